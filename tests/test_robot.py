"""Tests of graspopt.robot: kinematics, contact Jacobians, torques, shapes, grasp IK, the kinematic state.

Real Pinocchio models throughout: the bundled Salisbury-style hand, the Allegro
hand of example-robot-data, and a two-link planar finger written inline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize

from graspopt.contact import Contact
from graspopt.exceptions import GraspOptError
from graspopt.grasp import Grasp
from graspopt.robot import (
    Box,
    Cylinder,
    GraspConfigurationError,
    Hand,
    HandState,
    Sphere,
    salisbury_urdf_path,
)

REPO = Path(__file__).resolve().parents[1]
PARAMS = {"mu": 0.5, "torsion": 0.005, "f_nom": 1.0, "f_crush": 20.0}


@pytest.fixture(scope="module")
def salisbury() -> Hand:
    return Hand.salisbury()


@pytest.fixture(scope="module")
def allegro() -> Hand:
    return Hand.allegro()


@dataclass
class Plan:
    """The three attributes joint_torques reads of a plan."""

    grasp: Grasp
    forces_world: np.ndarray
    moments_world: np.ndarray


def random_q(hand: Hand, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(hand.lower, hand.upper)


def points_on_fingertips(hand: Hand, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One point on each fingertip sphere's surface, world frame."""
    u = rng.normal(size=(hand.n_fingers, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return hand.fingertip_positions(q) + hand.fingertip_radii[:, None] * u


def random_grasp(points: np.ndarray, rng: np.random.Generator) -> Grasp:
    normals = rng.normal(size=points.shape)
    return Grasp(
        [Contact(position=p, normal=n, **PARAMS) for p, n in zip(points, normals, strict=True)],
        origin=points.mean(axis=0),
    )


# --------------------------------------------------------------------------- robot files


def test_salisbury_urdf_is_bundled_and_linked_from_robots() -> None:
    path = salisbury_urdf_path()
    assert path.is_file()
    assert path.parent.name == "data"
    link = REPO / "robots" / "salisbury_hand.urdf"
    assert link.is_symlink()
    # one file: robots/ links to the package data (installed copies have the same bytes)
    assert link.resolve() == (REPO / "src" / "graspopt" / "data" / "salisbury_hand.urdf").resolve()
    assert link.read_bytes() == path.read_bytes()


def test_salisbury_structure(salisbury: Hand) -> None:
    hand = salisbury
    assert hand.nq == hand.nv == 9
    assert hand.fingertip_frames == ("finger1_tip", "finger2_tip", "thumb_tip")
    np.testing.assert_allclose(hand.fingertip_radii, 0.01)
    np.testing.assert_allclose(hand.torque_limits, np.tile([0.5, 0.7, 0.4], 3))
    assert np.all(hand.lower < hand.upper)
    assert hand.finger_dofs == ((0, 1, 2), (3, 4, 5), (6, 7, 8))
    # roll axis perpendicular to the two parallel flexion axes, in every finger
    data = hand.model.createData()
    pin.forwardKinematics(hand.model, data, pin.neutral(hand.model))
    axes = {1: [0, 0, 1], 2: [0, 1, 0], 3: [0, 1, 0]}  # joint-local axes in the URDF
    for finger in ("finger1", "finger2", "thumb"):
        w = [data.oMi[hand.model.getJointId(f"{finger}_joint{j}")].rotation @ axes[j] for j in (1, 2, 3)]
        assert abs(w[0] @ w[1]) < 1e-12
        np.testing.assert_allclose(np.cross(w[1], w[2]), 0.0, atol=1e-12)
    # the thumb opposes the two fingers: its flexion curls towards +x, theirs towards -x
    q = np.tile([0.0, 0.5, 0.5], 3)
    tips0 = hand.fingertip_positions(np.zeros(9))
    tips = hand.fingertip_positions(q)
    assert tips[0, 0] < tips0[0, 0] and tips[1, 0] < tips0[1, 0] and tips[2, 0] > tips0[2, 0]
    # the collision model loads (cylinder + sphere per distal link)
    geom = pin.buildGeomFromUrdf(hand.model, str(salisbury_urdf_path()), pin.COLLISION)
    assert len(geom.geometryObjects) == 1 + 3 * 4


def test_allegro_fingertips(allegro: Hand) -> None:
    assert allegro.nv == 16
    assert allegro.fingertip_frames[-1] == "link_15.0_tip"  # the thumb
    np.testing.assert_allclose(allegro.fingertip_radii, 0.012)
    assert all(len(d) == 4 for d in allegro.finger_dofs)


def test_from_urdf_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="frame 'nope'"):
        Hand.from_urdf(salisbury_urdf_path(), ["finger1_tip", "nope"])
    with pytest.raises(ValueError, match="no collision sphere"):
        Hand.from_urdf(salisbury_urdf_path(), ["finger1_link3"])
    with pytest.raises(ValueError, match="no such URDF"):
        Hand.from_urdf(tmp_path / "missing.urdf", ["x"])
    with pytest.raises(ValueError, match="fingertip_radii"):
        Hand.from_urdf(salisbury_urdf_path(), ["finger1_tip"], fingertip_radii=[-1.0])
    hand = Hand.from_urdf(salisbury_urdf_path(), ["thumb_tip"], fingertip_radii=0.02)
    assert hand.n_fingers == 1 and hand.fingertip_radii[0] == 0.02


# --------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_contact_jacobian_is_shifted_frame_jacobian(which: str, request) -> None:
    hand: Hand = request.getfixturevalue(which)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = random_q(hand, rng)
        points = points_on_fingertips(hand, q, rng)
        for i, fid in enumerate(hand.fingertip_frame_ids):
            J = hand.contact_jacobian(q, i, points[i])
            data = hand.model.createData()
            Jf = pin.computeFrameJacobian(hand.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            r = points[i] - data.oMf[fid].translation
            expected_lin = Jf[:3] + np.cross(Jf[3:].T, r).T  # v_p = v_o + w x r
            np.testing.assert_allclose(J[:3], expected_lin, atol=1e-12)
            np.testing.assert_allclose(J[3:], Jf[3:], atol=1e-12)
            # by name, too
            np.testing.assert_array_equal(hand.contact_jacobian(q, hand.fingertip_frames[i], points[i]), J)


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_contact_jacobian_against_finite_differences(which: str, request) -> None:
    hand: Hand = request.getfixturevalue(which)
    rng = np.random.default_rng(2)
    q = random_q(hand, rng)
    points = points_on_fingertips(hand, q, rng)
    placements = hand.fingertip_placements(q)
    local = [M.actInv(p) for M, p in zip(placements, points, strict=True)]
    J = hand.contact_jacobians(q, points)
    dq = rng.normal(size=hand.nv)
    eps = 1e-7
    qp = pin.integrate(hand.model, q, eps * dq)
    qm = pin.integrate(hand.model, q, -eps * dq)
    Mp, Mm = hand.fingertip_placements(qp), hand.fingertip_placements(qm)
    for i in range(hand.n_fingers):
        v = (Mp[i].act(local[i]) - Mm[i].act(local[i])) / (2 * eps)
        w = pin.log3(Mm[i].rotation.T @ Mp[i].rotation) / (2 * eps)
        np.testing.assert_allclose(J[i, :3] @ dq, v, atol=1e-7)
        np.testing.assert_allclose(J[i, 3:] @ dq, placements[i].rotation @ w, atol=1e-6)


# --------------------------------------------------------------------------- torques


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_joint_torques_virtual_work(which: str, request) -> None:
    """tau . dq = sum_i (f_i . dp_i + m_i . dtheta_i) for small joint motions."""
    hand: Hand = request.getfixturevalue(which)
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(5):
        q = random_q(hand, rng)
        points = points_on_fingertips(hand, q, rng)
        grasp = random_grasp(points, rng)
        plan = Plan(grasp, rng.normal(size=points.shape), rng.normal(size=points.shape) * 0.01)
        tau = hand.joint_torques(q, plan)
        placements = hand.fingertip_placements(q)
        local = [M.actInv(p) for M, p in zip(placements, points, strict=True)]
        for _ in range(3):
            dq = rng.normal(size=hand.nv)
            Mp = hand.fingertip_placements(pin.integrate(hand.model, q, eps * dq))
            Mm = hand.fingertip_placements(pin.integrate(hand.model, q, -eps * dq))
            work = 0.0
            for i in range(hand.n_fingers):
                dp = (Mp[i].act(local[i]) - Mm[i].act(local[i])) / (2 * eps)
                dth = placements[i].rotation @ pin.log3(Mm[i].rotation.T @ Mp[i].rotation)
                work += plan.forces_world[i] @ dp + plan.moments_world[i] @ dth / (2 * eps)
            assert tau @ dq == pytest.approx(work, rel=1e-6, abs=1e-9)


TWO_LINK = """<?xml version="1.0"?>
<robot name="planar2">
  <link name="base"/>
  <link name="l1"><inertial><mass value="0.1"/><origin xyz="0.05 0 0"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <link name="l2"><inertial><mass value="0.05"/><origin xyz="0.03 0 0"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="2.0" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1.0" velocity="1"/></joint>
  <joint name="jt" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.06 0 0"/></joint>
</robot>
"""


def test_two_link_planar_finger_closed_form() -> None:
    l1, l2, radius = 0.1, 0.06, 0.01
    model = pin.buildModelFromXML(TWO_LINK)
    hand = Hand(model, ["tip"], radius)
    np.testing.assert_allclose(hand.torque_limits, [2.0, 1.0])
    rng = np.random.default_rng(4)
    for _ in range(10):
        q1, q2 = rng.uniform(-3, 3, size=2)
        q = np.array([q1, q2])
        tip = np.array([l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l1 * np.sin(q1) + l2 * np.sin(q1 + q2), 0])
        np.testing.assert_allclose(hand.fingertip_positions(q)[0], tip, atol=1e-14)
        # contact on the tip sphere, in the plane, along the distal link
        point = tip + radius * np.array([np.cos(q1 + q2), np.sin(q1 + q2), 0.0])
        le = l2 + radius  # effective distal length to the contact point
        J = np.array(
            [
                [-l1 * np.sin(q1) - le * np.sin(q1 + q2), -le * np.sin(q1 + q2)],
                [l1 * np.cos(q1) + le * np.cos(q1 + q2), le * np.cos(q1 + q2)],
            ]
        )
        f = np.array([*rng.normal(size=2), 0.0])
        mz = rng.normal() * 0.01
        grasp = Grasp([Contact(position=point, normal=[0, 0, 1.0], **PARAMS)])
        plan = Plan(grasp, f[None], np.array([[0.0, 0.0, mz]]))
        np.testing.assert_allclose(hand.joint_torques(q, plan), J.T @ f[:2] + mz, rtol=1e-12, atol=1e-14)
    # gravity along -x: the holding torque is tau_g = dV/dq, V = 9.81 * sum_j m_j x_j
    g = hand.gravity_torques(np.zeros(2), gravity=[-9.81, 0, 0])
    np.testing.assert_allclose(g, 0.0, atol=1e-12)  # straight along x: no moment arm
    g = hand.gravity_torques(np.array([np.pi / 2, 0.0]), gravity=[-9.81, 0, 0])
    # links along +y; dx_j/dq1 = -y_j, dx_2/dq2 = -0.03
    m1c, m2c = 0.1 * 0.05, 0.05 * (0.1 + 0.03)
    np.testing.assert_allclose(g, [-9.81 * (m1c + m2c), -9.81 * 0.05 * 0.03], rtol=1e-12)
    np.testing.assert_allclose(model.gravity.linear, [0, 0, -9.81])  # restored


def test_gravity_torques_match_rnea(salisbury: Hand) -> None:
    q = random_q(salisbury, np.random.default_rng(5))
    z = np.zeros(salisbury.nv)
    data = salisbury.model.createData()
    expected = pin.rnea(salisbury.model, data, q, z, z)
    np.testing.assert_allclose(salisbury.gravity_torques(q), expected, atol=1e-14)
    np.testing.assert_allclose(salisbury.gravity_torques(q, gravity=[0, 0, 0]), 0.0, atol=1e-14)


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_torque_map_equals_joint_torques(which: str, request) -> None:
    hand: Hand = request.getfixturevalue(which)
    rng = np.random.default_rng(6)
    k = hand.n_fingers
    models = ["soft", "point"] * k
    for _ in range(5):
        q = random_q(hand, rng)
        points = points_on_fingertips(hand, q, rng)
        contacts = [
            Contact(
                position=p,
                normal=rng.normal(size=3),
                mu=0.4,
                f_nom=1.0,
                f_crush=10.0,
                torsion=0.005 if m == "soft" else None,
                model=m,
            )
            for p, m in zip(points, models[:k], strict=True)
        ]
        grasp = Grasp(contacts, origin=rng.normal(size=3) * 0.01)
        T = hand.torque_map(q, grasp)
        assert T.shape == (hand.nv, grasp.n_vars)
        c = rng.normal(size=grasp.n_vars)
        forces, moments = grasp.world_wrenches(c)
        tau = hand.joint_torques(q, Plan(grasp, forces, moments))
        np.testing.assert_allclose(T @ c, tau, atol=1e-12)
        # a finger's columns only touch that finger's joints
        for i, dofs in enumerate(hand.finger_dofs):
            cols = T[:, grasp.offsets[i] : grasp.offsets[i] + contacts[i].dim]
            others = np.setdiff1d(np.arange(hand.nv), dofs)
            np.testing.assert_array_equal(cols[others], 0.0)


def test_torque_map_checks_contact_count(salisbury: Hand) -> None:
    grasp = Grasp([Contact(position=[0, 0, 0.1], normal=[1, 0, 0], **PARAMS)])
    with pytest.raises(ValueError, match="1 contacts but the hand has 3 fingers"):
        salisbury.torque_map(salisbury.q_home, grasp)


def test_with_torque_limits(salisbury: Hand) -> None:
    new = salisbury.with_torque_limits(np.arange(1, 10) * 0.1)
    np.testing.assert_allclose(new.torque_limits, np.arange(1, 10) * 0.1)
    np.testing.assert_allclose(salisbury.torque_limits, np.tile([0.5, 0.7, 0.4], 3))
    assert new.model is salisbury.model and new.data is not salisbury.data
    assert new.fingertip_frames == salisbury.fingertip_frames
    np.testing.assert_array_equal(new.q_home, salisbury.q_home)
    np.testing.assert_allclose(salisbury.with_torque_limits(2.0).torque_limits, 2.0)
    with pytest.raises(ValueError, match="length nv=9"):
        salisbury.with_torque_limits(np.ones(8))
    with pytest.raises(ValueError, match=r"torque_limits\[3\]"):
        salisbury.with_torque_limits([1, 1, 1, -1, 1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match=r"torque_limits\[0\]"):
        salisbury.with_torque_limits([0, 1, 1, 1, 1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="finite"):
        salisbury.with_torque_limits([np.inf] * 9)
    with pytest.raises(ValueError, match="finite"):
        salisbury.with_torque_limits([np.nan] * 9)
    with pytest.raises(ValueError, match="torque_limits"):
        salisbury.with_torque_limits("big")
    with pytest.raises(ValueError):
        salisbury.torque_limits[0] = 3.0


def test_torque_limit_messages_show_plain_numbers(salisbury: Hand) -> None:
    # was "torque_limits[0]=np.float64(-1.0)": a numpy repr in a user-facing message
    with pytest.raises(ValueError) as info:
        salisbury.with_torque_limits(np.array([-1.0] + [1.0] * 8))
    assert str(info.value).startswith("torque_limits[0]=-1.0: ")
    assert "np." not in str(info.value) and "array(" not in str(info.value)


def test_q_validation(salisbury: Hand) -> None:
    with pytest.raises(ValueError, match="9 finite numbers"):
        salisbury.fingertip_positions(np.zeros(8))
    with pytest.raises(ValueError, match="9 finite numbers"):
        salisbury.fingertip_positions([np.nan] * 9)
    with pytest.raises(ValueError, match="finger=3"):
        salisbury.contact_jacobian(np.zeros(9), 3, [0, 0, 0])
    with pytest.raises(ValueError, match="finger='index'"):
        salisbury.contact_jacobian(np.zeros(9), "index", [0, 0, 0])


# --------------------------------------------------------------------------- shapes


def fd_gradient(shape, p: np.ndarray, h: float = 1e-7) -> np.ndarray:
    return np.array(
        [(shape.signed_distance(p + h * e) - shape.signed_distance(p - h * e)) / (2 * h) for e in np.eye(3)]
    )


def test_shapes_beyond_the_plannable_range_are_refused() -> None:
    # they were accepted, and the IK then failed with "q: must be 9 finite numbers" or a 300-digit distance
    with pytest.raises(ValueError, match=r"center=\[0.0, 0.0, 1e\+300\]: coordinates must be within"):
        Sphere([0.0, 0.0, 1e300], 0.1)
    rule = r"must be within \[0.0001, 10\] m \(the physical range, docs/ranges.md\)"
    with pytest.raises(ValueError, match=r"radius=1e\+300: " + rule):
        Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1e300, 0.1)
    with pytest.raises(ValueError, match=r"height=10000000000000.0: " + rule):
        Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1, 1e13)
    with pytest.raises(ValueError, match=r"size\[1\]=1e\+300: " + rule):
        Box([0.0, 0.0, 0.0], np.eye(3), [1.0, 1e300, 1.0])


def test_sphere_queries() -> None:
    s = Sphere([1.0, 0, 0], 0.5)
    np.testing.assert_allclose(s.closest_point([3, 0, 0]), [1.5, 0, 0])
    np.testing.assert_allclose(s.normal([1, 0, -2]), [0, 0, -1])
    assert s.signed_distance([1, 0.2, 0]) == pytest.approx(-0.3)
    assert s.signed_distance([1, 0, 0]) == pytest.approx(-0.5)  # centre: any normal
    with pytest.raises(ValueError, match="radius"):
        Sphere([0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="center"):
        Sphere([0, 0], 1.0)
    with pytest.raises(AttributeError):
        s.radius = 2.0  # type: ignore[misc]


def test_cylinder_queries() -> None:
    c = Cylinder([0, 0, 0], [0, 0, 2.0], radius=0.1, height=0.4)
    np.testing.assert_allclose(c.axis, [0, 0, 1])
    # side
    p, n, d = c.project([0.3, 0, 0.1])
    np.testing.assert_allclose(p, [0.1, 0, 0.1])
    np.testing.assert_allclose(n, [1, 0, 0])
    assert d == pytest.approx(0.2)
    # cap
    p, n, d = c.project([0.05, 0, 0.5])
    np.testing.assert_allclose(p, [0.05, 0, 0.2])
    np.testing.assert_allclose(n, [0, 0, 1])
    assert d == pytest.approx(0.3)
    # edge region
    p, n, d = c.project([0.2, 0, 0.3])
    np.testing.assert_allclose(p, [0.1, 0, 0.2])
    np.testing.assert_allclose(n, [np.sqrt(0.5), 0, np.sqrt(0.5)])
    assert d == pytest.approx(np.sqrt(0.02))
    # inside, nearer the side / nearer the bottom cap
    p, n, d = c.project([0.0, 0.08, 0.0])
    np.testing.assert_allclose(p, [0, 0.1, 0])
    np.testing.assert_allclose(n, [0, 1, 0])
    assert d == pytest.approx(-0.02)
    p, n, d = c.project([0.0, 0.0, -0.19])
    np.testing.assert_allclose(p, [0, 0, -0.2])
    np.testing.assert_allclose(n, [0, 0, -1])
    assert d == pytest.approx(-0.01)
    rng = np.random.default_rng(7)
    tilted = Cylinder([0.1, 0.2, 0.3], [1, 1, 0], 0.05, 0.2)
    for _ in range(20):
        x = tilted.center + rng.normal(size=3) * 0.15
        p, n, d = tilted.project(x)
        np.testing.assert_allclose(fd_gradient(tilted, x), n, atol=1e-5)
        assert abs(tilted.signed_distance(p)) < 1e-12
    for kwargs, field in (
        ({"radius": -1.0}, "radius"),
        ({"height": 0.0}, "height"),
        ({"axis": [0, 0, 0]}, "axis"),
    ):
        args = {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 1.0, "height": 1.0} | kwargs
        with pytest.raises(ValueError, match=field):
            Cylinder(**args)


def test_box_queries() -> None:
    rot = pin.rpy.rpyToMatrix(0.3, -0.2, 0.9)
    b = Box([0.1, 0, 0], rot, [0.2, 0.4, 0.6])
    # inside, nearest face +z by a clear margin (0.03 m away; +x 0.08, +y 0.1), so no tie for rounding to decide
    local = np.array([0.02, 0.1, 0.27])
    p, n, d = b.project(b.center + rot @ local)
    np.testing.assert_allclose(p, b.center + rot @ [0.02, 0.1, 0.3])
    np.testing.assert_allclose(n, rot[:, 2])
    assert d == pytest.approx(-0.03)
    corner = np.array([0.1, 0.2, 0.3])
    p, n, d = b.project(b.center + rot @ (corner + 0.01))
    np.testing.assert_allclose(p, b.center + rot @ corner)
    np.testing.assert_allclose(n, rot @ np.ones(3) / np.sqrt(3))
    assert d == pytest.approx(0.01 * np.sqrt(3))
    rng = np.random.default_rng(8)
    for _ in range(20):
        x = b.center + rng.normal(size=3) * 0.3
        p, n, _ = b.project(x)
        np.testing.assert_allclose(fd_gradient(b, x), n, atol=1e-5)
        assert abs(b.signed_distance(p)) < 1e-12
    with pytest.raises(ValueError, match="rotation"):
        Box([0, 0, 0], np.diag([1.0, 1.0, -1.0]), [1, 1, 1])
    with pytest.raises(ValueError, match="rotation"):
        Box([0, 0, 0], np.eye(3) * 2, [1, 1, 1])
    with pytest.raises(ValueError, match="size"):
        Box([0, 0, 0], np.eye(3), [1, 0, 1])


# --------------------------------------------------------------------------- grasps


def holds_weight(grasp: Grasp, mu: float, weight: float = 1.0, f_max: float = 5.0, edges: int = 8) -> bool:
    """LP: point contacts in linearised friction cones, 0.1 N <= f_n <= f_max, balance the weight.

    Independent of the planner: only the contact geometry of the grasp is tested.
    """
    cols = []
    for c in grasp.contacts:
        t1, t2, n = c.frame.T
        for a in np.linspace(0, 2 * np.pi, edges, endpoint=False):
            f = n + mu * np.cos(a) * t1 + mu * np.sin(a) * t2
            cols.append(np.hstack((f, np.cross(c.position - grasp.origin, f))))
    A = np.array(cols).T
    w_ext = np.array([0, 0, -weight, 0, 0, 0])
    k = len(grasp)
    S = np.zeros((k, A.shape[1]))  # S @ lambda = normal forces
    for i in range(k):
        S[i, i * edges : (i + 1) * edges] = 1.0
    A_ub = np.vstack((-S, S))
    b_ub = np.hstack((-0.1 * np.ones(k), f_max * np.ones(k)))
    res = scipy.optimize.linprog(
        np.ones(A.shape[1]), A_ub=A_ub, b_ub=b_ub, A_eq=A, b_eq=-w_ext, bounds=(0, None), method="highs"
    )
    return bool(res.status == 0)


OBJECTS = {
    "salisbury": [
        Sphere([0.0, 0.0, 0.10], 0.025),
        Cylinder([0.0, 0.0, 0.10], [0, 1, 0], 0.02, 0.08),
        Box([0.0, 0.0, 0.10], np.eye(3), [0.04, 0.07, 0.04]),
    ],
    "allegro": [
        Sphere([0.10, 0.01, 0.03], 0.035),
        Cylinder([0.10, 0.01, 0.03], [0, 0, 1], 0.03, 0.12),
    ],
}


@pytest.mark.parametrize(
    ("which", "index"),
    [("salisbury", 0), ("salisbury", 1), ("salisbury", 2), ("allegro", 0), ("allegro", 1)],
)
def test_grasp_configuration_puts_fingertips_on_object(which: str, index: int, request) -> None:
    hand: Hand = request.getfixturevalue(which)
    obj = OBJECTS[which][index]
    q, info = hand.grasp_configuration(obj, return_info=True)
    assert info["iterations"] < 50
    assert np.all(q >= hand.lower) and np.all(q <= hand.upper)
    gaps = hand.fingertip_gaps(q, obj)
    assert np.max(np.abs(gaps)) < 1e-4  # 0.1 mm
    np.testing.assert_allclose(gaps, info["residuals"], atol=1e-15)
    grasp = hand.grasp(q, obj, **PARAMS)
    assert len(grasp) == hand.n_fingers
    np.testing.assert_array_equal(grasp.origin, obj.center)
    tips = hand.fingertip_positions(q)
    for i, c in enumerate(grasp.contacts):
        assert abs(obj.signed_distance(c.position)) < 1e-12  # on the object surface
        # the fingertip centre lies one radius outside, against the inward normal
        np.testing.assert_allclose(c.position - hand.fingertip_radii[i] * c.normal, tips[i], atol=1e-4)
        np.testing.assert_allclose(c.normal, -obj.normal(tips[i]), atol=1e-12)
    assert grasp.rank() == 6
    assert holds_weight(grasp, mu=PARAMS["mu"])
    if which == "salisbury":  # contacts at or above the equator: friction holds the weight
        assert not holds_weight(grasp, mu=0.02)


def test_grasp_per_finger_parameters(salisbury: Hand) -> None:
    obj = OBJECTS["salisbury"][0]
    q = salisbury.grasp_configuration(obj)
    grasp = salisbury.grasp(
        q,
        obj,
        mu=[0.3, 0.4, 0.5],
        f_nom=1.0,
        f_crush=20.0,
        model=["soft", "point", "soft"],
        torsion=[0.005, None, 0.004],
        origin=[0, 0, 0],
    )
    assert [c.mu for c in grasp.contacts] == [0.3, 0.4, 0.5]
    assert [c.model for c in grasp.contacts] == ["soft", "point", "soft"]
    assert grasp.n_vars == 11
    np.testing.assert_array_equal(grasp.origin, 0.0)
    with pytest.raises(ValueError, match="needs 3 values"):
        salisbury.grasp(q, obj, mu=[0.3, 0.4], f_nom=1.0, f_crush=20.0, torsion=0.005)
    with pytest.raises(ValueError, match="position"):
        salisbury.grasp(q, obj, position=[0, 0, 0], **PARAMS)


def test_grasp_rejects_fingertips_off_the_object(salisbury: Hand) -> None:
    obj = Sphere([0.0, 0.0, 0.30], 0.02)
    with pytest.raises(ValueError, match="fingertip 0 .'finger1_tip'. is"):
        salisbury.grasp(salisbury.q_home, obj, **PARAMS)
    grasp = salisbury.grasp(salisbury.q_home, obj, tol=None, **PARAMS)
    assert len(grasp) == 3


def test_grasp_configuration_out_of_reach(salisbury: Hand) -> None:
    obj = Sphere([0.0, 0.0, 0.30], 0.02)
    with pytest.raises(GraspConfigurationError, match=r"finger \d \('\w+_tip'\) is \+\d+\.\d+ mm") as err:
        salisbury.grasp_configuration(obj, max_iter=100)
    assert isinstance(err.value, GraspOptError)
    # the start is the argument q0 or the hand's q_home (a scene's [hand] q_home), not "another q0" alone
    assert "grasp_configuration(obj, q0=...)" in str(err.value) and "[hand] q_home" in str(err.value)
    assert err.value.residual > 0.1
    assert err.value.frame == salisbury.fingertip_frames[err.value.finger]
    assert np.all(err.value.q <= salisbury.upper) and np.all(err.value.q >= salisbury.lower)


def test_grasp_configuration_from_random_starts(salisbury: Hand) -> None:
    """From perturbed pre-shapes the IK still converges, within the limits."""
    obj = OBJECTS["salisbury"][0]
    rng = np.random.default_rng(9)
    for _ in range(10):
        q0 = salisbury.clip(salisbury.q_home + rng.normal(size=9) * 0.2)
        q = salisbury.grasp_configuration(obj, q0)
        assert np.max(np.abs(salisbury.fingertip_gaps(q, obj))) < 1e-4


# --------------------------------------------------------------------------- the kinematic state
# HandState's references come from other Pinocchio entry points than its own (framesForwardKinematics
# and computeFrameJacobian on a fresh Data; the state runs computeJointJacobians, getFrameJacobian)
# and from finite differences.


def fresh(hand: Hand, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fingertip positions, rotations and LWA Jacobians from a new Data (no shared state)."""
    data = hand.model.createData()
    pin.framesForwardKinematics(hand.model, data, q)
    pos = np.array([data.oMf[f].translation for f in hand.fingertip_frame_ids])
    rot = np.array([data.oMf[f].rotation for f in hand.fingertip_frame_ids])
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    jac = np.array([pin.computeFrameJacobian(hand.model, hand.model.createData(), q, f, lwa)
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
    grasp = random_grasp(points_on_fingertips(hand, q, rng), rng)
    point = dict(PARAMS, model="point")  # one point contact: its columns have no torsion term
    grasp = Grasp([Contact(position=grasp.contacts[0].position, normal=grasp.contacts[0].normal, **point),
                   *grasp.contacts[1:]], grasp.origin)
    assert [c.is_soft for c in grasp.contacts] == [False, True, True]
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
    from graspopt.plotting import hand_skeleton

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
    grasp = salisbury.grasp(q, ball, **PARAMS)
    np.testing.assert_array_equal(salisbury.state(q).torque_map(grasp), salisbury.torque_map(q, grasp))
