"""The polish every backend applies to its answer (solvers.base.polish, compiled in graspopt.kernels).

Checked against an independent formulation: the weighted projection onto equilibrium is the
solution of the KKT system [M Gs'; Gs 0] [dx; y] = [0; -(Gs x + w)] (numpy.linalg.solve), and
a polished plan balances the wrench, keeps every contact at or above its slip floor and every
normal force within [f_min, F_crush].
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspopt import plan_forces
from graspopt.problem import Layout
from graspopt.solvers.base import polish, project_equilibrium, slip_slack
from graspopt.testing import random_grasp, random_wrench


@pytest.mark.parametrize("seed", range(5))
def test_projection_is_the_weighted_least_change_onto_equilibrium(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 20))
    Gs = rng.normal(size=(6, n))
    w = rng.normal(size=6)
    x = rng.normal(size=n)
    weight = rng.uniform(0.1, 10.0, size=n)
    K = np.zeros((n + 6, n + 6))
    K[:n, :n] = np.diag(weight)
    K[:n, n:] = Gs.T
    K[n:, :n] = Gs
    dx = np.linalg.solve(K, np.concatenate([np.zeros(n), -(Gs @ x + w)]))[:n]
    got = x.copy()
    project_equilibrium(got, Gs, w, weight)
    assert np.allclose(got, x + dx, rtol=1e-10, atol=1e-12)
    assert np.abs(Gs @ got + w).max() <= 1e-12 * (1 + np.abs(w).max() + np.abs(got).max())


def test_projection_leaves_x_alone_for_a_rank_deficient_grip() -> None:
    rng = np.random.default_rng(0)
    Gs = rng.normal(size=(6, 9))
    Gs[5] = Gs[4]  # rank 5
    x = rng.normal(size=9)
    got = x.copy()
    project_equilibrium(got, Gs, rng.normal(size=6))
    assert np.array_equal(got, x)


def _optimal(seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(50):
        grasp = random_grasp(rng, int(rng.integers(3, 6)))
        w = random_wrench(rng)
        try:
            plan = plan_forces(grasp, w)
        except Exception:  # noqa: BLE001 - an infeasible draw: try the next one
            continue
        return grasp, w, plan
    raise AssertionError("no feasible random grasp")


@pytest.mark.parametrize("seed", range(4))
def test_polish_restores_equilibrium_floors_and_force_limits(seed: int) -> None:
    grasp, w, plan = _optimal(seed)
    layout = Layout.from_grasp(grasp)
    x0 = plan.contact_vector / layout.scale
    fn = layout.fn_index
    # a crush limit just below contact 0's planned force: the polished plan must respect it
    crush = layout.f_crush.copy()
    crush[0] = x0[fn[0]] - 1e-7
    tight = dataclasses.replace(layout, f_crush=crush)
    rng = np.random.default_rng(seed)
    x = x0 + 1e-7 * rng.normal(size=x0.shape)  # a solver's tolerance-sized error
    Gs = grasp.G * layout.scale
    slack = slip_slack(layout, x0)
    polish(x, Gs, w, tight, slack)
    scale = 1.0 + max(np.abs(w).max(), np.abs(x).max())
    assert np.abs(Gs @ x + w).max() <= 1e-12 * scale
    assert np.all(x[fn] <= crush + 1e-12) and np.all(x[fn] >= layout.f_min - 1e-12)
    floor = layout.floor * layout.slack_over_distance()
    assert np.all(slip_slack(layout, x) >= floor * (1 - 1e-9))
    assert np.abs(x - x0).max() <= 1e-5  # a small correction, not a new plan


def test_projection_still_balances_when_the_weights_make_it_singular() -> None:
    """Weights 1e40 apart (a metric that pins all but five variables) make the weighted 6 x 6
    system numerically singular; the projection then balances the wrench in the plain metric
    instead of leaving the solver's residual (the soak found plans 4e-9 N out of equilibrium)."""
    rng = np.random.default_rng(3)
    Gs = rng.normal(size=(6, 12))
    w = rng.normal(size=6)
    x = rng.normal(size=12)
    weight = np.full(12, 1e40)
    weight[:5] = 1.0
    got = x.copy()
    project_equilibrium(got, Gs, w, weight)
    assert np.abs(Gs @ got + w).max() <= 1e-12 * (1 + np.abs(w).max() + np.abs(got).max())


def test_hold_torque_limits_puts_a_joint_over_its_limit_back_in_equilibrium() -> None:
    """solvers.base.hold_torque_limits on the Salisbury hand's plan with a joint at its (tightened) limit,
    moved 1e-7 N*m over it along the grasp's internal forces (equilibrium kept): afterwards every joint is
    inside its limit, the wrench is balanced to 1e-12 and the plan moved by less than 1e-5 N; a plan
    inside every limit is left exactly as it was."""
    from helpers import tightened_torque_limits

    from graspopt import ForcePlanner
    from graspopt.robot import Hand, Sphere
    from graspopt.solvers.base import hold_torque_limits

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    w = np.array([0.0, 0.0, -0.981, 0.0, 0.0, 0.0])
    _free, j, limits = tightened_torque_limits(hand, q, grasp, w)
    planner = ForcePlanner(grasp, backend="native", hand=hand.with_torque_limits(limits), q=q)
    plan = planner.solve(w, q=q)
    assert plan.status == "optimal", plan.info
    layout = planner.layout
    Gs = grasp.G * layout.scale
    Ts = hand.torque_map(q, grasp) * layout.scale
    x = plan.contact_vector / layout.scale
    assert abs(abs(Ts[j] @ x) - limits[j]) <= 1e-6 * limits[j]  # the tightened joint binds
    inside = x.copy()
    hold_torque_limits(inside, Gs, w, Ts, limits, layout, slip_slack(layout, x))
    assert np.array_equal(inside, x)  # the planner's plan is inside every limit (its verdict held)
    # over the limit along an internal force (the null space of Gs): equilibrium kept, joint j over
    null = np.linalg.svd(Gs)[2][6:].T
    d = null @ (null.T @ Ts[j])
    over = x + np.sign(Ts[j] @ x) * 1e-7 / (Ts[j] @ d) * d
    assert abs(Ts[j] @ over) > limits[j] + 5e-8
    assert np.abs(Gs @ over + w).max() <= 1e-12
    held = over.copy()
    hold_torque_limits(held, Gs, w, Ts, limits, layout, slip_slack(layout, over))
    assert np.all(np.abs(Ts @ held) <= limits + 1e-9), (Ts @ held, limits)
    assert np.abs(Gs @ held + w).max() <= 1e-12
    assert np.abs(held - over).max() <= 1e-5
