"""The benchmark of issue 4: accuracy, speed and plan quality (``graspopt bench``).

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
  contacts, **new contact geometry every call**; and the reference the issue
  defines: the same min-max problem written once in cvxpy with Parameters for
  the scaled grip transform (6 x n) and the wrench (DPP), re-solved with
  Clarabel every call;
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
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt import analytic
from graspopt.baseline import analytic_law_plan
from graspopt.bench_native import TARGETS, native_section
from graspopt.contact import Contact, tangent_frames
from graspopt.exceptions import GraspOptError
from graspopt.grasp import Grasp
from graspopt.grasp import grip_transform as grasp_grip_transform
from graspopt.planner import (
    distance_floor,
    error_expression,
    plan_forces,
    slip_constraints,
    solve_single_finger,
    torsion_scale,
)
from graspopt.solution import LIMIT_TOL, ForcePlan
from graspopt.solvers.settings import PLAN_OPTIONS

__all__ = ["run_benchmark", "DPPMinMax", "SIZES"]

FloatArray = NDArray[np.float64]

#: Problem sizes and repetitions, full run and ``quick=True``.
SIZES: dict[str, dict[str, Any]] = {
    "full": {"accuracy_cases": 400, "contacts": [2, 3, 4, 5, 6, 7, 8], "pool": 40, "warmup": 5,
             "reps_fast": 400, "block": 10, "reps_law": 150, "reps_plan_forces": 25, "reps_single_finger": 10,
             "batch": 100_000, "quality_grasps": 1000},
    "quick": {"accuracy_cases": 16, "contacts": [2, 4], "pool": 8, "warmup": 2,
              "reps_fast": 30, "block": 10, "reps_law": 10, "reps_plan_forces": 2, "reps_single_finger": 1,
              "batch": 10_000, "quality_grasps": 40},
}
#: max_iter of the analytic-law baseline in the benchmark (its default is 50).
BASELINE_MAX_ITER = 1000
#: Targets of issue 4 (4 soft contacts).
TARGET_CONTACTS = 4
TARGET_CLARABEL_SPEEDUP = 4.0
TARGET_CLARABEL_P99_US = 1000.0
TARGET_QP_SPEEDUP = 10.0
#: Slip-safety tolerance on margins (N) when counting unsafe contacts.
MARGIN_TOL = LIMIT_TOL

#: The contact template of the speed section (soft, paper-like numbers).
SPEED_TEMPLATE = Contact(position=[0.05, 0.0, 0.0], normal=[-1.0, 0.0, 0.0], mu=0.6, torsion=0.005,
                         f_nom=2.0, f_crush=30.0, f_min=0.1, alpha=1.0, beta=0.03, model="soft")

METHOD_LABELS = {
    "closed_form_scalar": "closed form, scalar call per contact",
    "closed_form_vectorised": "closed form, one vectorised call",
    "solve_single_finger": "solve_single_finger per contact",
    "analytic_law_baseline": "analytic-law baseline (iterated)",
    "plan_forces": "plan_forces (cvxpy, rebuilt)",
    "dpp_cvxpy_clarabel": "reference: cvxpy DPP + Clarabel (stage one)",
    "force_planner_native": "ForcePlanner native (graspopt's IPM, tie-break)",
    "force_planner_native_stage1": "ForcePlanner native, tie_break=False",
    "force_planner_clarabel": "ForcePlanner clarabel (default, one-solve tie-break)",
    "force_planner_clarabel_stage1": "ForcePlanner clarabel, tie_break=False",
    "force_planner_qp": "ForcePlanner qp (OSQP)",
    "force_planner_qp_daqp": "ForcePlanner qp:daqp",
}
#: The QP backends timed and checked (method name -> ForcePlanner backend).
QP_METHODS = {"force_planner_qp": "qp", "force_planner_qp_daqp": "qp:daqp"}
#: Short keys of the QP methods in the targets and quality sections ("qp", "qp_daqp").
QP_KEYS = {name: name.removeprefix("force_planner_") for name in QP_METHODS}
#: Timed a second time at TARGET_CONTACTS as single interleaved calls (cold caches).
COLD_METHODS = ("dpp_cvxpy_clarabel", "force_planner_native", "force_planner_native_stage1",
                "force_planner_clarabel", "force_planner_clarabel_stage1", *QP_METHODS)


# --------------------------------------------------------------------------- helpers


def _force_planner_class() -> Any:
    """graspopt.force_planner.ForcePlanner, or None when it is not available (imported lazily)."""
    try:
        from graspopt.force_planner import ForcePlanner
    except ImportError:
        return None
    return ForcePlanner


def _finite(x: Any, keep_inf: bool = False) -> Any:
    """JSON-safe: non-finite floats become None (unless ``keep_inf``), numpy values Python ones."""
    if isinstance(x, dict):
        return {str(k): _finite(v, keep_inf) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v, keep_inf) for v in x]
    if isinstance(x, np.ndarray):
        return _finite(x.tolist(), keep_inf)
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if keep_inf or math.isfinite(float(x)) else None
    return x


def _stats_us(times: Sequence[float]) -> dict[str, Any]:
    t = np.asarray(times, dtype=float) * 1e6
    if t.size == 0:
        return {"median_us": None, "p99_us": None, "n": 0}
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)), "n": int(t.size)}


def _random_unit(rng: np.random.Generator) -> FloatArray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _geometry(rng: np.random.Generator, k: int, radius: float = 0.05) -> tuple[FloatArray, FloatArray]:
    """k contacts around a sphere, alternating sides (so they can squeeze): positions, inward normals."""
    base = _random_unit(rng)
    normals = np.empty((k, 3))
    for i in range(k):
        n = (base if i % 2 == 0 else -base) + 0.7 * _random_unit(rng)
        normals[i] = n / np.linalg.norm(n)
    return -radius * normals, normals


def _random_contact(rng: np.random.Generator, position: FloatArray, normal: FloatArray, *,
                    model: str | None = None, active: bool = True) -> Contact:
    model = model or str(rng.choice(["soft", "point"]))
    return Contact(
        position=position, normal=normal, mu=float(rng.uniform(0.3, 1.0)),
        torsion=float(rng.uniform(0.002, 0.01)) if model == "soft" else None,
        f_nom=float(rng.uniform(0.5, 3.0)), f_crush=float(rng.uniform(10.0, 40.0)),
        f_min=float(rng.uniform(0.0, 0.3)), alpha=float(rng.uniform(0.2, 2.0)),
        beta=float(rng.choice([0.0, 0.003, 0.03, 0.3])), model=model, active=active,
    )


def random_grasp(rng: np.random.Generator, k: int, *, model: str | None = None,
                 passive: bool = False) -> Grasp:
    """A random grasp as in the test-suite: k contacts around a 5 cm sphere, random parameters."""
    p, n = _geometry(rng, k)
    contacts = [_random_contact(rng, p[i], n[i], model=model, active=not (passive and i == k - 1))
                for i in range(k)]
    return Grasp(contacts, origin=rng.normal(scale=0.01, size=3))


def random_wrench(rng: np.random.Generator, force: float = 3.0, moment: float = 0.03) -> FloatArray:
    return np.concatenate([rng.normal(scale=force, size=3), rng.normal(scale=moment, size=3)])


def grip_transform(grasp: Grasp, positions: FloatArray, normals: FloatArray) -> FloatArray:
    """G of ``grasp``'s layout at new positions/normals (equal to Grasp.from_arrays(...).G)."""
    return grasp_grip_transform(positions, tangent_frames(normals)[1], tuple(c.is_soft for c in grasp.contacts),
                                grasp.origin)


