"""Clarabel settings shared by plan_forces, the Clarabel backend and the benchmark's reference."""

from __future__ import annotations

__all__ = ["CLARABEL_OPTIONS", "PLAN_OPTIONS", "SINGLE_FINGER_OPTIONS"]

#: Clarabel's defaults, stated so they are visible (tighter tolerances stall on the thin
#: second-stage set of plan_forces).
CLARABEL_OPTIONS: dict[str, float] = {
    "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8,
}

#: plan_forces' stage one (and the infeasibility probes): tight gaps, reached reliably.
PLAN_OPTIONS: dict[str, float] = {
    "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
}

#: solve_single_finger: f_n is fixed by a flat minimum, so the gap must be tighter still.
SINGLE_FINGER_OPTIONS: dict[str, float] = {
    "tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-10,
}
