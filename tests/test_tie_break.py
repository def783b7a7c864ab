"""ForcePlanner's one-solve tie-break: min t + w_tb R(x), w_tb from problem.TieBreakScale (every backend)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import regression_case

import graspopt.problem as problem
from graspopt import ForcePlan, Grasp, InfeasibleGraspError, analytic, plan_forces
from graspopt.force_planner import ForcePlanner
from graspopt.problem import TIE_BREAK_WEIGHT, TieBreakScale, eps_scale, nominal_plan, tie_break_weight, torsion_scale
from graspopt.testing import random_grasp, random_wrench


def _distance(grasp: Grasp, plan) -> float:
    """R(x) of a plan: the weighted squared distance of x = c / scale from the nominal plan."""
    nominal, weight = nominal_plan(grasp)
    x = plan.contact_vector / torsion_scale(grasp)
    return float(np.sum((weight * (x - nominal)) ** 2))


def _regularised(grasp: Grasp, plan, weight: float) -> float:
    """t + w_tb R(x) of a plan: its true max eps plus the weighted distance from nominal."""
    return plan.objective + weight * _distance(grasp, plan)


def test_eps_scale_from_the_unloaded_error_figures():
    """alpha F_nom plus beta eps_s at (F_nom, no load) from the analytic module: eq. 2 for a
    point contact, K' times eq. 10 for a soft one (the scale the weight was measured with)."""
    rng = np.random.default_rng(3)
    for model in ("soft", "point"):
        grasp = random_grasp(rng, 3, model=model)
        want = []
        for c in grasp.contacts:
            if c.is_soft:
                slip = c.k_torsion * float(analytic.error_figure_3d(
                    c.f_nom, 0.0, 0.0, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom, alpha=c.alpha, beta=c.beta))
            else:
                slip = float(analytic.error_figure_2d(c.f_nom, 0.0, mu=c.mu, f_nom=c.f_nom,
                                                      alpha=c.alpha, beta=c.beta))
            want.append(c.alpha * c.f_nom + slip)
        assert eps_scale(grasp) == pytest.approx(max(want))
        assert tie_break_weight(grasp) == pytest.approx(TIE_BREAK_WEIGHT * max(want))


@pytest.mark.parametrize("backend", ["native", "clarabel"])
@pytest.mark.parametrize("seed", range(8))
def test_tie_break_plan_minimises_the_regularised_objective(seed, backend):
    """The planner's plan is (to solver tolerance) the minimiser of t + w_tb R: no other
    optimal plan -- plan_forces' lexicographic one, stage one alone -- scores lower, and
    its max eps is plan_forces' optimum within 1e-6."""
    rng = np.random.default_rng(100 + seed)
    grasp = random_grasp(rng, 2 + seed % 4, model=[None, "soft"][seed % 2])
    w = random_wrench(rng, force=1.5, moment=0.015)
    try:
        reference = plan_forces(grasp, w)
    except InfeasibleGraspError:
        pytest.skip("infeasible draw")
    plan = ForcePlanner(grasp, backend=backend).solve(w)
    stage_one = ForcePlanner(grasp, backend=backend, tie_break=False).solve(w)
    assert plan.status == "optimal" and plan.info["unique"]
    assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-9)
    weight = plan.info["tie_break_weight"]
    assert weight > 0.0
    mine = _regularised(grasp, plan, weight)
    # a plan's true max eps may exceed its solver's bound t by ~1e-7 relative next to slip (eps ~
    # beta / d magnifies the 1e-9 tolerances; Clarabel's stage one shows the same), well inside the
    # 1e-6 the plans are certified to (problem.STAGE2_ACCEPT)
    slack = 3e-7 * max(1.0, abs(mine))
    assert mine <= _regularised(grasp, reference, weight) + slack
    assert mine <= _regularised(grasp, stage_one, weight) + slack


