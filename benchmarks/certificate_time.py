"""How long one plan certificate takes: the compiled kernels against the NumPy/SciPy reference.

    python benchmarks/certificate_time.py [--contacts 4] [--grasps 5] [--calls 1000] [--seed 3]

For each of ``--grasps`` random grasps of soft contacts (graspopt.testing.random_grasp, random_wrench,
a Clarabel plan that is optimal), prints p50 and p99 of ``--calls`` calls after 50 warm-up calls of:

- ``kernel``: the compiled dual point, projection onto K* and bound (``_certificate_kernels.certify_compiled``
  through ``certificate._compiled_dual``) on the plan's completion and box;
- ``optimality_certificate``: the whole call (the program's copy, the completion, the box, the kernel);
- ``reference``: ``dual_from_plan`` + ``lower_bound`` (100 calls), on the same completion and box;

and the relative gap of both bounds.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

import graspopt
from graspopt.certificate import (
    WIDTH_PAD,
    _compiled_dual,
    _plan_and_box,
    dual_from_plan,
    lower_bound,
    optimality_certificate,
)
from graspopt.problem import ConicProgram, build_program
from graspopt.testing import random_grasp, random_wrench


def _percentiles(f: Callable[[], object], calls: int) -> tuple[float, float]:
    """(p50, p99) of one call of f, in microseconds, after 50 warm-up calls."""
    for _ in range(50):
        f()
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        f()
        times[i] = time.perf_counter() - t0
    return float(np.percentile(times, 50) * 1e6), float(np.percentile(times, 99) * 1e6)


def _report(prog: ConicProgram, data: np.ndarray, b: np.ndarray, c: np.ndarray, calls: int) -> str:
    """One grasp's line: the three timings and both relative gaps."""
    conic, z, value, lo, hi = _plan_and_box(prog, data, b, c)

    def reference() -> float:
        return lower_bound(conic, dual_from_plan(conic, z, hi - lo + WIDTH_PAD), lo, hi)[0]

    kernel = _percentiles(lambda: _compiled_dual(conic, z, lo, hi, None), calls)
    whole = _percentiles(lambda: optimality_certificate(prog, data, b, c), calls)
    ref = _percentiles(reference, 100)
    gap = optimality_certificate(prog, data, b, c).relative_gap
    ref_gap = (value - reference()) / abs(value)
    return (f"kernel p50 {kernel[0]:.1f} us p99 {kernel[1]:.1f} us | optimality_certificate p50 {whole[0]:.1f} us "
            f"p99 {whole[1]:.1f} us | reference p50 {ref[0]:.0f} us p99 {ref[1]:.0f} us | relative gap {gap:.1e} "
            f"(reference {ref_gap:.1e})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--contacts", type=int, default=4)
    parser.add_argument("--grasps", type=int, default=5)
    parser.add_argument("--calls", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    done = 0
    while done < args.grasps:
        g = random_grasp(rng, args.contacts, model="soft")
        w = random_wrench(rng)
        fp = graspopt.ForcePlanner(g, backend="clarabel")
        plan = fp.solve(w)
        if plan.status != "optimal":
            continue
        prog = build_program(fp.layout, "minmax")
        data, b = prog.data.copy(), prog.b.copy()
        prog.fill(data, b, g.G * fp.layout.scale, w)
        print(f"grasp {done}: " + _report(prog, data, b, plan.contact_vector, args.calls), flush=True)
        done += 1


if __name__ == "__main__":
    main()
