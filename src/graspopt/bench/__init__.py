"""The benchmark: accuracy, speed and plan quality (``graspopt bench``).

:func:`run_benchmark` writes ``bench.json``, ``bench.md`` and PNG plots into a
folder and returns the JSON content as a dict.  Sections:

- **accuracy**: :func:`graspopt.solve_single_finger` (a cone program) against
  the closed form (eq. 4-5, 11-12), max relative error of f_n over random cases
  in every regime (a, b, c and crush-limited);
- **speed** (median and p99, one run, methods interleaved round-robin so that
  load changes of the shared machine hit all of them alike; steady state: turns
  of ``block`` consecutive calls, the first not recorded, as in a control loop
  that plans every tick; the target methods also as single interleaved calls,
  with cold caches, reported beside the targets): the closed form
  (a scalar call per contact, and one vectorised call per grasp; plus the
  per-contact cost over a large batch), solve_single_finger (one call per
  contact), the analytic-law baseline, plan_forces, ForcePlanner clarabel
  (with and without the tie-break stage) and ForcePlanner qp, for 2 to 8 soft
  contacts, **new contact geometry every call**; and the reference every speed
  target is judged against: the same min-max problem written once in cvxpy
  with Parameters for the scaled grip transform (6 x n) and the wrench (DPP),
  re-solved with Clarabel every call;
- **targets**: ForcePlanner clarabel >= 4x faster than that reference at 4 soft
  contacts with p99 < 1 ms, ForcePlanner qp >= 10x faster with slip-safe plans;
- **quality** on random grasps and wrenches: the min-max plan (plan_forces)
  against the analytic-law baseline (:func:`graspopt.baseline.analytic_law_plan`):
  worst eps, slip-unsafe contacts, margins, baseline convergence; and the QP
  backend's objective loss against the SOCP;
- the machine and the library versions;
- **physics** (``physics=True``, ``graspopt bench --physics``; needs ``graspopt[sim]``): every
  controller of :mod:`graspopt.physics` on scenes A and B in MuJoCo (:func:`physics_section`).

Times are wall-clock (``time.perf_counter``) on whatever machine runs it; on a
shared machine only ratios measured within one run are meaningful.

Modules: :mod:`~graspopt.bench.cases` (the problems, from :mod:`graspopt.testing`),
:mod:`~graspopt.bench.reference` (the cvxpy DPP reference, the closed form),
:mod:`~graspopt.bench.timing` (interleaved round-robin timing), :mod:`~graspopt.bench.methods`
(the methods compared and the target rules), one module per section
(:mod:`~graspopt.bench.accuracy`, :mod:`~graspopt.bench.speed`, :mod:`~graspopt.bench.quality`,
:mod:`~graspopt.bench.native`, :mod:`~graspopt.bench.physics`) and
:mod:`~graspopt.bench.report` (JSON, markdown, plots).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspopt.bench.accuracy import accuracy_section
from graspopt.bench.cases import SPEED_TEMPLATE
from graspopt.bench.methods import (
    BASELINE_MAX_ITER,
    COLD_METHODS,
    MARGIN_TOL,
    METHOD_LABELS,
    QP_KEYS,
    QP_METHODS,
    TARGET_CLARABEL_P99_US,
    TARGET_CLARABEL_SPEEDUP,
    TARGET_CONTACTS,
    TARGET_QP_SPEEDUP,
    judge_targets,
    native_targets,
)
from graspopt.bench.native import TARGETS, native_section
from graspopt.bench.physics import PHYSICS_DURATION, physics_section
from graspopt.bench.quality import quality_section
from graspopt.bench.reference import DPPMinMax, grip_transform
from graspopt.bench.report import json_safe, library_versions, machine_info, markdown, physics_markdown, write_plots
from graspopt.bench.speed import speed_section
from graspopt.bench.timing import progress_bar

__all__ = [
    "BASELINE_MAX_ITER", "COLD_METHODS", "DPPMinMax", "MARGIN_TOL", "METHOD_LABELS", "PHYSICS_DURATION", "QP_KEYS",
    "QP_METHODS", "SIZES", "SPEED_TEMPLATE", "TARGETS", "TARGET_CLARABEL_P99_US", "TARGET_CLARABEL_SPEEDUP",
    "TARGET_CONTACTS", "TARGET_QP_SPEEDUP", "grip_transform", "physics_section", "run_benchmark",
]

#: Problem sizes and repetitions, full run and ``quick=True``.
SIZES: dict[str, dict[str, Any]] = {
    "full": {"accuracy_cases": 400, "contacts": [2, 3, 4, 5, 6, 7, 8], "pool": 40, "warmup": 5,
             "reps_fast": 400, "block": 10, "reps_law": 150, "reps_plan_forces": 25, "reps_single_finger": 10,
             "batch": 100_000, "quality_grasps": 1000},
    "quick": {"accuracy_cases": 16, "contacts": [2, 4], "pool": 8, "warmup": 2,
              "reps_fast": 30, "block": 10, "reps_law": 10, "reps_plan_forces": 2, "reps_single_finger": 1,
              "batch": 10_000, "quality_grasps": 40},
}


def run_benchmark(out_dir: str | os.PathLike[str], *, quick: bool = False, seed: int = 0,
                  progress: bool = True, physics: bool = False) -> dict[str, Any]:
    """Run the benchmark and write ``bench.json``, ``bench.md``, ``speed.png`` and ``quality.png``.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    quick : bool
        Small sizes (CI, tens of seconds): 2 and 4 contacts, few repetitions, 40 grasps.
    seed : int
        Seed of every random draw.
    progress : bool
        Show tqdm progress bars (on stderr).
    physics : bool
        Also run :func:`physics_section` (MuJoCo; key ``"physics"``, a markdown section).

    Returns
    -------
    dict
        The content of ``bench.json`` (non-finite numbers are null there).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sizes = SIZES["quick" if quick else "full"]
    rng = np.random.default_rng(seed)
    # independent streams per section, so that changing one section's size leaves the others alone
    r_acc, r_speed, r_quality = (np.random.default_rng(s) for s in rng.integers(0, 2**63, size=3))
    accuracy = accuracy_section(r_acc, sizes["accuracy_cases"], progress)
    speed = speed_section(r_speed, sizes, progress)
    targets = judge_targets(speed)
    with progress_bar(2 * max(int(sizes["reps_fast"]) // 2, 10), "native", progress) as bar:
        native = native_section(np.random.default_rng(seed + 11), sizes, bar.update)
    targets.update(native_targets(native))
    quality = quality_section(r_quality, sizes["quality_grasps"], progress)
    result: dict[str, Any] = {
        "meta": {"quick": quick, "seed": seed, "sizes": sizes,
                 "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                 "note": "wall-clock times on a shared machine: only ratios within one run are meaningful",
                 "wall_s": 0.0},
        "machine": machine_info(),
        "versions": library_versions(),
        "accuracy": accuracy,
        "speed": speed,
        "targets": targets,
        "native": native,
        "quality": quality,
        "files": {"json": "bench.json", "markdown": "bench.md", "png": []},
    }
    result["files"]["png"] = write_plots(out, speed, quality)
    del quality["_plot"]
    markdown_extra = ""
    if physics:
        result["physics"] = physics_section(quick=quick, progress=progress)
        markdown_extra = "\n" + physics_markdown(result["physics"])
    result["meta"]["wall_s"] = time.perf_counter() - start
    (out / "bench.md").write_text(markdown(json_safe(result, keep_inf=True)) + markdown_extra)
    result = json_safe(result)
    (out / "bench.json").write_text(json.dumps(result, indent=2))
    return result
