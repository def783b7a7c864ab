"""A MuJoCo model of a graspopt hand holding an object: :class:`PhysicsScene`.

:func:`build_scene` compiles the hand's URDF with MuJoCo (primitives for the
Salisbury hand, example-robot-data's STL meshes for the Allegro hand, ``package://``
URIs resolved to files), and adds

- a free object body (:class:`~graspopt.robot.Sphere`, :class:`~graspopt.robot.Cylinder`
  or :class:`~graspopt.robot.Box`) with its mass and the solid's inertia (closed forms);
- one explicit contact pair per fingertip sphere and the object, ``condim=4``
  (sliding and torsional friction), elliptic cones, friction ``[mu, mu, K']`` from
  the grasp's contact parameters: MuJoCo's elliptic limit
  (f_t / mu)^2 + (m / K')^2 <= f_n^2 contains the paper's linearised limit
  surface mu |m| + K' |f_t| <= K' mu f_n (eq. 9), so a plan that is slip-safe for
  graspopt is slip-safe in MuJoCo.  Only these pairs collide: the grasp is made
  by the fingertip spheres (the model :meth:`Hand.grasp_configuration` places);
  the other links neither touch the object nor each other;
- one torque motor per joint, its control range the hand's torque limits;
- a 6-axis force/torque sensor at each fingertip frame (a site at the frame
  origin, the centre of the fingertip sphere, with the frame's axes), read in
  graspopt's convention by :meth:`PhysicsScene.sensor_readings`.

Units: SI (m, kg, s, N, N*m).  World frame = the hand's base (palm) frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import cross
from graspopt._validate import RANGES, finite_vector, real_or_why, shown
from graspopt.exceptions import SceneError
from graspopt.grasp import Grasp
from graspopt.physics._contacts import ContactReader
from graspopt.physics.assets import (
    collecting_warnings,
    hand_urdf_path,
    import_mujoco,
    mujoco_available,
    mujoco_warnings,
    object_inertia,
    quaternion_of,
    resolve_package_uris,
    resolved_meshes,
    with_compiler_options,
)

__all__ = [
    "CONDIMS",
    "CONES",
    "DEFAULT_SOLIMP",
    "DEFAULT_SOLREF",
    "DEFAULT_TIMESTEP",
    "LENGTH_RANGE",
    "MASS_RANGE",
    "MAX_GRAVITY",
    "MODEL_ERROR_RANGES",
    "TIMESTEP_RANGE",
    "MujocoContact",
    "PhysicsScene",
    "build_scene",
    "check_gravity",
    "check_length",
    "check_mass",
    "check_object",
    "hand_urdf_path",
    "mujoco_available",
    "object_inertia",
    "resolve_package_uris",
]

FloatArray = NDArray[np.float64]

_XYZ = np.arange(3)  # a 3-vector's offsets in MuJoCo's sensordata

#: Physics step, s (2 kHz).
DEFAULT_TIMESTEP = 5e-4
#: Contact softness of the fingertip pairs: MuJoCo ``solref`` (time constant 1 ms, critically
#: damped: MuJoCo's floor of two physics steps at 2 kHz) and ``solimp``.  MuJoCo scales contact
#: stiffness with the effective mass, so light fingers get soft contacts: at 4 ms the Allegro
#: fingertips sank ~3 mm into the object under 1-3 N and rolled off it, even with the object
#: clamped; at 1 ms the penetration is a few tens of micrometres.
DEFAULT_SOLREF = (0.001, 1.0)
DEFAULT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: MuJoCo's ratio of frictional to normal constraint impedance: > 1 makes friction stiffer
#: than the normal direction, which limits the creep of MuJoCo's soft friction under a
#: steady tangential load (at rest on the Salisbury demo: 0.076 mm/s of slip at 10, 0.008 at 100).
DEFAULT_IMPRATIO = 100.0
#: Joint damping given to every hand joint, N*m*s/rad (a small physical damping that the
#: implicit integrator handles at 2 kHz; the Allegro URDF's values,
#: 3-10 N*m*s/rad with 5-12 N*m of Coulomb friction, would lock joints driven by 0.7 N*m
#: motors; they are replaced by this value and no friction).
DEFAULT_JOINT_DAMPING = 0.02
#: Armature (reflected rotor inertia) of every hand joint, kg*m^2: keeps light distal links
#: stable at the 2 kHz step.
DEFAULT_ARMATURE = 1e-5
#: Rolling friction of the fingertip pairs, m (MuJoCo needs 5 numbers; condim 4 ignores these, 6 uses them).
_ROLLING = 1e-4

# Physical ranges of a scene's numbers (SI).  A hand holds milligrams to tonnes and objects of a
# tenth of a millimetre to metres only in the widest sense; outside these ranges the numbers are
# a unit mistake or garbage, and MuJoCo simulates them anyway: a 1e5 m sphere "held" with 1e14 mm
# of slip, a 1e308 kg object overflowing its weight.
#: Mass of the object, kg (1 mg to 1 t); a hand link's mass may also be 0 (a frame), not above.
MASS_RANGE = (1e-6, 1e3)
#: The object's radius, height and edge lengths, m (0.1 mm to 10 m); the fingertip radii: RANGES["fingertip_radius"].
LENGTH_RANGE = (RANGES["object_size"].low, RANGES["object_size"].high)  # the shapes' own range
#: Largest |gravity|, m/s^2 (about 100 g; 0 is free fall).
MAX_GRAVITY = 1e3
#: Physics step, s (1 us to 5 ms: 1 MHz to 200 Hz).
TIMESTEP_RANGE = (1e-6, 5e-3)
#: MuJoCo's range of a constraint impedance (mjMINIMP, mjMAXIMP): solimp's d0, d_width and
#: midpoint outside it are clamped into it without a word.
_IMPEDANCE_RANGE = (1e-4, 0.9999)
#: MuJoCo's friction cones the scene can use (``option.cone``): elliptic (the default; it contains
#: the paper's limit surface, module docstring) or pyramidal (MuJoCo's pyramid approximation).
CONES = ("elliptic", "pyramidal")
#: Contact dimensions of a soft fingertip pair: 4 (sliding and torsional friction) or 6 (also
#: rolling friction, coefficient 1e-4 m); a point contact's pair is always 3 (sliding friction).
CONDIMS = (4, 6)
#: Ranges of the controllers' model errors (:func:`build_scene`): ``planner_mu_scale`` (the
#: planner's mu over MuJoCo's), ``link_length_error`` (m, added to every finger link of the
#: planner's kinematic model) and ``tip_mass_error`` (MuJoCo's fingertip mass over the model's,
#: less 1): model errors, not another hand.
MODEL_ERROR_RANGES = {"planner_mu_scale": (0.5, 2.0), "link_length_error": (-5e-3, 5e-3),
                      "tip_mass_error": (-0.5, 0.5)}


def _number(value: Any) -> float | None:
    """``value`` as a float if it is one finite real number (not a bool, a string...), else None."""
    raw, why = real_or_why(value) if not isinstance(value, str | bytes) else (None, "a string")
    if why is not None or raw is None or raw.ndim != 0:
        return None
    out = float(raw.reshape(-1)[0])
    return out if math.isfinite(out) else None


def _refused(name: str, value: Any, rule: str, source: str | None) -> SceneError:
    """The error of a parameter: ``name=value: must be rule`` (a scene file's ``source: key = value: ...``)."""
    if source is None:
        return SceneError(f"{name}={shown(value)}: must be {rule}")
    return SceneError(f"{source}: {name} = {shown(value)}: must be {rule}")


def _rule_vector(name: str, value: Any, size: int, rule: str, ok: Callable[[NDArray[np.float64]], bool]
                 ) -> NDArray[np.float64]:
    """``value`` as ``size`` finite numbers that meet ``ok``, else the error naming ``rule``."""
    try:
        vec = finite_vector(name, value, size, rule)
    except ValueError:
        raise _refused(name, value, rule, None) from None
    if not ok(vec):
        raise _refused(name, value, rule, None)
    return vec


def _in_range(name: str, value: Any, lo: float, hi: float, unit: str, what: str,
              source: str | None = None) -> float:
    """One finite number within [lo, hi]; SceneError (a ValueError) naming ``name`` otherwise."""
    x = _number(value)
    if x is None or not lo <= x <= hi:
        span = f">= {lo:g}" if math.isinf(hi) else f"within [{lo:g}, {hi:g}]"
        raise _refused(name, value, f"a finite number {span}{' ' + unit if unit else ''} ({what})", source)
    return x


def check_mass(name: str, value: Any, source: str | None = None) -> float:
    """The object's mass, kg, within :data:`MASS_RANGE`."""
    return _in_range(name, value, *MASS_RANGE, "kg", "a physical object's mass", source)


def check_length(name: str, value: Any, source: str | None = None) -> float:
    """An object's dimension, m, within :data:`LENGTH_RANGE`."""
    return _in_range(name, value, *LENGTH_RANGE, "m", "a graspable object's size", source)


def check_gravity(name: str, value: Any, source: str | None = None) -> FloatArray:
    """Gravity, m/s^2: three finite numbers of norm at most :data:`MAX_GRAVITY`."""
    rule = f"three finite numbers of norm <= {MAX_GRAVITY:g} m/s^2 (physical gravity)"
    try:
        g = finite_vector(name, value, 3, rule)
    except ValueError:
        raise _refused(name, value, rule, source) from None
    if not float(np.linalg.norm(g)) <= MAX_GRAVITY:
        raise _refused(name, value, rule, source)
    return g


def object_lengths(obj: Any) -> list[tuple[str, float]]:
    """The object's dimensions as (field, m): a sphere's radius, a cylinder's radius and height,
    a box's edge lengths (``size[i]``)."""
    kind = type(obj).__name__
    if kind == "Sphere":
        return [("radius", float(obj.radius))]
    if kind == "Cylinder":
        return [("radius", float(obj.radius)), ("height", float(obj.height))]
    if kind == "Box":
        return [(f"size[{i}]", float(x)) for i, x in enumerate(obj.size)]
    raise SceneError(f"obj={obj!r}: must be a graspopt Sphere, Cylinder or Box")


def check_object(prefix: str, obj: Any, source: str | None = None) -> None:
    """Every dimension of the object within :data:`LENGTH_RANGE` (``prefix``: ``obj`` or ``object``)."""
    for key, value in object_lengths(obj):
        check_length(f"{prefix}.{key}", value, source)


def _check_contact_softness(timestep: float, solref: Any, solimp: Any, impratio: Any) -> tuple[
        list[float], list[float], float]:
    """MuJoCo's solref, solimp and impratio of the fingertip pairs, checked against what MuJoCo
    would otherwise change without a word (its documentation, "Solver parameters")."""
    lo_d, hi_d = _IMPEDANCE_RANGE
    ref_rule = (f"(timeconst, dampratio): a time constant >= 2 physics steps ({2 * timestep:g} s; MuJoCo "
                "raises a shorter one to that) and a damping ratio > 0, both finite")
    ref = _rule_vector("solref", solref, 2, ref_rule, lambda v: v[0] >= 2.0 * timestep and v[1] > 0.0)
    imp_rule = (f"(d0, d_width, width, midpoint, power): d0, d_width and midpoint within [{lo_d:g}, {hi_d:g}] "
                "(MuJoCo clamps them into it), width >= 0 (m), power >= 1, all finite")
    imp = _rule_vector("solimp", solimp, 5, imp_rule,
                       lambda v: all(lo_d <= v[i] <= hi_d for i in (0, 1, 3)) and v[2] >= 0.0 and v[4] >= 1.0)
    ratio = _number(impratio)
    if ratio is None or ratio < 1.0:
        raise _refused("impratio", impratio, "a finite number >= 1 (MuJoCo's ratio of frictional to normal "
                       "impedance; 1 is its default, below it friction is softer than the normal direction)", None)
    return ref.tolist(), imp.tolist(), ratio


def _one_of(name: str, value: Any, options: tuple[Any, ...], what: str) -> Any:
    """``value`` if it is one of ``options`` (no bool for an int), else the error naming them."""
    if isinstance(value, bool) or value not in options or type(value) not in {type(o) for o in options}:
        raise _refused(name, value, f"one of {', '.join(repr(o) for o in options)} ({what})", None)
    return value


def check_model_errors(planner_mu_scale: Any, link_length_error: Any, tip_mass_error: Any) -> tuple[
        float, float, float]:
    """The controllers' model errors, each within :data:`MODEL_ERROR_RANGES` (SceneError naming it)."""
    units = {"planner_mu_scale": ("", "the planner's mu over MuJoCo's"),
             "link_length_error": ("m", "added to each finger link of the planner's model"),
             "tip_mass_error": ("", "MuJoCo's fingertip mass over the planner model's, less 1")}
    values = {"planner_mu_scale": planner_mu_scale, "link_length_error": link_length_error,
              "tip_mass_error": tip_mass_error}
    out = [_in_range(key, values[key], *MODEL_ERROR_RANGES[key], *units[key]) for key in values]
    return out[0], out[1], out[2]


def planner_hand(hand: Any, link_length_error: float) -> Any:
    """The hand the controllers believe in: ``hand`` with every finger link ``link_length_error`` m longer.

    A finger link is the offset from a joint to the next joint of its finger (Pinocchio's joint
    placement, for every joint but a finger's first, whose offset is the palm's) and from the last
    joint to the fingertip frame; each offset of non-zero length is lengthened along itself, the
    joint axes and the inertias unchanged.  0: ``hand`` itself.

    Raises
    ------
    SceneError
        When the error would leave an offset of length <= 0 (the message names the link).
    """
    if link_length_error == 0.0:
        return hand
    import pinocchio as pin

    from graspopt.robot import Hand

    model = pin.Model(hand.model)

    def longer(name: str, M: Any) -> Any:
        t = np.array(M.translation, dtype=float)
        n = float(np.linalg.norm(t))
        if n == 0.0:
            return M
        if n + link_length_error <= 0.0:
            raise _refused("link_length_error", link_length_error,
                           f"> -{n:g} m (the length of {name}; a link cannot be shortened to nothing)", None)
        out = M.copy()
        out.translation = t * ((n + link_length_error) / n)
        return out

    for j in range(1, model.njoints):
        if model.parents[j] != 0:
            model.jointPlacements[j] = longer(f"the link to joint {model.names[j]!r}", model.jointPlacements[j])
    for fid in hand.fingertip_frame_ids:
        frame = model.frames[fid]
        frame.placement = longer(f"the link to fingertip frame {frame.name!r}", frame.placement)
        model.frames[fid] = frame
    return Hand(model, hand.fingertip_frames, hand.fingertip_radii, torque_limits=hand.torque_limits,
                q_home=hand.q_home, name=hand.name)


def planner_grasp(hand: Any, q: ArrayLike, obj: Any, grasp: Grasp, planner_mu_scale: float) -> Grasp:
    """The grasp the controllers believe in: the contacts of ``hand``'s fingertips (the planner's
    model) at ``q`` on ``obj``, each with ``grasp``'s parameters and mu times ``planner_mu_scale``.

    The same contact points and normals as ``grasp`` when ``hand`` is the hand ``grasp`` was made by.
    """
    centres = hand.fingertip_positions(q)
    contacts = []
    for i, c in enumerate(grasp.contacts):
        point, outward, _ = obj.project(centres[i])  # the object's point nearest the believed fingertip
        try:
            contacts.append(c.replace(position=point, normal=-outward, mu=c.mu * planner_mu_scale))
        except ValueError as exc:
            raise _refused("planner_mu_scale", planner_mu_scale,
                           f"a scale that keeps contact {i}'s mu ({c.mu:g}) a valid mu: {exc}", None) from None
    return Grasp(contacts, grasp.origin)


@dataclass(frozen=True)
class MujocoContact:
    """MuJoCo's own contact between fingertip i and the object (its ground truth).

    ``in_contact`` False: no active contact (the other fields are NaN / 0).  Several
    MuJoCo contacts of one pair are combined: forces summed, the point their
    normal-force-weighted mean.

    Attributes
    ----------
    in_contact : (k,) bool ndarray
    point : (k, 3) ndarray
        Contact point, world frame, m (MuJoCo's: the middle of the penetration).
    normal : (k, 3) ndarray
        The object's inward normal (from the fingertip into the object).
    force : (k, 3) ndarray
        Force fingertip i applies on the object, N.
    torsion : (k,) ndarray
        Torsional moment fingertip i applies on the object along ``normal``, N*m.
    normal_force : (k,) ndarray
        f_n = force . normal, N.
    penetration : (k,) ndarray
        Depth of the contact, m (> 0 penetrating).
    """

    in_contact: NDArray[np.bool_]
    point: FloatArray
    normal: FloatArray
    force: FloatArray
    torsion: FloatArray
    normal_force: FloatArray
    penetration: FloatArray


@dataclass(eq=False)
class PhysicsScene:
    """A compiled MuJoCo model of a hand and an object, with graspopt's view of it.

    Build one with :func:`build_scene` or :func:`graspopt.physics.load_physics_scene`.

    Attributes
    ----------
    hand : graspopt.robot.Hand
        The controllers' model of the hand (Pinocchio: kinematics, gravity compensation); MuJoCo's
        differs from it by ``model_errors``.
    obj : Sphere, Cylinder or Box
        The object at its initial pose.
    mass : float
        Object mass, kg.
    grasp : Grasp
        The grasp at ``q0`` as the controllers see it: the contacts of ``hand`` (their model), the
        planner's mu; without model errors also MuJoCo's pairs' contact parameters.
    q0 : (nq,) ndarray
        The grasp configuration (Pinocchio order).
    model, data : mujoco.MjModel, mujoco.MjData
    urdf : Path
        The hand's URDF.
    qpos_index, dof_index : (nq,), (nv,) int ndarrays
        MuJoCo qpos / dof address of each Pinocchio configuration / velocity index.
    actuator_index : (nv,) int ndarray
        MuJoCo actuator driving each Pinocchio velocity index.
    object_body, object_geom : int
        MuJoCo ids.
    object_qpos, object_dof : int
        Addresses of the object's free joint in ``qpos`` (position, quaternion) and ``qvel``.
    tip_bodies, tip_geoms, tip_sites : (k,) int ndarrays
        MuJoCo ids of each fingertip's body, sphere geom and sensor site.
    force_adr, torque_adr : (k,) int ndarrays
        Addresses of the fingertip sensors in ``data.sensordata``.
    tip_mass : (k,) ndarray
        Mass of each fingertip body in the controllers' model, kg (its weight is tared off the
        sensor readings; MuJoCo's is ``1 + tip_mass_error`` times as much).
    tip_com : (k, 3) ndarray
        Its centre of mass in the sensor frame, m.
    gravity : (3,) ndarray
        m/s^2.
    meshes : list of Path
        The mesh files the model loaded.
    mujoco_mu : (k,) ndarray
        MuJoCo's friction coefficient of each fingertip pair (``grasp``'s mu over
        ``model_errors["planner_mu_scale"]``).
    model_errors : dict
        :func:`build_scene`'s ``planner_mu_scale``, ``link_length_error`` (m) and ``tip_mass_error``:
        how the controllers' model (``hand``, ``grasp``, ``tip_mass``) differs from MuJoCo's.
    """

    hand: Any
    obj: Any
    mass: float
    grasp: Grasp
    q0: FloatArray
    model: Any
    data: Any
    urdf: Path
    qpos_index: NDArray[np.intp]
    dof_index: NDArray[np.intp]
    actuator_index: NDArray[np.intp]
    object_body: int
    object_geom: int
    object_qpos: int
    object_dof: int
    tip_bodies: NDArray[np.intp]
    tip_geoms: NDArray[np.intp]
    tip_sites: NDArray[np.intp]
    force_adr: NDArray[np.intp]
    torque_adr: NDArray[np.intp]
    tip_mass: FloatArray
    tip_com: FloatArray
    gravity: FloatArray
    meshes: list[Path] = field(default_factory=list)
    mujoco_mu: FloatArray = field(default_factory=lambda: np.zeros(0))
    model_errors: dict[str, float] = field(default_factory=dict)

    # ------------------------------------------------------------------ basics
    @property
    def timestep(self) -> float:
        """Physics step, s."""
        return float(self.model.opt.timestep)

    @property
    def n_fingers(self) -> int:
        return int(self.hand.n_fingers)

    def __repr__(self) -> str:
        return (f"PhysicsScene({self.hand.name!r}, object={type(self.obj).__name__}, mass={self.mass:g} kg, "
                f"nq={self.model.nq}, timestep={self.timestep:g} s)")

    def reset(self) -> None:
        """Hand at ``q0``, object at its initial pose, everything at rest; forces cleared.

        Raises SceneError with MuJoCo's warning when MuJoCo finds the state unusable (outside
        :func:`graspopt.physics.simulate`, which flags its run instead).
        """
        mujoco = import_mujoco()
        d = self.data
        nested = collecting_warnings()  # simulate's block: its run is flagged, not raised
        with mujoco_warnings() as caught:
            n_before = len(caught)
            mujoco.mj_resetData(self.model, d)
            d.qpos[self.qpos_index] = self.q0
            a = self.object_qpos
            d.qpos[a:a + 3] = self.obj.center
            d.qpos[a + 3:a + 7] = quaternion_of(object_inertia(self.obj, self.mass)[1])
            mujoco.mj_forward(self.model, d)
        if len(caught) > n_before and not nested:
            raise SceneError(f"{self.urdf}: MuJoCo warns at the scene's initial state: {caught[n_before]}")

    def hand_state(self) -> tuple[FloatArray, FloatArray]:
        """(q, v) of the hand in Pinocchio order, rad and rad/s."""
        return self.data.qpos[self.qpos_index].copy(), self.data.qvel[self.dof_index].copy()

    def object_pose(self) -> tuple[FloatArray, FloatArray]:
        """Object position (3,) m and orientation (3, 3) in the world (palm) frame."""
        return self.data.xpos[self.object_body].copy(), self.data.xmat[self.object_body].reshape(3, 3).copy()

    def set_torques(self, tau: ArrayLike) -> None:
        """Command joint torques (Pinocchio order, N*m); MuJoCo clips them to the limits."""
        self.data.ctrl[self.actuator_index] = np.asarray(tau, dtype=float)

    def set_object_wrench(self, wrench: ArrayLike) -> None:
        """External wrench on the object at its centre of mass, world frame [N, N*m]."""
        self.data.xfrc_applied[self.object_body] = np.asarray(wrench, dtype=float)

    # ------------------------------------------------------------------ sensing
    def sensor_readings(self, *, tare: bool = True) -> tuple[FloatArray, FloatArray]:
        """Fingertip F/T readings in graspopt's convention.

        The wrench the object applies on each fingertip, in the fingertip (sensor)
        frame, moment about the frame origin (docs/conventions.md).  MuJoCo's force and
        torque sensors read the wrench the finger's link applies on the fingertip body;
        the fingertip's static equilibrium turns it into the contact wrench:
        F_c = -F_s - m_tip g, M_c = -M_s - r_com x m_tip g (g in the sensor frame).  With
        ``tare`` False the weight term is left in (an untared sensor).  The fingertip's
        inertia is not compensated: it is part of the sensing error.

        Returns
        -------
        forces, moments : (k, 3) ndarrays
            N and N*m.
        """
        s = self.data.sensordata
        F = -s[self.force_adr[:, None] + _XYZ]
        M = -s[self.torque_adr[:, None] + _XYZ]
        if tare:
            R = self.data.site_xmat[self.tip_sites].reshape(-1, 3, 3)
            g = np.einsum("kji,j->ki", R, self.gravity) * self.tip_mass[:, None]
            F -= g
            M -= cross(self.tip_com, g)
        return F, M

    def contacts(self) -> MujocoContact:
        """MuJoCo's own fingertip-object contacts (what the sensors should recover)."""
        reader = ContactReader(self)  # (the loop keeps one and reads it every physics step)
        reader.read()
        return MujocoContact(in_contact=reader.in_contact.copy(), point=reader.point.copy(),
                             normal=reader.normal.copy(), force=reader.force.copy(), torsion=reader.torsion.copy(),
                             normal_force=reader.normal_force.copy(), penetration=reader.penetration.copy())

    # ------------------------------------------------------------------ dynamics
    def gravity_torques(self, q: ArrayLike | None = None) -> FloatArray:
        """MuJoCo's joint torques that hold the hand's weight at q (Pinocchio order), N*m.

        Computed from ``qfrc_bias`` at zero velocity on a scratch MjData (the
        simulation state is untouched); compare :meth:`graspopt.robot.Hand.gravity_torques`.
        """
        mujoco = import_mujoco()
        scratch = mujoco.MjData(self.model)
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[self.qpos_index] = self.q0 if q is None else np.asarray(q, dtype=float)
        scratch.qvel[:] = 0.0
        mujoco.mj_forward(self.model, scratch)
        return scratch.qfrc_bias[self.dof_index].copy()


def _find_tip_geom(body: Any, radius: float) -> Any:
    mujoco = import_mujoco()
    for geom in body.geoms:
        if (geom.type == mujoco.mjtGeom.mjGEOM_SPHERE and abs(geom.size[0] - radius) < 1e-9
                and np.allclose(geom.pos, 0.0, atol=1e-9)):
            return geom
    return body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=0.0)


