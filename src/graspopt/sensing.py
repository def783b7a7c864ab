"""Intrinsic contact sensing: the contact from one fingertip force/torque reading.

A fingertip carries a 6-axis force/torque sensor and a known convex sensing
surface.  From one reading the contact centroid, the contact normal, the
normal and tangential forces and the torsional moment are recovered in closed
form (Bicchi, Salisbury & Dario, ICRA 1989, section 4; Bicchi, Salisbury &
Brock, "Contact sensing from force measurements", IJRR 1993).  Friction is
estimated from the friction ratio at slip onset.

Conventions (docs/conventions.md): SI units (N, N*m, m); everything here is in
the *sensor frame*.  A reading ``(force, moment)`` is the wrench the object
applies on the fingertip, the moment taken about the sensor origin; it is minus
the wrench the finger applies on the object.  The estimate reports what the
*finger applies on the object*, like the planners do:

* ``normal``: the fingertip's outward unit normal at the contact, which is the
  object's inward normal there: the direction in which the finger pushes.
* ``normal_force`` f_n >= 0: the finger's push along ``normal``.
* ``tangential_force``: the finger's force on the object minus its normal
  part, ``f - f_n n`` with ``f = -force``.  It is the friction force the finger
  exerts on the object (the object exerts ``-tangential_force`` on the finger).
* ``torsion`` t: the finger's torsional moment on the object is ``t n``
  (signed, along the outward normal), ``t = -(moment - point x force) . n``.

Contact model and derivation
----------------------------
Soft-finger contact: the object acts on the fingertip through a force F applied
at the contact centroid c on the surface plus a pure moment tau n(c) along the
surface normal, so the reading is

    M = c x F + tau n(c),     S(c) = 0,                                    (1)

four unknowns (c, tau) for four equations.  The force F is read directly; the
finger's torsion on the object is t = -tau.  A physical contact pushes *into*
the fingertip, F . n(c) < 0.

*Ellipsoid* (the sphere is the special case A = I / r^2).  Write the surface
as x^T A x = 1 with x = c - p0 (p0 the centre, A = R diag(a)^-2 R^T), and
L = R diag(a), so A = L^-T L^-1 and x = L y maps the unit sphere |y| = 1 onto
the surface.  The outward normal is parallel to A x = L^-T y, so tau n = k L^-T y
for a scalar multiplier k.  With M' = M - p0 x F (the moment about the centre)
and the cofactor identity (L u) x (L w) = det(L) L^-T (u x w), eq. (1) becomes

    m = y x g + kappa y,    |y| = 1,                                       (2)

with g = L^-1 F, m = L^T M' / det(L) and kappa = k / det(L): the same problem
on the unit sphere.  Split y = alpha g^ + y_perp (g^ = g / |g|, G = |g|).  The
component of (2) along g^ gives kappa alpha = s with s = m . g^; the part
orthogonal to g, m_perp = kappa y_perp - g x y_perp, is a planar rotation-
scaling and inverts to

    y_perp = (kappa m_perp + g x m_perp) / (kappa^2 + G^2),                (3)

so |y_perp|^2 = P / (kappa^2 + G^2) with P = |m_perp|^2.  The unit-length
condition alpha^2 + |y_perp|^2 = 1 with alpha = s / kappa is the scalar
equation in the torsion multiplier, kappa^4 + (G^2 - s^2 - P) kappa^2 - s^2 G^2
= 0.  Solving it for kappa and then dividing s / kappa loses all accuracy when
the torsion (hence s and kappa) is zero or tiny.  Instead eliminate the torsion
and solve for v = alpha^2 = s^2 / kappa^2, the squared direction cosine of the
contact point along the (mapped) line of action:

    G^2 v^2 + (s^2 + P - G^2) v - s^2 = 0.                                 (4)

The left side is -s^2 <= 0 at v = 0 and P >= 0 at v = 1, so (4) has exactly
one root in [0, 1]; it is evaluated without cancellation (the two algebraically
equal forms of the root are chosen by the sign of b = s^2 + P - G^2).  At zero
torsion it reduces to v = 1 - P / G^2, the intersection of the line of action
with the sphere.  F . n has the sign of g . y = alpha G, so the root that
pushes into the fingertip is alpha = -sqrt(v); then kappa = s / alpha (alpha is
bounded away from 0 for any contact whose force is not tangent), y_perp from
(3), c = p0 + L y and n = L^-T y / |L^-T y|.  The other root, alpha = +sqrt(v),
pulls the fingertip outward and is discarded.  v -> 0 means the only consistent
contact has a force tangent to the surface: the line of action misses or
grazes the fingertip, and the reading is refused.

*Capsule* (the paper's fingertip: a cylinder of radius r from ``center`` along
the unit ``axis`` for ``length``, capped by a hemisphere of the same radius
centred at p1 = center + length * axis).  The sensing surface is the cylinder
side, 0 <= (c - center) . axis <= length, and the hemispherical cap,
(c - p1) . axis >= 0; the flat base disc at ``center`` is where the fingertip
is mounted and is not a sensing surface.  Each piece is solved on its own and
the root is kept only if it lies on that piece:

- Cylinder side: c = p0 + z a + r n with n orthogonal to a (p0 = ``center``,
  M' = M - p0 x F).  The torsion
  (along n, orthogonal to a) drops out of the axial component of (1):
  M' . a = r n . (F x a).  With e1 = F_perp / |F_perp| (F_perp the part of F
  orthogonal to a) and e2 = a x e1 this gives n . e2 = -M' . a / (r |F_perp|):
  the line of action's distance from the axis fixes the normal (|n . e2| > 1:
  the line misses the cylinder).  Pushing in requires n . e1 < 0.  The
  remaining two components of W = M' - r n x F = z (a x F) + tau n, with
  a x F = |F_perp| e2, are linear in (z, tau).
- Hemispherical cap: the sphere solution above, about p1.

At the seam both pieces give the same point.  Should both pieces ever hold a
valid root the cap's is kept (none was found in 400,000 random readings; the
uniqueness is not proven here).  A capsule reading is refused as off the
sensing surface when a piece has a pushing root only outside its range (below
the base, or on the lower half of the cap's sphere).

All solvers are vectorised over a batch of readings.  :func:`estimate_contacts`
flags bad rows and never raises on them; :func:`estimate_contact` calls it and
raises a ValueError that explains the first bad reading.

Friction
--------
:func:`friction_coefficient_from_slip` reads the static friction coefficient
off a slip-onset trace: the friction ratio |f_t| / f_n grows while the
tangential load is increased and drops when the contact breaks away; its peak
before the drop is mu.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import direction3, finite_number, float_array, plannable, positive, shown, vector3

__all__ = [
    "CapsuleTip",
    "ContactEstimate",
    "EllipsoidTip",
    "FingertipSurface",
    "SensingStatus",
    "SphereTip",
    "estimate_contact",
    "estimate_contacts",
    "friction_coefficient_from_slip",
    "sensor_reading",
]

FloatArray = NDArray[np.float64]

# Relative tolerance (times the capsule radius) with which a root on the
# capsule's seam or base edge still counts as lying on its piece.
_PIECE_TOL = 1e-9


class SensingStatus(IntEnum):
    """Outcome of one reading's contact estimate.

    ``OK`` and ``NO_CONTACT`` are valid readings; the others are refused.
    """

    OK = 0
    """A contact was found on the sensing surface."""
    NO_CONTACT = 1
    """|force| < threshold and |moment| <= moment_threshold: nothing touches the tip."""
    NON_FINITE = 2
    """The reading contains NaN or inf."""
    PURE_MOMENT = 3
    """|force| < threshold but |moment| > moment_threshold: no contact force explains it."""
    TANGENT = 4
    """The force is (nearly) tangent to the surface at the only consistent point: the line
    of action misses or grazes the fingertip (friction ratio above ``max_friction_ratio``)."""
    OFF_SURFACE = 5
    """The only contact that pushes into the fingertip lies off the sensing surface (capsule
    base or below it); on the sensing surface the force would pull the fingertip outward."""


_MESSAGES = {
    SensingStatus.NON_FINITE: "the reading must be finite numbers",
    SensingStatus.PURE_MOMENT: (
        "pure moment: |force| < threshold but |moment| > moment_threshold; "
        "no contact force on the fingertip produces it"
    ),
    SensingStatus.TANGENT: (
        "force (nearly) tangent to the surface at the only contact point consistent with the "
        "moment (friction ratio |f_t|/f_n above max_friction_ratio or infinite): the line of "
        "action misses or grazes the fingertip"
    ),
    SensingStatus.OFF_SURFACE: (
        "the only contact that pushes into the fingertip lies off the sensing surface "
        "(cylinder side and hemispherical cap); there the force would pull the fingertip outward"
    ),
}


def _readonly(arr: FloatArray) -> FloatArray:
    arr.flags.writeable = False
    return arr


def _rows(name: str, value: ArrayLike) -> FloatArray:
    """Points as an (N, 3) float array (a single point becomes one row)."""
    arr = float_array(name, value, "points of shape (3,) or (N, 3)")
    if arr.shape[-1:] != (3,) or arr.ndim > 2:
        raise ValueError(f"{name} of shape {arr.shape}: must have shape (3,) or (N, 3)")
    return arr.reshape(-1, 3)


def _shape_like(out: FloatArray, value: ArrayLike) -> FloatArray:
    """One row (point) in, one result out; (N, 3) in, N results out."""
    return out[0] if np.ndim(value) == 1 else out


def _unit(v: FloatArray) -> FloatArray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rng={shown(rng)}: must be a numpy Generator, an integer seed or None") from exc


def _count(count: int) -> int:
    """A sample count: an integer >= 0."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise ValueError(f"count={shown(count)}: must be an integer >= 0")
    return int(count)