@pytest.mark.parametrize("backend", ["native", "clarabel"])
def test_tie_break_pulls_towards_nominal(monkeypatch, backend):
    """A much heavier weight moves the plan towards nominal, as R's gradient says it must (both backends
    read problem.TIE_BREAK_WEIGHT when they plan).  The grasp's min-max optimum is not unique (measured:
    x1e3 the weight brings the plan 40% nearer nominal); where it is unique (seed 11, used before) the
    weight changes nothing but rounding, and the test passed by noise alone."""
    rng = np.random.default_rng(13)
    grasp = random_grasp(rng, 4, model="soft")
    w = random_wrench(rng, force=1.0, moment=0.01)
    plan = ForcePlanner(grasp, backend=backend).solve(w)
    monkeypatch.setattr(problem, "TIE_BREAK_WEIGHT", TIE_BREAK_WEIGHT * 1e3)
    planner = ForcePlanner(grasp, backend=backend)
    # the backend's own answer: the tie-break's plan, before the planner checks it
    answer = planner.backend.solve(grasp.G * planner.layout.scale, np.asarray(w, dtype=float))
    assert answer.x is not None
    tie_broken = ForcePlan.from_contact_vector(grasp, w, planner.layout.scale * answer.x, status=answer.status,
                                               solve_time=0.0)
    assert tie_broken.is_held() and tie_broken.is_slip_safe()
    assert _distance(grasp, tie_broken) < 0.9 * _distance(grasp, plan)
    assert tie_broken.objective > (1.0 + 1e-4) * plan.objective  # the price: max eps rises with the weight
    # ...which the certificate sees: the heavy plan is no longer the optimum within 1e-6, and the planner
    # returns a second opinion's proven optimum instead
    heavy = planner.solve(w)
    assert plan.is_optimal() and heavy.is_optimal(), heavy.info
    assert heavy.info["first_opinion"]["certificate_gap"] > 1e-4
    assert heavy.objective == pytest.approx(plan.objective, rel=2e-6)


@pytest.mark.parametrize("backend", [
    "native",
    pytest.param("clarabel", marks=pytest.mark.xfail(strict=True, reason=(
        "known: with the tie-break weight scaled by the optimum (5e-5 t*, 7e-4 here) Clarabel's "
        "first solve ends AlmostSolved on this grasp (a beta = 0 contact on its slip line) and its "
        "re-solve ladder lands on different points of the weakly pinned tie-break: steps of 0.04 N "
        "against a median 0.005 N; the fixed 2e-4 eps_scale weight was smooth here but 2% off the "
        "optimum elsewhere"))),
])
def test_plans_are_continuous_in_the_wrench(backend):
    """Small wrench steps give small plan steps (no jumps between optimal plans)."""
    grasp, vectors = regression_case("tie_break_continuity_1")  # pinned: the grasp of the known Clarabel jumps
    w0, dw = vectors["w0"], 0.2 * vectors["dw"]
    planner = ForcePlanner(grasp, backend=backend)
    plans = [planner.solve(w0 + s * dw) for s in np.linspace(0.0, 1.0, 41)]
    assert all(p.is_optimal() for p in plans)
    steps = np.max(np.abs(np.diff([p.contact_vector for p in plans], axis=0)), axis=1)
    assert steps.max() <= 3.0 * np.median(steps)


