"""The multi-finger loop: F/T readings -> contacts -> ForcePlanner -> joint torques."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import Hand, Sphere
from graspopt.control import GraspController
from graspopt.experiments import salisbury_grasp_loop
from graspopt.force_planner import ForcePlanner

PARAMS = dict(mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)


@pytest.fixture(scope="module")
def setup():
    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, **PARAMS)
    planner = ForcePlanner(grasp, hand=hand, q=q)
    return hand, q, grasp, planner


def readings_for(hand, q, grasp, plan):
    """What each fingertip sensor reads when the fingers apply ``plan`` (fingertip frame)."""
    F, M = [], []
    for i, placement in enumerate(hand.fingertip_placements(q)):
        R, p = placement.rotation, placement.translation
        f, m = plan.forces_world[i], plan.moments_world[i]
        F.append(-R.T @ f)
        M.append(-R.T @ (np.cross(grasp.contacts[i].position - p, f) + m))
    return np.array(F), np.array(M)


def test_tick_reproduces_the_plan_from_its_own_readings(setup):
    hand, q, grasp, planner = setup
    w = np.array([0.2, -0.1, -0.981, 0.002, 0.0, 0.001])
    plan = planner.solve(w, q=q)
    F, M = readings_for(hand, q, grasp, plan)
    controller = GraspController(hand, planner)
    cmd = controller.tick(q, F, M)
    assert cmd.ok and not cmd.held
    # the wrench is recovered from equilibrium of the sensed contact wrenches
    np.testing.assert_allclose(cmd.wrench, w, atol=1e-8)
    # same geometry (to ~1e-12), same wrench: the same plan and torques, up to the
    # second stage's flat-bottom tolerance (docs/theory.md: ~1e-4 relative)
    np.testing.assert_allclose(cmd.plan.forces_world, plan.forces_world, atol=2e-3)
    np.testing.assert_allclose(cmd.joint_torques, hand.joint_torques(q, plan), atol=2e-3)
    np.testing.assert_allclose(cmd.plan.objective, plan.objective, rtol=1e-5)


def test_flags_and_never_throws(setup):
    hand, q, grasp, planner = setup
    plan = planner.solve([0, 0, -0.981, 0, 0, 0], q=q)
    F, M = readings_for(hand, q, grasp, plan)
    controller = GraspController(hand, planner)
    good = controller.tick(q, F, M)
    # a finger loses contact: flagged, last torques held
    F2 = F.copy()
    F2[1] = 0.0
    M2 = M.copy()
    M2[1] = 0.0
    lost = controller.tick(q, F2, M2)
    assert lost.no_contact.tolist() == [False, True, False] and lost.held
    np.testing.assert_array_equal(lost.joint_torques, good.joint_torques)
    # slip: a reading far outside the friction cone
    F3, M3 = F.copy(), M.copy()
    n = hand.fingertip_placements(q)[0].rotation.T @ grasp.contacts[0].normal  # sensor frame
    t = np.cross(n, [1.0, 0.0, 0.0])
    F3[0] = -(0.5 * n + 1.5 * t / np.linalg.norm(t))  # friction ratio 3 > mu = 0.8
    M3[0] = np.cross(hand.fingertip_radii[0] * n, F3[0])
    slipping = controller.tick(q, F3, M3, wrench=[0, 0, -0.981, 0, 0, 0])
    assert slipping.slip[0] and not slipping.slip[1:].any()
    assert not slipping.held  # slip is flagged, the plan still goes out
    # garbage of every kind: flagged, never raised
    for args in [(q, np.full((3, 3), np.nan), M), (np.full(hand.nq, np.inf), F, M), (q, "abc", M),
                 (q, F[:2], M), (None, F, M), (q, F, M, [np.nan] * 6)]:
        cmd = controller.tick(*args)
        assert cmd.held and not cmd.ok
        np.testing.assert_array_equal(cmd.joint_torques, slipping.joint_torques)
    # an unresistible wrench: infeasible flagged, torques held
    heavy = controller.tick(q, F, M, wrench=[0, 0, -500.0, 0, 0, 0])
    assert heavy.infeasible and heavy.held


@pytest.mark.parametrize("kind", [complex, bool, str])
@pytest.mark.parametrize("field", ["q", "forces", "moments", "wrench"])
def test_entries_that_are_not_real_numbers_are_a_flagged_tick(setup, kind, field):
    """complex readings lost their imaginary part with a ComplexWarning, bool ones were read as 0/1 and
    string ones parsed: now a flagged tick naming the field (last torques held), with no warning."""
    import warnings

    hand, q, grasp, planner = setup
    w = np.array([0, 0, -0.981, 0, 0, 0])
    F, M = readings_for(hand, q, grasp, planner.solve(w, q=q))
    controller = GraspController(hand, planner)
    good = controller.tick(q, F, M, wrench=w)
    assert good.ok
    args = {"q": q, "forces": F, "moments": M, "wrench": w}
    args[field] = np.asarray(args[field]).astype(kind)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cmd = controller.tick(**args)
    assert cmd.held and not cmd.ok
    assert cmd.reason.startswith(f"{field} must be real numbers, not "), cmd.reason
    np.testing.assert_array_equal(cmd.joint_torques, good.joint_torques)


def test_constructor_validates(setup):
    hand, q, grasp, planner = setup
    with pytest.raises(ValueError, match="threshold"):
        GraspController(hand, planner, threshold=0.0)
    with pytest.raises(ValueError, match="tips"):
        GraspController(hand, planner, tips=[None])


def test_conservative_beta_slips_less_in_the_closed_loop():
    # beta = 0 plans on the slip boundary: under a delayed random load it slips;
    # a conservative beta keeps a margin that absorbs one tick of delay (cf. Fig. 9)
    risky = salisbury_grasp_loop(beta=0.0, duration=0.3, seed=1)
    safe = salisbury_grasp_loop(beta=0.02, duration=0.3, seed=1)
    assert risky.slip_events > 0 and risky.slip_fraction > 0.1
    assert safe.slip_fraction < 0.5 * risky.slip_fraction
    again = salisbury_grasp_loop(beta=0.02, duration=0.3, seed=1)
    np.testing.assert_array_equal(again.slip, safe.slip)
    np.testing.assert_allclose(again.margins, safe.margins)


#: Pinocchio's entry points that run a forward-kinematics pass (placements of every joint)
FK_PASSES = ("forwardKinematics", "framesForwardKinematics", "computeJointJacobians", "computeFrameJacobian",
             "computeJointJacobian", "computeAllTerms")


def test_a_tick_runs_forward_kinematics_once(setup, monkeypatch):
    """Sensing (fingertip placements) and planning (the torque map) share one kinematic pass."""
    import pinocchio as pin

    hand, q, grasp, planner = setup
    w = np.array([0.1, 0.0, -0.981, 0.0, 0.001, 0.0])
    F, M = readings_for(hand, q, grasp, planner.solve(w, q=q))
    controller = GraspController(hand, planner)
    calls = []
    for name in FK_PASSES:
        real = getattr(pin, name)
        monkeypatch.setattr(pin, name, lambda *a, _real=real, _name=name: calls.append(_name) or _real(*a))
    moved = q + 1e-4  # a configuration the hand has not seen yet
    command = controller.tick(moved, F, M)
    assert command.plan is not None and not command.held
    assert calls == ["computeJointJacobians"]
    controller.tick(moved, F, M)  # the same q again: nothing to compute
    assert calls == ["computeJointJacobians"]
    controller.tick(moved + 1e-4, F, M)  # the counter sees every pass: a new q is one more
    assert calls == ["computeJointJacobians"] * 2
    # and the kept state is the right one: the torque map equals a fresh hand's
    fresh = Hand.salisbury()
    assert np.allclose(hand.torque_map(moved, command.plan.grasp), fresh.torque_map(moved, command.plan.grasp))


_FIRST_TICK_SCRIPT = r"""
import sys
import numpy as np
from numba.core.registry import CPUDispatcher
from graspopt import Hand, Sphere
from graspopt.control import GraspController
from graspopt.force_planner import ForcePlanner


