"""Fingertip sensing surfaces: the sphere, the ellipsoid and the paper's capsule, in the sensor frame.

Each surface knows its geometry (implicit function, outward normal, surface
samples) and inverts a batch of F/T readings on itself (:meth:`SphereTip.solve`,
by the closed forms of :mod:`graspopt.sensing.inversion`).  Lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import cross
from graspopt._validate import (
    MAX_MAGNITUDE,
    direction3,
    float_array,
    plannable,
    point3,
    positive,
    readonly,
    shown,
    vector3,
)
from graspopt.sensing.inversion import SensingStatus, solve_cylinder_side, solve_ellipsoid, unit_rows

__all__ = ["CapsulePiece", "CapsuleTip", "EllipsoidTip", "FingertipSurface", "SphereTip"]

FloatArray = NDArray[np.float64]

# Relative tolerance (times the capsule radius) with which a root on the
# capsule's seam or base edge still counts as lying on its piece.
_PIECE_TOL = 1e-9


def _rows(name: str, value: ArrayLike) -> FloatArray:
    """Points as an (N, 3) float array (a single point becomes one row)."""
    arr = float_array(name, value, "points of shape (3,) or (N, 3)")
    if arr.shape[-1:] != (3,) or arr.ndim > 2:
        raise ValueError(f"{name} of shape {arr.shape}: must have shape (3,) or (N, 3)")
    with np.errstate(invalid="ignore"):
        huge = np.abs(arr) > MAX_MAGNITUDE  # NaN passes (NaN in, NaN out); inf is refused with these
    if huge.any():
        raise ValueError(f"{name}: a coordinate {shown(arr[huge].flat[0])} beyond {MAX_MAGNITUDE:g} m; such points "
                         "cannot be computed reliably in double precision (their squares overflow)")
    return arr.reshape(-1, 3)


def _shape_like(out: FloatArray, value: ArrayLike) -> FloatArray:
    """One row (point) in, one result out; (N, 3) in, N results out."""
    return out[0] if np.ndim(value) == 1 else out


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rng={shown(rng)}: must be a numpy Generator, an integer seed or None") from exc


#: The most points one sample_surface call draws (240 MB of them): a larger count is refused
#: with its reason instead of failing in numpy's allocator.
MAX_SAMPLES = 10_000_000


def _count(count: int) -> int:
    """A sample count: an integer in [0, MAX_SAMPLES]."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or not 0 <= count <= MAX_SAMPLES:
        raise ValueError(f"count={shown(count)}: must be an integer in [0, {MAX_SAMPLES:,}] (points per call)")
    return int(count)


