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
from dataclasses import replace
from functools import partial
from typing import TYPE_CHECKING

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import MAX_MAGNITUDE, float_array, shown
from graspopt.certificate import Certifier
from graspopt.diagnosis import diagnosed, explained_failure, note_load_limit
from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SolverError
from graspopt.grasp import Grasp, as_wrench
from graspopt.problem import (  # noqa: F401 - re-exported: the formulation's constants
    MARGIN_FLOOR,
    STAGE2_ACCEPT,
    STAGE2_ATOL,
    TIE_BREAK_WEIGHT,
    Layout,
    build_program,
    distance_floor,
    eps_scale,
    meets_bound,
    nominal_plan,
    tie_break_weight,
    torsion_scale,
)
from graspopt.socp import Model, build_model, solve_problem, value_of
from graspopt.solution import ForcePlan, verdict
from graspopt.solvers.base import (
    SECOND_OPINION_ROUNDS,
    active_set_optimum,
    certified_optimum,
    project_equilibrium,
    restore_bound,
    slack_weights,
    slip_slack,
)
from graspopt.solvers.settings import CLARABEL_OPTIONS, PLAN_OPTIONS
from graspopt.status import ACCEPTED, OBJECTIVES, OPTIMAL, OPTIMAL_INACCURATE, Objective

if TYPE_CHECKING:
    from graspopt.robot import Hand

__all__ = ["Objective", "plan_forces", "hand_torque_rows", "CLARABEL_OPTIONS"]

#: Relative slack of the second stage's level max_i eps_i <= t* (1 + rtol) + atol;
#: the looser one is tried when the interior-point method stalls on the thin set.
STAGE2_RTOLS = (2e-7, 5e-7)


def _nominal_distance(grasp: Grasp, x: cp.Variable) -> cp.Expression:
    nominal, weight = nominal_plan(grasp)
    return cp.sum_squares(cp.multiply(weight, x - nominal))


def _stage_one(objective: str, model: Model) -> tuple[cp.Problem, cp.Variable | None]:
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