@pytest.mark.parametrize("backend", ["native", "clarabel"])
def test_tie_break_keeps_the_optimum_where_eps_is_far_below_its_a_priori_scale(backend):
    """Large alpha F_nom makes eps_scale ~ 100x the optimum (every finger near F_nom): a weight
    from eps_scale alone shifted max eps by up to 2% there; scaled by the optimum, within 1e-6."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        base = random_grasp(rng, 3, model="soft")
        grasp = Grasp([c.replace(alpha=c.alpha * 50.0, beta=c.beta * 1e-3) for c in base.contacts], base.origin)
        w = random_wrench(rng, force=0.01, moment=1e-4)
        try:
            reference = plan_forces(grasp, w)
        except InfeasibleGraspError:
            continue
        if reference.status != "optimal" or eps_scale(grasp) < 20.0 * reference.objective:
            continue  # only the regime of the old failure
        plan = ForcePlanner(grasp, backend=backend).solve(w)
        assert plan.is_optimal() and plan.info["unique"]
        assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-9)
        checked += 1
    assert checked >= 3


def test_native_first_tick_sets_the_weight_inside_its_solve():
    """A fresh native planner's one solve sets w = TIE_BREAK_WEIGHT t from its t where the pure
    min-max problem's gap fell below CALIBRATION_TOL: an upper estimate of the optimum t* (t* from
    plan_forces, an independent cvxpy model; 1.00-1.44 t* on 282 grasps, up to 1.51 here, inside
    the 2.5x TieBreakScale accepts on later ticks), and the plan ends at the optimum."""
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(20):
        grasp = random_grasp(rng, int(rng.integers(2, 6)))
        w = random_wrench(rng)
        try:
            reference = plan_forces(grasp, w)
        except InfeasibleGraspError:
            continue
        if reference.status != "optimal" or reference.objective <= 0.0:
            continue
        planner = ForcePlanner(grasp, backend="native")
        plan = planner.solve(w)
        assert plan.is_optimal() and plan.info["unique"]
        weight = plan.info["tie_break_weight"]
        assert 1.0 - 1e-6 <= weight / (TIE_BREAK_WEIGHT * reference.objective) <= TieBreakScale.RESCALE
        assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-9)
        # one kernel solve (a separate calibration solve would add its iterations to the plan's)
        if not plan.info.get("rescaled"):
            assert plan.info["iterations"] == planner.backend.last_iterations
        checked += 1
    assert checked >= 8


def test_native_tick_with_an_off_weight_is_solved_again_from_its_own_answer():
    """A tick whose bound t is off the weight's reference by more than RESCALE is solved again at
    w(t), warm from its own answer as a nearby problem (WARM_START_SHIFT, also after a new grasp's
    NEW_GRASP_SHIFT start: 4.4 iterations against 6.1 measured): the plan is a cold solve's at that
    weight, at a fraction of its iterations."""
    from graspopt.solvers import ipm
    from graspopt.solvers.native import NEW_GRASP_SHIFT, WARM_START_SHIFT

    rng = np.random.default_rng(5)
    grasp = random_grasp(rng, 4)
    w = random_wrench(rng)
    planner = ForcePlanner(grasp, backend="native")
    first = planner.solve(w)
    assert first.is_optimal() and not first.info.get("rescaled")
    planner.backend.scale.reference = first.info["t"] / 10.0  # the next tick's weight is 10x too small
    shifts = []
    run = planner.backend.run

    def recording_run(calibration=None):
        shifts.append(float(planner.backend.settings[ipm.SETTINGS["warm_start"][0]]))
        return run(calibration)

    planner.backend.run = recording_run
    w2 = 1.5 * w  # moved by more than NEW_GRASP_CHANGE: a new grasp's start
    again = planner.solve(w2)
    assert again.is_optimal() and again.info["rescaled"] and again.info["unique"], again.info
    assert shifts == [NEW_GRASP_SHIFT, WARM_START_SHIFT], shifts
    weight = again.info["tie_break_weight"]
    # the same weight from the cold start
    cold = ForcePlanner(grasp, backend="native")
    cold.backend.warm_start = False
    cold.solve(w2)
    cold.backend.scale.reference = weight / TIE_BREAK_WEIGHT
    reference = cold.solve(w2)
    assert reference.info["tie_break_weight"] == weight and not reference.info.get("rescaled")
    assert again.objective == pytest.approx(reference.objective, rel=1e-7)
    # the kernel stops on the gap of t + w R (1e-8 relative), which fixes R's weakly pinned directions
    # only to ~1e-8 / 5e-5: plans of two starts differ by up to ~6e-4 of the largest force (measured)
    scale = np.max(np.abs(reference.contact_vector))
    assert np.max(np.abs(again.contact_vector - reference.contact_vector)) <= 1e-3 * scale
    assert 0 < planner.backend.last_iterations < reference.info["iterations"] / 2, (
        planner.backend.last_iterations, reference.info["iterations"])