@dataclass(frozen=True, eq=False)
class SphereTip:
    """A spherical fingertip, in the sensor frame.

    Parameters
    ----------
    radius : float
        Sphere radius, m; > 0.
    center : (3,) array_like, default (0, 0, 0)
        Sphere centre in the sensor frame, m (coordinates within +-1e12, as a contact's).

    The whole sphere is the sensing surface.  Instances compare by identity.
    """

    radius: float
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    _lin: FloatArray = field(init=False, repr=False)
    _lin_inv: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", plannable("radius", positive("radius", self.radius, "m"), "m"))
        object.__setattr__(self, "center", readonly(point3("center", self.center)))
        # the sphere as the ellipsoid p0 + L (unit sphere), once: every control tick inverts readings on it
        object.__setattr__(self, "_lin", readonly(self.radius * np.eye(3)))
        object.__setattr__(self, "_lin_inv", readonly(np.eye(3) / self.radius))

    def ellipsoid_map(self) -> tuple[FloatArray, FloatArray, float, FloatArray]:
        """(L, L^-1, det L, p0): the sphere as p0 + L (unit sphere) (:func:`solve_ellipsoid`'s arguments)."""
        return self._lin, self._lin_inv, self.radius**3, self.center

    @property
    def bounding_radius(self) -> float:
        """Radius of a ball about the sensor origin holding the sensing surface, m."""
        return float(np.linalg.norm(self.center)) + self.radius

    def implicit(self, points: ArrayLike) -> FloatArray:
        """Signed distance |x - center| - radius, m: 0 on the surface, < 0 inside."""
        x = _rows("points", points) - self.center
        return _shape_like(np.linalg.norm(x, axis=1) - self.radius, points)

    def normal(self, points: ArrayLike) -> FloatArray:
        """Outward unit normal (x - center) / |x - center| at points on the surface."""
        x = _rows("points", points) - self.center
        return _shape_like(unit_rows(x), points)

    def sample_surface(
        self, count: int, rng: np.random.Generator | int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` points (at most MAX_SAMPLES) uniformly distributed on the sphere and their outward normals."""
        n = unit_rows(_rng(rng).standard_normal((_count(count), 3)))
        return self.center + self.radius * n, n

    def solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        """Contact point (B, 3), outward normal (B, 3) and status (B,) of each reading on this surface.

        ``f`` (B, 3) N and ``mom`` (B, 3) N*m: force and moment about the sensor origin
        that the object applies on the fingertip, each force non-zero (what
        :func:`~graspopt.sensing.estimate_contacts` passes); rows without a pushing
        contact are NaN, their status says why (:class:`~graspopt.sensing.SensingStatus`).
        """
        point, normal, ok = solve_ellipsoid(*self.ellipsoid_map(), f, mom)
        status = np.where(ok, SensingStatus.OK, SensingStatus.TANGENT).astype(np.int8)
        return point, normal, status


@dataclass(frozen=True, eq=False)
class EllipsoidTip:
    """An ellipsoidal fingertip, in the sensor frame.

    The surface is {center + rotation @ diag(semi_axes) @ u : |u| = 1}, i.e.
    (x - center)^T A (x - center) = 1 with A = R diag(semi_axes)^-2 R^T.

    Parameters
    ----------
    semi_axes : (3,) array_like
        Semi-axis lengths along the columns of ``rotation``, m; each > 0.
    center : (3,) array_like, default (0, 0, 0)
        Ellipsoid centre in the sensor frame, m (coordinates within +-1e12, as a contact's).
    rotation : (3, 3) array_like, default identity
        Proper rotation (orthonormal, det +1, to 1e-9) whose columns are the
        ellipsoid's axes in the sensor frame.

    The whole ellipsoid is the sensing surface.  Instances compare by identity.
    """

    semi_axes: FloatArray
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    rotation: FloatArray = field(default_factory=lambda: np.eye(3))
    _lin: FloatArray = field(init=False, repr=False)
    _lin_inv: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        axes = vector3("semi_axes", self.semi_axes)
        if np.any(axes <= 0.0):
            raise ValueError(f"semi_axes={shown(self.semi_axes)}: each must be > 0 (m)")
        for a in axes:
            plannable("semi_axes", float(a), "m")  # their product (det) must stay a normal double
        center = point3("center", self.center)
        try:
            rot = np.array(self.rotation, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"rotation={shown(self.rotation)}: must be a 3x3 rotation matrix") from exc
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise ValueError(f"rotation={rot.tolist()!r}: must be a 3x3 rotation matrix")
        # (a rotation's entries lie in [-1, 1]: larger ones are refused before R'R could overflow)
        if np.abs(rot).max() > 1.0 + 1e-9 or not np.allclose(rot.T @ rot, np.eye(3), rtol=0.0, atol=1e-9) \
                or np.linalg.det(rot) < 0:
            raise ValueError(
                f"rotation={rot.tolist()!r}: must be orthonormal with determinant +1 (to 1e-9)"
            )
        set_(self, "semi_axes", readonly(axes))
        set_(self, "center", readonly(center))
        set_(self, "rotation", readonly(rot))
        set_(self, "_lin", readonly(rot * axes))
        set_(self, "_lin_inv", readonly((rot / axes).T))

    def ellipsoid_map(self) -> tuple[FloatArray, FloatArray, float, FloatArray]:
        """(L, L^-1, det L, p0) with L = R diag(semi_axes): the surface p0 + L (unit sphere)
        (:func:`solve_ellipsoid`'s arguments)."""
        return self._lin, self._lin_inv, float(np.prod(self.semi_axes)), self.center

    @property
    def matrix(self) -> FloatArray:
        """A = R diag(semi_axes)^-2 R^T, 1/m^2: the surface is x^T A x = 1 about the centre."""
        return self._lin_inv.T @ self._lin_inv

    @property
    def bounding_radius(self) -> float:
        """Radius of a ball about the sensor origin holding the sensing surface, m."""
        return float(np.linalg.norm(self.center) + np.max(self.semi_axes))

    def implicit(self, points: ArrayLike) -> FloatArray:
        """(x - center)^T A (x - center) - 1 (dimensionless): 0 on the surface, < 0 inside."""
        y = (_rows("points", points) - self.center) @ self._lin_inv.T
        return _shape_like(np.einsum("ij,ij->i", y, y) - 1.0, points)

    def normal(self, points: ArrayLike) -> FloatArray:
        """Outward unit normal A (x - center) / |A (x - center)| at points on the surface."""
        x = _rows("points", points) - self.center
        return _shape_like(unit_rows(x @ self.matrix), points)

    def sample_surface(
        self, count: int, rng: np.random.Generator | int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` surface points (at most MAX_SAMPLES) and outward normals.

        The points are images of uniform points on the unit sphere: they cover
        the whole surface but are not uniform in area.
        """
        y = unit_rows(_rng(rng).standard_normal((_count(count), 3)))
        return self.center + y @ self._lin.T, unit_rows(y @ self._lin_inv)

    def solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        """As :meth:`SphereTip.solve`: point, outward normal and status of each reading."""
        point, normal, ok = solve_ellipsoid(*self.ellipsoid_map(), f, mom)
        status = np.where(ok, SensingStatus.OK, SensingStatus.TANGENT).astype(np.int8)
        return point, normal, status


CapsulePiece = Literal["side", "cap"]


@dataclass(frozen=True, eq=False)
class CapsuleTip:
    """A cylindrical fingertip with a hemispherical end (the paper's fingertip).

    A cylinder of ``radius`` runs from ``center`` along ``axis`` for ``length``;
    a hemisphere of the same radius, centred at ``tip_center = center + length *
    axis``, caps that end.  The *sensing surface* is the cylinder side,
    0 <= (x - center) . axis <= length at distance ``radius`` from the axis, and
    the hemispherical cap, (x - tip_center) . axis >= 0.  The flat disc at
    ``center`` (where the fingertip is mounted) is not part of it: a contact is
    never reported there.

    Parameters
    ----------
    radius : float
        Radius of the cylinder and the hemisphere, m; > 0.
    length : float
        Length of the cylinder side, m; > 0.
    center : (3,) array_like, default (0, 0, 0)
        Centre of the base disc in the sensor frame, m (coordinates within +-1e12, as a contact's).
    axis : (3,) array_like, default (0, 0, 1)
        Direction from the base towards the cap; normalised on input.

    Instances compare by identity.
    """

    radius: float
    length: float
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "radius", plannable("radius", positive("radius", self.radius, "m"), "m"))
        set_(self, "length", plannable("length", positive("length", self.length, "m"), "m"))
        center = point3("center", self.center)
        axis = direction3("axis", self.axis)
        set_(self, "center", readonly(center))
        set_(self, "axis", readonly(axis))

    @property
    def tip_center(self) -> FloatArray:
        """Centre of the hemispherical cap, center + length * axis, m."""
        return self.center + self.length * self.axis

    @property
    def bounding_radius(self) -> float:
        """Radius of a ball about the sensor origin holding the sensing surface, m."""
        return max(float(np.linalg.norm(self.center)), float(np.linalg.norm(self.tip_center))) + self.radius

    def _axial(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        x = _rows("points", points) - self.center
        z = x @ self.axis
        return z, x - z[:, None] * self.axis

    def implicit(self, points: ArrayLike) -> FloatArray:
        """An implicit function of the solid capsule, m: 0 on its boundary, < 0 inside.

        |x - tip_center| - radius beyond the cap's base plane, otherwise
        max(distance from the axis - radius, -(x - center) . axis).  It is the
        signed distance inside and near the sensing surface (not a distance off
        the base disc's rim).
        """
        z, x_perp = self._axial(points)
        rho = np.linalg.norm(x_perp, axis=1)
        cap = np.linalg.norm(_rows("points", points) - self.tip_center, axis=1) - self.radius
        body = np.maximum(rho - self.radius, -z)
        return _shape_like(np.where(z > self.length, cap, body), points)

    def normal(self, points: ArrayLike) -> FloatArray:
        """Outward unit normal at points on the sensing surface.

        Radial (orthogonal to ``axis``) on the cylinder side, (x - tip_center) /
        radius on the cap; continuous across the seam.
        """
        z, x_perp = self._axial(points)
        cap = unit_rows(_rows("points", points) - self.tip_center)
        out = np.where((z > self.length)[:, None], cap, unit_rows(x_perp))
        return _shape_like(out, points)

    def _frame(self) -> tuple[FloatArray, FloatArray]:
        e = np.zeros(3)
        e[int(np.argmin(np.abs(self.axis)))] = 1.0
        u = unit_rows(e - (e @ self.axis) * self.axis)
        return u, cross(self.axis, u)

    def sample_surface(
        self,
        count: int,
        rng: np.random.Generator | int | None = None,
        *,
        piece: CapsulePiece | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` points (at most MAX_SAMPLES) uniform in area on the sensing surface and their normals.

        ``piece="side"`` or ``"cap"`` samples only the cylinder side or only
        the hemispherical cap; ``None`` both, in proportion to their areas.
        """
        if piece not in (None, "side", "cap"):
            raise ValueError(f"piece={piece!r}: must be 'side', 'cap' or None")
        gen = _rng(rng)
        count = _count(count)
        r, length = self.radius, self.length
        if piece is None:
            on_cap = gen.random(count) < r / (r + length)  # areas 2 pi r^2 : 2 pi r L
        else:
            on_cap = np.full(count, piece == "cap")
        u, w = self._frame()
        theta = gen.uniform(0.0, 2.0 * np.pi, count)
        radial = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * w
        side_pts = self.center + gen.uniform(0.0, length, count)[:, None] * self.axis + r * radial
        hemi = unit_rows(gen.standard_normal((count, 3)))
        hemi = hemi * np.where(hemi @ self.axis < 0.0, -1.0, 1.0)[:, None]
        cap_pts = self.tip_center + r * hemi
        points = np.where(on_cap[:, None], cap_pts, side_pts)
        normals = np.where(on_cap[:, None], hemi, radial)
        return points, normals

    def solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        """As :meth:`SphereTip.solve`: point, outward normal and status of each reading."""
        r, a = self.radius, self.axis
        tol = _PIECE_TOL * r
        # Hemispherical cap: the sphere about tip_center, kept above its base plane.
        p1 = self.tip_center
        cap_pt, cap_n, cap_ok = solve_ellipsoid(r * np.eye(3), np.eye(3) / r, r**3, p1, f, mom)
        with np.errstate(invalid="ignore"):
            cap_on = cap_ok & ((cap_pt - p1) @ a >= -tol)
        side_pt, side_n, side_ok, z = solve_cylinder_side(r, a, self.center, f, mom)
        with np.errstate(invalid="ignore"):
            side_on = side_ok & (z >= -tol) & (z <= self.length + tol)
        use_side = side_on & ~cap_on
        point = np.where(use_side[:, None], side_pt, cap_pt)
        normal = np.where(use_side[:, None], side_n, cap_n)
        found = cap_on | side_on
        point[~found] = np.nan
        normal[~found] = np.nan
        off = (cap_ok & ~cap_on) | (side_ok & ~side_on)
        status = np.select(
            [found, off], [SensingStatus.OK, SensingStatus.OFF_SURFACE], SensingStatus.TANGENT
        ).astype(np.int8)
        return point, normal, status


FingertipSurface = SphereTip | EllipsoidTip | CapsuleTip
"""Any of the fingertip surfaces :func:`estimate_contact` accepts."""
