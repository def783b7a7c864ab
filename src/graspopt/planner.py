"""Grasp-force planning as a second-order cone program (cvxpy + Clarabel).

The problem (paper section 3, generalised to several fingers; docs/theory.md):

    minimise   max_i eps_i(c_i)           over the active contacts
    subject to G c = -w                   (equilibrium)
               f_min_i <= f_n,i <= F_crush_i
               c_i slip-safe              (eq. 9 soft / eq. 7 point)

with eps_i = alpha_i |f_n,i - F_nom,i| + beta_i N_i / d_i (eq. 3 with eq. 10 or
eq. 2) and d_i the margin numerator (K' mu f_n - mu |m| - K' |f_t| soft,
mu f_n - |f_t| point).  beta N / d is convex for d > 0 (``inv_pos``), so
the problem is an SOCP.

Min-max fixes only the worst contact.  A second stage makes the plan unique
and continuous in the wrench: holding max_i eps_i <= t* (1 + 1e-7) + 1e-9 it
finds the plan closest to the nominal one, each finger at F_nom with no
friction load (a strictly convex projection, scaled per contact by F_crush and
K' F_crush).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import MAX_MAGNITUDE, finite_number, float_array, shown
from graspopt.analytic import error_figure_2d, error_figure_3d, slip_margin_2d, slip_margin_3d
from graspopt.contact import Contact
from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SolverError
from graspopt.grasp import Grasp, as_wrench
from graspopt.problem import (  # noqa: F401 - re-exported: the formulation's constants
    MARGIN_FLOOR,
    OBJECTIVES,
    STAGE2_ACCEPT,
    STAGE2_ATOL,
    TIE_BREAK_WEIGHT,
    Layout,
    distance_floor,
    eps_scale,
    meets_bound,
    nominal_plan,
    tie_break_weight,
    torsion_scale,
)
from graspopt.solution import ForcePlan, SingleFingerPlan, contact_figures, verdict
from graspopt.solvers.base import project_equilibrium, slack_weights, slip_slack
from graspopt.solvers.settings import CLARABEL_OPTIONS, PLAN_OPTIONS, SINGLE_FINGER_OPTIONS

if TYPE_CHECKING:
    from graspopt.robot import Hand

__all__ = ["Objective", "plan_forces", "solve_single_finger", "CLARABEL_OPTIONS", "at_load_limit"]

Objective = Literal["minmax", "sum", "min_normal"]

#: Relative slack of the second stage's level max_i eps_i <= t* (1 + rtol) + atol;
#: the looser one is tried when the interior-point method stalls on the thin set.
STAGE2_RTOLS = (2e-7, 5e-7)


def slip_constraints(
    contact: Contact, f_t: cp.Expression, f_n: cp.Expression, m_scaled: cp.Expression | None,
    delta: cp.Expression,
) -> list[cp.Constraint]:
    """Cones that make ``delta`` a lower bound on the contact's distance from slip.

    Soft (eq. 9 divided by K', one cone per sign of m, m_scaled = m / K'):
        ||f_t|| <= mu f_n -/+ mu m_scaled - (N / K') delta
    Point (eq. 7):  ||f_t|| <= mu f_n - sqrt(mu^2 + 1) delta.
    delta is then at most the Euclidean distance of eq. 10 / eq. 2.
    """
    mu = contact.mu
    if contact.is_soft:
        assert m_scaled is not None, "a soft contact needs its moment variable"
        n_over_k = contact.slip_norm / contact.k_torsion
        return [
            cp.norm(f_t, 2) <= mu * f_n - mu * m_scaled - n_over_k * delta,
            cp.norm(f_t, 2) <= mu * f_n + mu * m_scaled - n_over_k * delta,
        ]
    return [cp.norm(f_t, 2) <= mu * f_n - contact.slip_norm * delta]


def error_expression(
    contact: Contact, f_n: cp.Expression, delta: cp.Expression, balance: float | None = None,
    nominal: bool | None = None,
) -> tuple[cp.Expression, list[cp.Constraint], cp.Variable | None]:
    """eps = alpha |f_n - F_nom| + u with u >= beta / delta (eq. 3), the cone for u, and u.

    In a grasp a passive contact keeps only its slip term u (it is not asked to stay near
    F_nom): ``nominal`` defaults to ``contact.active``; the single-finger problem passes True.

    u delta >= beta is the rotated cone ||(2 sqrt(beta), a - b)|| <= a + b with
    a = s u, b = delta / s.  The cone is well conditioned only when a ~ b, so s
    ("balance") is chosen to make them equal near the solution: s = 1/sqrt(alpha)
    by default (exact at the single-finger optimum, where u / delta = alpha), or
    sqrt(delta / u) from a previous solve.
    """
    with_nominal = contact.active if nominal is None else nominal
    expr: cp.Expression = (contact.alpha * cp.abs(f_n - contact.f_nom) if with_nominal
                           else cp.Constant(0.0))
    cons: list[cp.Constraint] = []
    u = None
    if contact.beta > 0:
        if balance is None:
            balance = 1.0 / np.sqrt(contact.alpha) if contact.alpha > 0 else 1.0
        u = cp.Variable(nonneg=True)
        a, b = balance * u, delta / balance
        cons.append(cp.SOC(a + b, cp.hstack([cp.Constant(2.0 * np.sqrt(contact.beta)), a - b])))
        expr = expr + u
    return expr, cons, u


@dataclass
class _Model:
    """The cvxpy pieces shared by every objective."""

    x: cp.Variable  # scaled local contact vector: c = scale * x
    scale: NDArray[np.float64]
    constraints: list[cp.Constraint]
    eps: list[cp.Expression]  # one per active contact
    eps_cones: list[cp.Constraint]  # r >= 1/delta; only with an objective that bounds r
    f_n: list[cp.Expression]
    delta: cp.Variable
    u: dict[int, cp.Variable]  # contact index -> u >= beta / delta (beta > 0, active)

    def balance(self) -> NDArray[np.float64]:
        """sqrt(delta / u) per contact at the current solution, to balance a re-solve's cones."""
        out = np.ones(self.delta.shape[0])
        for i, u in self.u.items():
            d = max(float(value_of(self.delta)[i]), 1e-15)
            out[i] = np.sqrt(d / max(float(value_of(u)), 1e-15))
        return out

    @property
    def c(self) -> cp.Expression:
        return cp.multiply(self.scale, self.x)

    def c_value(self) -> NDArray[np.float64]:
        return self.scale * value_of(self.x)


def _build(
    grasp: Grasp, w: NDArray[np.float64], *, crush: bool = True,
    torque_map: NDArray[np.float64] | None = None,
    torque_limits: NDArray[np.float64] | None = None,
    balance: NDArray[np.float64] | None = None,
) -> _Model:
    scale = torsion_scale(grasp)
    x = cp.Variable(grasp.n_vars)
    delta = cp.Variable(len(grasp))
    cons: list[cp.Constraint] = [(grasp.G * scale) @ x == -w]
    eps: list[cp.Expression] = []
    eps_cones: list[cp.Constraint] = []
    f_ns: list[cp.Expression] = []
    us: dict[int, cp.Variable] = {}
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        f_t, f_n = x[j : j + 2], x[j + 2]
        m = x[j + 3] if contact.is_soft else None
        cons += slip_constraints(contact, f_t, f_n, m, delta[i])
        cons += [delta[i] >= distance_floor(contact), f_n >= contact.f_min]
        if crush:
            cons.append(f_n <= contact.f_crush)
        f_ns.append(f_n)
        if contact.active or contact.beta > 0:  # passive: the slip term alone
            e, extra, u = error_expression(contact, f_n, delta[i],
                                           None if balance is None else float(balance[i]))
            eps.append(e)
            eps_cones += extra
            if u is not None:
                us[i] = u
    if torque_map is not None and torque_limits is not None:
        rows = np.isfinite(torque_limits)  # joints without a limit add no row
        if rows.any():
            cons += [cp.abs((torque_map[rows] * scale) @ x) <= torque_limits[rows]]
    return _Model(x, scale, cons, eps, eps_cones, f_ns, delta, us)


def value_of(expr: cp.Expression | cp.Variable) -> NDArray[np.float64]:
    """The solved value of a cvxpy expression as an array (after a successful solve)."""
    if expr.value is None:
        raise SolverError("no solution value: the problem was not solved to optimality")
    return np.asarray(expr.value, dtype=float)


def _solve(problem: cp.Problem, options: dict[str, float] | None = None) -> str:
    """Solve with Clarabel; the status, or graspopt's SolverError for any failure of cvxpy or the
    solver (cvxpy's SolverError, its ValueError "Problem data contains NaN or Inf" when the
    problem's numbers overflow, an arithmetic error inside the solver)."""
    try:
        with warnings.catch_warnings():
            # cvxpy warns on "optimal_inaccurate"; the status is returned and handled
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **(options or CLARABEL_OPTIONS))
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed: {exc}", status="solver_error", problem=problem) from exc
    except (ValueError, ArithmeticError) as exc:  # the problem's data overflowed (inf/NaN entries)
        raise SolverError(f"the cone program could not be solved: {type(exc).__name__}: {shown(str(exc), 200)}",
                          status="bad_data", problem=problem) from exc
    return str(problem.status)


