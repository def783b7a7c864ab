"""The quality section: the min-max plan against the analytic-law baseline and the other backends."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from graspopt.baseline import analytic_law_plan
from graspopt.bench.cases import quality_case
from graspopt.bench.methods import BASELINE_MAX_ITER, MARGIN_TOL, QP_KEYS, QP_METHODS, force_planner_class
from graspopt.bench.timing import progress_bar
from graspopt.exceptions import GraspOptError
from graspopt.planner import plan_forces

__all__ = ["quality_section"]


def quality_section(rng: np.random.Generator, n: int, progress: bool) -> dict[str, Any]:
    """Worst eps, slip-unsafe contacts and margins of the min-max plan and the baseline on ``n``
    random grasps, and every ForcePlanner backend's objective against plan_forces'."""
    FP = force_planner_class()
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
    with progress_bar(n, "quality", progress) as bar:
        for i in range(n):
            grasp, w = quality_case(rng, i)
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
