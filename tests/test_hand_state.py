"""HandState: one forward-kinematics pass per configuration, then queries that equal Pinocchio's own.

The reference values come from other Pinocchio entry points than the state's
(framesForwardKinematics and computeFrameJacobian on a fresh Data, where the state runs
computeJointJacobians and reads getFrameJacobian), and from finite differences.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from graspopt import Grasp, Hand, Sphere
from graspopt.contact import Contact
from graspopt.plotting import hand_skeleton
from graspopt.robot import HandState

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def salisbury() -> Hand:
    return Hand.salisbury()


@pytest.fixture(scope="module")
def allegro() -> Hand:
    return Hand.allegro()


def random_q(hand: Hand, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(hand.lower), hand.lower, -np.pi)
    hi = np.where(np.isfinite(hand.upper), hand.upper, np.pi)
    return rng.uniform(lo, hi)


def fresh(hand: Hand, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fingertip positions, rotations and LWA Jacobians from a new Data (no shared state)."""
    data = hand.model.createData()
    pin.framesForwardKinematics(hand.model, data, q)
    pos = np.array([data.oMf[f].translation for f in hand.fingertip_frame_ids])
    rot = np.array([data.oMf[f].rotation for f in hand.fingertip_frame_ids])
    jac = np.array([pin.computeFrameJacobian(hand.model, hand.model.createData(), q, f, LWA)
                    for f in hand.fingertip_frame_ids])
    return pos, rot, jac


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_state_queries_equal_fresh_pinocchio_calls(which: str, request) -> None:
    hand = request.getfixturevalue(which)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = random_q(hand, rng)
        state = hand.state(q)
        pos, rot, jac = fresh(hand, q)
        np.testing.assert_allclose(state.fingertip_positions, pos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(state.fingertip_rotations, rot, rtol=0, atol=1e-12)
        np.testing.assert_allclose(state.fingertip_jacobians, jac, rtol=0, atol=1e-12)
        for placement, p, r in zip(state.fingertip_placements(), pos, rot, strict=True):
            np.testing.assert_allclose(placement.translation, p, atol=1e-12)
            np.testing.assert_allclose(placement.rotation, r, atol=1e-12)
        # a point off the frame origin: the shifted Jacobian, by central differences of the point's motion
        offsets = rng.normal(scale=0.01, size=(hand.n_fingers, 3))
        points = pos + offsets
        local = np.einsum("kji,kj->ki", rot, offsets)  # the points in their fingertip frames
        J = state.contact_jacobians(points)
        h = 1e-6
        for j in range(hand.nv):
            dq = np.zeros(hand.nv)
            dq[j] = h
            moved = []
            for sign in (1.0, -1.0):
                p, r, _ = fresh(hand, pin.integrate(hand.model, q, sign * dq))
                moved.append(p + np.einsum("kij,kj->ki", r, local))
            np.testing.assert_allclose(J[:, :3, j], (moved[0] - moved[1]) / (2 * h), atol=1e-7)


def test_torque_map_is_the_sum_of_transposed_jacobians(salisbury: Hand) -> None:
    """T(q) c = sum_i J_i^T [f_i; m_i n_i], with J_i shifted to the contact point by hand."""
    hand = salisbury
    rng = np.random.default_rng(3)
    q = random_q(hand, rng)
    pos, _, jac = fresh(hand, q)
    contacts = [Contact(position=p + rng.normal(scale=0.005, size=3), normal=rng.normal(size=3), mu=0.5,
                        torsion=0.004, f_nom=1.0, f_crush=10.0, model="soft" if i % 2 else "point")
                for i, p in enumerate(pos)]
    grasp = Grasp(contacts, pos.mean(axis=0))
    c = rng.normal(size=grasp.n_vars)
    tau = np.zeros(hand.nv)
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        r = contact.position - pos[i]
        lin = jac[i, :3] - np.cross(r, jac[i, 3:].T).T  # v_p = v_o + w x r = v_o - r x w
        f = contact.frame @ c[j : j + 3]
        tau += lin.T @ f
        if contact.is_soft:
            tau += jac[i, 3:].T @ (c[j + 3] * contact.normal)
    np.testing.assert_allclose(hand.state(q).torque_map(grasp) @ c, tau, rtol=1e-12, atol=1e-12)


def test_state_is_kept_for_the_same_q_and_read_only(salisbury: Hand) -> None:
    q = salisbury.q_home + 0.05
    state = salisbury.state(q)
    assert salisbury.state(q.copy()) is state and salisbury.state(list(q)) is state
    assert salisbury.state(q + 1e-9) is not state
    with pytest.raises(ValueError):
        state.fingertip_positions[0, 0] = 1.0
    out = salisbury.fingertip_positions(q)  # the hand's methods hand out their own arrays
    out[0, 0] = 1.0
    assert salisbury.fingertip_positions(q)[0, 0] != 1.0


def test_state_stays_true_when_the_hand_moves_on(salisbury: Hand) -> None:
    """A state is a value: later states, gravity torques or a drawing on hand.data do not change it."""
    hand = salisbury
    q1, q2 = hand.q_home, hand.q_home + 0.3
    s1 = hand.state(q1)
    before = s1.fingertip_positions.copy()
    hand.state(q2)
    hand.gravity_torques(q2)
    hand_skeleton(hand, q2)  # forward kinematics on hand.data at q2
    np.testing.assert_array_equal(s1.fingertip_positions, before)
    np.testing.assert_allclose(hand.fingertip_positions(q1), fresh(hand, q1)[0], atol=1e-12)
    hand.state(q1)
    hand_skeleton(hand, q2)  # even when q1's state is the one the hand keeps
    np.testing.assert_allclose(hand.fingertip_positions(q1), fresh(hand, q1)[0], atol=1e-12)


def test_state_checks_its_arguments(salisbury: Hand) -> None:
    state = salisbury.state(salisbury.q_home)
    assert isinstance(state, HandState) and state.n_fingers == 3 and state.nv == 9
    with pytest.raises(ValueError, match="finger"):
        state.contact_jacobian(3, [0, 0, 0])
    with pytest.raises(ValueError, match="points_world"):
        state.contact_jacobians(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="grasp"):
        state.torque_map("not a grasp")
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = salisbury.grasp_configuration(ball)
    grasp = salisbury.grasp(q, ball, mu=0.5, torsion=0.004, f_nom=1.0, f_crush=10.0)
    np.testing.assert_array_equal(salisbury.state(q).torque_map(grasp), salisbury.torque_map(q, grasp))