def _nominal_distance(grasp: Grasp, x: cp.Variable) -> cp.Expression:
    nominal, weight = nominal_plan(grasp)
    return cp.sum_squares(cp.multiply(weight, x - nominal))


def _stage_one(
    grasp: Grasp, w: NDArray[np.float64], objective: str, model: _Model
) -> tuple[cp.Problem, cp.Variable | None]:
    t = None
    if objective == "minmax":
        t = cp.Variable(nonneg=True)
        problem = cp.Problem(cp.Minimize(t), model.constraints + model.eps_cones
                             + [e <= t for e in model.eps])
    elif objective == "sum":
        problem = cp.Problem(cp.Minimize(cp.sum(cp.hstack(model.eps)) if model.eps else 0.0),
                             model.constraints + model.eps_cones)
    else:
        problem = cp.Problem(cp.Minimize(cp.sum(cp.hstack(model.f_n))), model.constraints)
    return problem, t


def _max_eps(grasp: Grasp, c: NDArray[np.float64], margin_tol: float = 1e-9) -> float:
    """max eps (eq. 3) over the active contacts (0 when none is active); inf when any
    contact is more than ``margin_tol`` N outside its limit surface (the default is
    ForcePlan.is_slip_safe's tolerance)."""
    figures = contact_figures(grasp, c)
    if np.any(figures["margins"] < -margin_tol):
        return float("inf")
    active = np.array([contact.active for contact in grasp.contacts], dtype=bool)
    return float(figures["epsilon"][active].max()) if active.any() else 0.0


