"""ForcePlanner's deadline: a tick that cannot finish in time returns the last good plan, flagged "deadline".

The kernel's iterations, Clarabel's time and the fallback's iterations are budgeted from the time
left (graspopt.solvers.native, clarabel_conic).  Wall-clock bounds here are generous (deadline + 1 s):
what is asserted is the flag, the plan it carries, the budgets and the next tick.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers import plan_defects
from test_grasp_controller import PARAMS, readings_for

from graspopt import Hand, SolverError, Sphere
from graspopt.control import GraspController
from graspopt.force_planner import ForcePlanner, default_deadline
from graspopt.solvers.clarabel_conic import ClarabelBackend
from graspopt.status import DEADLINE, FLAGGED, NO_SOLUTION
from graspopt.testing import random_grasp, random_wrench

#: a deadline no solve can keep (a tenth of a microsecond)
TOO_SHORT = 1e-7
#: generous for a shared 2-core machine: no tick of these grasps comes near it
ROOMY = 5.0


@pytest.fixture
def ticks():
    """A 4-contact grasp and two nearby ticks (wrench, positions)."""
    rng = np.random.default_rng(11)
    grasp = random_grasp(rng, 4)
    w = 0.3 * random_wrench(rng)
    return grasp, [(w, grasp.positions), (w + 0.02, grasp.positions + 1e-3)]


def _reference(grasp, w, P):
    """The same tick on a planner without a deadline (and without history)."""
    return ForcePlanner(grasp, deadline=None).solve(w, P)


@pytest.mark.parametrize("backend", ["native", "clarabel"])
def test_a_deadline_too_short_gives_the_last_good_plan_flagged_then_the_next_tick_solves(ticks, backend):
    grasp, ((w0, P0), (w1, P1)) = ticks
    planner = ForcePlanner(grasp, backend=backend, deadline=ROOMY)
    good = planner.solve(w0, P0)
    assert good.status == "optimal" and good.is_held()
    planner.deadline = TOO_SHORT
    start = time.perf_counter()
    late = planner.solve(w1, P1)
    assert time.perf_counter() - start < TOO_SHORT + 1.0
    assert late.status == DEADLINE and late.status in FLAGGED and late.status in NO_SOLUTION
    assert late.info["fallback"] == "last_good"
    np.testing.assert_array_equal(late.contact_vector, good.contact_vector)
    assert "deadline" in str(late.info["reason"])
    # never held, even though its numbers are the last good plan's: the verdict says why
    assert not late.is_held() and "'deadline'" in str(late.verdict())
    # time enough again: the same tick solves normally, the plan a planner without a deadline finds
    planner.deadline = ROOMY
    plan = planner.solve(w1, P1)
    assert plan.status == "optimal" and plan.is_held()
    assert plan_defects(plan, plan.grasp, w1) == []
    ref = _reference(grasp, w1, P1)
    np.testing.assert_allclose(plan.objective, ref.objective, rtol=1e-5)


def test_the_first_tick_under_a_too_short_deadline_carries_zeros(ticks):
    grasp, ((w0, P0), _) = ticks
    planner = ForcePlanner(grasp, deadline=TOO_SHORT)
    plan = planner.solve(w0, P0)
    assert plan.status == DEADLINE and plan.info["fallback"] == "zeros" and not plan.is_held()
    with pytest.raises(SolverError, match="deadline"):
        planner.solve_checked(w0, P0)


def test_the_native_kernel_runs_no_more_iterations_than_the_time_left_pays_for(ticks):
    """Each kernel run gets floor(time left / iteration_time) - 1 iterations: with an iteration priced
    at a quarter of a roomy deadline's solver time, a run gets at most 3, too few for a cold start; the
    tick ends flagged after that one run (no cold retry, no fallback)."""
    grasp, ((w0, P0), _) = ticks
    planner = ForcePlanner(grasp, deadline=ROOMY)
    backend = planner.backend
    runs = []
    original = backend.run

    def counted(*args, **kwargs):
        try:
            return original(*args, **kwargs)
        finally:
            runs.append(backend.last_iterations)

    backend.run = counted
    backend.iteration_time = ROOMY / 4
    plan = planner.solve(w0, P0)
    assert plan.status == DEADLINE and not plan.is_held()
    assert len(runs) == 1 and runs[0] <= 3
    assert backend.fallbacks == 0


def test_the_clarabel_fallback_keeps_its_own_iteration_budget(ticks, monkeypatch):
    """A native kernel that cannot certify (one iteration allowed) hands the tick to Clarabel, whose
    solves in one tick together get at most the fallback's iteration_budget; with too small a budget the
    tick is "deadline", with FALLBACK_ITERATIONS it is solved."""
    grasp, ((w0, P0), (w1, P1)) = ticks
    spent = []
    original = ClarabelBackend._run

    def counted(self, solver, data, b):
        self.last_iterations = 0
        try:
            return original(self, solver, data, b)
        finally:
            spent.append(self.last_iterations)

    monkeypatch.setattr(ClarabelBackend, "_run", counted)
    planner = ForcePlanner(grasp, deadline=ROOMY)
    native = planner.backend
    native._max_iter = 1.0  # the kernel stops after one iteration: never certified
    fallback = native._clarabel
    assert fallback is not None  # built by the constructor (prepare_deadline), not in a tick
    fallback.iteration_budget = 4
    plan = planner.solve(w0, P0)
    assert plan.status == DEADLINE and plan.info.get("fallback_solver") == "clarabel"
    assert "iteration budget" in str(plan.info["solver_reason"])
    assert 0 < sum(spent) <= 4
    spent.clear()
    from graspopt.solvers.native import FALLBACK_ITERATIONS

    fallback.iteration_budget = FALLBACK_ITERATIONS
    plan = planner.solve(w1, P1)
    assert plan.status == "optimal" and plan.info.get("fallback_solver") == "clarabel"
    assert 0 < sum(spent) <= FALLBACK_ITERATIONS
    assert plan_defects(plan, plan.grasp, w1) == []


def test_clarabel_on_positions_scaled_by_1e11_is_bounded_by_the_deadline():
    """Positions 1e11 m off (below MAX_MAGNITUDE: planned, not refused) made every Clarabel tick
    run its re-solve ladder and the active set's Newton steps (~0.3-1.3 s a tick).  Under the "auto"
    deadline each tick returns within it (generously: + 1 s), flagged, never a held plan; the next
    ordinary tick solves."""
    rng = np.random.default_rng(3)
    grasp = random_grasp(np.random.default_rng(3), 4)
    w = 0.3 * random_wrench(rng)
    planner = ForcePlanner(grasp, backend="clarabel", deadline="auto")
    assert planner.deadline == default_deadline(4)
    assert planner.solve(w).status == "optimal"
    for _ in range(3):
        start = time.perf_counter()
        plan = planner.solve(w, grasp.positions * 1e11)
        assert time.perf_counter() - start < planner.deadline + 1.0
        assert plan.status in FLAGGED and not plan.is_held()
    plan = planner.solve(w, grasp.positions)
    assert plan.status == "optimal" and plan_defects(plan, plan.grasp, w) == []


def test_active_set_steps_stop_at_their_deadline(ticks):
    """solvers.base.certified_optimum with a deadline already past starts no Newton round: None."""
    from graspopt.layout import Layout
    from graspopt.solvers.base import certified_optimum

    grasp, ((w0, P0), _) = ticks
    plan = ForcePlanner(grasp, deadline=None).solve(w0, P0)
    layout = Layout.from_grasp(grasp)
    x = plan.contact_vector / layout.scale
    Gs = grasp.G * layout.scale
    bound = float(plan.info["t"])
    assert certified_optimum(x, bound, Gs, w0, layout, lambda _x: bound, deadline=time.perf_counter() - 1.0) is None


def test_deadline_is_validated():
    grasp = random_grasp(np.random.default_rng(0), 3)
    for bad in (0.0, -1e-3, float("nan"), float("inf"), True, "fast", [1e-3]):
        with pytest.raises(ValueError, match="deadline"):
            ForcePlanner(grasp, deadline=bad)
    with pytest.raises(ValueError, match="keeps no deadline"):
        ForcePlanner(grasp, backend="qp", deadline=2e-3)
    assert ForcePlanner(grasp, backend="qp", deadline="auto").deadline is None
    assert ForcePlanner(grasp, deadline="auto").deadline == default_deadline(3)
    assert ForcePlanner(grasp).deadline is None
    planner = ForcePlanner(grasp, deadline=None)
    with pytest.raises(ValueError, match="deadline"):
        planner.deadline = -1.0
    assert planner.deadline is None


def test_grasp_controller_holds_the_last_torques_when_the_deadline_is_missed():
    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, **PARAMS)
    planner = ForcePlanner(grasp, hand=hand, q=q, deadline=ROOMY)
    F, M = readings_for(hand, q, grasp, planner.solve([0.0, 0.0, -0.981, 0.0, 0.0, 0.0], q=q))
    controller = GraspController(hand, planner)
    good = controller.tick(q, F, M)
    assert good.ok and not good.held and not good.deadline_missed
    planner.deadline = TOO_SHORT
    late = controller.tick(q, F * 1.01, M)
    assert late.held and late.deadline_missed and not late.infeasible
    assert "deadline" in late.reason and late.plan.status == DEADLINE
    np.testing.assert_array_equal(late.joint_torques, good.joint_torques)
    planner.deadline = ROOMY
    again = controller.tick(q, F * 1.01, M)
    assert again.ok and not again.held and not again.deadline_missed
