"""Contact estimation from fingertip F/T readings, and the forward model it inverts.

Everything is vectorised over a batch of readings.  :func:`estimate_contacts`
flags bad rows and never raises on them; :func:`estimate_contact` calls it and
raises a ValueError that explains the first bad reading.  :func:`sensor_reading`
is the forward model: the reading a given contact produces.  Conventions:
:mod:`graspopt.sensing` (sensor frame; the estimate reports what the finger applies
on the object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._jit import njit
from graspopt._linalg import cross
from graspopt._validate import MAX_MAGNITUDE, finite_number, shown
from graspopt.sensing.inversion import SensingStatus, _solve_ellipsoid_rows
from graspopt.sensing.surfaces import CapsuleTip, EllipsoidTip, FingertipSurface, SphereTip

__all__ = [
    "MAX_FRICTION_RATIO", "NO_CONTACT_STATUS", "OK_STATUS", "ContactEstimate", "default_moment_threshold",
    "estimate_contact", "estimate_contacts", "estimate_rows", "sensor_reading",
]

FloatArray = NDArray[np.float64]

_MESSAGES = {
    SensingStatus.NON_FINITE: "the reading must be finite numbers",
    SensingStatus.OUT_OF_RANGE: f"a force or moment component beyond {MAX_MAGNITUDE:g} (N, N*m): not a sensor reading",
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
            f"force={shown(force)}, moment={shown(moment)}: must be arrays of numbers, shape (3,) or (B, 3)"
        ) from exc
    if f.shape != m.shape or f.shape[-1:] != (3,) or f.ndim not in (1, 2):
        raise ValueError(
            f"force of shape {f.shape}, moment of shape {m.shape}: must both be (3,) or (B, 3)"
        )
    return f.reshape(-1, 3), m.reshape(-1, 3)


# status codes as plain integers for the compiled code
_OK, _NO_CONTACT, _NON_FINITE, _PURE_MOMENT, _TANGENT, _OUT_OF_RANGE = (int(SensingStatus[name]) for name in (
    "OK", "NO_CONTACT", "NON_FINITE", "PURE_MOMENT", "TANGENT", "OUT_OF_RANGE"))
OK_STATUS, NO_CONTACT_STATUS = _OK, _NO_CONTACT  # for callers that test the status array (plain ints: cheap)


@njit(cache=True, error_model="numpy")
def _screen_readings(f_on_tip, m_on_tip, threshold, f_solve, no_force):
    """Per reading: usable (finite, within MAX_MAGNITUDE), no force (|F| below threshold or 0),
    and the force to solve with (a dummy (0, 0, -1) for rows without a usable force)."""
    B = f_on_tip.shape[0]
    usable = np.empty(B, dtype=np.bool_)
    for r in range(B):
        ok = True
        for i in range(3):
            if not (abs(f_on_tip[r, i]) <= MAX_MAGNITUDE and abs(m_on_tip[r, i]) <= MAX_MAGNITUDE):
                ok = False  # NaN, inf or out of range: refused below, never squared here
        usable[r] = ok
        f2 = f_on_tip[r, 0] ** 2 + f_on_tip[r, 1] ** 2 + f_on_tip[r, 2] ** 2 if ok else 0.0
        f_norm = math.sqrt(f2)
        no_force[r] = (f_norm < threshold) or (f_norm == 0.0)
        for i in range(3):
            f_solve[r, i] = f_on_tip[r, i] if not no_force[r] else (-1.0 if i == 2 else 0.0)
    return usable


@njit(cache=True, error_model="numpy")
def _contact_figures(f_on_tip, m_on_tip, usable, no_force, moment_threshold, max_ratio, point, normal, status,
                     fn, ft, torsion):
    """Each reading's contact figures and status, from its surface solve (point, normal, status).

    The finger's force on the object is f = -F; f_n = f . n, f_t = f - f_n n and the torsion
    (c x F - M) . n.  A contact needs f_n > 0 and |f_t| <= max_ratio f_n (else TANGENT);
    a reading without a force is NO_CONTACT when its moment is quiet, else PURE_MOMENT;
    refused and idle rows get NaN / zero figures.
    """
    nan = np.nan
    for r in range(f_on_tip.shape[0]):
        finite = True
        for i in range(3):
            if not (math.isfinite(f_on_tip[r, i]) and math.isfinite(m_on_tip[r, i])):
                finite = False
        st = np.int64(status[r])
        if not finite:
            st = _NON_FINITE
        elif not usable[r]:
            st = _OUT_OF_RANGE
        elif no_force[r]:
            quiet = math.sqrt(m_on_tip[r, 0] ** 2 + m_on_tip[r, 1] ** 2 + m_on_tip[r, 2] ** 2) <= moment_threshold
            st = _NO_CONTACT if quiet else _PURE_MOMENT
        if st == _OK:
            f0, f1, f2 = -f_on_tip[r, 0], -f_on_tip[r, 1], -f_on_tip[r, 2]
            n0, n1, n2 = normal[r, 0], normal[r, 1], normal[r, 2]
            f_n = f0 * n0 + f1 * n1 + f2 * n2
            t0, t1, t2 = f0 - f_n * n0, f1 - f_n * n1, f2 - f_n * n2
            p0, p1, p2 = point[r, 0], point[r, 1], point[r, 2]
            c0 = p1 * f_on_tip[r, 2] - p2 * f_on_tip[r, 1] - m_on_tip[r, 0]
            c1 = p2 * f_on_tip[r, 0] - p0 * f_on_tip[r, 2] - m_on_tip[r, 1]
            c2 = p0 * f_on_tip[r, 1] - p1 * f_on_tip[r, 0] - m_on_tip[r, 2]
            if not (f_n > 0.0) or math.sqrt(t0 * t0 + t1 * t1 + t2 * t2) > max_ratio * f_n:
                st = _TANGENT
            else:
                fn[r] = f_n
                ft[r, 0], ft[r, 1], ft[r, 2] = t0, t1, t2
                torsion[r] = c0 * n0 + c1 * n1 + c2 * n2
        status[r] = st
        if st != _OK:
            idle = 0.0 if st == _NO_CONTACT else nan
            fn[r] = idle
            ft[r, :] = idle
            torsion[r] = idle
            point[r, :] = nan
            normal[r, :] = nan


@njit(cache=True, error_model="numpy")
def _estimate_ellipsoid_rows(lin, lin_inv, det, p0, f_on_tip, m_on_tip, threshold, moment_threshold, max_ratio,
                             point, normal, status, fn, ft, torsion):
    """:func:`estimate_rows` on an ellipsoid-family tip (p0 + lin (unit sphere)) in one compiled call.

    The same three steps as for any tip (:func:`_screen_readings`, the surface solve
    :func:`~graspopt.sensing.inversion.solve_ellipsoid`'s rows, :func:`_contact_figures`), the
    same functions, so the same numbers; without the Python between them (every control tick).
    """
    B = f_on_tip.shape[0]
    f_solve = np.empty((B, 3))
    no_force = np.empty(B, dtype=np.bool_)
    usable = _screen_readings(f_on_tip, m_on_tip, threshold, f_solve, no_force)
    m_solve = np.empty((B, 3))
    for r in range(B):
        for i in range(3):
            m_solve[r, i] = m_on_tip[r, i] if usable[r] else 0.0
    ok = np.empty(B, dtype=np.bool_)
    _solve_ellipsoid_rows(lin, lin_inv, det, p0, f_solve, m_solve, point, normal, ok)
    for r in range(B):
        status[r] = _OK if ok[r] else _TANGENT
    _contact_figures(f_on_tip, m_on_tip, usable, no_force, moment_threshold, max_ratio, point, normal, status,
                     fn, ft, torsion)


def estimate_rows(tip: FingertipSurface, f_on_tip: FloatArray, m_on_tip: FloatArray, threshold: float,
                  moment_threshold: float, max_ratio: float, ellipsoid: Any = None, out: Any = None
                  ) -> tuple[FloatArray, FloatArray, NDArray[np.int8], FloatArray, FloatArray, FloatArray]:
    """:func:`estimate_contacts`' work without its checks: (point, normal, status, f_n, f_t, torsion) of rows.

    ``f_on_tip``, ``m_on_tip``: C-contiguous float (B, 3) readings; the parameters already
    checked (a caller that checked them once, :class:`graspopt.control.GraspController`, calls
    this every tick).  ``ellipsoid``: the tip's ``ellipsoid_map()`` when the caller keeps it;
    ``out``: arrays for the six results (the shapes and dtypes returned) to write into and
    return, when the caller reuses them.
    """
    B = f_on_tip.shape[0]
    if out is not None and not isinstance(tip, CapsuleTip):
        point, normal, status, fn, ft, torsion = out
    else:
        point, normal, ft = np.empty((B, 3)), np.empty((B, 3)), np.empty((B, 3))
        fn, torsion = np.empty(B), np.empty(B)
        status = np.empty(B, dtype=np.int8)
    if not isinstance(tip, CapsuleTip):
        lin, lin_inv, det, p0 = tip.ellipsoid_map() if ellipsoid is None else ellipsoid
        _estimate_ellipsoid_rows(lin, lin_inv, det, p0, f_on_tip, m_on_tip, threshold, moment_threshold, max_ratio,
                                 point, normal, status, fn, ft, torsion)
        return point, normal, status, fn, ft, torsion
    f_solve = np.empty((B, 3))
    no_force = np.empty(B, dtype=np.bool_)
    usable = _screen_readings(f_on_tip, m_on_tip, threshold, f_solve, no_force)
    # every row is solved (rows without a usable force with a dummy one, masked out below)
    point, normal, status = tip.solve(f_solve, np.where(usable[:, None], m_on_tip, 0.0))
    point, normal = np.ascontiguousarray(point), np.ascontiguousarray(normal)
    status = np.ascontiguousarray(status, dtype=np.int8)
    _contact_figures(f_on_tip, m_on_tip, usable, no_force, moment_threshold, max_ratio, point, normal, status,
                     fn, ft, torsion)
    if out is None:
        return point, normal, status, fn, ft, torsion
    for dest, value in zip(out, (point, normal, status, fn, ft, torsion), strict=True):
        dest[...] = value
    return out


#: estimate_contacts' default max_friction_ratio: readings needing |f_t| / f_n above it are refused as tangent
MAX_FRICTION_RATIO = 10.0


def default_moment_threshold(tip: FingertipSurface, threshold: float) -> float:
    """estimate_contacts' default moment_threshold, N*m: ``threshold * tip.bounding_radius``."""
    return threshold * tip.bounding_radius


def estimate_contacts(
    tip: FingertipSurface,
    forces: ArrayLike,
    moments: ArrayLike,
    *,
    threshold: float = 1e-3,
    moment_threshold: float | None = None,
    max_friction_ratio: float = MAX_FRICTION_RATIO,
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
        raise ValueError(f"threshold={shown(threshold)}: must be >= 0 (N)")
    if moment_threshold is None:
        moment_threshold = default_moment_threshold(tip, threshold)
    moment_threshold = finite_number("moment_threshold", moment_threshold)
    if moment_threshold < 0.0:
        raise ValueError(f"moment_threshold={shown(moment_threshold)}: must be >= 0 (N*m)")
    try:
        max_ratio = float(max_friction_ratio)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"max_friction_ratio={shown(max_friction_ratio)}: must be > 0") from exc
    if not max_ratio > 0.0:
        raise ValueError(f"max_friction_ratio={shown(max_friction_ratio)}: must be > 0")

    point, normal, status, fn, ft, torsion = estimate_rows(tip, f_on_tip, m_on_tip, threshold, moment_threshold,
                                                           max_ratio)
    contact = status == _OK
    valid = contact | (status == _NO_CONTACT)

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
        return -f, -(cross(c, f) + t[..., None] * n)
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
    max_friction_ratio: float = MAX_FRICTION_RATIO,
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