def _stage_two(
    grasp: Grasp, w: NDArray[np.float64], first: _Model, t_star: float, c_first: NDArray[np.float64],
    status: str, info: dict[str, object], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None, minimize_torques: bool,
) -> tuple[NDArray[np.float64], str]:
    """Make the min-max plan unique: the tie-break's minimiser at level max eps_i <= t*.

    The level set is thin, so the cones of 1/delta are re-balanced with the
    stage-one solution, a slightly looser level is tried when the solver stalls,
    and a result whose true max eps (eq. 3 evaluated, not the solver's bound)
    exceeds the level, or that leaves a slip boundary, is refused.  If every try fails the stage-one plan stands
    (valid, possibly not unique; ``info["unique"]`` says which).
    """
    model = _build(grasp, w, torque_map=torque_map, torque_limits=torque_limits, balance=first.balance())
    if minimize_torques and torque_map is not None and torque_limits is not None:
        # joints without a limit get weight 0; the small nominal term keeps the
        # tie-break strictly convex where T has a null space (nv < n_vars)
        weight = np.where(np.isfinite(torque_limits), 1.0 / torque_limits, 0.0)
        tie_break = (cp.sum_squares(cp.multiply(weight, (torque_map * model.scale) @ model.x))
                     + 1e-3 * _nominal_distance(grasp, model.x))
    else:
        tie_break = _nominal_distance(grasp, model.x)
    info["unique"] = False
    tries = [(rtol, opts) for rtol in STAGE2_RTOLS for opts in (PLAN_OPTIONS, CLARABEL_OPTIONS)]
    for rtol, opts in tries:
        level = t_star * (1.0 + rtol) + STAGE2_ATOL
        second = cp.Problem(cp.Minimize(tie_break),
                            model.constraints + model.eps_cones + [e <= level for e in model.eps])
        try:
            status2 = _solve(second, opts)
        except SolverError:
            continue
        if status2 not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            continue
        c = model.c_value()
        # no slip tolerance: an "almost solved" tie-break may sit a hair outside a slip
        # boundary (seen: 2.7e-7 N on a passive contact); stage one's tight solve does not
        if not meets_bound(_max_eps(grasp, c, margin_tol=0.0), t_star):
            continue
        # the plan's status stays the optimum's (stage one): the tie-break's level was
        # checked on the true eps above; its own solver status is kept for inspection
        info.update(unique=True, stage_two_rtol=rtol, stage_two_status=status2)
        return c, status
    return c_first, status


