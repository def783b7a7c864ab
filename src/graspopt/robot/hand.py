"""The robot hand: a Pinocchio model with one fingertip sphere per finger.

:class:`Hand` holds the model, the fingertip frames and radii, the joint and torque
limits; its kinematic and static queries at a configuration q are those of the
:class:`~graspopt.robot.state.HandState` at q (forward kinematics once per q), and it
builds grasps on :mod:`~graspopt.robot.shapes` (:mod:`~graspopt.robot.ik` for the
configuration).  Conventions: :mod:`graspopt.robot`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import same_bits
from graspopt._validate import finite_number, positive, readonly, shown, vector3, within_range
from graspopt.grasp import Grasp
from graspopt.robot.grasping import fingertip_grasp, place_fingertips
from graspopt.robot.shapes import Shape, check_shape
from graspopt.robot.state import HandState, check_grasp
from graspopt.robot.urdf import allegro_model, load_hand_model, salisbury_urdf_path

__all__ = ["Hand"]


class Hand:
    """A robot hand: a Pinocchio model with one fingertip sphere per finger.

    Parameters
    ----------
    model : pinocchio.Model
        Kinematic model; its base frame is the world frame of every result.
    fingertips : sequence of str
        Fingertip frame names, one per finger, in finger order.  A finger's
        contact is finger ``i`` of a :class:`~graspopt.grasp.Grasp`.
    fingertip_radii : float or sequence of float
        Radius of each fingertip sphere, m, > 0.  The sphere is centred on the
        origin of the fingertip frame.
    torque_limits : (nv,) array_like, optional
        Largest |tau_j| of each joint, N*m (N for prismatic joints).  Default:
        the model's effort limits, where a non-positive or non-finite one is
        read as "no limit" (``inf``).
    q_home : (nq,) array_like, optional
        Default start of :meth:`grasp_configuration`.  Default: the neutral
        configuration clipped to the joint limits.
    name : str, optional
        A label.

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The model and its work space (computing a :meth:`state` or the gravity
        torques overwrites ``data``; a state keeps its own copies).
    fingertip_frames : tuple of str
        Fingertip frame names, in finger order.
    fingertip_frame_ids : tuple of int
        Their Pinocchio frame indices.
    fingertip_radii : numpy.ndarray
        (k,) fingertip sphere radii, m.
    torque_limits : numpy.ndarray
        (nv,) actuator torque limits, N*m (``inf``: unlimited).
    finger_dofs : tuple of tuple of int
        Velocity indices of the joints that move each fingertip.
    lower, upper : numpy.ndarray
        (nq,) joint position limits, rad.
    q_home : numpy.ndarray
        (nq,) default start configuration.
    """

    def __init__(
        self,
        model: pin.Model,
        fingertips: Sequence[str],
        fingertip_radii: ArrayLike,
        *,
        torque_limits: ArrayLike | None = None,
        q_home: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise ValueError(f"model={model!r}: must be a pinocchio.Model")
        self.model = model
        self.data = model.createData()
        self._state: HandState | None = None  # the last configuration's kinematics (state)
        if name is not None and not isinstance(name, str):
            raise ValueError(f"name={shown(name)}: must be a string or None")
        self.name = name or model.name
        if isinstance(fingertips, str):
            fingertips = [fingertips]
        if not isinstance(fingertips, Sequence) or not all(isinstance(f, str) for f in fingertips):
            raise ValueError(f"fingertips={shown(fingertips)}: must be a sequence of fingertip frame names (str)")
        frames = tuple(fingertips)
        if not frames:
            raise ValueError("fingertips=[]: a hand needs at least one fingertip frame")
        if len(set(frames)) != len(frames):
            raise ValueError(f"fingertips={list(frames)!r}: frame names must be distinct")
        ids = []
        for f in frames:
            if not model.existFrame(f):
                raise ValueError(f"fingertips: frame {f!r} is not in model {model.name!r}")
            ids.append(int(model.getFrameId(f)))
        self.fingertip_frames: tuple[str, ...] = frames
        self.fingertip_frame_ids: tuple[int, ...] = tuple(ids)
        k = len(frames)
        try:
            radii = np.array(
                [fingertip_radii] * k if np.ndim(fingertip_radii) == 0 else fingertip_radii,
                dtype=float,
            ).reshape(-1)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"fingertip_radii={shown(fingertip_radii)}: must be {k} finite radii > 0 (m), "
                             "one per fingertip") from exc
        if radii.shape != (k,) or not np.all(np.isfinite(radii)) or np.any(radii <= 0.0):
            raise ValueError(
                f"fingertip_radii={shown(fingertip_radii)}: must be {k} finite radii > 0 (m), one per fingertip"
            )
        for i, radius in enumerate(radii.tolist()):
            within_range(f"fingertip_radii[{i}]", radius, "fingertip_radius")
        self.fingertip_radii = readonly(radii)
        self.lower = readonly(np.array(model.lowerPositionLimit, dtype=float))
        self.upper = readonly(np.array(model.upperPositionLimit, dtype=float))
        if torque_limits is None:
            eff = np.array(model.effortLimit, dtype=float).reshape(-1)
            eff = np.where(np.isfinite(eff) & (eff > 0.0), eff, np.inf)
            self.torque_limits = readonly(eff)
        else:
            self.torque_limits = self._validated_limits(torque_limits)
        self.finger_dofs: tuple[tuple[int, ...], ...] = tuple(self._dofs_of_frame(fid) for fid in ids)
        if q_home is None:
            home = self.clip(pin.neutral(model))
        else:
            home = self._q(q_home, "q_home")
        self.q_home = readonly(home)

    # ---------------------------------------------------------------- constructors

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        fingertips: Sequence[str],
        fingertip_radii: ArrayLike | None = None,
        **kwargs: Any,
    ) -> Hand:
        """Load a hand from a URDF file (fixed base).

        Parameters
        ----------
        path : str or Path
            URDF file.
        fingertips : sequence of str
            Fingertip frame names (URDF link names), in finger order.
        fingertip_radii : float or sequence of float, optional
            Fingertip sphere radii, m.  Default: the radius of a
            ``<collision><sphere>`` of each fingertip link centred on the link
            origin; a ValueError names the link that has none.
        **kwargs
            ``torque_limits``, ``q_home``, ``name`` of :class:`Hand`.
        """
        model, tips, radii = load_hand_model(path, fingertips, fingertip_radii)
        return cls(model, tips, radii, **kwargs)

    @classmethod
    def salisbury(cls) -> Hand:
        """The bundled three-finger Salisbury (Stanford/JPL) style hand.

        Fingers ``finger1_tip``, ``finger2_tip`` and the opposing ``thumb_tip``;
        3 revolute joints each (roll, flexion, flexion); fingertip radius 10 mm.
        Palm normal +z, the two fingers on the +x side, the thumb on -x.  See
        ``robots/README.md`` for the sources of the dimensions (partly estimates).
        """
        q_home = np.tile([0.0, -0.3, 1.0], 3)
        return cls.from_urdf(
            salisbury_urdf_path(),
            ["finger1_tip", "finger2_tip", "thumb_tip"],
            q_home=q_home,
            name="salisbury_hand",
        )

    @classmethod
    def allegro(cls) -> Hand:
        """The Allegro right hand of ``example-robot-data`` (16 joints, 4 fingers).

        Fingers in order index ``link_3.0_tip``, middle ``link_7.0_tip``, ring
        ``link_11.0_tip``, thumb ``link_15.0_tip``; fingertip spheres of radius
        12 mm (from the URDF collision spheres).  The palm faces +x, the fingers
        extend along +z.  Torque limits are the URDF's effort limits (15 N*m per
        joint, well above what the real hand's motors deliver: set realistic
        ones with :meth:`with_torque_limits`).
        """
        model, tips, radii, q_home = allegro_model()
        return cls(model, tips, radii, q_home=q_home, name="allegro_right_hand")

    def with_torque_limits(self, limits: ArrayLike) -> Hand:
        """The same hand (model shared, fresh ``data``) with other torque limits.

        Parameters
        ----------
        limits : float or (nv,) array_like
            Positive, finite limits, N*m; a scalar applies to every joint.  Each within the
            physical range ``RANGES["torque_limit"]`` (docs/ranges.md), else ValueError.
        """
        return Hand(
            self.model,
            self.fingertip_frames,
            self.fingertip_radii,
            torque_limits=limits,
            q_home=self.q_home,
            name=self.name,
        )

    # ---------------------------------------------------------------- basics

    def __repr__(self) -> str:
        return f"Hand({self.name!r}, nq={self.nq}, nv={self.nv}, fingertips={list(self.fingertip_frames)!r})"

    @property
    def n_fingers(self) -> int:
        """Number of fingers k."""
        return len(self.fingertip_frames)

    @property
    def nq(self) -> int:
        """Size of a configuration q."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of joint velocities (and torques)."""
        return int(self.model.nv)

    @property
    def dof_names(self) -> tuple[str, ...]:
        """Name of the joint each velocity (torque) index belongs to, (nv,)."""
        names = [""] * self.nv
        for joint, name in zip(self.model.joints[1:], self.model.names[1:], strict=True):
            for k in range(joint.nv):
                names[joint.idx_v + k] = name if joint.nv == 1 else f"{name}[{k}]"
        return tuple(names)

    def clip(self, q: ArrayLike) -> NDArray[np.float64]:
        """q clipped to the joint position limits (where finite)."""
        q = self._q(q)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.inf)
        hi = np.where(np.isfinite(self.upper), self.upper, np.inf)
        return np.asarray(np.clip(q, lo, hi))

    def finger_index(self, finger: int | str) -> int:
        """Index of a finger given by index or fingertip frame name."""
        if isinstance(finger, str):
            if finger not in self.fingertip_frames:
                raise ValueError(
                    f"finger={finger!r}: not a fingertip frame; one of {list(self.fingertip_frames)!r}"
                )
            return self.fingertip_frames.index(finger)
        try:
            i = int(finger)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"finger={finger!r}: must be an index or a fingertip frame name") from exc
        if not 0 <= i < self.n_fingers or i != finger:
            raise ValueError(f"finger={finger!r}: must be an integer in [0, {self.n_fingers})")
        return i

    def _q(self, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
        if isinstance(q, str | bytes):
            raise ValueError(f"{name}={shown(q)}: must be {self.nq} finite numbers")
        try:
            arr = np.array(q, dtype=float).reshape(-1)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{name}={shown(q)}: must be {self.nq} finite numbers") from exc
        if arr.shape != (self.nq,) or not np.isfinite(arr).all():
            raise ValueError(f"{name}: must be {self.nq} finite numbers, got shape {arr.shape}")
        return arr

    def _validated_limits(self, limits: ArrayLike) -> NDArray[np.float64]:
        try:
            arr = np.array(limits, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"torque_limits={shown(limits)}: must be {self.nv} finite numbers > 0") from exc
        if arr.ndim == 0:
            arr = np.full(self.nv, float(arr))
        arr = arr.reshape(-1) if arr.ndim == 1 else arr
        if arr.shape != (self.nv,):
            raise ValueError(
                f"torque_limits: must have length nv={self.nv} (one per joint), got shape {arr.shape}"
            )
        bad = ~np.isfinite(arr) | (arr <= 0.0)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise ValueError(
                f"torque_limits[{j}]={shown(arr[j])}: every torque limit must be finite and > 0 (N*m)"
            )
        for j, limit in enumerate(arr.tolist()):
            within_range(f"torque_limits[{j}]", limit, "torque_limit")
        return readonly(arr.copy())

    def _dofs_of_frame(self, fid: int) -> tuple[int, ...]:
        joint = self.model.frames[fid].parentJoint
        dofs: list[int] = []
        for j in self.model.supports[joint]:
            if j == 0:
                continue
            jm = self.model.joints[j]
            dofs.extend(range(jm.idx_v, jm.idx_v + jm.nv))
        return tuple(dofs)

    # ---------------------------------------------------------------- kinematics

    def state(self, q: ArrayLike) -> HandState:
        """The kinematic state at q: forward kinematics run once, then queried.

        The last state is kept: the hand's methods called with the same q (a control
        tick's fingertip placements for sensing, then its torque map for planning) share
        one forward pass.  The state holds copies, so it stays valid after the hand has
        moved on (see :mod:`graspopt.robot.state`).

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        """
        qq = self._q(q)
        last = self._state
        if last is not None and same_bits(last.q, qq):
            return last
        self._state = HandState.compute(self.model, self.data, self.fingertip_frame_ids, qq)
        return self._state

    def fingertip_placements(self, q: ArrayLike) -> list[pin.SE3]:
        """World placements (pinocchio.SE3) of the fingertip frames at q."""
        return self.state(q).fingertip_placements()

    def fingertip_positions(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 3) world positions of the fingertip frame origins (sphere centres), m."""
        return np.array(self.state(q).fingertip_positions)

    def fingertip_rotations(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 3, 3) world orientations of the fingertip frames."""
        return np.array(self.state(q).fingertip_rotations)

    def fingertip_jacobians(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 6, nv) LOCAL_WORLD_ALIGNED Jacobians of the fingertip frame origins."""
        return np.array(self.state(q).fingertip_jacobians)

    def contact_jacobian(
        self, q: ArrayLike, finger: int | str, point_world: ArrayLike
    ) -> NDArray[np.float64]:
        """6 x nv Jacobian of a point rigidly attached to a fingertip.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        finger : int or str
            Finger index or fingertip frame name.
        point_world : (3,) array_like
            The point (e.g. the contact point) at configuration q, world frame, m.

        Returns
        -------
        (6, nv) numpy.ndarray
            LOCAL_WORLD_ALIGNED: rows 0-2 the point's linear velocity, rows 3-5
            the fingertip's angular velocity, world axes.  J^T [f; m] are the
            joint torques that balance a wrench (f, m about the point) applied
            by the fingertip at the point.
        """
        i = self.finger_index(finger)
        return self.state(q).contact_jacobian(i, point_world)

    def contact_jacobians(self, q: ArrayLike, points_world: ArrayLike) -> NDArray[np.float64]:
        """(k, 6, nv) Jacobians of one point per finger (see :meth:`contact_jacobian`)."""
        return self.state(q).contact_jacobians(points_world)

    # ---------------------------------------------------------------- statics

    def wrench_torques(
        self,
        q: ArrayLike,
        points_world: ArrayLike,
        forces_world: ArrayLike,
        moments_world: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """tau = sum_i J_i^T [f_i; m_i] for wrenches the fingers apply at given points.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        points_world : (k, 3) array_like
            Application point on each finger, world frame, m.
        forces_world : (k, 3) array_like
            Force finger i applies on the object, N.
        moments_world : (k, 3) array_like, optional
            Moment finger i applies on the object about its point, N*m.

        Returns
        -------
        (nv,) numpy.ndarray
            Actuator torques, N*m.
        """
        return self.state(q).wrench_torques(points_world, forces_world, moments_world)

    def joint_torques(self, q: ArrayLike, plan: Any) -> NDArray[np.float64]:
        """Actuator torques that make the fingers exert a plan on the object.

        tau = sum_i J_i(q)^T [f_i; m_i], J_i the Jacobian of contact point i
        (``plan.grasp.positions[i]``) on finger i.  The hand's own weight is not
        included: add :meth:`gravity_torques`.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        plan
            Any object with ``forces_world`` (k, 3) N, ``moments_world``
            (k, 3) N*m (what finger i applies on the object; may be None) and
            ``grasp`` (a :class:`~graspopt.grasp.Grasp`, contact i on finger i).

        Returns
        -------
        (nv,) numpy.ndarray
            Joint torques, N*m.
        """
        grasp = getattr(plan, "grasp", None)
        if not hasattr(plan, "forces_world") or not isinstance(grasp, Grasp):
            raise ValueError(f"plan={shown(plan)}: must have grasp (a Grasp), forces_world and moments_world "
                             "(a graspopt.ForcePlan)")
        check_grasp(grasp, self.n_fingers)
        return self.wrench_torques(q, grasp.positions, plan.forces_world, getattr(plan, "moments_world", None))

    def torque_map(self, q: ArrayLike, grasp: Grasp) -> NDArray[np.float64]:
        """Matrix T (nv, grasp.n_vars) with tau = T @ c for the stacked local contact vector c.

        c stacks each contact's local coordinates (f_t1, f_t2, f_n[, m]) as in
        :mod:`graspopt.grasp`; block i of T is J_i^T W_i, where W_i maps c_i to
        the wrench [f_i; m_i n_i] at contact point i.  So ``T @ c`` equals
        :meth:`joint_torques` of the plan with ``grasp.world_wrenches(c)``, and
        |T c| <= torque_limits are linear constraints on c.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        grasp : Grasp
            Contact i is on finger i.

        Returns
        -------
        (nv, n_vars) numpy.ndarray
            N*m per N (force coordinates) or per N*m (torsional moment).
        """
        return self.state(q).torque_map(grasp)

    def gravity_torques(self, q: ArrayLike, gravity: ArrayLike | None = None) -> NDArray[np.float64]:
        """Joint torques g(q) that hold the hand's own weight, N*m.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad.
        gravity : (3,) array_like, optional
            Gravity acceleration in the hand's base (world) frame, m/s^2.
            Default: the model's, [0, 0, -9.81].

        Notes
        -----
        Total actuator torque to hold a grasp statically is
        ``joint_torques(q, plan) + gravity_torques(q)``.
        """
        qq = self._q(q)
        if gravity is None:
            return np.array(pin.computeGeneralizedGravity(self.model, self.data, qq))
        g = vector3("gravity", gravity)
        saved = pin.Motion(self.model.gravity)
        try:
            self.model.gravity = pin.Motion(g, np.zeros(3))
            return np.array(pin.computeGeneralizedGravity(self.model, self.data, qq))
        finally:
            self.model.gravity = saved

    # ---------------------------------------------------------------- grasps

    def fingertip_gaps(self, q: ArrayLike, obj: Shape) -> NDArray[np.float64]:
        """(k,) signed distance from each fingertip sphere's surface to the object, m.

        > 0: gap, < 0: penetration (sphere-centre signed distance minus radius).
        """
        check_shape(obj)
        centres = self.fingertip_positions(q)
        return np.array([obj.project(c)[2] for c in centres]) - self.fingertip_radii

    def grasp(
        self,
        q: ArrayLike,
        obj: Shape,
        *,
        tol: float | None = 1e-3,
        origin: ArrayLike | None = None,
        **contact_params: Any,
    ) -> Grasp:
        """The grasp the fingertips make on ``obj`` at configuration q.

        Contact i is where fingertip sphere i touches the object: the object's
        surface point closest to the sphere centre, with the object's inward
        normal there.

        Parameters
        ----------
        q : (nq,) array_like
            Joint configuration, rad (e.g. from :meth:`grasp_configuration`).
        obj : Sphere, Cylinder, Box or another Shape
            The grasped object.
        tol : float or None, default 1e-3
            Largest |gap| (m) accepted between a fingertip surface and the
            object; None accepts any.
        origin : (3,) array_like, optional
            Moment origin of the grasp, m.  Default: ``obj.center``.
        **contact_params
            Passed to every :class:`~graspopt.contact.Contact` (``mu``,
            ``f_nom``, ``f_crush``, ``torsion``, ``model``, ...).  A list or
            tuple value gives one value per finger.  Each contact is named after
            its fingertip frame (:attr:`fingertip_frames`) unless ``name`` (one
            per finger) says otherwise.

        Raises
        ------
        ValueError
            If a fingertip is farther than ``tol`` from the object surface, or a
            per-finger list has the wrong length.
        """
        check_shape(obj)
        if tol is not None:
            tol = finite_number("tol", tol)
        return fingertip_grasp(self, q, obj, tol=tol, origin=origin, contact_params=contact_params)

    def grasp_configuration(
        self,
        obj: Shape,
        q0: ArrayLike | None = None,
        *,
        tol: float = 1e-6,
        max_iter: int = 300,
        damping: float = 1e-3,
        max_step: float = 0.2,
        return_info: bool = False,
    ) -> Any:
        """Joint configuration that puts every fingertip surface on the object.

        Damped least squares on the k scalar residuals e_i = sd(c_i) - r_i,
        the signed distance from fingertip sphere i (centre c_i, radius r_i)
        to the object surface; the row of e_i is n_i^T J_i, n_i the outward
        normal at the point of the object closest to c_i.  Each step is thus
        the smallest joint motion that moves every fingertip centre towards
        the object's offset surface along the local normal: each fingertip
        lands near the projection of where it starts, so ``q0`` (a pre-shape
        with the fingers around the object) decides where the contacts are.
        Joints stay within their limits: a joint at a limit is frozen while the
        step would push it further.  Only the fingertip spheres are considered,
        not collisions of other links with the object or each other.

        Parameters
        ----------
        obj : Sphere, Cylinder, Box or another Shape
            The object.
        q0 : (nq,) array_like, optional
            Start configuration; default ``q_home``.
        tol : float, default 1e-6
            Required max |e_i|, m.
        max_iter : int, default 300
            Iteration limit.
        damping : float, default 1e-3
            DLS damping lambda, m (added as lambda^2 to J J^T).
        max_step : float, default 0.2
            Largest joint change per iteration, rad.
        return_info : bool, default False
            Also return a dict ``{"iterations", "residuals"}``.

        Returns
        -------
        q : numpy.ndarray
            (nq,) configuration (and the info dict if ``return_info``).

        Raises
        ------
        GraspConfigurationError
            When the residuals stay above ``tol`` (out of reach, joint limits);
            the message names the worst finger and its residual distance.
        """
        check_shape(obj)
        q = self.clip(self.q_home if q0 is None else self._q(q0, "q0"))
        tol, damping, max_step = positive("tol", tol, "m"), finite_number("damping", damping), \
            positive("max_step", max_step, "rad")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer):
            raise ValueError(f"max_iter={shown(max_iter)}: must be an integer >= 1")
        if not (tol > 0.0 and max_iter >= 1 and damping >= 0.0 and max_step > 0.0):
            raise ValueError(
                f"tol={shown(tol)}, max_iter={shown(max_iter)}, damping={shown(damping)}, max_step={shown(max_step)}: "
                "need tol > 0, max_iter >= 1, damping >= 0, max_step > 0"
            )
        q, iterations, residuals = place_fingertips(self, obj, q, tol=tol, max_iter=int(max_iter), damping=damping,
                                                    max_step=max_step)
        if return_info:
            return q, {"iterations": iterations, "residuals": residuals}
        return q
