"""The closed loop's fast path (graspopt.physics.simulate and PlannerController.tick) against the
plain Python it replaced, kept here as the reference.

- ``reference_contacts``: MuJoCo's contact list walked contact by contact, ``mj_contactForce`` each;
- ``reference_simulate``: the loop with that per step, the slip through two ``mj_jac`` per contact,
  each tick's figures computed as it is recorded, the sensing error one fingertip at a time through
  its SE3 placement;
- ``ReferencePlannerController``: graspopt's controller with the wrench estimate from the
  fingertip placements (SE3), numpy.cross, the Kabsch rotation with an LU determinant and a diagonal
  matrix, each finger's kinematics from the scene's hand (a forward pass of its own).

The simulation is deterministic and the fast path does the same floating-point operations wherever
its numbers feed back into the simulation, so the drift, the torques, the contact forces and every
flag are equal to the bit; the slip (MuJoCo's Jacobian products summed in another order than
numpy's matrix product) and the sensing error (a batched rotation of the estimate) are compared
to a few ulps of their magnitudes.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mujoco  # noqa: E402

from graspopt import sensing  # noqa: E402
from graspopt.physics import (  # noqa: E402
    ObjectWrench,
    PlannerController,
    band_limited_wrench,
    load_physics_scene,
    make_controller,
    simulate,
    vertical_sinusoid,
)
from graspopt.physics._contacts import ContactReader  # noqa: E402
from graspopt.physics.assets import mujoco_warnings  # noqa: E402
from graspopt.physics.scene import MujocoContact  # noqa: E402
from graspopt.scene import demo_scene_path  # noqa: E402

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long

#: recorded series equal to the bit (the same operations as the reference)
EXACT = ("t", "drift", "rotation", "normal_force", "tangential_force", "torsion", "torques", "torque_use",
         "in_contact", "ok")
#: recorded series computed in another order, and the absolute tolerance of each: the slip, a sum of
#: positive terms, to 1e-12 of itself; the sensing errors, differences of points (|p| ~ 0.1 m), forces
#: (<= 20 N) and torsions (<= 1e-3 N*m) whose rounding in another order is ~1e-17 m, 4e-15 N, 2e-19 N*m:
#: about 100 times that
CLOSE = {"slip": 1e-18, "estimate_point_error": 1e-15, "estimate_force_error": 1e-13,
         "estimate_torsion_error": 1e-17}


# ----------------------------------------------------------------------------------- the reference
def reference_contacts(scene) -> MujocoContact:
    """MuJoCo's fingertip-object contacts, one contact at a time through mj_contactForce."""
    k, d = scene.n_fingers, scene.data
    force, torsion, weighted, fn = np.zeros((k, 3)), np.zeros(k), np.zeros((k, 3)), np.zeros(k)
    normal, depth, hits, local = np.zeros((k, 3)), np.zeros(k), np.zeros(k, dtype=bool), np.zeros(6)
    tips = {int(g): i for i, g in enumerate(scene.tip_geoms)}
    for j in range(d.ncon):
        c = d.contact[j]
        if c.efc_address < 0:
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        if g2 == scene.object_geom and g1 in tips:
            i, sign = tips[g1], 1.0
        elif g1 == scene.object_geom and g2 in tips:
            i, sign = tips[g2], -1.0
        else:
            continue
        mujoco.mj_contactForce(scene.model, d, j, local)
        frame = c.frame.reshape(3, 3)
        force[i] += sign * (frame.T @ local[:3])
        torsion[i] += local[3]
        weighted[i] += local[0] * c.pos
        fn[i] += local[0]
        normal[i] += local[0] * (sign * frame[0])
        depth[i] = max(depth[i], -float(c.dist))
        hits[i] = True
    point, nrm = np.full((k, 3), np.nan), np.full((k, 3), np.nan)
    ok = hits & (fn > 0.0)
    point[ok] = weighted[ok] / fn[ok, None]
    nrm[ok] = normal[ok] / np.linalg.norm(normal[ok], axis=1)[:, None]
    return MujocoContact(in_contact=ok, point=point, normal=nrm, force=force, torsion=torsion,
                         normal_force=np.where(ok, np.einsum("ki,ki->k", force, np.nan_to_num(nrm)), 0.0),
                         penetration=depth)


