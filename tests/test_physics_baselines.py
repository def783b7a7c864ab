"""The compared controllers' own plans (graspopt.physics.controllers): quick, no simulation.

Each baseline's commanded contact vector is checked against an independent formulation: the
equilibrium as the sum of the world forces and moments the fingers apply (not G), the torque
limits through the Jacobians (``Hand.joint_torques``), the squeeze's minimality through
scipy's null-space basis of G (not the least squares the controllers use).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from graspopt.baseline import analytic_law_plan  # noqa: E402
from graspopt.layout import torsion_scale  # noqa: E402
from graspopt.physics import (  # noqa: E402
    TUNED,
    TUNING_GRID,
    constant_squeeze,
    load_physics_scene,
    make_controller,
    static_wrench,
)
from graspopt.physics.controllers import planning_limits  # noqa: E402
from graspopt.scene import demo_scene_path  # noqa: E402


@pytest.fixture(scope="module", params=["salisbury", "allegro"])
def scene(request):
    return load_physics_scene(demo_scene_path(request.param))


def _net_wrench(grasp, c):
    """The wrench the fingers apply on the object, summed from their world forces and moments."""
    forces, moments = grasp.world_wrenches(c)
    arm = grasp.positions - grasp.origin
    return np.concatenate([forces.sum(axis=0), (np.cross(arm, forces) + moments).sum(axis=0)])


def _wrenches(scene, n=4, seed=0):
    """The static load and a few disturbed ones (the scenes' disturbance sizes), N and N*m."""
    rng = np.random.default_rng(seed)
    w0 = static_wrench(scene)
    return [w0] + [w0 + np.concatenate([rng.normal(scale=1.0, size=3), rng.normal(scale=0.01, size=3)])
                   for _ in range(n - 1)]


def test_balanced_squeeze_is_in_equilibrium_with_the_least_change(scene):
    """The squeeze's contact forces balance the weight (to 1e-9 N, N*m), and the change from the
    set normal-force level is the smallest one (orthogonal to every internal force, torsion-scaled)."""
    level = 4.0
    ctrl = constant_squeeze(level)
    ctrl.start(scene)
    c, grasp = ctrl.contact_vector_, scene.grasp
    np.testing.assert_allclose(_net_wrench(grasp, c), -static_wrench(scene), rtol=0, atol=1e-9)
    target = np.zeros(grasp.n_vars)
    target[np.asarray(grasp.offsets) + 2] = level
    E = grasp.internal_forces()  # scipy's orthonormal null-space basis of G
    s = torsion_scale(grasp)
    np.testing.assert_allclose(E.T @ ((c - target) / s**2), 0.0, atol=1e-9)
    # the squeeze is not a null change: the fingers press with about the level set
    assert abs(c[np.asarray(grasp.offsets) + 2].mean() - level) < 0.5 * level


def test_least_squares_distribution_balances_every_wrench(scene):
    """F/T feedback: G c = -w for each wrench (to 1e-9), the internal squeeze the same every tick."""
    ctrl = make_controller("least_squares")
    ctrl.start(scene)
    grasp = scene.grasp
    E, s = grasp.internal_forces(), torsion_scale(grasp)
    internal = []
    for w in _wrenches(scene):
        plan = ctrl.planner.solve(w, grasp.positions, grasp.normals, q=scene.q0)
        np.testing.assert_allclose(_net_wrench(grasp, plan.contact_vector), -w, rtol=0, atol=1e-9)
        internal.append(E.T @ (plan.contact_vector / s**2))
        np.testing.assert_allclose(plan.joint_torques, scene.hand.joint_torques(scene.q0, plan), atol=1e-12)
    np.testing.assert_allclose(np.array(internal) - internal[0], 0.0, atol=1e-9)
    assert np.linalg.norm(internal[0]) > 0.1  # a squeeze there is


def test_capped_law_stays_within_the_torque_limits(scene):
    """The paper's law per finger, capped: in equilibrium, every joint within the limits the loop
    leaves it (the hand's limits less the fingers' gravity torques), where the law alone is not."""
    ctrl = make_controller("analytic")
    ctrl.start(scene)
    grasp, hand, q0 = scene.grasp, scene.hand, scene.q0
    limits = planning_limits(scene)
    over = []
    for w in _wrenches(scene, n=6, seed=1):
        plan = ctrl.planner.solve(w, grasp.positions, grasp.normals, q=q0)
        tau = hand.joint_torques(q0, plan)  # through the Jacobians, not the planner's torque map
        assert np.all(np.abs(tau) <= limits + 1e-9)
        np.testing.assert_allclose(_net_wrench(grasp, plan.contact_vector), -w, rtol=0, atol=1e-9)
        law = analytic_law_plan(grasp, w, max_iter=1000)
        over.append(np.max(np.abs(hand.joint_torques(q0, law)) / limits))
        if over[-1] <= 1.0:  # within the limits the capped law is the law
            np.testing.assert_allclose(plan.contact_vector, law.contact_vector, rtol=0, atol=1e-9)
        else:
            assert plan.info["cap"] < 1.0
    if scene.n_fingers == 4:  # the Allegro's 0.7 N*m motors: the law alone asks for more than they give
        assert max(over) > 1.0


def test_beta0_keeps_every_finger_at_graspopts_f_min(scene):
    """beta = 0 plans with the loop's sensing threshold as f_min: no finger is planned out of contact."""
    ctrl = make_controller("beta0")
    ctrl.start(scene)
    grasp = scene.grasp
    assert all(c.beta == 0.0 and c.f_min == ctrl.threshold for c in ctrl.planner.grasp.contacts)
    for w in _wrenches(scene, n=6, seed=2):
        plan = ctrl.planner.solve(w, grasp.positions, grasp.normals, q=scene.q0)
        if plan.status in ("optimal", "optimal_inaccurate"):
            assert np.all(plan.normal_forces >= ctrl.threshold - 1e-9)


def test_open_loop_adds_a_joint_pd_within_the_limits(scene):
    """open_loop: the static plan's torques plus Kp (q0 - q) - Kd v, clipped so that with the
    loop's gravity compensation every joint stays within its limit."""
    ctrl = make_controller("open_loop")
    ctrl.start(scene)
    kp, kd = ctrl.gains
    assert (kp, kd) == (TUNED["open_loop"], TUNED["open_loop"] * 0.01)
    hand, q0 = scene.hand, scene.q0
    k = scene.n_fingers
    zero = np.zeros((k, 3))
    tau0, ok = ctrl.tick(q0, np.zeros(hand.nv), zero, zero, False)
    assert ok
    np.testing.assert_allclose(tau0, np.clip(ctrl.tau, *ctrl.limits_at(q0)), atol=1e-12)
    rng = np.random.default_rng(5)
    dq, v = rng.normal(scale=1e-3, size=hand.nq), rng.normal(scale=1e-2, size=hand.nv)
    tau, _ = ctrl.tick(q0 + dq, v, zero, zero, False)
    lo, hi = ctrl.limits_at(q0 + dq)
    np.testing.assert_allclose(tau, np.clip(ctrl.tau - kp * dq - kd * v, lo, hi), atol=1e-12)
    # far from q0 the PD saturates: the command plus gravity compensation stays within the motors' range
    tau, _ = ctrl.tick(q0 + 10.0 * np.sign(dq), v, zero, zero, False)
    total = tau + hand.gravity_torques(q0 + 10.0 * np.sign(dq))
    assert np.all(np.abs(total) <= np.asarray(hand.torque_limits) + 1e-12)


def test_every_baseline_has_a_grid_and_a_tuned_value():
    for name in ("analytic", "beta0", "squeeze", "least_squares", "open_loop"):
        _, grid = TUNING_GRID[name]
        assert len(grid) >= 3 and TUNED[name] in grid
    with pytest.raises(ValueError, match="controller='nope'"):
        make_controller("nope")
    with pytest.raises(ValueError, match=r"value=-1\.0.*squeeze"):
        make_controller("squeeze", value=-1.0)