class DPPMinMax:
    """The issue's reference: the min-max stage-one problem written once in cvxpy (DPP).

    Parameters: ``Gs`` (6 x n_vars), the grip transform scaled as in the planner
    (c = torsion_scale * x), and ``w`` (6,); everything else (the contacts'
    mu, K', F_nom, F_crush, f_min, alpha, beta) is constant.  Every
    :meth:`solve` sets both parameters and re-solves with Clarabel at
    plan_forces' stage-one tolerances (cvxpy re-uses the compiled problem).
    """

    def __init__(self, grasp: Grasp) -> None:
        import cvxpy as cp

        self._cp = cp
        self.grasp = grasp
        self.scale = torsion_scale(grasp)
        n, k = grasp.n_vars, len(grasp)
        self.Gs = cp.Parameter((6, n), name="Gs")
        self.w = cp.Parameter(6, name="w")
        self.x = cp.Variable(n)
        delta = cp.Variable(k)
        self.t = cp.Variable(nonneg=True)
        cons = [self.Gs @ self.x == -self.w]
        for i, (c, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
            f_n = self.x[j + 2]
            cons += slip_constraints(c, self.x[j : j + 2], f_n, self.x[j + 3] if c.is_soft else None,
                                     delta[i])
            cons += [delta[i] >= distance_floor(c), f_n >= c.f_min, f_n <= c.f_crush]
            if c.active or c.beta > 0:
                e, extra, _ = error_expression(c, f_n, delta[i])
                cons += extra + [e <= self.t]
        self.problem = cp.Problem(cp.Minimize(self.t), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a formulation error
            raise RuntimeError("the reference problem is not DPP")

    def solve(self, wrench: FloatArray, positions: FloatArray, normals: FloatArray) -> tuple[str, float]:
        """Set the parameters (new geometry) and re-solve; returns (status, t*)."""
        self.Gs.value = grip_transform(self.grasp, positions, normals) * self.scale
        self.w.value = wrench
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            self.problem.solve(solver=self._cp.CLARABEL, **PLAN_OPTIONS)
        value = self.t.value
        return str(self.problem.status), float(value) if value is not None else math.inf


def _time_round_robin(methods: dict[str, tuple[Callable[[int], Any], int]], warmup: int,
                      tick: Callable[[], None] | None = None, block: int = 1) -> dict[str, list[float]]:
    """Time each method (called with the repetition index), interleaved round-robin after a warm-up.

    ``block`` > 1: each turn of a method is ``block`` consecutive calls whose first is
    not recorded (steady state: a control loop calls its planner every tick, so its code
    and data stay in cache; single calls interleaved with cvxpy's measure the planner
    with cold caches instead).  Interleaving the turns makes load changes of the shared
    machine hit every method alike.
    """
    for fn, _ in methods.values():
        for r in range(warmup):
            fn(r)
    times: dict[str, list[float]] = {name: [] for name in methods}
    calls = dict.fromkeys(methods, 0)  # each method sees the same sequence of ticks
    per_turn = max(block - 1, 1)
    for _ in range(max(_turns(reps, block) for _, reps in methods.values())):
        for name, (fn, reps) in methods.items():
            left = reps - len(times[name])
            for j in range(min(per_turn, left) + (block > 1) if left > 0 else 0):
                t0 = time.perf_counter()
                fn(calls[name])
                dt = time.perf_counter() - t0
                calls[name] += 1
                if block == 1 or j > 0:
                    times[name].append(dt)
        if tick is not None:
            tick()
    return times


def _turns(reps: int, block: int) -> int:
    """Turns of _time_round_robin that record ``reps`` calls in turns of ``block``."""
    return -(-reps // max(block - 1, 1))


def _progress(total: int, desc: str, enabled: bool) -> Any:
    # plain tqdm: tqdm.auto warns in Jupyter without ipywidgets, even when disabled
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, file=sys.stderr)


# --------------------------------------------------------------------------- sections


def _machine() -> dict[str, Any]:
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        affinity = None
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
            "cpus_available": affinity, "python": sys.version.split()[0],
            "python_implementation": platform.python_implementation()}


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for key, dist in (("graspopt", "graspopt"), ("numpy", "numpy"), ("scipy", "scipy"),
                      ("cvxpy", "cvxpy"), ("clarabel", "clarabel"), ("qpsolvers", "qpsolvers"),
                      ("osqp", "osqp"), ("daqp", "daqp"), ("pinocchio", "pin"), ("matplotlib", "matplotlib")):
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = None
    return out


def _accuracy_case(rng: np.random.Generator, i: int) -> tuple[Contact, float, float, str]:
    """A random single-finger case; regimes a, b, c and crush-limited in turn, soft and point."""
    model = "soft" if i % 2 == 0 else "point"
    kind = ("a", "b", "c", "crush")[(i // 2) % 4]
    mu = float(rng.uniform(0.3, 1.0))
    torsion = float(rng.uniform(0.002, 0.01))
    f_nom, f_crush = float(rng.uniform(0.5, 3.0)), float(rng.uniform(10.0, 40.0))
    alpha = float(rng.uniform(0.2, 2.0))
    inv_sin = (float(analytic.limit_surface_norm(mu, torsion)) / (torsion * mu) if model == "soft"
               else math.sqrt(1.0 + mu * mu) / mu)
    # the offset sqrt(beta/alpha * inv_sin) of eq. 4 / eq. 12 at f_t = 0
    offset = {"a": 0.0, "b": rng.uniform(0.1, 0.9) * f_nom, "c": rng.uniform(1.1, 3.0) * f_nom,
              "crush": rng.uniform(0.0, 2.0)}[kind]
    beta = alpha * float(offset) ** 2 / inv_sin
    contact = Contact(position=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], mu=mu,
                      torsion=torsion if model == "soft" else None, f_nom=f_nom, f_crush=f_crush,
                      f_min=float(rng.uniform(0.0, 0.3)), alpha=alpha, beta=beta, model=model)
    m = float(rng.uniform(-0.3, 0.3) * torsion * f_nom) if model == "soft" else 0.0
    if kind == "crush":  # the law asks for more than F_crush (and may slip at F_crush)
        load = float(mu * f_crush * rng.uniform(0.95, 1.3))
    else:
        load = float(mu * rng.uniform(0.0, 0.6) * f_crush)
    return contact, load, m, kind


def _closed_form(contact: Contact, load: float, m: float) -> float:
    common = {"mu": contact.mu, "f_nom": contact.f_nom, "f_crush": contact.f_crush,
              "alpha": contact.alpha, "beta": contact.beta, "f_min": contact.f_min}
    if contact.is_soft:
        return float(analytic.optimal_normal_force_3d(load, m, torsion=contact.k_torsion, **common))
    return float(analytic.optimal_normal_force_2d(load, **common))


def _accuracy(rng: np.random.Generator, n: int, progress: bool) -> dict[str, Any]:
    errors: dict[str, list[float]] = {"a": [], "b": [], "c": [], "crush": []}
    worst: dict[str, Any] | None = None
    with _progress(n, "accuracy", progress) as bar:
        for i in range(n):
            contact, load, m, kind = _accuracy_case(rng, i)
            want = _closed_form(contact, load, m)
            got = solve_single_finger(contact, load, m).normal_force
            err = abs(got - want) / max(abs(want), 1e-12)
            errors[kind].append(err)
            if worst is None or err > worst["rel_error"]:
                worst = {"rel_error": err, "regime": kind, "model": contact.model, "f_t": load, "m": m,
                         "closed_form": want, "cone_program": got}
            bar.update()
    every = [e for v in errors.values() for e in v]
    return {
        "n_cases": n,
        "max_rel_error": max(every) if every else None,
        "median_rel_error": float(np.median(every)) if every else None,
        "by_regime": {k: {"n": len(v), "max_rel_error": max(v) if v else None} for k, v in errors.items()},
        "worst_case": worst,
        "quantity": "normal force f_n, |cone - closed| / closed",
    }


def _speed_pool(rng: np.random.Generator, k: int, size: int) -> list[dict[str, Any]]:
    """Feasible (geometry, wrench) ticks for k soft contacts with the speed template."""
    template = Grasp.from_arrays(*_geometry(rng, k), SPEED_TEMPLATE)
    probe = DPPMinMax(template)
    pool: list[dict[str, Any]] = []
    tries = 0
    while len(pool) < size and tries < 50 * size:
        tries += 1
        p, n = _geometry(rng, k)
        w = random_wrench(rng, force=1.5, moment=0.015)
        status, _ = probe.solve(w, p, n)
        if status == "optimal":
            grasp = Grasp.from_arrays(p, n, SPEED_TEMPLATE)
            pool.append({"p": p, "n": n, "w": w, "grasp": grasp})
    if not pool:  # pragma: no cover - the generator makes mostly feasible grasps
        raise RuntimeError(f"no feasible {k}-contact grasp found for the speed benchmark")
    return pool


def _planner_tick(planner: Any, pool: list[dict[str, Any]]) -> Callable[[int], ForcePlan]:
    def tick(r: int) -> ForcePlan:
        t = pool[r % len(pool)]
        return planner.solve(t["w"], t["p"], t["n"])  # type: ignore[no-any-return]

    return tick


def _speed_methods(pool: list[dict[str, Any]], loads: FloatArray, moments: FloatArray,
                   sizes: dict[str, Any], law_kw: dict[str, Any]) -> dict[str, tuple[Callable[[int], Any], int]]:
    """The per-tick callables (index -> one plan) of the methods that need no ForcePlanner."""
    npool, k = loads.shape
    loads_list, moments_list = loads.tolist(), moments.tolist()
    dpp = DPPMinMax(pool[0]["grasp"])
    contact = SPEED_TEMPLATE

    def cf_scalar(r: int) -> None:
        row, mrow = loads_list[r % npool], moments_list[r % npool]
        for i in range(k):
            analytic.optimal_normal_force_3d(row[i], mrow[i], **law_kw)

    def cf_vec(r: int) -> None:
        analytic.optimal_normal_force_3d(loads[r % npool], moments[r % npool], **law_kw)

    def single(r: int) -> None:
        row, mrow = loads_list[r % npool], moments_list[r % npool]
        for i in range(k):
            solve_single_finger(contact, row[i], mrow[i])

    def law(r: int) -> None:
        tick = pool[r % npool]
        analytic_law_plan(tick["grasp"], tick["w"], max_iter=BASELINE_MAX_ITER)

    def pf(r: int) -> None:
        tick = pool[r % npool]
        plan_forces(tick["grasp"], tick["w"])

    def ref(r: int) -> None:
        tick = pool[r % npool]
        dpp.solve(tick["w"], tick["p"], tick["n"])

    return {
        "closed_form_scalar": (cf_scalar, sizes["reps_fast"]),
        "closed_form_vectorised": (cf_vec, sizes["reps_fast"]),
        "solve_single_finger": (single, sizes["reps_single_finger"]),
        "analytic_law_baseline": (law, sizes["reps_law"]),
        "plan_forces": (pf, sizes["reps_plan_forces"]),
        "dpp_cvxpy_clarabel": (ref, sizes["reps_fast"]),
    }


def _speed(rng: np.random.Generator, sizes: dict[str, Any], progress: bool) -> dict[str, Any]:
    FP = _force_planner_class()
    contacts = list(sizes["contacts"])
    per_k: dict[str, dict[str, Any]] = {name: {} for name in METHOD_LABELS}
    slip_safe_qp: dict[str, bool] = {}
    unplanned: dict[str, dict[str, int]] = {}
    optimal_ticks: dict[str, dict[str, int]] = {}
    errors: dict[str, str] = {}
    c0 = SPEED_TEMPLATE
    law_kw: dict[str, Any] = {"mu": c0.mu, "torsion": c0.torsion, "f_nom": c0.f_nom, "f_crush": c0.f_crush,
              "alpha": c0.alpha, "beta": c0.beta, "f_min": c0.f_min}
    block = int(sizes["block"])
    per_k_rounds = _turns(int(sizes["reps_fast"]), block)
    cold_reps = max(int(sizes["reps_fast"]) // 2, 1)
    rounds_total = len(contacts) * per_k_rounds + (cold_reps if TARGET_CONTACTS in contacts else 0)
    cold: dict[str, dict[str, Any]] = {}
    with _progress(rounds_total, "speed", progress) as bar:
        for k in contacts:
            pool = _speed_pool(rng, k, sizes["pool"])
            npool = len(pool)
            loads = rng.uniform(0.0, 5.0, size=(npool, k))
            moments = rng.uniform(-0.005, 0.005, size=(npool, k))
            methods = _speed_methods(pool, loads, moments, sizes, law_kw)
            if FP is not None:
                configs: list[tuple[str, dict[str, Any]]] = [
                    ("force_planner_native", {"backend": "native"}),
                    ("force_planner_native_stage1", {"backend": "native", "tie_break": False}),
                    ("force_planner_clarabel", {"backend": "clarabel"}),
                    ("force_planner_clarabel_stage1", {"backend": "clarabel", "tie_break": False}),
                    *((name, {"backend": b}) for name, b in QP_METHODS.items()),
                ]
                for name, kwargs in configs:
                    try:
                        planner = FP(pool[0]["grasp"], **kwargs)
                    except Exception as exc:  # noqa: BLE001 - recorded, the benchmark goes on
                        errors[name] = f"{type(exc).__name__}: {exc}"
                        continue
                    fp = _planner_tick(planner, pool)
                    methods[name] = (fp, sizes["reps_fast"])
                    plans = [fp(r) for r in range(npool)]
                    optimal_ticks.setdefault(name, {})[str(k)] = sum(p.is_optimal() for p in plans)
                    if name in QP_METHODS:
                        # every plan slip-safe and balanced; a tick without a plan (the inner
                        # polygon can be infeasible next to slip where the cone is not) must come
                        # back flagged, and is counted
                        safe = all(p.is_slip_safe(MARGIN_TOL) and p.equilibrium_residual() < 1e-6
                                   if p.is_optimal() else p.status in ("infeasible", "solver_error")
                                   for p in plans)
                        slip_safe_qp[name] = slip_safe_qp.get(name, True) and safe
                        unplanned.setdefault(name, {})[str(k)] = sum(not p.is_optimal() for p in plans)
            times = _time_round_robin(methods, sizes["warmup"], bar.update, block=block)
            for name, t in times.items():
                per_k[name][str(k)] = _stats_us(t)
            if k == TARGET_CONTACTS:  # the target methods once more, single calls (cold caches)
                subset = {name: (methods[name][0], cold_reps) for name in COLD_METHODS if name in methods}
                cold = {name: _stats_us(t)
                        for name, t in _time_round_robin(subset, sizes["warmup"], bar.update).items()}

    # per-contact cost of the closed form over a large batch
    batch = int(sizes["batch"])
    f_t = rng.uniform(0.0, 5.0, size=batch)
    m = rng.uniform(-0.005, 0.005, size=batch)
    t_batch = []
    for _ in range(5):
        t0 = time.perf_counter()
        analytic.optimal_normal_force_3d(f_t, m, **law_kw)
        t_batch.append(time.perf_counter() - t0)
    t_scalar = []
    fl, ml = f_t[:200].tolist(), m[:200].tolist()
    for i in range(200):
        t0 = time.perf_counter()
        analytic.optimal_normal_force_3d(fl[i], ml[i], **law_kw)
        t_scalar.append(time.perf_counter() - t0)
    return {
        "contacts": contacts,
        "model": "soft",
        "template": {"mu": c0.mu, "torsion": c0.torsion, "f_nom": c0.f_nom, "f_crush": c0.f_crush,
                     "f_min": c0.f_min, "alpha": c0.alpha, "beta": c0.beta},
        "geometry": "new contact positions and normals every call (a pool of feasible ticks, cycled)",
        "timing": f"steady state: turns of {block} consecutive calls per method, the first not recorded, "
                  "turns interleaved round-robin over the methods",
        "cold": {"contacts": TARGET_CONTACTS, "methods": cold,
                 "timing": "single calls interleaved round-robin over these methods (each call follows "
                           "the others': cold caches)"},
        "labels": METHOD_LABELS,
        "methods": {name: v for name, v in per_k.items()},
        "force_planner_available": FP is not None,
        "errors": errors,
        "qp_slip_safe": slip_safe_qp if FP is not None else None,  # per QP method
        "qp_unplanned_ticks": unplanned,  # per QP method and k: flagged ticks (no plan)
        "pool_size": int(sizes["pool"]),
        "optimal_ticks": optimal_ticks,
        "closed_form_per_contact": {
            "scalar_call": _stats_us(t_scalar),
            "vectorised_batch": {"batch": batch, "per_contact_ns_median": float(np.median(t_batch)) / batch * 1e9,
                                 "call_median_us": float(np.median(t_batch)) * 1e6},
        },
        "reference": "cvxpy DPP problem with Parameters Gs (6 x n) and w (6), built once, re-solved by "
                     "Clarabel at plan_forces' stage-one tolerances (PLAN_OPTIONS)",
    }


def _targets(speed: dict[str, Any]) -> dict[str, Any]:
    key = str(TARGET_CONTACTS)
    methods = speed["methods"]
    ref = methods["dpp_cvxpy_clarabel"].get(key, {})
    cold = speed.get("cold", {}).get("methods", {})
    out: dict[str, Any] = {"contacts": TARGET_CONTACTS, "reference_median_us": ref.get("median_us"),
                           "reference_p99_us": ref.get("p99_us")}

    def entry(name: str, speedup_target: float, p99_target: float | None) -> dict[str, Any]:
        s = methods[name].get(key, {})
        med, p99 = s.get("median_us"), s.get("p99_us")
        speedup = ref["median_us"] / med if med and ref.get("median_us") else None
        ok = speedup is not None and speedup >= speedup_target
        if p99_target is not None:
            ok = ok and p99 is not None and p99 < p99_target
        c, c_ref = cold.get(name, {}), cold.get("dpp_cvxpy_clarabel", {})
        cold_speedup = (c_ref["median_us"] / c["median_us"]
                        if c.get("median_us") and c_ref.get("median_us") else None)
        return {"median_us": med, "p99_us": p99, "speedup": speedup, "speedup_target": speedup_target,
                "p99_target_us": p99_target, "pass": bool(ok), "cold_median_us": c.get("median_us"),
                "cold_p99_us": c.get("p99_us"), "cold_speedup": cold_speedup}

    # issue 11: judged on single calls interleaved call by call with the reference (cold)
    for label, name in (("native", "force_planner_native"), ("native_stage1", "force_planner_native_stage1")):
        e = entry(name, TARGETS["native_speedup"], TARGETS["native_p99_us"])
        e["pass"] = bool(e["cold_speedup"] is not None and e["cold_speedup"] >= TARGETS["native_speedup"]
                         and e["cold_p99_us"] is not None and e["cold_p99_us"] < TARGETS["native_p99_us"])
        e["criterion"] = "cold (single calls interleaved call by call with the reference)"
        out[label] = e
    out["clarabel"] = entry("force_planner_clarabel", TARGET_CLARABEL_SPEEDUP, TARGET_CLARABEL_P99_US)
    out["clarabel_stage1"] = entry("force_planner_clarabel_stage1", TARGET_CLARABEL_SPEEDUP,
                                   TARGET_CLARABEL_P99_US)
    for name, label in QP_KEYS.items():
        qp = entry(name, TARGET_QP_SPEEDUP, None)
        qp["slip_safe"] = (speed.get("qp_slip_safe") or {}).get(name)
        qp["unplanned_ticks"] = sum((speed.get("qp_unplanned_ticks") or {}).get(name, {}).values())
        qp["pass"] = bool(qp["pass"] and qp["slip_safe"])
        out[label] = qp
    out["note"] = ("speed-up = reference median / method median, same run, steady state (the pass "
                   "criterion of issue 4's targets); cold = the same ratio from single calls interleaved "
                   "with the others (cold caches: the pass criterion of issue 11's native targets); 'native' "
                   "is graspopt's own solver; 'clarabel' is the default "
                   "Clarabel backend (one interior-point solve of min t + w_tb R, the tie-break), "
                   "'clarabel_stage1' solves the same problem as the reference (min t); 'qp' is the "
                   "default QP backend (OSQP), 'qp_daqp' the same QP solved by DAQP")
    return out


def _quality(rng: np.random.Generator, n: int, progress: bool) -> dict[str, Any]:
    FP = _force_planner_class()
    mm_obj: list[float] = []
    base_obj: list[float] = []  # paired with mm_obj (grasps the planner solved)
    mm_margins: list[float] = []
    base_margins: list[float] = []
    base_unsafe = mm_unsafe = base_crush = mm_slipping_grasps = 0
    base_infeasible_grasps_unsafe = 0  # baseline plans on grasps without any feasible plan
    conv = not_conv = 0
    iterations: list[int] = []
    law_residuals: list[float] = []
    # per QP backend (the default and DAQP): objective losses, slip-unsafe contacts, failures
    qp_runs: dict[str, dict[str, Any]] = {b: {"loss": [], "unsafe": 0, "fail": 0} for b in QP_METHODS.values()}
    qp_key = {backend: QP_KEYS[name] for name, backend in QP_METHODS.items()}
    fp_diff: list[float] = []
    fp_fail = 0
    native_diff: list[float] = []
    native_fail = native_fallbacks = 0
    infeasible = 0
    baseline_feasible = baseline_better = base_slipping_grasps = 0
    feasible_mask: list[bool] = []
    with _progress(n, "quality", progress) as bar:
        for i in range(n):
            k = int(rng.integers(2, 9))
            grasp = random_grasp(rng, k, passive=bool(i % 4 == 0))
            w = random_wrench(rng)
            base = analytic_law_plan(grasp, w, max_iter=BASELINE_MAX_ITER)
            conv += bool(base.info["converged"])
            not_conv += not base.info["converged"]
            iterations.append(int(base.info["iterations"]))  # type: ignore[call-overload]
            law_residuals.append(float(base.info["law_residual"]))  # type: ignore[arg-type]
            b_unsafe = int(np.sum(base.margins < -MARGIN_TOL))
            try:
                plan = plan_forces(grasp, w)
            except GraspOptError:
                infeasible += 1
                base_infeasible_grasps_unsafe += b_unsafe
                bar.update()
                continue
            mm_obj.append(plan.objective)
            base_obj.append(base.objective)
            mm_margins += plan.margins.tolist()
            base_margins += base.margins.tolist()
            mm_unsafe += int(np.sum(plan.margins < -MARGIN_TOL))
            mm_slipping_grasps += bool(np.any(plan.margins < -MARGIN_TOL))
            base_unsafe += b_unsafe
            base_crush += int(np.sum(base.normal_forces >= np.array([c.f_crush for c in grasp.contacts])
                                     * (1 - 1e-12)))
            ok = (np.isfinite(base.objective) and base.is_slip_safe(MARGIN_TOL)
                  and base.within_force_limits())
            baseline_feasible += bool(ok)
            feasible_mask.append(bool(ok))
            base_slipping_grasps += b_unsafe > 0
            baseline_better += bool(ok and base.objective < plan.objective * (1 - 1e-6) - 1e-8)
            if FP is not None:
                for backend in ("native", "clarabel", *QP_METHODS.values()):
                    try:
                        fp = FP(grasp, backend=backend)
                        other = fp.solve(w)
                    except Exception:  # noqa: BLE001 - counted as a failure
                        other = None
                    good = other is not None and other.is_optimal()
                    if backend == "native":
                        native_fallbacks += int(fp.backend.fallbacks) if other is not None else 0
                        if good:
                            native_diff.append((other.objective - plan.objective) / max(plan.objective, 1e-12))
                        else:
                            native_fail += 1
                    elif backend == "clarabel":
                        if good:
                            fp_diff.append(abs(other.objective - plan.objective) / max(plan.objective, 1e-12))
                        else:
                            fp_fail += 1
                    elif good:
                        qp_runs[backend]["loss"].append((other.objective - plan.objective)
                                                        / max(plan.objective, 1e-12))
                        qp_runs[backend]["unsafe"] += int(np.sum(other.margins < -MARGIN_TOL))
                    else:
                        qp_runs[backend]["fail"] += 1
            bar.update()

    mm = np.asarray(mm_obj)
    bo = np.asarray(base_obj)
    both = np.asarray(feasible_mask, dtype=bool) & (mm > 0)  # baseline slip-safe and within limits
    ratio = bo[both] / mm[both]

    def pct(values: Sequence[float], q: float) -> float | None:
        if not len(values):
            return None
        arr = np.asarray(values, dtype=float)  # with inf present, no interpolation (inf - inf)
        return float(np.percentile(arr, q, method="linear" if np.isfinite(arr).all() else "nearest"))

    def margins(values: Sequence[float]) -> dict[str, Any]:
        return {"min": min(values) if values else None, "median": pct(values, 50)}

    return {
        "n_grasps": n,
        "contacts_per_grasp": [2, 8],
        "models": "soft and point mixed at random; every 4th grasp has one passive contact",
        "wrench": "force ~ N(0, 3 N) per axis, moment ~ N(0, 0.03 N*m) per axis",
        "n_feasible": len(mm_obj),
        "n_infeasible": infeasible,
        "minmax": {
            "solver": "plan_forces",
            "worst_eps": float(mm.max()) if mm.size else None,
            "median_eps": pct(mm_obj, 50),
            "slip_unsafe_contacts": mm_unsafe,
            "grasps_with_a_slipping_contact": int(mm_slipping_grasps),
            "margins": margins(mm_margins),
        },
        "baseline": {
            "max_iter": BASELINE_MAX_ITER,
            "converged": conv,
            "not_converged": not_conv,
            "iterations_median": pct(iterations, 50),
            "iterations_max": max(iterations) if iterations else None,
            "law_residual_median": pct(law_residuals, 50),
            "law_residual_max": max(law_residuals) if law_residuals else None,
            "worst_eps": float(bo.max()) if bo.size else None,
            "worst_finite_eps": float(bo[np.isfinite(bo)].max()) if np.isfinite(bo).any() else None,
            "median_eps": pct(bo.tolist(), 50),
            "grasps_with_infinite_eps": int(np.sum(~np.isfinite(bo))),
            "grasps_with_a_slipping_contact": int(base_slipping_grasps),
            "slip_unsafe_contacts": base_unsafe,
            "crush_limited_contacts": base_crush,
            "slip_unsafe_contacts_on_infeasible_grasps": base_infeasible_grasps_unsafe,
            "feasible_plans": baseline_feasible,
            "better_than_minmax": baseline_better,
            "margins": margins(base_margins),
        },
        "eps_ratio_baseline_over_minmax": {
            "over": "grasps where the baseline plan is feasible (slip-safe, within force limits)",
            "n": int(ratio.size), "min": float(ratio.min()) if ratio.size else None,
            "median": pct(ratio.tolist(), 50), "p90": pct(ratio.tolist(), 90),
        },
        **{qp_key[backend]: {
            "backend": backend, "available": FP is not None,
            "n": len(run["loss"]), "failures": run["fail"],
            "objective_loss_rel_median": pct(run["loss"], 50),
            "objective_loss_rel_p95": pct(run["loss"], 95),
            "objective_loss_rel_max": max(run["loss"]) if run["loss"] else None,
            "slip_unsafe_contacts": run["unsafe"],
        } for backend, run in qp_runs.items()},
        "force_planner_native_vs_plan_forces": {
            "n": len(native_diff), "failures": native_fail, "clarabel_fallbacks": native_fallbacks,
            "objective_rel_diff_max": max(map(abs, native_diff)) if native_diff else None,
            "objective_rel_excess_max": max(native_diff) if native_diff else None,
            "within_1e-6": int(sum(abs(d) <= 1e-6 for d in native_diff)),
        },
        "force_planner_clarabel_vs_plan_forces": {
            "n": len(fp_diff), "failures": fp_fail,
            "objective_rel_diff_max": max(fp_diff) if fp_diff else None,
        },
        "_plot": {"minmax": mm.tolist(), "baseline": bo.tolist(), "qp_loss": qp_runs["qp"]["loss"]},
    }


# --------------------------------------------------------------------------- outputs


def _plots(out: Path, speed: dict[str, Any], quality: dict[str, Any]) -> list[str]:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    files = []
    fig = Figure(figsize=(11, 5.5))
    ax = fig.add_subplot()
    ks = speed["contacts"]
    for name, per_k in speed["methods"].items():
        xs = [k for k in ks if per_k.get(str(k), {}).get("median_us")]
        if not xs:
            continue
        ys = [per_k[str(k)]["median_us"] for k in xs]
        p99 = [per_k[str(k)]["p99_us"] for k in xs]
        line, = ax.plot(xs, ys, marker="o", label=METHOD_LABELS[name])
        # p99 as a thin dotted line of the same colour: shaded bands overlapped until unreadable
        ax.plot(xs, p99, ls=":", lw=1, color=line.get_color())
    ax.axhline(1000.0, color="k", lw=0.8, ls="--", label="1 ms (1 kHz loop)")
    ax.set_yscale("log")
    ax.set_xticks(ks)  # contact counts are integers
    ax.set_xlabel("number of soft contacts [-]")
    ax.set_ylabel("time per plan [us] (solid: median, dotted: p99)")
    ax.set_title("graspopt: time per plan, new geometry every call")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out / "speed.png", dpi=110)
    files.append("speed.png")

    fig = Figure(figsize=(11, 4.5))
    ax1, ax2 = fig.subplots(1, 2)
    mm = np.asarray(quality["_plot"]["minmax"], dtype=float)
    bo = np.asarray(quality["_plot"]["baseline"], dtype=float)
    if mm.size:
        finite = np.isfinite(bo)
        top = float(np.nanmax(np.concatenate([mm, bo[finite]]))) * 3.0 if finite.any() else 10.0
        low = max(float(np.min(mm[mm > 0])) / 3.0 if np.any(mm > 0) else 1e-3, 1e-6)
        ax1.scatter(np.maximum(mm[finite], low), np.maximum(bo[finite], low), s=6, alpha=0.5,
                    label="baseline eps finite (active contacts slip-safe)")
        if (~finite).any():
            ax1.scatter(np.maximum(mm[~finite], low), np.full((~finite).sum(), top), s=6, marker="x",
                        color="C3", label="baseline slips (eps = inf)")
        ax1.plot([low, top], [low, top], "k--", lw=0.8, label="equal (below: a passive contact slips)")
        ax1.set_xscale("log")
        ax1.set_yscale("log")
    ax1.set_xlabel("min-max plan: max_i eps_i [-]")
    ax1.set_ylabel("analytic-law baseline: max_i eps_i [-]")
    ax1.set_title("worst eps per grasp")
    ax1.legend(fontsize=7)
    loss = np.asarray(quality["_plot"]["qp_loss"], dtype=float)
    if loss.size:
        ax2.hist(np.log10(np.maximum(loss, 1e-6)), bins=40)
    ax2.set_xlabel("log10 (eps_qp - eps_socp) / eps_socp [-]")  # short: a long label was clipped
    ax2.set_ylabel("grasps [-]")
    ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_title("ForcePlanner qp: objective loss vs SOCP (floor 1e-6)")
    fig.tight_layout()
    fig.savefig(out / "quality.png", dpi=110)
    files.append("quality.png")
    return files


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "PASS" if x else "FAIL"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "inf"
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.{digits - 1}e}"
        return f"{x:.{digits}g}"
    return str(x)


def _markdown(result: dict[str, Any]) -> str:
    m, v = result["machine"], result["versions"]
    acc, sp, tg, q = result["accuracy"], result["speed"], result["targets"], result["quality"]
    lines = [
        "# graspopt benchmark",
        "",
        f"Run {result['meta']['created']}, {'quick' if result['meta']['quick'] else 'full'} mode, "
        f"seed {result['meta']['seed']}, {result['meta']['wall_s']:.1f} s.",
        "",
        f"Machine: {m['platform']}, {m['cpu_count']} CPUs ({m['cpus_available']} available), "
        f"Python {m['python']}.",
        "Libraries: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".",
        "",
        "> Times are wall clock on a shared, noisy machine: absolute numbers vary from run to run;",
        "> only ratios within one run are meaningful (methods are timed interleaved, round-robin,",
        f"> {result['speed']['timing']}).",
        "",
        "## Accuracy: solve_single_finger vs the closed form",
        "",
        "| regime | cases | max relative error of f_n |",
        "|---|---:|---:|",
    ]
    for r, s in acc["by_regime"].items():
        lines.append(f"| {r} | {s['n']} | {_fmt(s['max_rel_error'])} |")
    lines += [f"| **all** | {acc['n_cases']} | **{_fmt(acc['max_rel_error'])}** |", ""]
    ks = sp["contacts"]
    lines += ["## Speed: time per plan, soft contacts, new geometry every call",
              "", "Median [us] (p99 [us]); n repetitions in the JSON.", "",
              "| method | " + " | ".join(f"k={k}" for k in ks) + " |",
              "|---|" + "---:|" * len(ks)]
    for name, per_k in sp["methods"].items():
        cells = []
        for k in ks:
            s = per_k.get(str(k), {})
            cells.append(f"{_fmt(s.get('median_us'))} ({_fmt(s.get('p99_us'))})" if s.get("median_us")
                         else "n/a")
        lines.append(f"| {METHOD_LABELS[name]} | " + " | ".join(cells) + " |")
    cf = sp["closed_form_per_contact"]
    lines += ["", f"Closed form per contact: scalar call {_fmt(cf['scalar_call']['median_us'])} us median; "
              f"vectorised over {cf['vectorised_batch']['batch']} contacts "
              f"{_fmt(cf['vectorised_batch']['per_contact_ns_median'])} ns per contact.", ""]
    if sp["optimal_ticks"]:
        lines += ["ForcePlanner plans with status optimal, per k, out of the "
                  f"{sp['pool_size']} ticks of the pool: "
                  + "; ".join(f"{METHOD_LABELS[n]}: {c}" for n, c in sp["optimal_ticks"].items()), ""]
    if sp["errors"]:
        lines += ["Errors: " + "; ".join(f"{k}: {e}" for k, e in sp["errors"].items()), ""]
    lines += [f"## Targets ({tg['contacts']} soft contacts, reference: cvxpy DPP + Clarabel, "
              f"median {_fmt(tg['reference_median_us'])} us, p99 {_fmt(tg['reference_p99_us'])} us)", "",
              "| method | median [us] | p99 [us] | speed-up | target | result | cold: median [us] (p99) | "
              "cold speed-up |", "|---|---:|---:|---:|---|---|---:|---:|"]
    for key, label in (("native", "ForcePlanner native (judged cold)"),
                       ("native_stage1", "ForcePlanner native, tie_break=False (judged cold)"),
                       ("clarabel", "ForcePlanner clarabel (default, one-solve tie-break)"),
                       ("clarabel_stage1", "ForcePlanner clarabel, tie_break=False"),
                       ("qp", "ForcePlanner qp (OSQP)"), ("qp_daqp", "ForcePlanner qp:daqp")):
        e = tg[key]
        target = f">= {e['speedup_target']:g}x" + (f", p99 < {e['p99_target_us']:g} us"
                                                    if e["p99_target_us"] else "")
        if key.startswith("qp"):
            target += (f", slip-safe ({_fmt(e['slip_safe'])}; ticks without a plan, flagged: "
                       f"{e['unplanned_ticks']})")
        lines.append(f"| {label} | {_fmt(e['median_us'])} | {_fmt(e['p99_us'])} | "
                     f"{_fmt(e['speedup'])} | {target} | {_fmt(e['pass'])} | "
                     f"{_fmt(e['cold_median_us'])} ({_fmt(e['cold_p99_us'])}) | {_fmt(e['cold_speedup'])} |")
    nat = result["native"]
    g, bt, tk, fu = nat["growth"], nat["batch"], nat["controller_tick"], nat["first_use"]
    nq = q["force_planner_native_vs_plan_forces"]
    lines += ["", "## graspopt's own solver (issue 11 targets)", "",
              "| target | measured | result |", "|---|---|---|",
              f"| 16 contacts <= {g['target']:g}x the 4-contact time (interleaved) | "
              f"{_fmt(g['ratio_16_over_4'])}x ({_fmt(g['stats']['native_k4']['median_us'])} vs "
              f"{_fmt(g['stats']['native_k16']['median_us'])} us) | {_fmt(g['pass'])} |",
              f"| plan_batch >= {bt['target']:g} plans/s (4 soft contacts, {bt['threads']} threads) | "
              f"{_fmt(bt['plans_per_s'])} plans/s ({bt['grasps']} grasps, {bt['replanned']} re-planned) | "
              f"{_fmt(bt['pass'])} |",
              f"| GraspController tick, Salisbury hand, p99 < {tk['target_p99_us']:g} us | median "
              f"{_fmt(tk['median_us'])} us, p99 {_fmt(tk['p99_us'])} us | {_fmt(tk['pass'])} |",
              f"| first solve in a second process < {nat['targets']['first_solve_s']:g} s | "
              f"{_fmt(fu.get('cached', {}).get('first_solve_s'))} s (numba compile, first process: "
              f"{_fmt(fu.get('compile', {}).get('first_solve_s'))} s) | {_fmt(nat['first_solve_pass'])} |",
              "",
              f"Native vs plan_forces on the quality grasps: {nq['n']} plans, max |relative difference| "
              f"{_fmt(nq['objective_rel_diff_max'])}, {nq['within_1e-6']} within 1e-6, {nq['failures']} failures, "
              f"{nq['clarabel_fallbacks']} answers from the Clarabel fallback; plan_batch vs single calls: "
              f"{_fmt(bt['single_call_max_rel_diff'])}.", ""]
    b, mm = q["baseline"], q["minmax"]
    lines += ["", tg["note"] + ".", "",
              f"## Quality: min-max plan vs the analytic-law baseline ({q['n_grasps']} random grasps)", "",
              f"{q['n_feasible']} grasps have a plan, {q['n_infeasible']} none (plan_forces raises). "
              f"{q['models']}; {q['wrench']}.", "",
              "| | min-max (plan_forces) | analytic-law baseline |", "|---|---:|---:|",
              f"| worst eps (max over grasps) | {_fmt(mm['worst_eps'])} | {_fmt(b['worst_eps'])} |",
              f"| worst finite eps | {_fmt(mm['worst_eps'])} | {_fmt(b['worst_finite_eps'])} |",
              f"| median eps | {_fmt(mm['median_eps'])} | {_fmt(b['median_eps'])} |",
              f"| grasps with eps = inf (an active contact slips) | 0 | {b['grasps_with_infinite_eps']} |",
              f"| grasps with a slip-unsafe contact (passive included) | "
              f"{mm['grasps_with_a_slipping_contact']} | {b['grasps_with_a_slipping_contact']} |",
              f"| slip-unsafe contacts | {mm['slip_unsafe_contacts']} | {b['slip_unsafe_contacts']} |",
              f"| margin min [N] | {_fmt(mm['margins']['min'])} | {_fmt(b['margins']['min'])} |",
              f"| margin median [N] | {_fmt(mm['margins']['median'])} | {_fmt(b['margins']['median'])} |",
              f"| crush-limited contacts | - | {b['crush_limited_contacts']} |",
              f"| feasible plans (slip-safe, in limits) | {q['n_feasible']} | {b['feasible_plans']} |",
              "",
              f"Baseline (max_iter {b['max_iter']}, all {q['n_grasps']} grasps): converged {b['converged']}, "
              f"not converged {b['not_converged']}; iterations median {_fmt(b['iterations_median'])}, "
              f"max {b['iterations_max']}; law residual |f_n - law| median {_fmt(b['law_residual_median'])} N, "
              f"max {_fmt(b['law_residual_max'])} N. Baseline better than min-max: "
              f"{b['better_than_minmax']} (must be 0). On the {q['n_infeasible']} grasps without a plan the "
              f"baseline has {b['slip_unsafe_contacts_on_infeasible_grasps']} slip-unsafe contacts.", ""]
    r = q["eps_ratio_baseline_over_minmax"]
    lines += [f"eps ratio baseline / min-max where the baseline plan is feasible (slip-safe at every "
              f"contact, within [f_min, F_crush]; n = {r['n']}, >= 1 by optimality): min {_fmt(r['min'])}, "
              f"median {_fmt(r['median'])}, p90 {_fmt(r['p90'])}.", ""]
    fpd = q["force_planner_clarabel_vs_plan_forces"]
    lines += ["## QP backend vs the SOCP", "",
              "| backend | n | failures | loss median | loss p95 | loss max | slip-unsafe contacts |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for key in QP_KEYS.values():
        qp = q[key]
        lines.append(f"| {qp['backend']} | {qp['n']} | {qp['failures']} | {_fmt(qp['objective_loss_rel_median'])} | "
                     f"{_fmt(qp['objective_loss_rel_p95'])} | {_fmt(qp['objective_loss_rel_max'])} | "
                     f"{qp['slip_unsafe_contacts']} |")
    lines += ["",
              "Loss = (eps_qp - eps_socp) / eps_socp of max_i eps_i (true eps, eq. 3). ForcePlanner clarabel vs "
              f"plan_forces: max relative objective difference {_fmt(fpd['objective_rel_diff_max'])} "
              f"over {fpd['n']} grasps, {fpd['failures']} failures.", "",
              "Plots: " + ", ".join(f"![{f}]({f})" for f in result["files"]["png"]), ""]
    return "\n".join(lines)


#: Simulated seconds of the physics section (issue 13: 10 s per scene; quick: 1 s).
PHYSICS_DURATION = {"full": 10.0, "quick": 1.0}


def physics_section(*, quick: bool = False, progress: bool = False, duration: float | None = None) -> dict[str, Any]:
    """The physics section (issue 13): every controller on scenes A and B in MuJoCo.

    Scene A: the Salisbury demo (100 g sphere) under gravity and a 3 N vertical sinusoid at
    4 Hz; scene B: the Allegro demo (100 g sphere) under a band-limited random wrench (2 N,
    0.02 N*m rms force and moment vectors, 5 Hz).  500 Hz control, one tick delay, 2 kHz
    physics; ``duration`` (s) overrides :data:`PHYSICS_DURATION`.  Returns
    ``{"scenes": {"A": {"controllers": {name: summary}}, "B": ...}}`` plus the settings;
    needs ``graspopt[sim]``.
    """
    from graspopt import physics
    from graspopt.scene import demo_scene_path

    if duration is None:
        duration = PHYSICS_DURATION["quick" if quick else "full"]
    out: dict[str, Any] = {"duration_s": duration, "control_rate_hz": 500.0, "delay_ticks": 1, "scenes": {}}
    for key, hand, dist in (("A", "salisbury", physics.vertical_sinusoid()),
                            ("B", "allegro", physics.band_limited_wrench(duration=duration))):
        scene = physics.load_physics_scene(demo_scene_path(hand))
        runs = physics.compare(scene, duration=duration, control_rate=500.0, delay=1, disturbance=dist,
                               progress=progress)
        out["scenes"][key] = {"hand": hand, "disturbance": dist.label,
                              "controllers": {n: r.summary() for n, r in runs.items()}}
    return out


def _physics_markdown(section: dict[str, Any]) -> str:
    lines = ["## Physics (MuJoCo closed loop)", "",
             f"{section['duration_s']:g} s simulated, control {section['control_rate_hz']:g} Hz, "
             f"{section['delay_ticks']} tick delay, physics 2 kHz.", ""]
    for key, sc in section["scenes"].items():
        lines += [f"Scene {key}: {sc['hand']}, {sc['disturbance']}.", "",
                  "| controller | held | drop at [s] | max drift [mm] | max slip [mm] | max torque use |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for name, r in sc["controllers"].items():
            drift = "-" if r["max_drift_m"] is None else f"{r['max_drift_m'] * 1e3:.3f}"
            drop = "-" if r["drop_time_s"] is None else f"{r['drop_time_s']:.3f}"
            lines.append(f"| {name} | {'yes' if r['held'] else 'no'} | {drop} | {drift} | "
                         f"{r['max_slip_m'] * 1e3:.3f} | {r['max_torque_use']:.0%} |")
        lines.append("")
    return "\n".join(lines)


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
    accuracy = _accuracy(r_acc, sizes["accuracy_cases"], progress)
    speed = _speed(r_speed, sizes, progress)
    targets = _targets(speed)
    with _progress(2 * max(int(sizes["reps_fast"]) // 2, 10), "native", progress) as bar:
        native = native_section(np.random.default_rng(seed + 11), sizes, bar.update)
    g, bt, tk = native["growth"], native["batch"], native["controller_tick"]
    cached = native["first_use"].get("cached", {}).get("first_solve_s")
    targets.update({
        "native_growth": {"measured": g["ratio_16_over_4"], "target": g["target"], "relation": "<=",
                          "unit": "x (16 / 4 contacts)", "pass": g["pass"]},
        "plan_batch": {"measured": bt["plans_per_s"], "target": bt["target"], "relation": ">=",
                       "unit": "plans/s", "pass": bt["pass"]},
        "tick_p99": {"measured": tk["p99_us"], "target": tk["target_p99_us"], "relation": "<", "unit": "us",
                     "pass": tk["pass"]},
        "first_solve": {"measured": cached if cached is not None else float("nan"),
                        "target": TARGETS["first_solve_s"], "relation": "<", "unit": "s",
                        "pass": native["first_solve_pass"]},
    })
    quality = _quality(r_quality, sizes["quality_grasps"], progress)
    result: dict[str, Any] = {
        "meta": {"quick": quick, "seed": seed, "sizes": sizes,
                 "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                 "note": "wall-clock times on a shared machine: only ratios within one run are meaningful",
                 "wall_s": 0.0},
        "machine": _machine(),
        "versions": _versions(),
        "accuracy": accuracy,
        "speed": speed,
        "targets": targets,
        "native": native,
        "quality": quality,
        "files": {"json": "bench.json", "markdown": "bench.md", "png": []},
    }
    result["files"]["png"] = _plots(out, speed, quality)
    del quality["_plot"]
    markdown_extra = ""
    if physics:
        result["physics"] = physics_section(quick=quick, progress=progress)
        markdown_extra = "\n" + _physics_markdown(result["physics"])
    result["meta"]["wall_s"] = time.perf_counter() - start
    (out / "bench.md").write_text(_markdown(_finite(result, keep_inf=True)) + markdown_extra)
    result = _finite(result)
    (out / "bench.json").write_text(json.dumps(result, indent=2))
    return result
