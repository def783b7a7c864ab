"""Grasped objects: solid shapes that answer the closest-point query a grasp needs.

:meth:`graspopt.robot.Hand.grasp` and :meth:`~graspopt.robot.Hand.grasp_configuration`
ask an object one thing, :meth:`Shape.project`: the surface point closest to a
fingertip centre, the outward unit normal there and the signed distance (m).  A
contact ``normal`` is the object's *inward* normal, the negative of the one a
shape reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import direction3, point3, positive, readonly, shown, vector3, within_range

__all__ = ["Box", "Cylinder", "Shape", "Sphere", "check_shape"]

_EPS = 1e-12


def _length(name: str, value: Any) -> float:
    """A radius or height, m: > 0, and within the physical range of object sizes (``RANGES["object_size"]``)."""
    return within_range(name, positive(name, value, "m"), "object_size")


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
        object.__setattr__(self, "center", readonly(point3("center", self.center)))
        object.__setattr__(self, "radius", _length("radius", self.radius))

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
        set_(self, "center", readonly(point3("center", self.center)))
        set_(self, "axis", readonly(direction3("axis", self.axis, _EPS)))
        set_(self, "radius", _length("radius", self.radius))
        set_(self, "height", _length("height", self.height))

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
        set_(self, "center", readonly(point3("center", self.center)))
        try:
            rot = np.array(self.rotation, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"rotation={shown(self.rotation)}: must be a 3x3 rotation matrix") from exc
        if (
            rot.shape != (3, 3)
            or not np.all(np.isfinite(rot))
            or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6)
            or np.linalg.det(rot) < 0.0
        ):
            raise ValueError(
                f"rotation={shown(self.rotation)}: must be a 3x3 rotation matrix "
                "(orthonormal columns, determinant +1)"
            )
        set_(self, "rotation", readonly(rot))
        size = vector3("size", self.size)
        if np.any(size <= 0.0):
            raise ValueError(f"size={shown(self.size)}: every edge length must be > 0 (m)")
        for i, edge in enumerate(size.tolist()):
            within_range(f"size[{i}]", edge, "object_size")
        set_(self, "size", readonly(size))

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


def check_shape(obj: Any) -> None:
    """ValueError unless ``obj`` is a Shape (a ``center`` and a callable ``project``)."""
    if not (callable(getattr(obj, "project", None)) and hasattr(obj, "center")):
        raise ValueError(f"obj={shown(obj)}: must be a Shape (Sphere, Cylinder, Box, or an object with "
                         "center and project(point))")
