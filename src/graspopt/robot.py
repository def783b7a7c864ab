"""Robot hands: fingertip kinematics, contact Jacobians, joint torques, grasps on shapes.

A :class:`Hand` is a thin layer over a :class:`pinocchio.Model`: one fingertip
frame per finger, each fingertip modelled as a sphere of radius
``fingertip_radii[i]`` centred on the origin of its frame.

Conventions (docs/conventions.md): SI units (m, rad, N, N*m); the world frame
is the model's base frame.  Jacobians are LOCAL_WORLD_ALIGNED: they map joint
velocities to the twist [v; w] of a point on the finger, both in world axes,
v the velocity of that point.  Joint torques are

    tau = sum_i J_i(q)^T [f_i; m_i n_i],

with J_i the Jacobian of contact point i on finger i and [f_i; m_i n_i] what
finger i applies on the object: tau is what the actuators must apply so that
the fingers exert the plan (the hand's own weight is separate, see
:meth:`Hand.gravity_torques`).  A contact ``normal`` is the object's *inward*
normal; shapes report their *outward* normal.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import positive, read_bounded, vector3
from graspopt.contact import Contact
from graspopt.exceptions import GraspOptError
from graspopt.grasp import Grasp, skew

__all__ = [
    "Box",
    "Cylinder",
    "GraspConfigurationError",
    "Hand",
    "Shape",
    "Sphere",
    "salisbury_urdf_path",
]

_EPS = 1e-12
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class GraspConfigurationError(GraspOptError):
    """Inverse kinematics could not bring every fingertip onto the object.

    Attributes
    ----------
    finger : int
        Index of the worst finger (in ``Hand.fingertip_frames`` order).
    frame : str
        Its fingertip frame name.
    residual : float
        Its residual, m: signed distance from the fingertip surface to the
        object surface (> 0: gap, < 0: penetration).
    q : numpy.ndarray
        The last joint configuration reached.
    residuals : numpy.ndarray
        Residuals of all fingers, m.
    """

    def __init__(
        self,
        message: str,
        *,
        finger: int,
        frame: str,
        residual: float,
        q: NDArray[np.float64],
        residuals: NDArray[np.float64],
    ) -> None:
        super().__init__(message)
        self.finger = finger
        self.frame = frame
        self.residual = residual
        self.q = q
        self.residuals = residuals


# --------------------------------------------------------------------------- shapes


def _frozen(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    arr.flags.writeable = False
    return arr


class Shape(Protocol):
    """What :meth:`Hand.grasp` and :meth:`Hand.grasp_configuration` need of an object."""

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre of the object, world frame, m."""
        ...

    def project(self, point: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Closest surface point (3,), outward unit normal (3,), signed distance (m)."""
        ...


class _ShapeMethods:
    """Derived queries shared by the shapes, all built on ``project``."""

    def project(self, point: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        raise NotImplementedError

    def signed_distance(self, point: ArrayLike) -> float:
        """Signed distance from ``point`` (3,) to the surface, m: > 0 outside, < 0 inside."""
        return self.project(point)[2]

    def closest_point(self, point: ArrayLike) -> NDArray[np.float64]:
        """The surface point (3,) closest to ``point``, world frame, m."""
        return self.project(point)[0]

    def normal(self, point: ArrayLike) -> NDArray[np.float64]:
        """Outward unit normal (3,) at :meth:`closest_point` of ``point``.

        Off the surface it is the gradient of the signed distance at ``point``
        (so it is also defined at edges and corners).  The contact normal of
        graspopt (inward) is its negative.
        """
        return self.project(point)[1]


@dataclass(frozen=True, eq=False, init=False)
class Sphere(_ShapeMethods):
    """A sphere.

    Parameters
    ----------
    center : (3,) array_like
        Centre, world frame, m.
    radius : float
        Radius, m, > 0.
    """

    center: NDArray[np.float64]
    radius: float

    def __init__(self, center: ArrayLike, radius: float) -> None:
        # typed entry point (array_like in, validated arrays stored by __post_init__)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", radius)
        self.__post_init__()

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _frozen(vector3("center", self.center)))
        object.__setattr__(self, "radius", positive("radius", self.radius, "m"))

    def project(self, point: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Closest surface point (3,), outward unit normal (3,), signed distance (m)."""
        v = vector3("point", point) - self.center
        r = float(np.linalg.norm(v))
        u = v / r if r > _EPS else np.array([0.0, 0.0, 1.0])
        return self.center + self.radius * u, u, r - self.radius


@dataclass(frozen=True, eq=False, init=False)
class Cylinder(_ShapeMethods):
    """A solid circular cylinder with flat caps.

    Parameters
    ----------
    center : (3,) array_like
        Centre (midpoint of the axis segment), world frame, m.
    axis : (3,) array_like
        Axis direction, normalised on input.
    radius : float
        Radius, m, > 0.
    height : float
        Length along the axis, cap to cap, m, > 0.
    """

    center: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius: float
    height: float

    def __init__(self, center: ArrayLike, axis: ArrayLike, radius: float, height: float) -> None:
        # typed entry point (array_like in, validated arrays stored by __post_init__)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "height", height)
        self.__post_init__()

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "center", _frozen(vector3("center", self.center)))
        axis = vector3("axis", self.axis)
        norm = float(np.linalg.norm(axis))
        if norm < _EPS:
            raise ValueError(f"axis={self.axis!r}: must be a non-zero vector")
        set_(self, "axis", _frozen(axis / norm))
        set_(self, "radius", positive("radius", self.radius, "m"))
        set_(self, "height", positive("height", self.height, "m"))

    def project(self, point: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Closest surface point (3,), outward unit normal (3,), signed distance (m)."""
        p = vector3("point", point)
        a, big_r, half = self.axis, self.radius, 0.5 * self.height
        v = p - self.center
        h = float(v @ a)
        rho = v - h * a
        r = float(np.linalg.norm(rho))
        if r > _EPS:
            u = rho / r
        else:  # on the axis: any radial direction
            u = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
            u /= np.linalg.norm(u)
        s = 1.0 if h >= 0.0 else -1.0
        dr, dh = r - big_r, abs(h) - half
        if dr > 0.0 or dh > 0.0:  # outside: clamp radially and axially
            closest = self.center + np.clip(h, -half, half) * a + min(r, big_r) * u
            diff = p - closest
            dist = float(np.linalg.norm(diff))
            if dist > _EPS:
                return closest, diff / dist, dist
        if dr >= dh:  # nearest feature: the side
            return self.center + h * a + big_r * u, u, max(dr, dh)
        return self.center + s * half * a + rho, s * a, max(dr, dh)


@dataclass(frozen=True, eq=False, init=False)
class Box(_ShapeMethods):
    """A solid rectangular box.

    Parameters
    ----------
    center : (3,) array_like
        Centre, world frame, m.
    rotation : (3, 3) array_like
        Orientation: its columns are the box axes in the world frame (a
        rotation matrix, orthonormal with determinant +1).
    size : (3,) array_like
        Full edge lengths along the box axes, m, each > 0 (as URDF ``<box size>``).
    """

    center: NDArray[np.float64]
    rotation: NDArray[np.float64]
    size: NDArray[np.float64]

    def __init__(self, center: ArrayLike, rotation: ArrayLike, size: ArrayLike) -> None:
        # typed entry point (array_like in, validated arrays stored by __post_init__)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "size", size)
        self.__post_init__()

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "center", _frozen(vector3("center", self.center)))
        try:
            rot = np.array(self.rotation, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"rotation={self.rotation!r}: must be a 3x3 rotation matrix") from exc
        if (
            rot.shape != (3, 3)
            or not np.all(np.isfinite(rot))
            or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6)
            or np.linalg.det(rot) < 0.0
        ):
            raise ValueError(
                f"rotation={self.rotation!r}: must be a 3x3 rotation matrix "
                "(orthonormal columns, determinant +1)"
            )
        set_(self, "rotation", _frozen(rot))
        size = vector3("size", self.size)
        if np.any(size <= 0.0):
            raise ValueError(f"size={self.size!r}: every edge length must be > 0 (m)")
        set_(self, "size", _frozen(size))

    def project(self, point: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Closest surface point (3,), outward unit normal (3,), signed distance (m)."""
        p = vector3("point", point)
        rot, half = self.rotation, 0.5 * self.size
        local = rot.T @ (p - self.center)
        d = np.abs(local) - half
        if np.any(d > 0.0):
            closest_l = np.clip(local, -half, half)
            diff = local - closest_l
            dist = float(np.linalg.norm(diff))
            if dist > _EPS:
                return self.center + rot @ closest_l, rot @ (diff / dist), dist
        k = int(np.argmax(d))  # nearest face
        s = 1.0 if local[k] >= 0.0 else -1.0
        closest_l = local.copy()
        closest_l[k] = s * half[k]
        n_l = np.zeros(3)
        n_l[k] = s
        return self.center + rot @ closest_l, rot @ n_l, float(d[k])


# --------------------------------------------------------------------------- hand


def salisbury_urdf_path() -> Path:
    """Path of the bundled Salisbury-style hand URDF (``graspopt/data/salisbury_hand.urdf``)."""
    return Path(str(importlib.resources.files("graspopt") / "data" / "salisbury_hand.urdf"))


#: Largest URDF file read, bytes (the Allegro hand's is ~30 kB; meshes are separate files).
MAX_URDF_BYTES = 16 << 20


def _read_urdf(path: Path) -> Any:
    """The parsed XML root of a URDF file, or ValueError: bounded size, no DTD entities.

    defusedxml refuses entity declarations and external references (billion laughs,
    XXE) before anything expands; the file is checked here before Pinocchio reads it.
    """
    try:
        raw = read_bounded(path, MAX_URDF_BYTES)
    except ValueError as exc:
        raise ValueError(f"path={str(path)!r}: URDF file: {exc}") from None
    try:
        return SafeET.fromstring(raw)
    except Exception as exc:  # ParseError and defusedxml's EntitiesForbidden / DTDForbidden...
        raise ValueError(f"path={str(path)!r}: not a well-formed URDF without entity declarations "
                         f"({type(exc).__name__}: {str(exc)[:120]})") from None


def _sphere_radii_from_urdf(root: Any, links: Sequence[str]) -> list[float | None]:
    """Radius of a collision sphere centred on each named link's origin, or None."""
    out: list[float | None] = []
    for name in links:
        radius: float | None = None
        for link in root.iter("link"):
            if link.get("name") != name:
                continue
            for col in link.iter("collision"):
                sphere = col.find("geometry/sphere")
                if sphere is None:
                    continue
                origin = col.find("origin")
                xyz = [0.0, 0.0, 0.0]
                if origin is not None and origin.get("xyz"):
                    xyz = [float(x) for x in origin.get("xyz", "").split()]
                if np.allclose(xyz, 0.0, atol=1e-9):
                    radius = float(sphere.get("radius", "nan"))
                    break
        out.append(radius)
    return out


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
        The model and its work space (methods overwrite ``data``).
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
        self.name = name or model.name
        if isinstance(fingertips, str):
            fingertips = [fingertips]
        frames = tuple(str(f) for f in fingertips)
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
        radii = np.array(
            [fingertip_radii] * k if np.ndim(fingertip_radii) == 0 else fingertip_radii,
            dtype=float,
        ).reshape(-1)
        if radii.shape != (k,) or not np.all(np.isfinite(radii)) or np.any(radii <= 0.0):
            raise ValueError(
                f"fingertip_radii={fingertip_radii!r}: must be {k} finite radii > 0 (m), one per fingertip"
            )
        self.fingertip_radii = _frozen(radii)
        self.lower = _frozen(np.array(model.lowerPositionLimit, dtype=float))
        self.upper = _frozen(np.array(model.upperPositionLimit, dtype=float))
        if torque_limits is None:
            eff = np.array(model.effortLimit, dtype=float).reshape(-1)
            eff = np.where(np.isfinite(eff) & (eff > 0.0), eff, np.inf)
            self.torque_limits = _frozen(eff)
        else:
            self.torque_limits = self._validated_limits(torque_limits)
        self.finger_dofs: tuple[tuple[int, ...], ...] = tuple(self._dofs_of_frame(fid) for fid in ids)
        if q_home is None:
            home = self.clip(pin.neutral(model))
        else:
            home = self._q(q_home, "q_home")
        self.q_home = _frozen(home)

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
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"path={str(path)!r}: no such URDF file")
        root = _read_urdf(path)
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f"path={str(path)!r}: Pinocchio cannot build a model from it ({str(exc)[:200]})") from None
        for f in [fingertips] if isinstance(fingertips, str) else fingertips:
            if not model.existFrame(f):
                raise ValueError(f"fingertips: frame {f!r} is not in {str(path)!r}")
        if fingertip_radii is None:
            found = _sphere_radii_from_urdf(root, list(fingertips))
            missing = [f for f, r in zip(fingertips, found, strict=True) if r is None]
            if missing:
                raise ValueError(
                    f"fingertip_radii=None: links {missing!r} of {str(path)!r} have no collision "
                    "sphere centred on their origin; pass fingertip_radii (m)"
                )
            fingertip_radii = [float(r) for r in found]  # type: ignore[arg-type]
        return cls(model, fingertips, fingertip_radii, **kwargs)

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
        import example_robot_data

        robot = example_robot_data.load("allegro_right_hand")
        tips = ["link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"]
        radii = _sphere_radii_from_urdf(_read_urdf(Path(robot.urdf)), tips)
        if any(r is None for r in radii):
            raise ValueError(f"allegro: fingertip collision spheres not found in {robot.urdf!r}")
        model = robot.model
        q_home = np.zeros(model.nq)
        for j, value in {
            "joint_1.0": 0.5,
            "joint_2.0": 0.6,
            "joint_3.0": 0.5,
            "joint_5.0": 0.5,
            "joint_6.0": 0.6,
            "joint_7.0": 0.5,
            "joint_9.0": 0.5,
            "joint_10.0": 0.6,
            "joint_11.0": 0.5,
            "joint_12.0": 1.2,
            "joint_13.0": 0.6,
            "joint_14.0": 0.6,
            "joint_15.0": 0.6,
        }.items():
            q_home[model.joints[model.getJointId(j)].idx_q] = value
        return cls(
            model,
            tips,
            [float(r) for r in radii if r is not None],
            q_home=q_home,
            name="allegro_right_hand",
        )

    def with_torque_limits(self, limits: ArrayLike) -> Hand:
        """The same hand (model shared, fresh ``data``) with other torque limits.

        Parameters
        ----------
        limits : float or (nv,) array_like
            Positive, finite limits, N*m; a scalar applies to every joint.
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
        except (TypeError, ValueError) as exc:
            raise ValueError(f"finger={finger!r}: must be an index or a fingertip frame name") from exc
        if not 0 <= i < self.n_fingers or i != finger:
            raise ValueError(f"finger={finger!r}: must be an integer in [0, {self.n_fingers})")
        return i

    def _q(self, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
        try:
            arr = np.array(q, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}={q!r}: must be {self.nq} finite numbers") from exc
        if arr.shape != (self.nq,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: must be {self.nq} finite numbers, got shape {arr.shape}")
        return arr

    def _validated_limits(self, limits: ArrayLike) -> NDArray[np.float64]:
        try:
            arr = np.array(limits, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"torque_limits={limits!r}: must be {self.nv} finite numbers > 0") from exc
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
                f"torque_limits[{j}]={arr[j]!r}: every torque limit must be finite and > 0 (N*m)"
            )
        return _frozen(arr.copy())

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

    def _update(self, q: NDArray[np.float64], jacobians: bool) -> None:
        if jacobians:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def fingertip_placements(self, q: ArrayLike) -> list[pin.SE3]:
        """World placements (pinocchio.SE3) of the fingertip frames at q."""
        self._update(self._q(q), jacobians=False)
        return [pin.SE3(self.data.oMf[f]) for f in self.fingertip_frame_ids]

    def fingertip_positions(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 3) world positions of the fingertip frame origins (sphere centres), m."""
        self._update(self._q(q), jacobians=False)
        return np.array([self.data.oMf[f].translation for f in self.fingertip_frame_ids])

    def fingertip_rotations(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 3, 3) world orientations of the fingertip frames."""
        self._update(self._q(q), jacobians=False)
        return np.array([self.data.oMf[f].rotation for f in self.fingertip_frame_ids])

    def fingertip_jacobians(self, q: ArrayLike) -> NDArray[np.float64]:
        """(k, 6, nv) LOCAL_WORLD_ALIGNED Jacobians of the fingertip frame origins."""
        self._update(self._q(q), jacobians=True)
        return np.array(
            [pin.getFrameJacobian(self.model, self.data, f, _LWA) for f in self.fingertip_frame_ids]
        )

    def _point_jacobian(self, fid: int, point: NDArray[np.float64]) -> NDArray[np.float64]:
        # after _update(q, jacobians=True): shift the frame Jacobian from the frame
        # origin o to point p, v_p = v_o + w x (p - o)
        J = np.array(pin.getFrameJacobian(self.model, self.data, fid, _LWA))
        J[:3] -= skew(point - self.data.oMf[fid].translation) @ J[3:]
        return J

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
        p = vector3("point_world", point_world)
        self._update(self._q(q), jacobians=True)
        return self._point_jacobian(self.fingertip_frame_ids[i], p)

    def contact_jacobians(self, q: ArrayLike, points_world: ArrayLike) -> NDArray[np.float64]:
        """(k, 6, nv) Jacobians of one point per finger (see :meth:`contact_jacobian`)."""
        pts = self._points(points_world)
        self._update(self._q(q), jacobians=True)
        return np.array(
            [self._point_jacobian(f, p) for f, p in zip(self.fingertip_frame_ids, pts, strict=True)]
        )

    def _points(self, points: ArrayLike, name: str = "points_world") -> NDArray[np.float64]:
        arr = np.asarray(points, dtype=float)
        if arr.shape != (self.n_fingers, 3) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"{name}: must be ({self.n_fingers}, 3) finite numbers, one per finger, got shape {arr.shape}"
            )
        return arr

    # ---------------------------------------------------------------- statics

    def _check_grasp(self, grasp: Grasp) -> None:
        if len(grasp) != self.n_fingers:
            raise ValueError(
                f"grasp: has {len(grasp)} contacts but the hand has {self.n_fingers} fingers "
                "(contact i is finger i)"
            )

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
        pts = self._points(points_world)
        f = self._points(forces_world, "forces_world")
        m = np.zeros_like(f) if moments_world is None else self._points(moments_world, "moments_world")
        J = self.contact_jacobians(q, pts)
        return np.einsum("kij,ki->j", J, np.hstack((f, m)))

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
        grasp = plan.grasp
        self._check_grasp(grasp)
        return self.wrench_torques(q, grasp.positions, plan.forces_world, plan.moments_world)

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
        self._check_grasp(grasp)
        J = self.contact_jacobians(q, grasp.positions)
        T = np.zeros((self.nv, grasp.n_vars))
        for i, (c, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
            T[:, j : j + 3] = J[i, :3].T @ c.frame
            if c.is_soft:
                T[:, j + 3] = J[i, 3:].T @ c.normal
        return T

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
            tuple value gives one value per finger.

        Raises
        ------
        ValueError
            If a fingertip is farther than ``tol`` from the object surface, or a
            per-finger list has the wrong length.
        """
        k = self.n_fingers
        per_finger: list[dict[str, Any]] = [{} for _ in range(k)]
        for key, value in contact_params.items():
            if key in ("position", "normal"):
                raise ValueError(f"{key}: set by the hand's kinematics, not a contact parameter")
            if isinstance(value, list | tuple | np.ndarray):
                if len(value) != k:
                    raise ValueError(f"{key}={value!r}: a per-finger list needs {k} values, got {len(value)}")
                for i in range(k):
                    per_finger[i][key] = value[i]
            else:
                for i in range(k):
                    per_finger[i][key] = value
        centres = self.fingertip_positions(q)
        contacts = []
        for i, c in enumerate(centres):
            point, n_out, dist = obj.project(c)
            gap = dist - float(self.fingertip_radii[i])
            if tol is not None and abs(gap) > tol:
                raise ValueError(
                    f"q: fingertip {i} ({self.fingertip_frames[i]!r}) is {gap * 1e3:+.3f} mm from "
                    f"the object surface; |gap| must be <= tol={tol * 1e3:.3f} mm "
                    "(use grasp_configuration)"
                )
            contacts.append(Contact(position=point, normal=-n_out, **per_finger[i]))
        return Grasp(contacts, obj.center if origin is None else origin)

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
        q = self.clip(self.q_home if q0 is None else self._q(q0, "q0"))
        if not (tol > 0.0 and max_iter >= 1 and damping >= 0.0 and max_step > 0.0):
            raise ValueError(
                f"tol={tol!r}, max_iter={max_iter!r}, damping={damping!r}, max_step={max_step!r}: "
                "need tol > 0, max_iter >= 1, damping >= 0, max_step > 0"
            )
        radii = self.fingertip_radii
        k, nv = self.n_fingers, self.nv
        lam2 = damping * damping
        it = 0
        e = np.zeros(k)
        for it in range(max_iter + 1):
            self._update(q, jacobians=True)
            A = np.zeros((k, nv))
            for i, fid in enumerate(self.fingertip_frame_ids):
                c = self.data.oMf[fid].translation
                _, n_out, dist = obj.project(c)
                e[i] = dist - radii[i]
                A[i] = n_out @ pin.getFrameJacobian(self.model, self.data, fid, _LWA)[:3]
            if np.max(np.abs(e)) <= tol or it == max_iter:
                break
            free = np.ones(nv, dtype=bool)
            dq = np.zeros(nv)
            for _ in range(nv + 1):
                Af = A * free
                dq = -Af.T @ np.linalg.solve(Af @ Af.T + lam2 * np.eye(k), e)
                if self.nq != nv:  # limits are per q; only handled when q and v align
                    break
                push_low = (q <= self.lower + 1e-12) & (dq < 0.0) & free
                push_up = (q >= self.upper - 1e-12) & (dq > 0.0) & free
                blocked = push_low | push_up
                if not np.any(blocked):
                    break
                free &= ~blocked
            step = float(np.max(np.abs(dq)))
            if step > max_step:
                dq *= max_step / step
            q = self.clip(pin.integrate(self.model, q, dq))
        worst = int(np.argmax(np.abs(e)))
        if abs(e[worst]) > tol:
            raise GraspConfigurationError(
                f"grasp_configuration: finger {worst} ({self.fingertip_frames[worst]!r}) is "
                f"{e[worst] * 1e3:+.4f} mm from the object surface after {it} iterations "
                f"(tol {tol * 1e3:.4f} mm): object out of reach or joint limits bind; "
                "move the object or give another q0",
                finger=worst,
                frame=self.fingertip_frames[worst],
                residual=float(e[worst]),
                q=q,
                residuals=e.copy(),
            )
        if return_info:
            return q, {"iterations": it, "residuals": e.copy()}
        return q