def reference_sensing_errors(scene, q, forces, moments, truth):
    k = scene.n_fingers
    pe, fe, te = (np.full(k, np.nan) for _ in range(3))
    placements = scene.hand.fingertip_placements(q)
    for i in range(k):
        if not truth.in_contact[i]:
            continue
        tip = sensing.SphereTip(radius=float(scene.hand.fingertip_radii[i]))
        est = sensing.estimate_contacts(tip, forces[i:i + 1], moments[i:i + 1], threshold=0.05)
        if not (est.valid[0] and est.in_contact[0]):
            continue
        R, p = placements[i].rotation, placements[i].translation
        force = R @ (est.normal_force[0] * est.normal[0] + est.tangential_force[0])
        pe[i] = float(np.linalg.norm(p + R @ est.point[0] - truth.point[i]))
        fe[i] = float(np.linalg.norm(force - truth.force[i]))
        te[i] = float(est.torsion[0] * ((R @ est.normal[0]) @ truth.normal[i]) - truth.torsion[i])
    return pe, fe, te


def reference_simulate(scene, controller, *, duration, disturbance, control_rate=500.0, delay=1, settle=0.1,
                       drop_distance=0.02, sensing_error_every=5):
    """graspopt.physics.simulate's loop as plain Python (gravity compensation on); the recorded series."""
    dt = scene.timestep
    sub = int(round(1.0 / (control_rate * dt)))
    period = sub * dt
    n_ticks, n_settle = int(round(duration / period)), int(round(settle / period))
    m, d, hand, k = scene.model, scene.data, scene.hand, scene.n_fingers
    limits = np.asarray(hand.torque_limits, dtype=float)
    history = None
    if isinstance(disturbance, ObjectWrench):  # sampled at once, as simulate does
        history = disturbance.sample(np.arange(n_ticks * sub) * dt)
    rec: dict[str, list] = {name: [] for name in (*EXACT, *CLOSE)}
    with mujoco_warnings() as caught:
        scene.reset()
        scene.set_torques(hand.gravity_torques(scene.q0))
        mujoco.mj_forward(m, d)
        controller.start(scene)
        a, dof = scene.object_qpos, scene.object_dof
        obj_qpos0 = d.qpos[a:a + 7].copy()
        slip, queue = np.zeros(k), deque()
        jp_o, jp_f = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        p_ref, R_ref = scene.object_pose()
        for tick in range(-n_settle, n_ticks):
            acquiring, t = tick < 0, tick * period
            q, v = scene.hand_state()
            F, M = scene.sensor_readings()
            tau_c, tick_ok = controller.tick(q, v, F, M, acquiring)
            tau = np.asarray(tau_c, dtype=float) + hand.gravity_torques(q)
            queue.append(tau)
            if len(queue) > delay:
                scene.set_torques(queue.popleft())
            for s in range(sub):
                if acquiring:
                    d.qpos[a:a + 7] = obj_qpos0
                    d.qvel[dof:dof + 6] = 0.0
                    scene.set_object_wrench(np.zeros(6))
                else:
                    scene.set_object_wrench(history[tick * sub + s] if history is not None else disturbance(t + s * dt))
                mujoco.mj_step(m, d)
                if acquiring:
                    continue
                truth = reference_contacts(scene)
                for i in np.flatnonzero(truth.in_contact):
                    p = truth.point[i]
                    mujoco.mj_jac(m, d, jp_o, None, p, scene.object_body)
                    mujoco.mj_jac(m, d, jp_f, None, p, int(scene.tip_bodies[i]))
                    rel = (jp_o - jp_f) @ d.qvel
                    n = truth.normal[i]
                    slip[i] += float(np.linalg.norm(rel - (rel @ n) * n)) * dt
            if acquiring:
                if tick == -1:
                    p_ref, R_ref = scene.object_pose()
                continue
            p_obj, R_obj = scene.object_pose()
            truth = reference_contacts(scene)
            nrm = np.nan_to_num(truth.normal)
            drift = float(np.linalg.norm(p_obj - p_ref))
            pe, fe, te = (np.full(k, np.nan) for _ in range(3))
            if sensing_error_every and tick % sensing_error_every == 0:
                q_now, _ = scene.hand_state()
                F_now, M_now = scene.sensor_readings()
                pe, fe, te = reference_sensing_errors(scene, q_now, F_now, M_now, truth)
            with np.errstate(divide="ignore", invalid="ignore"):
                use = float(np.max(np.where(np.isfinite(limits), np.abs(tau) / limits, 0.0)))
            for name, value in (
                    ("t", t + period), ("drift", drift),
                    ("rotation", float(np.arccos(np.clip(0.5 * (np.trace(R_ref.T @ R_obj) - 1.0), -1.0, 1.0)))),
                    ("normal_force", truth.normal_force), ("torsion", truth.torsion), ("torques", tau),
                    ("tangential_force", np.linalg.norm(truth.force - truth.normal_force[:, None] * nrm, axis=1)),
                    ("torque_use", use), ("in_contact", truth.in_contact), ("ok", tick_ok), ("slip", slip.copy()),
                    ("estimate_point_error", pe), ("estimate_force_error", fe), ("estimate_torsion_error", te)):
                rec[name].append(value)
            if drift > drop_distance or truth.in_contact.sum() < 2:
                break
    assert not caught
    return {name: np.array(values) for name, values in rec.items()}