def loaded():
    return {f"{name}.{key}": len(value.overloads) for name, module in list(sys.modules.items())
            if name.startswith("graspopt") for key, value in vars(module).items() if isinstance(value, CPUDispatcher)}


hand = Hand.salisbury()
ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
q = hand.grasp_configuration(ball)
grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
planner = ForcePlanner(grasp, hand=hand, q=q)
controller = GraspController(hand, planner)
plan = planner.solve(np.array([0.0, 0.0, -0.981, 0.0, 0.0, 0.0]), q=q)
F, M = [], []
for i, placement in enumerate(hand.fingertip_placements(q)):
    R, p = placement.rotation, placement.translation
    F.append(-R.T @ plan.forces_world[i])
    M.append(-R.T @ (np.cross(grasp.contacts[i].position - p, plan.forces_world[i]) + plan.moments_world[i]))
before = loaded()
command = controller.tick(q + 1e-5, np.array(F) * 1.1, np.array(M))
after = loaded()
assert command.ok and command.plan.info.get("iterations", 0) > 0, command.reason
print(sorted(k for k in after if after[k] != before.get(k, 0)))
"""


def test_first_tick_after_one_solve_loads_no_compiled_code(tmp_path):
    """numba loads a compiled function from its cache on its first call (~5 ms each): the constructors
    load the tick's own (GraspController: sensing and world frame; ForcePlanner: the grip transform;
    the native backend: the warm start's test), so after one planner.solve the loop's first tick loads
    nothing.  A fresh process: in this one earlier tests have loaded everything already."""
    import subprocess
    import sys

    script = tmp_path / "first_tick.py"
    script.write_text(_FIRST_TICK_SCRIPT)
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1] == "[]", run.stdout
