"""Closed-form inversion of one F/T reading on a fingertip surface: the contact point and normal.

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

The solvers here are vectorised over a batch of readings; each reports per row
whether a contact that pushes into the fingertip exists (:class:`SensingStatus`).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from graspopt._linalg import cross

__all__ = ["SensingStatus", "solve_cylinder_side", "solve_ellipsoid", "unit_rows"]

FloatArray = NDArray[np.float64]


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
    OUT_OF_RANGE = 6
    """A force or moment component beyond MAX_MAGNITUDE (1e12 N, N*m): no sensor reads that,
    and its squares overflow (the planner refuses such numbers too)."""


def unit_rows(v: FloatArray) -> FloatArray:
    """Each row (last axis) of ``v`` divided by its norm; NaN for a zero row."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm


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
    y_perp = (kappa[:, None] * m_perp + cross(g, m_perp)) / (kappa * kappa + big_g2)[:, None]
    y = unit_rows(alpha[:, None] * g_hat + y_perp)
    y[~ok] = np.nan
    return y, ok


def solve_ellipsoid(
    lin: FloatArray, lin_inv: FloatArray, det: float, p0: FloatArray, f: FloatArray, mom: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Contact point and outward normal on the ellipsoid p0 + lin (unit sphere)."""
    m_c = mom - cross(p0, f)
    g = f @ lin_inv.T
    m = (m_c @ lin) / det
    y, ok = _unit_sphere_solve(g, m)
    point = p0 + y @ lin.T
    normal = unit_rows(y @ lin_inv)
    return point, normal, ok


def solve_cylinder_side(
    r: float, a: FloatArray, p0: FloatArray, f: FloatArray, mom: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
    """Pushing root on the infinite cylinder of radius r about the line p0 + z a.

    Returns the point, outward normal, a flag (False: the line of action misses
    the cylinder or the force is axial or tangent) and the axial coordinate z.
    """
    m_c = mom - cross(p0, f)
    f_perp = f - np.outer(f @ a, a)
    fp = np.linalg.norm(f_perp, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        e1 = f_perp / fp[:, None]
        e2 = cross(a, e1)
        s = -(m_c @ a) / (r * fp)  # n . e2, fixed by the axial moment alone
        c = -np.sqrt(np.clip(1.0 - s * s, 0.0, None))  # n . e1 < 0: pushing in
        ok = (fp > 0.0) & (np.abs(s) <= 1.0) & (c < 0.0)
        normal = c[:, None] * e1 + s[:, None] * e2
        w = m_c - r * cross(normal, f)  # = z (a x F) + tau n, a x F = |F_perp| e2
        tau = np.einsum("ij,ij->i", w, e1) / c
        z = (np.einsum("ij,ij->i", w, e2) - tau * s) / fp
        point = p0 + z[:, None] * a + r * normal
    return point, normal, ok, z
