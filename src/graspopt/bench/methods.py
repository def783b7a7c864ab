"""The methods the benchmark compares and the targets they are judged by."""

from __future__ import annotations

from typing import Any

from graspopt.bench.native import TARGETS
from graspopt.solution import LIMIT_TOL

__all__ = [
    "BASELINE_MAX_ITER", "COLD_METHODS", "MARGIN_TOL", "METHOD_LABELS", "METHOD_STYLES", "QP_KEYS", "QP_METHODS",
    "TARGET_CLARABEL_P99_US", "TARGET_CLARABEL_SPEEDUP", "TARGET_CONTACTS", "TARGET_QP_SPEEDUP",
    "force_planner_class", "judge_targets", "native_targets",
]

#: max_iter of the analytic-law baseline in the benchmark (its default is 50).
BASELINE_MAX_ITER = 1000

#: The clarabel and qp speed targets are judged at 4 soft contacts.
TARGET_CONTACTS = 4

TARGET_CLARABEL_SPEEDUP = 4.0

TARGET_CLARABEL_P99_US = 1000.0

TARGET_QP_SPEEDUP = 10.0

#: Slip-safety tolerance on margins (N) when counting unsafe contacts.
MARGIN_TOL = LIMIT_TOL

METHOD_LABELS = {
    "closed_form_scalar": "closed form, scalar call per contact",
    "closed_form_vectorised": "closed form, one vectorised call",
    "solve_single_finger": "solve_single_finger per contact",
    "analytic_law_baseline": "analytic-law baseline (iterated)",
    "plan_forces": "plan_forces (cvxpy, rebuilt)",
    "dpp_cvxpy_clarabel": "reference: cvxpy DPP + Clarabel (stage one)",
    "force_planner_native": "ForcePlanner native (default: graspopt's IPM, tie-break)",
    "force_planner_native_stage1": "ForcePlanner native, tie_break=False",
    "force_planner_clarabel": "ForcePlanner clarabel (one-solve tie-break)",
    "force_planner_clarabel_stage1": "ForcePlanner clarabel, tie_break=False",
    "force_planner_qp": "ForcePlanner qp (OSQP)",
    "force_planner_qp_daqp": "ForcePlanner qp:daqp",
}

#: How the speed plot draws each method (matplotlib ``color`` and ``marker``): fixed per method, so a
#: method keeps its look from run to run whichever methods a run has, and no two methods share one
#: (12 methods do not fit matplotlib's 10-colour cycle).  Variants of one method share a hue, dark
#: and light (tab20's pairs), with different markers: closed form, native, clarabel, QP.
METHOD_STYLES: dict[str, dict[str, str]] = {
    "closed_form_scalar": {"color": "#1f77b4", "marker": "d"},  # blue
    "closed_form_vectorised": {"color": "#aec7e8", "marker": "s"},  # light blue
    "solve_single_finger": {"color": "#17becf", "marker": "v"},  # cyan
    "analytic_law_baseline": {"color": "#8c564b", "marker": "^"},  # brown
    "plan_forces": {"color": "#e377c2", "marker": "P"},  # pink
    "dpp_cvxpy_clarabel": {"color": "#000000", "marker": "D"},  # black: the reference
    "force_planner_native": {"color": "#d62728", "marker": "o"},  # red
    "force_planner_native_stage1": {"color": "#ff9896", "marker": "X"},  # light red
    "force_planner_clarabel": {"color": "#ff7f0e", "marker": "<"},  # orange
    "force_planner_clarabel_stage1": {"color": "#ffbb78", "marker": ">"},  # light orange
    "force_planner_qp": {"color": "#2ca02c", "marker": "h"},  # green
    "force_planner_qp_daqp": {"color": "#98df8a", "marker": "p"},  # light green
}

#: The QP backends timed and checked (method name -> ForcePlanner backend).
QP_METHODS = {"force_planner_qp": "qp", "force_planner_qp_daqp": "qp:daqp"}

#: Short keys of the QP methods in the targets and quality sections ("qp", "qp_daqp").
QP_KEYS = {name: name.removeprefix("force_planner_") for name in QP_METHODS}

#: Timed a second time at TARGET_CONTACTS as single interleaved calls (cold caches).
COLD_METHODS = ("dpp_cvxpy_clarabel", "force_planner_native", "force_planner_native_stage1",
                "force_planner_clarabel", "force_planner_clarabel_stage1", *QP_METHODS)


def force_planner_class() -> Any:
    """graspopt.force_planner.ForcePlanner, or None when it is not available (imported lazily)."""
    try:
        from graspopt.force_planner import ForcePlanner
    except ImportError:
        return None
    return ForcePlanner


def judge_targets(speed: dict[str, Any]) -> dict[str, Any]:
    """The speed targets at TARGET_CONTACTS from the speed section: speed-ups against the
    reference, steady state and cold, and whether each target passes."""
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

    # the native targets: judged on single calls interleaved call by call with the reference (cold)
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
                   "criterion of the clarabel and qp targets); cold = the same ratio from single calls interleaved "
                   "with the others (cold caches: the pass criterion of the native targets); 'native' "
                   "is graspopt's own solver, the default; 'clarabel' is the "
                   "Clarabel backend (one interior-point solve of min t + w_tb R, the tie-break), "
                   "'clarabel_stage1' solves the same problem as the reference (min t); 'qp' is the "
                   "default QP backend (OSQP), 'qp_daqp' the same QP solved by DAQP")
    return out


def native_targets(native: dict[str, Any]) -> dict[str, Any]:
    """The native solver's targets with one number each, from :func:`graspopt.bench.native.native_section`'s result."""
    g, bt, tk = native["growth"], native["batch"], native["controller_tick"]
    cached = native["first_use"].get("cached", {}).get("first_solve_s")
    return {
        "native_growth": {"measured": g["ratio_16_over_4"], "target": g["target"], "relation": "<=",
                          "unit": "x (16 / 4 contacts)", "pass": g["pass"]},
        "plan_batch": {"measured": bt["plans_per_s"], "target": bt["target"], "relation": ">=",
                       "unit": "plans/s", "pass": bt["pass"]},
        "tick_p99": {"measured": tk["p99_us"], "target": tk["target_p99_us"], "relation": "<", "unit": "us",
                     "pass": tk["pass"]},
        "first_solve": {"measured": cached if cached is not None else float("nan"),
                        "target": TARGETS["first_solve_s"], "relation": "<", "unit": "s",
                        "pass": native["first_solve_pass"]},
    }