def _unit_sphere_solve(
    g: FloatArray, m: FloatArray
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Solve m = y x g + kappa y, |y| = 1, g . y < 0 (eq. 2-4 of the module docstring).

    Rows of g must be non-zero.  Returns y (B, 3) and a flag that is False where
    the root is tangent (alpha = 0 to rounding), where y is NaN.
    """
    big_g2 = np.einsum("ij,ij->i", g, g)
    big_g = np.sqrt(big_g2)
    g_hat = g / big_g[:, None]
    s = np.einsum("ij,ij->i", m, g_hat)
    m_perp = m - s[:, None] * g_hat
    p = np.einsum("ij,ij->i", m_perp, m_perp)
    b = s * s + p - big_g2
    disc = np.hypot(b, 2.0 * big_g * s)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(b > 0.0, 2.0 * s * s / (b + disc), (disc - b) / (2.0 * big_g2))
    v = np.clip(np.nan_to_num(v, nan=0.0), 0.0, 1.0)
    alpha = -np.sqrt(v)
    ok = alpha < 0.0
    safe_alpha = np.where(ok, alpha, -1.0)
    kappa = s / safe_alpha
    y_perp = (kappa[:, None] * m_perp + np.cross(g, m_perp)) / (kappa * kappa + big_g2)[:, None]
    y = _unit(alpha[:, None] * g_hat + y_perp)
    y[~ok] = np.nan
    return y, ok


def _ellipsoid_solve(
    lin: FloatArray, lin_inv: FloatArray, det: float, p0: FloatArray, f: FloatArray, mom: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Contact point and outward normal on the ellipsoid p0 + lin (unit sphere)."""
    m_c = mom - np.cross(p0, f)
    g = f @ lin_inv.T
    m = (m_c @ lin) / det
    y, ok = _unit_sphere_solve(g, m)
    point = p0 + y @ lin.T
    normal = _unit(y @ lin_inv)
    return point, normal, ok


def _cylinder_side_solve(
    r: float, a: FloatArray, p0: FloatArray, f: FloatArray, mom: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
    """Pushing root on the infinite cylinder of radius r about the line p0 + z a.

    Returns the point, outward normal, a flag (False: the line of action misses
    the cylinder or the force is axial or tangent) and the axial coordinate z.
    """
    m_c = mom - np.cross(p0, f)
    f_perp = f - np.outer(f @ a, a)
    fp = np.linalg.norm(f_perp, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        e1 = f_perp / fp[:, None]
        e2 = np.cross(a, e1)
        s = -(m_c @ a) / (r * fp)  # n . e2, fixed by the axial moment alone
        c = -np.sqrt(np.clip(1.0 - s * s, 0.0, None))  # n . e1 < 0: pushing in
        ok = (fp > 0.0) & (np.abs(s) <= 1.0) & (c < 0.0)
        normal = c[:, None] * e1 + s[:, None] * e2
        w = m_c - r * np.cross(normal, f)  # = z (a x F) + tau n, a x F = |F_perp| e2
        tau = np.einsum("ij,ij->i", w, e1) / c
        z = (np.einsum("ij,ij->i", w, e2) - tau * s) / fp
        point = p0 + z[:, None] * a + r * normal
    return point, normal, ok, z


@dataclass(frozen=True, eq=False)
class SphereTip:
    """A spherical fingertip, in the sensor frame.

    Parameters
    ----------
    radius : float
        Sphere radius, m; > 0.
    center : (3,) array_like, default (0, 0, 0)
        Sphere centre in the sensor frame, m.

    The whole sphere is the sensing surface.  Instances compare by identity.
    """

    radius: float
    center: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", plannable("radius", positive("radius", self.radius, "m"), "m"))
        object.__setattr__(self, "center", _readonly(vector3("center", self.center)))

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
        return _shape_like(_unit(x), points)

    def sample_surface(
        self, count: int, rng: np.random.Generator | int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` points uniformly distributed on the sphere and their outward normals."""
        n = _unit(_rng(rng).standard_normal((_count(count), 3)))
        return self.center + self.radius * n, n

    def _solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        lin = self.radius * np.eye(3)
        point, normal, ok = _ellipsoid_solve(
            lin, np.eye(3) / self.radius, self.radius**3, self.center, f, mom
        )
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
        Ellipsoid centre in the sensor frame, m.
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
        center = vector3("center", self.center)
        try:
            rot = np.array(self.rotation, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"rotation={self.rotation!r}: must be a 3x3 rotation matrix") from exc
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise ValueError(f"rotation={rot.tolist()!r}: must be a 3x3 rotation matrix")
        if not np.allclose(rot.T @ rot, np.eye(3), rtol=0.0, atol=1e-9) or np.linalg.det(rot) < 0:
            raise ValueError(
                f"rotation={rot.tolist()!r}: must be orthonormal with determinant +1 (to 1e-9)"
            )
        set_(self, "semi_axes", _readonly(axes))
        set_(self, "center", _readonly(center))
        set_(self, "rotation", _readonly(rot))
        set_(self, "_lin", _readonly(rot * axes))
        set_(self, "_lin_inv", _readonly((rot / axes).T))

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
        return _shape_like(_unit(x @ self.matrix), points)

    def sample_surface(
        self, count: int, rng: np.random.Generator | int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` surface points and outward normals.

        The points are images of uniform points on the unit sphere: they cover
        the whole surface but are not uniform in area.
        """
        y = _unit(_rng(rng).standard_normal((_count(count), 3)))
        return self.center + y @ self._lin.T, _unit(y @ self._lin_inv)

    def _solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        det = float(np.prod(self.semi_axes))
        point, normal, ok = _ellipsoid_solve(self._lin, self._lin_inv, det, self.center, f, mom)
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
        Centre of the base disc in the sensor frame, m.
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
        center = vector3("center", self.center)
        axis = direction3("axis", self.axis)
        set_(self, "center", _readonly(center))
        set_(self, "axis", _readonly(axis))

    @property
    def tip_center(self) -> FloatArray:
        """Centre of the hemispherical cap, center + length * axis, m."""
        return self.center + self.length * self.axis

    @property
    def bounding_radius(self) -> float:
        """Radius of a ball about the sensor origin holding the sensing surface, m."""
        return max(float(np.linalg.norm(self.center)), float(np.linalg.norm(self.tip_center))) + (
            self.radius
        )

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
        cap = _unit(_rows("points", points) - self.tip_center)
        out = np.where((z > self.length)[:, None], cap, _unit(x_perp))
        return _shape_like(out, points)

    def _frame(self) -> tuple[FloatArray, FloatArray]:
        e = np.zeros(3)
        e[int(np.argmin(np.abs(self.axis)))] = 1.0
        u = _unit(e - (e @ self.axis) * self.axis)
        return u, np.cross(self.axis, u)

    def sample_surface(
        self,
        count: int,
        rng: np.random.Generator | int | None = None,
        *,
        piece: CapsulePiece | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """``count`` points uniform in area on the sensing surface and their normals.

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
        hemi = _unit(gen.standard_normal((count, 3)))
        hemi = hemi * np.where(hemi @ self.axis < 0.0, -1.0, 1.0)[:, None]
        cap_pts = self.tip_center + r * hemi
        points = np.where(on_cap[:, None], cap_pts, side_pts)
        normals = np.where(on_cap[:, None], hemi, radial)
        return points, normals

    def _solve(
        self, f: FloatArray, mom: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        r, a = self.radius, self.axis
        tol = _PIECE_TOL * r
        # Hemispherical cap: the sphere about tip_center, kept above its base plane.
        p1 = self.tip_center
        cap_pt, cap_n, cap_ok = _ellipsoid_solve(r * np.eye(3), np.eye(3) / r, r**3, p1, f, mom)
        with np.errstate(invalid="ignore"):
            cap_on = cap_ok & ((cap_pt - p1) @ a >= -tol)
        side_pt, side_n, side_ok, z = _cylinder_side_solve(r, a, self.center, f, mom)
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


@dataclass(frozen=True, eq=False)
class ContactEstimate:
    """The contact estimated from fingertip F/T readings, in the sensor frame.

    For one reading (force of shape (3,)) the vectors have shape (3,) and the
    scalars are Python floats and bools; for a batch of B readings the vectors
    are (B, 3) and the scalars (B,) arrays.  Forces and moments are what the
    *finger applies on the object* (the reading is minus that wrench).

    Attributes
    ----------
    point : (3,) or (B, 3) ndarray
        Contact centroid on the sensing surface, m.
    normal : (3,) or (B, 3) ndarray
        Fingertip's outward unit normal at ``point`` (the object's inward normal,
        the direction the finger pushes).
    normal_force : float or (B,) ndarray
        f_n = f . normal >= 0, N, with f = -force the finger's force on the object.
    tangential_force : (3,) or (B, 3) ndarray
        f - f_n normal, N: the friction force the finger applies on the object
        (orthogonal to ``normal``).
    torsion : float or (B,) ndarray
        Signed torsional moment t, N*m: the finger applies t * normal on the object.
    in_contact : bool or (B,) ndarray
        False when |force| < threshold (and the reading is valid).
    valid : bool or (B,) ndarray
        False for a refused reading (see ``status``); always True from
        :func:`estimate_contact`, which raises instead.
    status : SensingStatus or (B,) int8 ndarray
        Why a row is (in)valid; values of :class:`SensingStatus`.

    Rows without contact (``in_contact`` False) have NaN ``point`` and ``normal``
    and zero ``normal_force``, ``tangential_force`` and ``torsion``.  Refused rows
    (``valid`` False) are NaN in every float field.
    """

    point: FloatArray
    normal: FloatArray
    normal_force: Any
    tangential_force: FloatArray
    torsion: Any
    in_contact: Any
    valid: Any
    status: Any

    @property
    def friction_ratio(self) -> Any:
        """|tangential_force| / normal_force, the friction a contact needs (NaN without one)."""
        ft = np.linalg.norm(self.tangential_force, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(self.in_contact, ft / np.asarray(self.normal_force), np.nan)
        return float(out) if np.ndim(out) == 0 else out


def _readings(force: ArrayLike, moment: ArrayLike) -> tuple[FloatArray, FloatArray]:
    try:
        f = np.array(force, dtype=float)
        m = np.array(moment, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(
            f"force={force!r}, moment={moment!r}: must be arrays of numbers, shape (3,) or (B, 3)"
        ) from exc
    if f.shape != m.shape or f.shape[-1:] != (3,) or f.ndim not in (1, 2):
        raise ValueError(
            f"force of shape {f.shape}, moment of shape {m.shape}: must both be (3,) or (B, 3)"
        )
    return f.reshape(-1, 3), m.reshape(-1, 3)


def estimate_contacts(
    tip: FingertipSurface,
    forces: ArrayLike,
    moments: ArrayLike,
    *,
    threshold: float = 1e-3,
    moment_threshold: float | None = None,
    max_friction_ratio: float = 10.0,
) -> ContactEstimate:
    """Estimate the contacts of a batch of F/T readings; never raises on a bad row.

    Parameters
    ----------
    tip : SphereTip, EllipsoidTip or CapsuleTip
        The fingertip's sensing surface in the sensor frame.
    forces, moments : (B, 3) or (3,) array_like
        Readings: the force (N) the object applies on the fingertip and its
        moment (N*m) about the sensor origin, in the sensor frame.
    threshold : float, default 1e-3
        |force| below this (N) is no contact; >= 0.  A zero force is never a contact.
    moment_threshold : float, optional
        Largest |moment| (N*m) a no-contact reading may carry (sensor offset,
        noise); above it the reading is a refused pure moment.  Default
        ``threshold * tip.bounding_radius``.
    max_friction_ratio : float, default 10
        Readings whose contact would need |f_t| / f_n above this are refused as
        (nearly) tangent; > 0, may be inf (then only exactly tangent or
        outward-pulling forces are refused).

    Returns
    -------
    ContactEstimate
        Batched (or single, for (3,) input) fields with per-row ``valid`` and
        ``status``; refused rows are NaN.  Shape and parameter errors (a
        programming mistake, not a reading) still raise ValueError.
    """
    if not isinstance(tip, SphereTip | EllipsoidTip | CapsuleTip):
        raise ValueError(f"tip={tip!r}: must be a SphereTip, EllipsoidTip or CapsuleTip")
    f_on_tip, m_on_tip = _readings(forces, moments)
    threshold = finite_number("threshold", threshold)
    if threshold < 0.0:
        raise ValueError(f"threshold={threshold!r}: must be >= 0 (N)")
    if moment_threshold is None:
        moment_threshold = threshold * tip.bounding_radius
    moment_threshold = finite_number("moment_threshold", moment_threshold)
    if moment_threshold < 0.0:
        raise ValueError(f"moment_threshold={moment_threshold!r}: must be >= 0 (N*m)")
    try:
        max_ratio = float(max_friction_ratio)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"max_friction_ratio={max_friction_ratio!r}: must be > 0") from exc
    if not max_ratio > 0.0:
        raise ValueError(f"max_friction_ratio={max_friction_ratio!r}: must be > 0")

    finite = np.all(np.isfinite(f_on_tip), axis=1) & np.all(np.isfinite(m_on_tip), axis=1)
    f_on_tip = np.where(finite[:, None], f_on_tip, 0.0)
    m_on_tip = np.where(finite[:, None], m_on_tip, 0.0)
    f_norm = np.linalg.norm(f_on_tip, axis=1)
    no_force = (f_norm < threshold) | (f_norm == 0.0)
    quiet = np.linalg.norm(m_on_tip, axis=1) <= moment_threshold
    # Solve every row (no-force rows with a dummy force, masked out below).
    f_solve = np.where(no_force[:, None], np.array([0.0, 0.0, -1.0]), f_on_tip)
    point, normal, status = tip._solve(f_solve, m_on_tip)

    f = -f_on_tip  # the finger's force on the object
    fn = np.einsum("ij,ij->i", f, normal)
    ft = f - fn[:, None] * normal
    torsion = np.einsum("ij,ij->i", np.cross(point, f_on_tip) - m_on_tip, normal)
    with np.errstate(invalid="ignore"):
        steep = ~(fn > 0.0) | (np.linalg.norm(ft, axis=1) > max_ratio * fn)
    status = np.where((status == SensingStatus.OK) & steep, SensingStatus.TANGENT, status)
    silent = np.where(quiet, SensingStatus.NO_CONTACT, SensingStatus.PURE_MOMENT)
    status = np.where(no_force, silent, status)
    status = np.where(finite, status, SensingStatus.NON_FINITE).astype(np.int8)

    valid = (status == SensingStatus.OK) | (status == SensingStatus.NO_CONTACT)
    contact = status == SensingStatus.OK
    idle = status == SensingStatus.NO_CONTACT
    nan = np.nan
    point = np.where(contact[:, None], point, nan)
    normal = np.where(contact[:, None], normal, nan)
    fn = np.where(contact, fn, np.where(idle, 0.0, nan))
    ft = np.where(contact[:, None], ft, np.where(idle[:, None], 0.0, nan))
    torsion = np.where(contact, torsion, np.where(idle, 0.0, nan))

    if np.ndim(forces) == 1:
        return ContactEstimate(
            point=point[0], normal=normal[0], normal_force=float(fn[0]),
            tangential_force=ft[0], torsion=float(torsion[0]), in_contact=bool(contact[0]),
            valid=bool(valid[0]), status=SensingStatus(int(status[0])),
        )
    return ContactEstimate(
        point=point, normal=normal, normal_force=fn, tangential_force=ft, torsion=torsion,
        in_contact=contact, valid=valid, status=status,
    )


def sensor_reading(
    point: ArrayLike, normal: ArrayLike, force_on_object: ArrayLike, torsion: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray]:
    """The F/T reading a contact produces: the forward model that :func:`estimate_contacts` inverts.

    A finger applying ``force_on_object`` f (N) and the torsional moment
    ``torsion`` t (N*m, along ``normal``) on the object at ``point`` c (m), all in
    the sensor frame, reads the object's wrench on the fingertip, moment about
    the sensor origin: F = -f, M = -(c x f + t n).  Vectorised: (3,) or (B, 3)
    vectors, scalar or (B,) torsions.

    Returns
    -------
    force, moment : ndarray
        The reading, N and N*m.

    Raises
    ------
    ValueError
        Non-numeric input or shapes other than (3,) / (B, 3) (NaN propagates: a forward model).
    """
    try:
        c = np.asarray(point, dtype=float)
        n = np.asarray(normal, dtype=float)
        f = np.asarray(force_on_object, dtype=float)
        t = np.asarray(torsion, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"point={shown(point)}, normal={shown(normal)}, force_on_object={shown(force_on_object)}, "
                         f"torsion={shown(torsion)}: must be arrays of numbers") from exc
    if c.shape[-1:] != (3,) or n.shape[-1:] != (3,) or f.shape[-1:] != (3,):
        raise ValueError(f"point {c.shape}, normal {n.shape}, force_on_object {f.shape}: must be (3,) or (B, 3)")
    try:
        return -f, -(np.cross(c, f) + t[..., None] * n)
    except ValueError as exc:  # shapes that do not broadcast
        raise ValueError(f"point {c.shape}, normal {n.shape}, force_on_object {f.shape}, torsion {t.shape}: "
                         "must broadcast ((3,) or (B, 3) vectors, scalar or (B,) torsions)") from exc


def estimate_contact(
    tip: FingertipSurface,
    force: ArrayLike,
    moment: ArrayLike,
    *,
    threshold: float = 1e-3,
    moment_threshold: float | None = None,
    max_friction_ratio: float = 10.0,
) -> ContactEstimate:
    """Estimate the contact from a fingertip F/T reading; raise on an impossible one.

    Same parameters and result as :func:`estimate_contacts` (force, moment of
    shape (3,) or (B, 3)), but a reading that cannot come from a contact on the
    sensing surface raises.  |force| < threshold with a small moment is not an
    error: it returns ``in_contact=False``.

    Raises
    ------
    ValueError
        For the first refused reading, naming it and the reason: non-finite
        values, a pure moment (|force| < threshold, |moment| > moment_threshold),
        a force (nearly) tangent to the surface or a line of action that misses
        it, or a contact that would lie off the sensing surface / pull outward.
    """
    est = estimate_contacts(
        tip, force, moment, threshold=threshold, moment_threshold=moment_threshold,
        max_friction_ratio=max_friction_ratio,
    )
    bad = np.flatnonzero(~np.atleast_1d(est.valid))
    if bad.size:
        i = int(bad[0])
        code = SensingStatus(int(np.atleast_1d(est.status)[i]))
        f_rows, m_rows = _readings(force, moment)
        where = "" if np.ndim(force) == 1 else f"reading {i}: "
        raise ValueError(
            f"{where}force={f_rows[i].tolist()!r}, moment={m_rows[i].tolist()!r}: "
            f"{_MESSAGES[code]} ({code.name})"
        )
    return est


def friction_coefficient_from_slip(
    normal_force: ArrayLike,
    tangential_force: ArrayLike,
    *,
    drop: float = 0.05,
    min_normal_force: float = 0.0,
) -> float:
    """Static friction coefficient from a slip-onset trace: the friction ratio at break-away.

    The trace is a time series recorded while the tangential load on a contact
    is increased until it slips.  The friction ratio r_k = |f_t|_k / f_n_k
    rises while the contact sticks and drops when it breaks away (kinetic
    friction is lower than static friction, and the load is relieved).

    Detection rule: samples with f_n <= ``min_normal_force`` are skipped.
    Break-away is the first sample j at which r_j falls below (1 - drop) times
    the running maximum max(r_0..r_j); the estimate is that running maximum,
    the peak of the ratio before the drop.  The peak must come after the first
    usable sample (the loading must be seen).  A trace whose ratio is only
    lowered by unloading without slip would be read as a break-away too.

    Parameters
    ----------
    normal_force : (T,) array_like
        f_n at each sample, N; finite and >= 0.
    tangential_force : (T,) or (T, k) array_like
        |f_t| at each sample (N, >= 0), or tangential force vectors whose norms are used.
    drop : float, default 0.05
        Relative drop of the ratio that signals break-away, in (0, 1); choose it
        above the ratio's relative noise.
    min_normal_force : float, default 0
        Samples with f_n at or below this (N) carry no usable ratio.

    Returns
    -------
    float
        The estimated static friction coefficient mu (dimensionless).

    Raises
    ------
    ValueError
        If the trace is malformed (shapes, non-finite or negative values, fewer
        than 3 usable samples) or no break-away is found.
    """
    try:
        fn = np.array(normal_force, dtype=float)
        ft = np.array(tangential_force, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError("normal_force, tangential_force: must be arrays of numbers") from exc
    if fn.ndim != 1:
        raise ValueError(f"normal_force of shape {fn.shape}: must be a 1-D time series (T,)")
    if ft.ndim == 2:
        ft = np.linalg.norm(ft, axis=1)
    if ft.shape != fn.shape:
        raise ValueError(
            f"tangential_force of shape {np.shape(tangential_force)}: must be (T,) or (T, k) "
            f"with T = {fn.shape[0]} like normal_force"
        )
    if not (np.all(np.isfinite(fn)) and np.all(np.isfinite(ft))):
        raise ValueError("normal_force, tangential_force: must be finite")
    if np.any(fn < 0.0):
        raise ValueError(f"normal_force: must be >= 0 (N), min is {fn.min()!r}")
    if np.any(ft < 0.0):
        raise ValueError(f"tangential_force: magnitudes must be >= 0 (N), min is {ft.min()!r}")
    drop = finite_number("drop", drop)
    if not 0.0 < drop < 1.0:
        raise ValueError(f"drop={drop!r}: must lie in (0, 1)")
    min_fn = finite_number("min_normal_force", min_normal_force)
    if min_fn < 0.0:
        raise ValueError(f"min_normal_force={min_normal_force!r}: must be >= 0 (N)")
    usable = fn > min_fn
    if int(np.count_nonzero(usable)) < 3:
        raise ValueError(
            f"normal_force: only {int(np.count_nonzero(usable))} samples with f_n > "
            f"min_normal_force={min_fn!r}; need at least 3"
        )
    ratio = ft[usable] / fn[usable]
    running = np.maximum.accumulate(ratio)
    below = np.flatnonzero(ratio < (1.0 - drop) * running)
    if below.size == 0:
        raise ValueError(
            f"no break-away found: the friction ratio never drops by drop={drop!r} "
            f"({100 * drop:g}%) below its running peak (max ratio {running[-1]:.6g})"
        )
    j = int(below[0])
    peak = int(np.argmax(ratio[: j + 1]))
    if peak == 0:
        raise ValueError(
            "no break-away found: the friction ratio peaks at the first usable sample, "
            "so the trace does not show the loading before the drop"
        )
    mu = float(ratio[peak])
    if not math.isfinite(mu) or mu <= 0.0:
        raise ValueError(f"no break-away found: the peak friction ratio is {mu!r}")
    return mu