def _rebalanced_stage_one(
    grasp: Grasp, w: NDArray[np.float64], first: _Model, c_first: NDArray[np.float64],
    info: dict[str, object], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None,
) -> tuple[_Model, float, NDArray[np.float64], str] | None:
    """Stage one again with the 1/delta cones balanced at its solution, when its plan's
    true max eps misses the bound t* (near-slip grasps: eps = beta N / d magnifies the
    solver's 1e-10 infeasibility; seen: 2.9e6 for t* = 174).  (model, t*, plan, status)
    of the re-solve when its plan is better, else None."""
    t_star = float(info["stage_one"])  # type: ignore[arg-type]
    eps_first = _max_eps(grasp, c_first)
    if meets_bound(eps_first, t_star):
        return None
    model = _build(grasp, w, torque_map=torque_map, torque_limits=torque_limits, balance=first.balance())
    problem, t = _stage_one(grasp, w, "minmax", model)
    for options in (PLAN_OPTIONS, CLARABEL_OPTIONS):
        try:
            status = _solve(problem, options)
        except SolverError:
            continue
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            c = model.c_value()
            if _max_eps(grasp, c) < eps_first:
                return model, float(value_of(t)), c, status  # type: ignore[arg-type]
    return None


def plan_forces(
    grasp: Grasp,
    wrench: ArrayLike,
    objective: Objective = "minmax",
    *,
    hand: Hand | None = None,
    q: ArrayLike | None = None,
    minimize_torques: bool = False,
) -> ForcePlan:
    """Plan contact forces that hold ``grasp`` against ``wrench``.

    Parameters
    ----------
    grasp : Grasp
        Contacts on the object.
    wrench : (6,) array_like
        External wrench on the object [fx, fy, fz, mx, my, mz] (N, N*m), world
        frame, moments about ``grasp.origin`` (gravity: ``[0, 0, -m g, 0, 0, 0]``
        with the origin at the centre of mass).
    objective : {"minmax", "sum", "min_normal"}
        ``"minmax"``: minimise max_i eps_i over active contacts (then the unique
        plan closest to nominal at that level); ``"sum"``: minimise sum_i eps_i;
        ``"min_normal"``: least total normal force, slip-safe.
    hand, q : graspopt.robot.Hand and its configuration, optional
        When given, |tau_j| <= hand.torque_limits_j is added and the plan's
        ``joint_torques`` are filled in.
    minimize_torques : bool
        With a hand, break min-max ties by least squared (limit-scaled) joint
        torques instead of closeness to the nominal plan (paper criterion d).

    Returns
    -------
    ForcePlan

    Raises
    ------
    ValueError
        ``wrench`` is not six finite numbers of magnitude <= 1e12 (``MAX_MAGNITUDE``),
        ``objective`` is unknown, ``grasp`` is not a Grasp, ``hand`` is not a Hand, ``q`` is
        missing (with a hand) or malformed, or ``minimize_torques`` is not a bool.
    InfeasibleGraspError
        No plan exists; the message says why (``reason``: degenerate geometry, friction,
        F_crush, torque limits; ``"at_load_limit"`` when the wrench is within 1e-4 of the
        largest load along its direction (``details["capacity_ratio"]``), where the slip
        distances vanish and the solver cannot converge; ``"numerical"`` when the relaxed
        problems are feasible but the solver finds no plan).
    SolverError
        Clarabel failed (or the problem's numbers overflowed) on a problem whose
        infeasibility could not be established either; never cvxpy's own exceptions.
    """
    start = time.perf_counter()
    w = as_wrench(wrench)
    if float(np.abs(w).max()) > MAX_MAGNITUDE:  # its squares overflow in the solver: refused up front
        raise ValueError(f"wrench={shown(wrench)}: magnitude must be <= {MAX_MAGNITUDE:g} (N, N*m); larger loads "
                         "cannot be planned reliably in double precision")
    if not isinstance(objective, str) or objective not in OBJECTIVES:
        raise ValueError(f"objective={shown(objective)}: must be one of {OBJECTIVES}")
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp={shown(grasp)}: must be a graspopt.Grasp")
    if not isinstance(minimize_torques, bool | np.bool_):
        raise ValueError(f"minimize_torques={shown(minimize_torques)}: must be True or False")
    if len(grasp) == 0:
        raise InfeasibleGraspError("grasp has no contacts: nothing can resist the wrench",
                                   reason="no_contacts", grasp=grasp, wrench=w)
    torque_map = torque_limits = None
    names: tuple[str, ...] | None = None
    if hand is not None:
        from graspopt.robot import Hand as _Hand  # robot imports pinocchio: only when a hand is used

        if not isinstance(hand, _Hand):
            raise ValueError(f"hand={shown(hand)}: must be a graspopt.Hand")
        if q is None:
            raise ValueError("q=None: planning with a hand needs its joint configuration q")
        torque_map = np.asarray(hand.torque_map(float_array("q", q, "joint angles (rad)"), grasp),
                                dtype=np.float64)
        torque_limits = np.asarray(hand.torque_limits, dtype=np.float64)
        names = tuple(hand.dof_names)
    elif q is not None:
        raise ValueError("q: given without a hand; pass hand= too (or drop q)")

    model = _build(grasp, w, torque_map=torque_map, torque_limits=torque_limits)
    problem, t = _stage_one(grasp, w, objective, model)
    try:
        status = _solve(problem, PLAN_OPTIONS)
    except SolverError as exc:
        # the solver gave up: an infeasible problem is named as such; else the failure stands
        raise _explained(exc, grasp, w, torque_map, torque_limits, names) from exc
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise _diagnosed(grasp, w, status, torque_map, torque_limits, names)
    c_value = model.c_value()
    info: dict[str, object] = {"stage_one": float(problem.value)}
    if objective == "minmax":
        c_value, status = _stage_two(grasp, w, model, float(value_of(t)), c_value, status, info,  # type: ignore[arg-type]
                                     torque_map, torque_limits, minimize_torques)
        if not info["unique"]:
            again = _rebalanced_stage_one(grasp, w, model, c_value, info, torque_map, torque_limits)
            if again is not None:  # a better optimum: its own tie-break
                model, t2, c_value, status = again
                info.update(stage_one=t2, rebalanced=True)
                c_value, status = _stage_two(grasp, w, model, t2, c_value, status, info, torque_map,
                                             torque_limits, minimize_torques)

    # balance the wrench exactly (the solver's residual is ~1e-10 of the forces; the correction
    # goes to the contacts far from slip, as in every ForcePlanner backend)
    layout = Layout.from_grasp(grasp)
    x = c_value / layout.scale
    project_equilibrium(x, grasp.G * layout.scale, w, slack_weights(layout, slip_slack(layout, x)))
    c_value = layout.scale * x
    tau = torque_map @ c_value if torque_map is not None else None
    plan = ForcePlan.from_contact_vector(
        grasp, w, c_value, status=status, solve_time=time.perf_counter() - start,
        objective_name=objective, joint_torques=tau, info=info,
    )
    # "optimal" only for a plan that passes the one rule (limits, equilibrium, finite eps):
    # next to the load limit the solver's tolerance can leave f_n a hair above F_crush
    checked = verdict(plan, torque_limits=torque_limits)
    if not checked.held and plan.status == "optimal":
        info["checks"] = list(checked.reasons)
        plan = replace(plan, status="optimal_inaccurate")
    return plan


