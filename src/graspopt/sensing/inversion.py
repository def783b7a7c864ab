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

import math
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from graspopt._jit import njit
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
    """Each row (last axis) of ``v`` divided by its norm; NaN for a zero or non-finite row.

    Each row is scaled by its largest entry first: its squares would overflow from entries of
    ~1e154 and lose digits (denormal) below ~1e-154, giving normals that are not unit.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        big = np.abs(v).max(axis=-1, keepdims=True)
        u = v / np.where(np.isfinite(big) & (big > 0.0), big, 1.0)
        return u / np.linalg.norm(u, axis=-1, keepdims=True)


@njit(cache=True, error_model="numpy")
def _unit_sphere_root(g: FloatArray, m: FloatArray, y: FloatArray) -> bool:
    """Solve m = y x g + kappa y, |y| = 1, g . y < 0 for one reading (eq. 2-4 of the module docstring).

    g must be non-zero.  Writes y (3,) and returns False where the root is tangent
    (alpha = 0 to rounding); y is then NaN.
    """
    big_g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2]
    big_g = math.sqrt(big_g2)
    gh0, gh1, gh2 = g[0] / big_g, g[1] / big_g, g[2] / big_g
    s = m[0] * gh0 + m[1] * gh1 + m[2] * gh2
    mp0, mp1, mp2 = m[0] - s * gh0, m[1] - s * gh1, m[2] - s * gh2
    p = mp0 * mp0 + mp1 * mp1 + mp2 * mp2
    b = s * s + p - big_g2
    disc = math.hypot(b, 2.0 * big_g * s)
    # the root of eq. (4) in [0, 1], in the form without cancellation for the sign of b
    v = 2.0 * s * s / (b + disc) if b > 0.0 else (disc - b) / (2.0 * big_g2)
    if not v > 0.0:  # NaN or a tangent root
        y[:] = np.nan
        return False
    v = min(v, 1.0)
    alpha = -math.sqrt(v)
    kappa = s / alpha
    den = kappa * kappa + big_g2
    # y_perp = (kappa m_perp + g x m_perp) / (kappa^2 + G^2), eq. (3)
    y0 = alpha * gh0 + (kappa * mp0 + g[1] * mp2 - g[2] * mp1) / den
    y1 = alpha * gh1 + (kappa * mp1 + g[2] * mp0 - g[0] * mp2) / den
    y2 = alpha * gh2 + (kappa * mp2 + g[0] * mp1 - g[1] * mp0) / den
    norm = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y[0], y[1], y[2] = y0 / norm, y1 / norm, y2 / norm
    return True


@njit(cache=True, error_model="numpy")
def _solve_ellipsoid_rows(lin, lin_inv, det, p0, f, mom, point, normal, ok):
    """solve_ellipsoid's rows (compiled: it runs every control tick)."""
    g = np.empty(3)
    m = np.empty(3)
    y = np.empty(3)
    for r in range(f.shape[0]):
        # moment about the centre, M' = M - p0 x F, then g = L^-1 F and m = L^T M' / det(L)
        mc0 = mom[r, 0] - (p0[1] * f[r, 2] - p0[2] * f[r, 1])
        mc1 = mom[r, 1] - (p0[2] * f[r, 0] - p0[0] * f[r, 2])
        mc2 = mom[r, 2] - (p0[0] * f[r, 1] - p0[1] * f[r, 0])
        for i in range(3):
            g[i] = lin_inv[i, 0] * f[r, 0] + lin_inv[i, 1] * f[r, 1] + lin_inv[i, 2] * f[r, 2]
            m[i] = (mc0 * lin[0, i] + mc1 * lin[1, i] + mc2 * lin[2, i]) / det
        ok[r] = _unit_sphere_root(g, m, y)
        # c = p0 + L y, n = L^-T y / |L^-T y|
        nn = 0.0
        for i in range(3):
            point[r, i] = p0[i] + lin[i, 0] * y[0] + lin[i, 1] * y[1] + lin[i, 2] * y[2]
            normal[r, i] = y[0] * lin_inv[0, i] + y[1] * lin_inv[1, i] + y[2] * lin_inv[2, i]
            nn += normal[r, i] * normal[r, i]
        nn = math.sqrt(nn)
        for i in range(3):
            normal[r, i] /= nn


def solve_ellipsoid(
    lin: FloatArray, lin_inv: FloatArray, det: float, p0: FloatArray, f: FloatArray, mom: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Contact point and outward normal on the ellipsoid p0 + lin (unit sphere), per row of f, mom (B, 3).

    The third output is False where the root is tangent (point and normal NaN).
    """
    f = np.ascontiguousarray(f, dtype=float)
    point = np.empty_like(f)
    normal = np.empty_like(f)
    ok = np.empty(f.shape[0], dtype=np.bool_)
    _solve_ellipsoid_rows(np.ascontiguousarray(lin, dtype=float), np.ascontiguousarray(lin_inv, dtype=float),
                          float(det), np.ascontiguousarray(p0, dtype=float), f,
                          np.ascontiguousarray(mom, dtype=float), point, normal, ok)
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