def _old_kabsch(p0, p):
    H = p0.T @ p
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T)))])
    R = Vt.T @ D @ U.T
    angle = float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(axis))
    return axis * (angle / s) if s > 1e-12 else 0.5 * axis


class ReferencePlannerController(PlannerController):
    """PlannerController with its former tick: the scene's hand for the kinematics and GraspController
    (the planner's hand, with the planning limits, runs its own forward pass), SE3 placements, numpy.cross."""

    def start(self, scene):
        from graspopt.control import GraspController

        super().start(scene)
        self._hand = scene.hand
        self._ctrl = GraspController(scene.hand, self.planner, threshold=self.threshold)

    def _observed(self, q, forces, moments):
        w = np.zeros(6)
        for i, pl in enumerate(self._hand.fingertip_placements(q)):
            f = pl.rotation @ forces[i]
            w[:3] += f
            w[3:] += pl.rotation @ moments[i] + np.cross(pl.translation - self._origin, f)
        return w

    def _impedance(self, q, v):
        K, D, Kr, Dr = self.impedance
        tips = self._hand.fingertip_positions(q)
        J = self._hand.fingertip_jacobians(q)
        vel = J[:, :3] @ v
        c0, c = self._tips0.mean(axis=0), tips.mean(axis=0)
        x, xd = c - c0, vel.mean(axis=0)
        theta = _old_kabsch(self._tips0 - c0, tips - c)
        r = tips - c
        A = np.vstack([-np.array([[0, -ri[2], ri[1]], [ri[2], 0, -ri[0]], [-ri[1], ri[0], 0]]) for ri in r])
        omega = np.linalg.lstsq(A, (vel - xd).reshape(-1), rcond=None)[0]
        return np.concatenate([-(K * x + D * xd), -(Kr * theta + Dr * omega)])


def reference_controller(name):
    """The controller ``name`` with its former tick (the joint-impedance ones have not changed)."""
    ctrl = make_controller(name)
    if isinstance(ctrl, PlannerController):
        ref = ReferencePlannerController(ctrl.name)
        ref.__dict__.update({key: value for key, value in vars(ctrl).items() if not key.startswith("_")})
        return ref
    return ctrl


# ----------------------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def scenes():
    return {name: load_physics_scene(demo_scene_path(name)) for name in ("salisbury", "allegro")}


def _assert_same_run(res, ref):
    assert len(res.t) == len(ref["t"]) >= 1
    for name in EXACT:
        np.testing.assert_array_equal(getattr(res, name), ref[name], err_msg=name)
    for name, atol in CLOSE.items():
        np.testing.assert_allclose(getattr(res, name), ref[name], rtol=1e-12, atol=atol, err_msg=name)