def build_scene(
    hand: Any,
    obj: Any,
    *,
    mass: float,
    grasp: Grasp | None = None,
    q: ArrayLike | None = None,
    urdf: str | Path | None = None,
    gravity: ArrayLike = (0.0, 0.0, -9.81),
    timestep: float = DEFAULT_TIMESTEP,
    solref: tuple[float, float] = DEFAULT_SOLREF,
    solimp: tuple[float, ...] = DEFAULT_SOLIMP,
    impratio: float = DEFAULT_IMPRATIO,
    joint_damping: float = DEFAULT_JOINT_DAMPING,
    armature: float = DEFAULT_ARMATURE,
    cone: str = "elliptic",
    condim: int = 4,
    planner_mu_scale: float = 1.0,
    link_length_error: float = 0.0,
    tip_mass_error: float = 0.0,
    **contact_params: Any,
) -> PhysicsScene:
    """Compile a MuJoCo model of ``hand`` grasping ``obj`` (module docstring).

    The object's dimensions and the fingertip radii must lie within :data:`LENGTH_RANGE`, the
    URDF's link masses within [0, ``MASS_RANGE[1]``]; the URDF is read as the hand model's
    (:func:`graspopt.robot.urdf.read_urdf`: bounded, no DTD entities) and its meshes must lie
    inside its package (:func:`resolve_package_uris`).

    Parameters
    ----------
    hand : graspopt.robot.Hand
    obj : Sphere, Cylinder or Box
        The object at its initial pose, world (palm) frame.
    mass : float
        Object mass, kg, within :data:`MASS_RANGE`.
    grasp : Grasp, optional
        The grasp at ``q`` (its contacts' mu and K' set the MuJoCo friction).  Default:
        ``hand.grasp(q, obj, **contact_params)``.
    q : (nq,) array_like, optional
        Grasp configuration; default :meth:`Hand.grasp_configuration` of ``obj``.
    urdf : path, optional
        The hand's URDF; default :func:`hand_urdf_path` (built-in hands).
    gravity : (3,) array_like
        m/s^2, world frame, norm at most :data:`MAX_GRAVITY`.
    timestep : float
        Physics step, s, within :data:`TIMESTEP_RANGE` (default 0.5 ms, 2 kHz).
    solref, solimp, impratio
        MuJoCo contact softness of the fingertip pairs (see the module constants): solref
        (time constant >= 2 timesteps, damping ratio > 0), solimp (d0, d_width, midpoint
        within [1e-4, 0.9999], width >= 0 m, power >= 1), impratio >= 1: what MuJoCo would
        otherwise clamp without a word is refused.
    joint_damping, armature : float
        Every hand joint's viscous damping (N*m*s/rad) and armature (kg*m^2), finite, >= 0;
        the URDF's ``<dynamics>`` damping and friction are replaced.
    cone : {"elliptic", "pyramidal"}
        MuJoCo's friction cone (:data:`CONES`).
    condim : {4, 6}
        Contact dimension of the soft fingertip pairs (:data:`CONDIMS`; 6 adds rolling friction);
        point contacts get 3.
    planner_mu_scale, link_length_error, tip_mass_error : float
        How the controllers' model differs from MuJoCo's, each within :data:`MODEL_ERROR_RANGES`
        (the defaults 1, 0, 0: none): the scene's ``grasp`` has mu times
        ``planner_mu_scale`` (MuJoCo's pairs keep ``grasp``'s / the contact parameters' mu); its
        ``hand`` has every finger link ``link_length_error`` m longer (:func:`planner_hand`; ``q``,
        the IK and MuJoCo use the hand given), its ``grasp`` that hand's contacts at ``q``
        (:func:`planner_grasp`); MuJoCo's fingertip bodies weigh ``1 + tip_mass_error`` times the
        URDF's (mass and inertia), the model's (the gravity compensation, the sensors' tare) the
        URDF's.
    **contact_params
        Contact parameters for the default grasp (mu, torsion, f_nom, ...).

    Raises
    ------
    SceneError (a ValueError)
        A parameter out of its range (``name=value: must be rule``), a mesh that does not
        resolve inside the URDF's package, an object out of the fingers' reach, a fingertip
        frame that is not a URDF link, a MuJoCo warning while the scene is compiled; the
        message names the culprit.
    """
    mujoco = import_mujoco()
    from graspopt.robot import GraspConfigurationError
    from graspopt.robot.urdf import read_urdf

    mass = check_mass("mass", mass)
    timestep = _in_range("timestep", timestep, *TIMESTEP_RANGE, "s", "MuJoCo's physics step")
    g = check_gravity("gravity", gravity)
    ref, imp, impratio = _check_contact_softness(timestep, solref, solimp, impratio)
    joint_damping = _in_range("joint_damping", joint_damping, 0.0, math.inf, "N*m*s/rad", "viscous damping")
    armature = _in_range("armature", armature, 0.0, math.inf, "kg*m^2", "reflected rotor inertia")
    cone = _one_of("cone", cone, CONES, "MuJoCo's friction cone")
    condim = _one_of("condim", condim, CONDIMS, "a soft fingertip pair's contact dimension")
    mu_scale, length_error, mass_error = check_model_errors(planner_mu_scale, link_length_error, tip_mass_error)
    check_object("obj", obj)
    for i, r in enumerate(np.asarray(hand.fingertip_radii, dtype=float)):
        _in_range(f"hand.fingertip_radii[{i}]", r, RANGES["fingertip_radius"].low, RANGES["fingertip_radius"].high,
                  "m", "a fingertip's size")
    inertia, rot = object_inertia(obj, mass)
    path = Path(urdf) if urdf is not None else hand_urdf_path(hand)
    try:
        root = read_urdf(path)  # bounded, no DTD entities, as the hand model's own file is read
    except ValueError as exc:
        raise SceneError(f"urdf: {exc}") from None
    if q is None:
        try:
            q = hand.grasp_configuration(obj)
        except GraspConfigurationError as exc:
            raise SceneError(f"object at {np.round(obj.center, 4).tolist()} m: out of the hand's reach: {exc}"
                             ) from exc
    try:
        q0 = finite_vector("q", q, hand.nq, f"{hand.nq} finite joint angles (rad), one per configuration entry")
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    if grasp is None:
        try:
            grasp = hand.grasp(q0, obj, **contact_params)
        except ValueError as exc:
            raise SceneError(f"grasp: {exc}") from exc
    if len(grasp) != hand.n_fingers:
        raise SceneError(f"grasp: {len(grasp)} contacts for {hand.n_fingers} fingers")

    text, meshes = resolved_meshes(root, path)
    try:
        spec = mujoco.MjSpec.from_string(with_compiler_options(text))
    except ValueError as exc:
        raise SceneError(f"{path}: MuJoCo cannot load the URDF: {exc}") from exc
    spec.option.timestep = timestep
    spec.option.gravity = g
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.impratio = impratio
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for geom in spec.geoms:  # only the explicit fingertip pairs collide
        geom.contype = 0
        geom.conaffinity = 0
    for joint in spec.joints:
        joint.damping = [joint_damping, 0.0, 0.0]
        joint.frictionloss = 0.0
        joint.armature = armature

    # light for rendered frames (the URDF has none; MuJoCo's headlight alone leaves them dark)
    spec.worldbody.add_light(name="graspopt_light", pos=[0.0, 0.0, 0.6], dir=[0.0, 0.0, -1.0],
                             diffuse=[0.8, 0.8, 0.8])

    # object
    body = spec.worldbody.add_body(name="graspopt_object", pos=obj.center, quat=quaternion_of(rot))
    body.add_freejoint(name="graspopt_object_free")
    body.mass = mass
    body.inertia = inertia
    body.explicitinertial = True
    kind = type(obj).__name__
    if kind == "Sphere":
        size, gtype = [obj.radius, 0, 0], mujoco.mjtGeom.mjGEOM_SPHERE
    elif kind == "Cylinder":
        size, gtype = [obj.radius, 0.5 * obj.height, 0], mujoco.mjtGeom.mjGEOM_CYLINDER
    else:
        size, gtype = list(0.5 * np.asarray(obj.size)), mujoco.mjtGeom.mjGEOM_BOX
    body.add_geom(name="graspopt_object_geom", type=gtype, size=size, contype=0, conaffinity=0,
                  mass=0.0, rgba=[0.2, 0.45, 0.8, 0.6])

    # fingertips: sphere geom, sensor site, F/T sensors, contact pair
    for i, frame in enumerate(hand.fingertip_frames):
        tip = spec.body(frame)
        if tip is None:
            raise SceneError(f"{path}: fingertip frame {frame!r} is not a link of the URDF")
        if mass_error != 0.0:  # MuJoCo's fingertip heavier or lighter than the model's
            tip.mass = tip.mass * (1.0 + mass_error)
            tip.inertia = np.asarray(tip.inertia) * (1.0 + mass_error)
            tip.fullinertia = np.asarray(tip.fullinertia) * (1.0 + mass_error)
        geom = _find_tip_geom(tip, float(hand.fingertip_radii[i]))
        geom.name = f"graspopt_tip{i}"
        tip.add_site(name=f"graspopt_ft{i}", pos=[0, 0, 0])
        spec.add_sensor(name=f"graspopt_force{i}", type=mujoco.mjtSensor.mjSENS_FORCE,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"graspopt_ft{i}")
        spec.add_sensor(name=f"graspopt_torque{i}", type=mujoco.mjtSensor.mjSENS_TORQUE,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"graspopt_ft{i}")
        c = grasp.contacts[i]
        torsion = float(c.torsion) if c.is_soft and c.torsion is not None else 0.0
        spec.add_pair(name=f"graspopt_pair{i}", geomname1=f"graspopt_tip{i}", geomname2="graspopt_object_geom",
                      condim=condim if c.is_soft else 3, friction=[c.mu, c.mu, max(torsion, 1e-9), _ROLLING, _ROLLING],
                      solref=ref, solimp=imp)

    # motors, in Pinocchio's velocity order
    names = [n for n in hand.model.names[1:]]
    for j, name in enumerate(names):
        if spec.joint(name) is None:
            raise SceneError(f"{path}: joint {name!r} of the hand model is not in MuJoCo's model")
        limit = float(hand.torque_limits[hand.model.joints[j + 1].idx_v])
        kw: dict[str, Any] = {}
        if math.isfinite(limit):
            kw = {"ctrlrange": [-limit, limit], "ctrllimited": mujoco.mjtLimited.mjLIMITED_TRUE}
        spec.add_actuator(name=f"graspopt_motor_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[1, 0, 0, 0, 0, 0], **kw)
    with mujoco_warnings() as caught:
        try:
            model = spec.compile()
        except ValueError as exc:
            raise SceneError(f"{path}: MuJoCo cannot compile the scene: {exc}") from exc
    if caught:
        raise SceneError(f"{path}: MuJoCo warns while compiling the scene: {caught[0]}")
    data = mujoco.MjData(model)
    for b in range(1, model.nbody):  # the hand's links (the object's mass is checked above)
        m_b, i_b = float(model.body_mass[b]), model.body_inertia[b]
        if not (0.0 <= m_b <= MASS_RANGE[1] and np.all(np.isfinite(i_b))):
            raise SceneError(f"{path}: link {model.body(b).name!r}: mass = {m_b:g} kg, inertia = "
                             f"{shown(i_b)} kg*m^2: the mass must be within [0, {MASS_RANGE[1]:g}] kg and the "
                             "inertia finite (a physical link)")

    qpos_index = np.zeros(hand.nq, dtype=np.intp)
    dof_index = np.zeros(hand.nv, dtype=np.intp)
    act_index = np.zeros(hand.nv, dtype=np.intp)
    for j, name in enumerate(names):
        pj = hand.model.joints[j + 1]
        if pj.nq != 1 or pj.nv != 1:
            raise SceneError(f"joint {name!r}: only 1-dof joints are supported")
        mj = model.joint(name)
        qpos_index[pj.idx_q] = int(mj.qposadr[0])
        dof_index[pj.idx_v] = int(mj.dofadr[0])
        act_index[pj.idx_v] = model.actuator(f"graspopt_motor_{name}").id
    obj_body = model.body("graspopt_object").id
    obj_joint = model.joint("graspopt_object_free")
    k = hand.n_fingers
    tip_bodies = np.array([model.body(f).id for f in hand.fingertip_frames], dtype=np.intp)
    scene = PhysicsScene(
        hand=hand, obj=obj, mass=float(mass), grasp=grasp, q0=q0, model=model, data=data, urdf=path,
        qpos_index=qpos_index, dof_index=dof_index, actuator_index=act_index,
        object_body=obj_body, object_geom=model.geom("graspopt_object_geom").id,
        object_qpos=int(obj_joint.qposadr[0]), object_dof=int(obj_joint.dofadr[0]),
        tip_bodies=tip_bodies,
        tip_geoms=np.array([model.geom(f"graspopt_tip{i}").id for i in range(k)], dtype=np.intp),
        tip_sites=np.array([model.site(f"graspopt_ft{i}").id for i in range(k)], dtype=np.intp),
        force_adr=np.array([model.sensor(f"graspopt_force{i}").adr[0] for i in range(k)], dtype=np.intp),
        torque_adr=np.array([model.sensor(f"graspopt_torque{i}").adr[0] for i in range(k)], dtype=np.intp),
        tip_mass=np.array([model.body_mass[b] for b in tip_bodies]) / (1.0 + mass_error),
        tip_com=np.array([model.body_ipos[b] for b in tip_bodies]),
        gravity=g, meshes=meshes, mujoco_mu=np.array([c.mu for c in grasp.contacts]),
        model_errors={"planner_mu_scale": mu_scale, "link_length_error": length_error,
                      "tip_mass_error": mass_error},
    )
    if mu_scale != 1.0 or length_error != 0.0:  # the controllers' model: its hand, its grasp
        scene.hand = planner_hand(hand, length_error)
        scene.grasp = planner_grasp(scene.hand, q0, obj, grasp, mu_scale)
    scene.reset()
    return scene