def _stage_two(
    grasp: Grasp, w: NDArray[np.float64], first: Model, t_star: float, c_first: NDArray[np.float64],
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
    model = build_model(grasp, w, torque_map=torque_map, torque_limits=torque_limits, balance=first.balance())
    if minimize_torques and torque_map is not None and torque_limits is not None:
        # joints without a limit get weight 0; the small nominal term keeps the
        # tie-break strictly convex where T has a null space (nv < n_vars)
        weight = np.where(np.isfinite(torque_limits), 1.0 / torque_limits, 0.0)
        tie_break = (cp.sum_squares(cp.multiply(weight, (torque_map * model.scale) @ model.x))
                     + 1e-3 * _nominal_distance(grasp, model.x))
    else:
        tie_break = _nominal_distance(grasp, model.x)
    info["unique"] = False
    layout = Layout.from_grasp(grasp)
    tries = [(rtol, opts) for rtol in STAGE2_RTOLS for opts in (PLAN_OPTIONS, CLARABEL_OPTIONS)]
    for rtol, opts in tries:
        level = t_star * (1.0 + rtol) + STAGE2_ATOL
        second = cp.Problem(cp.Minimize(tie_break),
                            model.constraints + model.eps_cones + [e <= level for e in model.eps])
        try:
            status2 = solve_problem(second, opts)
        except SolverError:
            continue
        if status2 not in ACCEPTED:
            continue
        c = model.c_value()
        # no slip tolerance: an "almost solved" tie-break may sit a hair outside a slip
        # boundary (seen: 2.7e-7 N on a passive contact); stage one's tight solve does not
        if not meets_bound(layout.max_eps(layout.figures(c), tolerance=0.0), t_star):
            continue
        # the plan's status stays the optimum's (stage one): the tie-break's level was
        # checked on the true eps above; its own solver status is kept for inspection
        info.update(unique=True, stage_two_rtol=rtol, stage_two_status=status2)
        return c, status
    return c_first, status


def _rebalanced_stage_one(
    grasp: Grasp, w: NDArray[np.float64], first: Model, c_first: NDArray[np.float64],
    info: dict[str, object], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None,
) -> tuple[Model, float, NDArray[np.float64], str] | None:
    """Stage one again with the 1/delta cones balanced at its solution, when its plan's
    true max eps misses the bound t* (near-slip grasps: eps = beta N / d magnifies the
    solver's 1e-10 infeasibility; seen: 2.9e6 for t* = 174).  (model, t*, plan, status)
    of the re-solve when its plan is better, else None."""
    t_star = float(info["stage_one"])  # type: ignore[arg-type]
    layout = Layout.from_grasp(grasp)
    eps_first = layout.max_eps(layout.figures(c_first))
    if meets_bound(eps_first, t_star):
        return None
    model = build_model(grasp, w, torque_map=torque_map, torque_limits=torque_limits, balance=first.balance())
    problem, t = _stage_one("minmax", model)
    for options in (PLAN_OPTIONS, CLARABEL_OPTIONS):
        try:
            status = solve_problem(problem, options)
        except SolverError:
            continue
        if status in ACCEPTED:
            c = model.c_value()
            if layout.max_eps(layout.figures(c)) < eps_first:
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
        ``status`` is ``"optimal"`` only for a plan that passes solution.verdict and, for
        ``"minmax"``, whose true max eps is certified within problem.STAGE2_ACCEPT (1e-6
        relative) of the optimum: by stage one's bound t* (``info["stage_one"]``), by the
        active set's KKT conditions (``info["certified"] == "active_set"``, bare grasps) or, where
        the cvxpy solves stall or fail, by the direct-Clarabel backend's own certificate on the
        same program, torque rows included (``info["certified"] == "direct"``; its tie-break is
        closeness to the nominal plan, even with ``minimize_torques``).  Any other plan is flagged
        ``"optimal_inaccurate"`` and ``info["reason"]`` says why: ``"at_load_limit"`` (with
        ``info["capacity_ratio"]``; bare grasps), ``"bound_missed"`` (with ``info["bound_gap"]``,
        eps / t* - 1), ``"checks_failed"`` (with ``info["checks"]``, the verdict's reasons) or
        ``"solver_inaccurate"`` (Clarabel's own flag on a plan that passes every check).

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
    torque_map, torque_limits, names = hand_torque_rows(hand, q, grasp, "planning")

    model = build_model(grasp, w, torque_map=torque_map, torque_limits=torque_limits)
    problem, t = _stage_one(objective, model)
    try:
        status = solve_problem(problem, PLAN_OPTIONS)
    except SolverError as exc:
        # the solver gave up: the min-max program solved directly (torque rows included) may still plan it
        # (seen at 1 - 1e-4 of capacity); else an infeasible problem is named as such, or the failure stands
        rescued = _direct_plan(Layout.from_grasp(grasp), grasp.G * torsion_scale(grasp), w, torque_map,
                               torque_limits) if objective == "minmax" else None
        if rescued is None:
            raise explained_failure(exc, grasp, w, torque_map, torque_limits, names) from exc
        x, rescue_info = rescued
        return _checked_plan(grasp, w, Layout.from_grasp(grasp).scale * x, OPTIMAL,
                             {"stage_one_status": "solver_error", "certified": "direct", **rescue_info},
                             objective, torque_map, torque_limits, start)
    if status not in ACCEPTED:
        raise _with_farkas(diagnosed(grasp, w, status, torque_map, torque_limits, names), grasp, w, torque_map,
                           torque_limits)
    c_value = c_first = model.c_value()
    info: dict[str, object] = {"stage_one": float(problem.value)}
    if objective == "minmax":
        c_value, status = _stage_two(grasp, w, model, float(value_of(t)), c_value, status, info,  # type: ignore[arg-type]
                                     torque_map, torque_limits, minimize_torques)
        if not info["unique"]:
            again = _rebalanced_stage_one(grasp, w, model, c_value, info, torque_map, torque_limits)
            if again is not None:  # a better optimum: its own tie-break
                model, t2, c_value, status = again
                c_first = c_value
                info.update(stage_one=t2, rebalanced=True)
                c_value, status = _stage_two(grasp, w, model, t2, c_value, status, info, torque_map,
                                             torque_limits, minimize_torques)

    # balance the wrench exactly (the solver's residual is ~1e-10 of the forces; the correction
    # goes to the contacts far from slip, as in every ForcePlanner backend)
    layout = Layout.from_grasp(grasp)
    x = c_value / layout.scale
    Gs = grasp.G * layout.scale
    project_equilibrium(x, Gs, w, slack_weights(layout, slip_slack(layout, x)))
    if objective == "minmax":
        x_first = c_first / layout.scale
        project_equilibrium(x_first, Gs, w, slack_weights(layout, slip_slack(layout, x_first)))
        x, status = _certified(x, x_first, Gs, w, layout, status, info, torque_map, torque_limits)
    return _checked_plan(grasp, w, layout.scale * x, status, info, objective, torque_map, torque_limits, start)


def _with_farkas(error: GraspOptError, grasp: Grasp, w: NDArray[np.float64], torque_map: NDArray[np.float64] | None,
                 torque_limits: NDArray[np.float64] | None) -> GraspOptError:
    """An InfeasibleGraspError with graspopt's checked Farkas certificate of the cone program
    (``details["certificate"]``, a :class:`graspopt.certificate.FarkasCertificate`; ``details["certified"]``
    whether it proves the wrench unholdable, ``details["infeasible_because"]`` the rows that carry it)."""
    if isinstance(error, InfeasibleGraspError):
        layout = Layout.from_grasp(grasp)
        certifier = Certifier(build_program(layout, "minmax", n_torque=0 if torque_map is None else len(torque_map)))
        certifier.fill(grasp.G * layout.scale, w, None if torque_map is None else torque_map * layout.scale,
                       torque_limits)
        cert = certifier.infeasible()
        error.details.update(certificate=cert, certified=cert.proven, infeasible_because=list(cert.reasons))
    return error


def _checked_plan(
    grasp: Grasp, w: NDArray[np.float64], c_value: NDArray[np.float64], status: str, info: dict[str, object],
    objective: str, torque_map: NDArray[np.float64] | None, torque_limits: NDArray[np.float64] | None,
    start: float, rescue: bool = True,
) -> ForcePlan:
    """plan_forces' plan of the contact vector c, "optimal" only when it passes solution.verdict and its
    certificate proves it; a min-max plan the certificate does not prove (stage two accepts max eps up to
    STAGE2_ACCEPT above its bound, which near the load limit can be a little above the optimum's 1e-6)
    is replaced by the direct-Clarabel backend's when that one is proven (``rescue``)."""
    tau = torque_map @ c_value if torque_map is not None else None
    plan = ForcePlan.from_contact_vector(
        grasp, w, c_value, status=status, solve_time=time.perf_counter() - start,
        objective_name=objective, joint_torques=tau, info=info,
    )
    # "optimal" only for a plan that passes the one rule (limits, equilibrium, finite eps):
    # next to the load limit the solver's tolerance can leave f_n a hair above F_crush
    checked = verdict(plan, torque_limits=torque_limits)
    if not checked.held and plan.status == OPTIMAL:
        info["checks"] = list(checked.reasons)
        info.setdefault("reason", "checks_failed")
        plan = replace(plan, status=OPTIMAL_INACCURATE)
    layout = Layout.from_grasp(grasp)
    cert = None
    if checked.held:
        # graspopt's own proof: "optimal" only with a checked lower bound within CERTIFY_RTOL of the plan
        certifier = Certifier(build_program(layout, objective, n_torque=0 if torque_map is None else len(torque_map)))
        certifier.fill(grasp.G * layout.scale, w, None if torque_map is None else torque_map * layout.scale,
                       torque_limits)
        cert = certifier.optimal(plan.contact_vector)
    if rescue and objective == "minmax" and plan.status in (OPTIMAL, OPTIMAL_INACCURATE) and \
            not (plan.status == OPTIMAL and cert is not None and cert.proven):
        # a min-max plan not proven (or failing its checks, or its stage-two bound missed: seen near the load
        # limit with a hand's torque limits binding) is replaced by the direct-Clarabel backend's if that is proven
        rescued = _direct_plan(layout, grasp.G * layout.scale, w, torque_map, torque_limits, plan.contact_vector)
        if rescued is not None:
            kept = {key: v for key, v in info.items() if key not in ("reason", "checks")}
            rescue_info = {**kept, **rescued[1], "certified": "direct", "first_reason": info.get("reason"),
                           "not_certified_gap": cert.relative_gap if cert is not None else None}
            direct = _checked_plan(grasp, w, layout.scale * rescued[0], OPTIMAL, rescue_info, objective,
                                   torque_map, torque_limits, start, rescue=False)
            if direct.status == OPTIMAL:
                return direct
    if cert is not None:
        if plan.status == OPTIMAL and not cert.proven:
            info.update(reason="not_certified", certificate_gap=cert.relative_gap)
            plan = replace(plan, status=OPTIMAL_INACCURATE)
        plan = replace(plan, certificate=cert)
    if plan.status != OPTIMAL:
        _explain_flag(grasp, w, info, torque_map is None)
    return plan


def _certified(
    x: NDArray[np.float64], x_first: NDArray[np.float64], Gs: NDArray[np.float64], w: NDArray[np.float64],
    layout: Layout, status: str, info: dict[str, object], torque_map: NDArray[np.float64] | None,
    torque_limits: NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64], str]:
    """The min-max plan x (scaled, balanced) certified optimal, or flagged; (plan, status).

    Stage one's t* is Clarabel's primal objective at a gap of 1e-10 from its dual objective,
    a lower bound on the optimum, when it reports "optimal": a plan whose true max eps (eq. 3
    evaluated) is within problem.STAGE2_ACCEPT of t* is then within that of the optimum (the
    native backend's rule, solvers.native.dual_certified).  Near the load limit this fails
    three ways: the tie-break and the equilibrium projection push the plan above t* (seen:
    4.4e-6 relative at 1 - 1e-4 of capacity), a stalled stage one leaves t* below any plan's
    eps, or stage one ends "optimal_inaccurate" (t* proves nothing).  Then, on bare grasps (no
    torque rows, which the Newton steps below do not know):

    1. after an "optimal" stage one, the active set's Newton steps onto t*
       (solvers.base.restore_bound), the plan that stays closest to the tie-break's;
    2. Newton's method on the active set's optimality conditions from x, then from stage one's
       plan ``x_first`` (the two can sit on different faces of the optimal set):
       solvers.base.active_set_optimum, whose KKT certificate gives the optimum t_opt whatever
       the solver; x is kept when it meets t_opt, else the active set's own plan.

    3. the direct-Clarabel backend's plan of the same program (torque rows included: seen with
       limits that bind, where stage one ends "optimal_inaccurate" on ~7% of draws), with its
       re-solves and checks; its tie-break is the backends' (the distance from the nominal plan),
       not least joint torques.

    A plan certified so is "optimal" (``info["certified"]`` says by what).  One still above its
    bound keeps its eps but is flagged ``optimal_inaccurate`` with ``info["reason"] =
    "bound_missed"`` and ``info["bound_gap"]`` (eps / t* - 1).
    """
    t_star = float(info["stage_one"])  # type: ignore[arg-type]
    true_eps = partial(_strict_max_eps, layout)
    bare = torque_map is None

    floor = layout.floor * layout.slack_over_distance()

    def within_limits(xx: NDArray[np.float64]) -> bool:
        """F_crush, f_min and the program's slip floors (a plan below a floor can beat the program's
        optimum: seen 3.3e-6 relative at 1 - 1e-4 of capacity, so it is not the optimum certified)."""
        low, high = layout.force_limits_missed(xx[layout.fn_index])
        scale = 1.0 + max(float(np.abs(w).max()), float(np.abs(xx).max()))
        return not (low.any() or high.any()) and bool(np.all(slip_slack(layout, xx) >= floor - 1e-13 * scale))

    if not (layout.active.any() or layout.with_u("minmax").any()):
        return x, status
    eps = true_eps(x)
    if status == OPTIMAL and meets_bound(eps, t_star):
        return x, status
    if bare:
        if status == OPTIMAL:
            # aimed half-way into the accepted slack: t* can sit a hair below the optimum (its
            # 1e-10 gap), where the Newton steps have no solution and oscillate
            restored = restore_bound(x, Gs, w, layout, t_star * (1.0 + 0.5 * STAGE2_ACCEPT))
            if restored is not None and meets_bound(true_eps(restored), t_star) and within_limits(restored):
                info["certified"] = "restore_bound"
                return restored, status
        for start in (x, x_first):
            with np.errstate(over="ignore", invalid="ignore"):  # a diverging start: None, never a warning
                found = active_set_optimum(start, t_star, Gs, w, layout)
            if found is None:
                continue
            x_opt, t_opt = found
            for plan, unique in ((x, bool(info.get("unique"))), (x_opt, False)):
                if meets_bound(true_eps(plan), t_opt) and within_limits(plan):
                    info.update(certified="active_set", stage_one=t_opt, stage_one_bound=t_star, unique=unique,
                                stage_one_status=status)
                    return plan, OPTIMAL
    # the direct backend's plans keep its own checks and the verdict (_checked_plan); they may sit a few
    # percent of a slip floor below it, as every ForcePlanner backend's may (docs/theory.md, "The slip floors")
    rescued = _direct_plan(layout, Gs, w, torque_map, torque_limits)
    if rescued is not None:
        x_direct, direct_info = rescued
        info.update(direct_info, certified="direct", stage_one_bound=t_star, stage_one_status=status)
        return x_direct, OPTIMAL
    if not meets_bound(eps, t_star):
        info.update(reason="bound_missed", bound_gap=eps / t_star - 1.0 if t_star > 0 else float("inf"))
        return x, OPTIMAL_INACCURATE if status == OPTIMAL else status
    return x, status


def _strict_max_eps(layout: Layout, x: NDArray[np.float64]) -> float:
    """The true max eps (eq. 3 evaluated) of a scaled plan x, inf when any contact leaves its limit surface."""
    return layout.max_eps(layout.figures(layout.scale * x), tolerance=0.0)


def _direct_plan(layout: Layout, Gs: NDArray[np.float64], w: NDArray[np.float64],
                 torque_map: NDArray[np.float64] | None = None, torque_limits: NDArray[np.float64] | None = None,
                 start: NDArray[np.float64] | None = None,
                 ) -> tuple[NDArray[np.float64], dict[str, object]] | None:
    """The min-max plan of ForcePlanner's second opinion (the same program, with the hand's torque rows T(q)
    and limits when given): the active set's Newton steps from the plan ``start`` (a contact vector, N,
    N*m), then the direct-Clarabel backend with its tie-break and without (its re-solves and the active
    set's KKT certificate: solvers.clarabel_conic), the first that certifies one; (scaled x,
    {"stage_one": its t, "unique": ...}) or None.

    plan_forces' last resort near the load limit, where the cvxpy model's solves stall (seen at
    1 - 1e-4 of capacity: stage one 8% below the optimum, its plan 1e3 times above it, or Clarabel
    failing outright), before it flags or refuses."""
    from graspopt.solvers.clarabel_conic import ClarabelBackend  # the backend, only on this path

    n_torque = 0 if torque_map is None else torque_map.shape[0]
    Ts = None if torque_map is None else torque_map * layout.scale
    true_eps = partial(_strict_max_eps, layout)
    if start is not None and np.all(np.isfinite(start)):
        x0 = start / layout.scale
        found = certified_optimum(x0, true_eps(x0), Gs, w, layout, true_eps, rounds=SECOND_OPINION_ROUNDS, Ts=Ts,
                                  torque_limits=torque_limits)
        if found is not None:
            return found[0], {"stage_one": found[1], "unique": False, "active_set": True}
    for tie_break in (True, False):  # then the pure min-max program (ForcePlanner's second opinion)
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                result = ClarabelBackend(layout, "minmax", n_torque=n_torque, Gs=Gs, tie_break=tie_break).solve(
                    Gs, w, Ts, torque_limits, true_eps=true_eps)
        except Exception:  # noqa: BLE001 - a last resort: its failure leaves plan_forces' own verdict
            continue
        if result.status == OPTIMAL and result.x is not None:
            return result.x, {"stage_one": float(result.info["t"]),  # type: ignore[arg-type]
                              "unique": bool(result.info.get("unique"))}
    return None


def _explain_flag(grasp: Grasp, w: NDArray[np.float64], info: dict[str, object], bare: bool) -> None:
    """A flagged plan says why (info["reason"]): "at_load_limit" with ``capacity_ratio`` when w is
    within diagnosis.AT_LOAD_LIMIT_RTOL of the load capacity along its direction (bare grasps:
    ForcePlanner's rule, diagnosis.note_load_limit; the reason found before is kept as
    ``solver_reason``), else the one found ("bound_missed", "checks_failed"), else
    "solver_inaccurate" (Clarabel's own "optimal_inaccurate" on a plan that passes every check)."""
    if not (bare and note_load_limit(grasp, w, info)):
        info.setdefault("reason", "solver_inaccurate")


def hand_torque_rows(
    hand: Hand | None, q: ArrayLike | None, grasp: Grasp, purpose: str,
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None, tuple[str, ...] | None]:
    """(T(q), the torque limits, the joint names) of a hand for ``grasp``; (None, None, None) without one.

    ValueError when ``hand`` is not a graspopt.Hand, when it comes without ``q`` or ``q``
    without it (``purpose`` names the caller in the message: "planning", "a load capacity").
    """
    if hand is None:
        if q is not None:
            raise ValueError("q: given without a hand; pass hand= too (or drop q)")
        return None, None, None
    from graspopt.robot import Hand as _Hand  # robot imports pinocchio: only when a hand is used

    if not isinstance(hand, _Hand):
        raise ValueError(f"hand={shown(hand)}: must be a graspopt.Hand")
    if q is None:
        raise ValueError(f"q=None: {purpose} with a hand needs its joint configuration q")
    torque_map = np.asarray(hand.torque_map(float_array("q", q, "joint angles (rad)"), grasp), dtype=np.float64)
    return torque_map, np.asarray(hand.torque_limits, dtype=np.float64), tuple(hand.dof_names)