def _diagnosed(
    grasp: Grasp, w: NDArray[np.float64], status: str, torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None, names: tuple[str, ...] | None,
) -> GraspOptError:
    """diagnose_infeasibility, or the SolverError of a relaxed problem it could not solve."""
    try:
        return diagnose_infeasibility(grasp, w, status, torque_map, torque_limits, names)
    except SolverError as exc:
        return SolverError(f"the solver reported {status!r} and the infeasibility diagnosis failed: {exc}",
                           status=status)


def _explained(
    exc: SolverError, grasp: Grasp, w: NDArray[np.float64], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None, names: tuple[str, ...] | None,
) -> GraspOptError:
    """After a solver failure: the InfeasibleGraspError of a problem shown infeasible (a named
    limit), else the SolverError itself."""
    found = _diagnosed(grasp, w, exc.status or "solver_error", torque_map, torque_limits, names)
    if isinstance(found, InfeasibleGraspError) and found.reason != "numerical":
        return found
    at_limit = at_load_limit(grasp, w) if torque_map is None else None
    return at_limit if at_limit is not None else exc


#: A wrench within this (relative) of the grasp's load capacity along its own direction is "at
#: the load limit": the slip distances go to zero and eps = beta / d to infinity there.
AT_LOAD_LIMIT_RTOL = 1e-4


