"""The speed section: time per plan of every method, for 2 to 8 soft contacts, new geometry every call."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt import analytic
from graspopt.baseline import analytic_law_plan
from graspopt.bench.cases import SPEED_TEMPLATE, speed_pool
from graspopt.bench.methods import (
    BASELINE_MAX_ITER,
    COLD_METHODS,
    MARGIN_TOL,
    METHOD_LABELS,
    QP_METHODS,
    TARGET_CONTACTS,
    force_planner_class,
)
from graspopt.bench.reference import DPPMinMax
from graspopt.bench.timing import planner_tick, progress_bar, stats_us, time_round_robin, turns
from graspopt.planner import plan_forces
from graspopt.single_finger import solve_single_finger

__all__ = ["speed_methods", "speed_section"]

FloatArray = NDArray[np.float64]


def speed_methods(pool: list[dict[str, Any]], loads: FloatArray, moments: FloatArray,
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


def speed_section(rng: np.random.Generator, sizes: dict[str, Any], progress: bool) -> dict[str, Any]:
    """Time every method at each contact count of ``sizes`` (steady state, and cold at
    TARGET_CONTACTS), plus the closed form's per-contact cost over a large batch."""
    FP = force_planner_class()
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
    per_k_rounds = turns(int(sizes["reps_fast"]), block)
    cold_reps = max(int(sizes["reps_fast"]) // 2, 1)
    rounds_total = len(contacts) * per_k_rounds + (cold_reps if TARGET_CONTACTS in contacts else 0)
    cold: dict[str, dict[str, Any]] = {}
    with progress_bar(rounds_total, "speed", progress) as bar:
        for k in contacts:
            pool = speed_pool(rng, k, sizes["pool"])
            npool = len(pool)
            loads = rng.uniform(0.0, 5.0, size=(npool, k))
            moments = rng.uniform(-0.005, 0.005, size=(npool, k))
            methods = speed_methods(pool, loads, moments, sizes, law_kw)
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
                    fp = planner_tick(planner, pool)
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
            times = time_round_robin(methods, sizes["warmup"], bar.update, block=block)
            for name, t in times.items():
                per_k[name][str(k)] = stats_us(t)
            if k == TARGET_CONTACTS:  # the target methods once more, single calls (cold caches)
                subset = {name: (methods[name][0], cold_reps) for name in COLD_METHODS if name in methods}
                cold = {name: stats_us(t)
                        for name, t in time_round_robin(subset, sizes["warmup"], bar.update).items()}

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
            "scalar_call": stats_us(t_scalar),
            "vectorised_batch": {"batch": batch, "per_contact_ns_median": float(np.median(t_batch)) / batch * 1e9,
                                 "call_median_us": float(np.median(t_batch)) * 1e6},
        },
        "reference": "cvxpy DPP problem with Parameters Gs (6 x n) and w (6), built once, re-solved by "
                     "Clarabel at plan_forces' stage-one tolerances (PLAN_OPTIONS)",
    }