@pytest.mark.parametrize("scene_name", ["salisbury", "allegro"])
@pytest.mark.parametrize("controller", ["graspopt", "open_loop", "least_squares", "squeeze"])
def test_simulate_records_what_the_reference_loop_records(scenes, scene_name, controller):
    """0.2 s after 0.1 s of acquisition, each scene's nominal disturbance, the sensing error every 2 ticks."""
    scene = scenes[scene_name]
    dist = vertical_sinusoid() if scene_name == "salisbury" else band_limited_wrench(duration=0.3)
    res = simulate(scene, make_controller(controller), duration=0.2, disturbance=dist, sensing_error_every=2)
    ref = reference_simulate(scene, reference_controller(controller), duration=0.2, disturbance=dist,
                             sensing_error_every=2)
    _assert_same_run(res, ref)
    assert np.isfinite(res.estimate_point_error).any()


def test_simulate_at_other_rates_with_a_callable_disturbance(scenes):
    """250 Hz, two ticks of delay, a disturbance given as a function of time (one call per step)."""
    scene = scenes["salisbury"]

    def push(t):
        return np.array([1.5 * np.sin(9.0 * t), 0.0, -2.0 * t, 0.0, 0.01 * np.cos(5.0 * t), 0.0])

    res = simulate(scene, make_controller("graspopt"), duration=0.2, control_rate=250.0, delay=2,
                   disturbance=push, sensing_error_every=3)
    ref = reference_simulate(scene, reference_controller("graspopt"), duration=0.2, control_rate=250.0, delay=2,
                             disturbance=push, sensing_error_every=3)
    _assert_same_run(res, ref)


def _assert_same_contacts(got, want):
    np.testing.assert_array_equal(got.in_contact, want.in_contact)
    for name in ("point", "normal", "force", "torsion", "normal_force", "penetration"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_contacts_are_the_per_contact_loops(scenes, cone):
    """scene.contacts (efc_force, or mj_contactForce's decoding of a pyramidal cone, combined in one
    compiled call) against the per-contact loop, to the bit, over a pressed grasp and a fingertip pulled
    off the object."""
    scene = scenes["allegro"]
    m, d = scene.model, scene.data
    saved = m.opt.cone
    m.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    try:
        ctrl = make_controller("open_loop")
        scene.reset()
        ctrl.start(scene)
        seen_out = False
        for step in range(300):
            q, v = scene.hand_state()
            F, M = scene.sensor_readings()
            tau, _ = ctrl.tick(q, v, F, M, False)
            scene.set_torques(tau + scene.hand.gravity_torques(q))
            if step > 200:  # one fingertip pulled off the object
                scene.set_torques(np.where(np.arange(scene.hand.nv) < 4, -scene.hand.torque_limits, tau))
            mujoco.mj_step(m, d)
            got, want = scene.contacts(), reference_contacts(scene)
            _assert_same_contacts(got, want)
            seen_out |= bool((~want.in_contact).any() and want.in_contact.any())
        assert seen_out and d.ncon > 0
    finally:
        m.opt.cone = saved
        scene.reset()


def test_slip_kernel_is_mj_jac(scenes):
    """ContactReader.add_slip against mj_jac's Jacobians, from states of a run (mj_step's cdof, the new qvel)."""
    scene = scenes["salisbury"]
    m, d = scene.model, scene.data
    reader = ContactReader(scene)
    scene.reset()
    ctrl = make_controller("squeeze")
    ctrl.start(scene)
    jp_o, jp_f = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    n_checked = 0
    for step in range(200):
        q, v = scene.hand_state()
        F, M = scene.sensor_readings()
        tau, _ = ctrl.tick(q, v, F, M, False)
        scene.set_torques(tau + scene.hand.gravity_torques(q))
        scene.set_object_wrench([0.0, 0.0, 3.0 * np.sin(40.0 * step * m.opt.timestep), 0.0, 0.02, 0.0])
        mujoco.mj_step(m, d)
        reader.read()
        got = np.zeros(scene.n_fingers)
        reader.add_slip(got, 1.0)
        want = np.zeros(scene.n_fingers)
        for i in np.flatnonzero(reader.in_contact):
            p, n = reader.point[i], reader.normal[i]
            mujoco.mj_jac(m, d, jp_o, None, p, scene.object_body)
            mujoco.mj_jac(m, d, jp_f, None, p, int(scene.tip_bodies[i]))
            rel = (jp_o - jp_f) @ d.qvel
            want[i] = np.linalg.norm(rel - (rel @ n) * n)
            n_checked += 1
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15 * max(1e-3, float(np.abs(d.qvel).max())))
    assert n_checked >= 3 * 150