def at_load_limit(grasp: Grasp, w: NDArray[np.float64]) -> GraspOptError | None:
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


def diagnose_infeasibility(
    grasp: Grasp,
    w: NDArray[np.float64],
    status: str = "infeasible",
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
    free = _build(grasp, w, crush=False)
    ratio = cp.Variable()
    scaled = [f / c.f_crush <= ratio for f, c in zip(free.f_n, grasp.contacts, strict=True)]
    probe = cp.Problem(cp.Minimize(ratio), free.constraints + scaled)
    if _solve(probe) not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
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
        within = _build(grasp, w)
        level = cp.Variable()
        tau = torque_map @ within.c
        rows = np.isfinite(torque_limits)
        probe = cp.Problem(cp.Minimize(level), within.constraints
                           + [cp.abs(tau[rows]) <= cp.multiply(level, torque_limits[rows])])
        _solve(probe, PLAN_OPTIONS)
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


def solve_single_finger(
    contact: Contact, f_t: ArrayLike, m: float = 0.0
) -> SingleFingerPlan:
    """The paper's single-finger problem, solved as a cone program (not the closed form).

    The tangential load ``f_t`` (magnitude in N, or a 2-vector in the contact's
    tangent plane) and the torsional moment ``m`` (N*m; ignored for a point
    contact) are measured; the normal force is chosen to minimise eps (eq. 3)
    subject to f_min <= f_n <= F_crush and slip safety.  The result matches
    eq. 5 / eq. 11 (checked in the tests to 1e-5 relative).

    When the required normal force is above F_crush the plan is F_crush,
    flagged ``crush_limited`` (and ``slipping`` when even F_crush cannot stop
    the slip); this never raises for valid input, so it can run in a loop.

    Raises
    ------
    ValueError
        ``contact`` is not a Contact, ``f_t`` is not one finite number or two, ``m`` is not a
        finite number, or the load's magnitude cannot be planned (outside
        ``graspopt._validate.MAX_MAGNITUDE``).
    """
    start = time.perf_counter()
    if not isinstance(contact, Contact):
        raise ValueError(f"contact={shown(contact)}: must be a graspopt.Contact")
    f_t_arr = np.atleast_1d(float_array("f_t", f_t, "a finite magnitude or 2-vector, N"))
    if f_t_arr.shape not in ((1,), (2,)) or not np.all(np.isfinite(f_t_arr)):
        raise ValueError(f"f_t={shown(f_t)}: must be a finite magnitude or 2-vector, N")
    m = finite_number("m", m)
    if max(float(np.abs(f_t_arr).max()), abs(m)) > MAX_MAGNITUDE:
        raise ValueError(f"f_t={shown(f_t)}, m={shown(m)}: magnitude must be <= {MAX_MAGNITUDE:g} (N, N*m); "
                         "larger loads cannot be planned reliably in double precision")
    load = float(np.linalg.norm(f_t_arr))
    moment = float(m) if contact.is_soft else 0.0

    f_n = cp.Variable()
    delta = cp.Variable()
    m_scaled = cp.Constant(moment / contact.k_torsion if contact.is_soft else 0.0)
    cons = slip_constraints(contact, cp.Constant(np.array([load, 0.0])), f_n, m_scaled, delta)
    cons += [delta >= distance_floor(contact), f_n >= contact.f_min]
    upper = f_n <= contact.f_crush
    eps_expr, extra, _ = error_expression(contact, f_n, delta, nominal=True)
    problem = cp.Problem(cp.Minimize(eps_expr), cons + extra + [upper])
    # f_n is fixed by a flat minimum (eps - eps* ~ (f_n - f_n*)^2): tight gaps
    # are needed for 1e-5 in f_n, and this tiny problem reaches them.
    try:
        status = _solve(problem, SINGLE_FINGER_OPTIONS)
    except SolverError:
        # e.g. f_t exactly mu F_crush with beta > 0: the slip-safe set is empty
        # up to rounding and Clarabel gives up; that is the slipping case
        status = "solver_error"

    if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        value = float(value_of(f_n))
        dual = float(upper.dual_value) if upper.dual_value is not None else 0.0
        crush_limited = dual > 1e-9 * (1.0 + contact.alpha)
        slipping = False
    else:
        value, crush_limited, slipping, status = contact.f_crush, True, True, "infeasible"
    if contact.is_soft:
        margin = float(slip_margin_3d(value, load, moment, contact.mu, contact.k_torsion))
        eps = float(error_figure_3d(value, load, moment, mu=contact.mu, torsion=contact.k_torsion,
                                    f_nom=contact.f_nom, alpha=contact.alpha, beta=contact.beta))
    else:
        margin = float(slip_margin_2d(value, load, contact.mu))
        eps = float(error_figure_2d(value, load, mu=contact.mu, f_nom=contact.f_nom,
                                    alpha=contact.alpha, beta=contact.beta))
    return SingleFingerPlan(
        normal_force=value, epsilon=eps, margin=margin, crush_limited=crush_limited,
        slipping=slipping, status=status, solve_time=time.perf_counter() - start,
    )
