"""Why no plan exists: the infeasibility diagnosis of plan_forces (and ForcePlanner.solve_checked).

Each family of limits is relaxed in turn (geometry, friction, F_crush, joint torques)
to name the one that makes the grasp infeasible; a wrench within AT_LOAD_LIMIT_RTOL of
the grasp's load capacity is "at the load limit".
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SolverError
from graspopt.grasp import Grasp
from graspopt.socp import build_model, solve_problem, value_of
from graspopt.solvers.settings import PLAN_OPTIONS
from graspopt.status import ACCEPTED, INFEASIBLE, SOLVER_ERROR

__all__ = ["AT_LOAD_LIMIT_RTOL", "at_load_limit", "diagnose_infeasibility", "diagnosed", "explained_failure",
           "note_load_limit"]


def diagnosed(
    grasp: Grasp, w: NDArray[np.float64], status: str, torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None, names: tuple[str, ...] | None,
) -> GraspOptError:
    """diagnose_infeasibility, or the SolverError of a relaxed problem it could not solve."""
    try:
        return diagnose_infeasibility(grasp, w, status, torque_map, torque_limits, names)
    except SolverError as exc:
        return SolverError(f"the solver reported {status!r} and the infeasibility diagnosis failed: {exc}",
                           status=status)


def explained_failure(
    exc: SolverError, grasp: Grasp, w: NDArray[np.float64], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None, names: tuple[str, ...] | None,
) -> GraspOptError:
    """After a solver failure: the InfeasibleGraspError of a problem shown infeasible (a named
    limit), else the SolverError itself."""
    found = diagnosed(grasp, w, exc.status or SOLVER_ERROR, torque_map, torque_limits, names)
    if isinstance(found, InfeasibleGraspError) and found.reason != "numerical":
        return found
    at_limit = at_load_limit(grasp, w) if torque_map is None else None
    return at_limit if at_limit is not None else exc


#: A wrench within this (relative) of the grasp's load capacity along its own direction is "at
#: the load limit": the slip distances go to zero and eps = beta / d to infinity there.
AT_LOAD_LIMIT_RTOL = 1e-4


def at_load_limit(grasp: Grasp, w: NDArray[np.float64]) -> InfeasibleGraspError | None:
    """InfeasibleGraspError(reason="at_load_limit") when w is within AT_LOAD_LIMIT_RTOL of the
    largest load along its direction (graspopt.load_capacity, one SOCP), else None."""
    from graspopt.capacity import load_capacity  # capacity imports this module

    if not np.any(w):
        return None
    try:
        ratio = float(load_capacity(grasp, w).capacity)
    except GraspOptError:
        return None
    if abs(ratio - 1.0) > AT_LOAD_LIMIT_RTOL:
        return None
    return InfeasibleGraspError(
        f"at the load limit: the grasp holds at most {ratio:.8g} times this wrench along its direction, "
        "so no plan keeps any contact away from slip (eps -> inf); reduce the load or change the grasp",
        reason="at_load_limit", grasp=grasp, wrench=w, details={"capacity_ratio": ratio},
    )


def note_load_limit(grasp: Grasp, w: NDArray[np.float64], info: dict[str, object]) -> bool:
    """Mark a flagged plan's ``info`` when w is at the load limit (:func:`at_load_limit`): True and
    ``info["reason"] = "at_load_limit"``, ``info["capacity_ratio"]`` (a reason found before is kept
    as ``info["solver_reason"]``); False and ``info`` untouched otherwise.  Bare grasps (no torque
    rows): the capacity is the friction and F_crush one."""
    found = at_load_limit(grasp, w)
    if found is None:
        return False
    if "reason" in info:
        info["solver_reason"] = info["reason"]
    info.update(reason="at_load_limit", capacity_ratio=found.details["capacity_ratio"])
    return True


def diagnose_infeasibility(
    grasp: Grasp,
    w: NDArray[np.float64],
    status: str = INFEASIBLE,
    torque_map: NDArray[np.float64] | None = None,
    torque_limits: NDArray[np.float64] | None = None,
    joint_names: tuple[str, ...] | None = None,
) -> InfeasibleGraspError:
    """Explain why no plan exists, by relaxing one family of limits at a time."""
    rank = grasp.rank()
    residual = grasp.G @ grasp.particular_solution(w) + w
    if np.abs(residual).max() > 1e-9 * (1.0 + np.abs(w).max()):
        return InfeasibleGraspError(
            f"degenerate geometry: the grip transform has rank {rank} < 6 and the wrench "
            f"{np.round(w, 6).tolist()} has a component {np.round(-residual, 6).tolist()} that no "
            f"combination of the {len(grasp)} contact wrenches can produce",
            reason="degenerate_geometry", grasp=grasp, wrench=w, details={"rank": rank},
        )
    # Without F_crush (and without torque limits): is friction alone enough?
    free = build_model(grasp, w, crush=False)
    ratio = cp.Variable()
    scaled = [f / c.f_crush <= ratio for f, c in zip(free.f_n, grasp.contacts, strict=True)]
    probe = cp.Problem(cp.Minimize(ratio), free.constraints + scaled)
    if solve_problem(probe) not in ACCEPTED:
        return InfeasibleGraspError(
            f"friction: no slip-safe contact forces balance the wrench {np.round(w, 6).tolist()} "
            f"at any normal force (rank {rank}); the contacts need more friction (mu), more "
            "fingers, or positions that surround the load",
            reason="friction", grasp=grasp, wrench=w, details={"rank": rank},
        )
    needed = float(value_of(ratio))
    if needed > 1.0 + 1e-7:
        f_n = np.array([float(value_of(f)) for f in free.f_n])
        over = [i for i, c in enumerate(grasp.contacts) if f_n[i] > c.f_crush * (1 + 1e-7)]
        return InfeasibleGraspError(
            f"crush: balancing the wrench needs normal forces above F_crush at contact(s) {over} "
            f"(at best max_i f_n/F_crush = {needed:.4g}, f_n = {np.round(f_n, 4).tolist()} N)",
            reason="crush", grasp=grasp, wrench=w,
            details={"contacts": over, "crush_ratio": needed, "normal_forces": f_n},
        )
    if torque_map is not None and torque_limits is not None:
        within = build_model(grasp, w)
        level = cp.Variable()
        tau = torque_map @ within.c
        rows = np.isfinite(torque_limits)
        probe = cp.Problem(cp.Minimize(level), within.constraints
                           + [cp.abs(tau[rows]) <= cp.multiply(level, torque_limits[rows])])
        solve_problem(probe, PLAN_OPTIONS)
        tau_val = torque_map @ within.c_value()
        joints = [int(j) for j in np.flatnonzero(np.abs(tau_val) > torque_limits * (1 + 1e-7))]
        names = [joint_names[j] if joint_names else f"#{j}" for j in joints]
        described = ", ".join(f"{n} (index {j}: |tau| = {abs(tau_val[j]):.4g} > {torque_limits[j]:.4g})"
                              for n, j in zip(names, joints, strict=True))
        return InfeasibleGraspError(
            f"torque limits: every plan within F_crush and friction exceeds the torque limit of "
            f"joint(s) {described} (at best max_j |tau_j|/limit_j = {float(value_of(level)):.4g})",
            reason="torque_limits", grasp=grasp, wrench=w,
            details={"joints": joints, "joint_names": names, "torque_ratio": float(value_of(level)),
                     "joint_torques": tau_val},
        )
    return InfeasibleGraspError(f"solver reported {status!r} although relaxed problems are feasible",
                                reason="numerical", grasp=grasp, wrench=w)
