"""The paper's closed-form single-finger law and its error figures.

Bicchi, Salisbury & Dario (ICRA 1989), sections 2 and 3.  One finger's normal
force ``f_n`` is chosen, given the measured friction load, to minimise

    eps = alpha * |f_n - F_nom| + beta / (distance of the contact state from slip)

(eq. 3).  Everything here is vectorised with NumPy broadcasting: pass scalars
or arrays of matching shape.  Units are SI: forces in N, moments in N*m, the
torsion coefficient K' (``torsion``) in m.

``f_t`` is the magnitude of the tangential (friction) force and ``m`` the
torsional moment about the contact normal; their signs are ignored (the limit
surface is symmetric), so a signed planar ``f_t`` may be passed as is.

``beta = 0`` (alpha/beta = infinity, total confidence in mu) is allowed, and so
is ``alpha = 0`` with ``beta > 0`` (no preference for F_nom: the law then asks for
F_crush; without a crush limit, F_crush = +inf, no finite force is optimal and the law
refuses it).  ``alpha = beta = 0`` makes eps identically zero and is rejected.

Input checking.  The law functions (``optimal_normal_force_*``, ``error_figure_*``,
``classify_contact``, ``regime``) refuse non-numeric or non-finite input with a
ValueError naming the argument (F_crush may be +inf: no crush limit), and mu, K'
outside [1e-12, 1e12] (as :class:`graspopt.Contact` does).  The
evaluation kernels (``slip_margin_*``, ``slip_error_*``, ``force_error``,
``limit_surface_norm``) do not check: they run on every planner tick and on solver
output, where a NaN must propagate so the caller's own check sees it (NaN in, NaN
out; documented, not refused).

At the boundary.  With beta = 0 the optimum lies on the slip boundary; the closed
forms return the least float f_n (up to a few ulps) at which :func:`slip_margin_2d` /
:func:`slip_margin_3d`, evaluated in floating point, is >= 0, so the state is
classified slip-safe (on the line), never SLIPPING by a rounding step.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import MAX_MAGNITUDE, MIN_MAGNITUDE
from graspopt._validate import float_array as _floats
from graspopt._validate import shown as _shown

__all__ = [
    "ContactState",
    "classify_contact",
    "error_figure",
    "error_figure_2d",
    "error_figure_3d",
    "error_from_margin",
    "force_error",
    "limit_surface_norm",
    "optimal_normal_force_2d",
    "optimal_normal_force_3d",
    "optimum_offset",
    "regime",
    "slip_error_2d",
    "slip_error_3d",
    "slip_margin",
    "slip_margin_2d",
    "slip_margin_3d",
    "slip_ratio",
    "unclipped_normal_force_2d",
    "unclipped_normal_force_3d",
]

FloatArray = NDArray[np.float64]


def _finite(name: str, value: ArrayLike) -> FloatArray:
    arr = _floats(name, value)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={_shown(value)}: must be finite numbers")
    return arr


def _positive(name: str, value: ArrayLike) -> FloatArray:
    """mu or K': > 0 and of a magnitude the law can evaluate ([MIN_MAGNITUDE, MAX_MAGNITUDE])."""
    arr = _floats(name, value, "finite and > 0")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{name}={_shown(value)}: must be finite and > 0")
    if np.any(arr < MIN_MAGNITUDE) or np.any(arr > MAX_MAGNITUDE):
        raise ValueError(f"{name}={_shown(value)}: magnitude must be within [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]; "
                         "outside it K' mu f_n and the limit-surface norm leave double precision")
    return arr


def _force_limits(f_min: ArrayLike, f_crush: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """F_min finite, F_crush not NaN (+inf allowed: no limit), F_crush >= F_min."""
    lo = _finite("f_min", f_min)
    hi = _floats("f_crush", f_crush, "a number (+inf: no limit) >= f_min")
    if np.any(np.isnan(hi)) or np.any(hi < lo):
        raise ValueError(f"f_crush={_shown(f_crush)}: must be a number (+inf: no limit) >= f_min={_shown(f_min)}")
    return lo, hi


def _law_inputs(alpha: ArrayLike, beta: ArrayLike, f_min: ArrayLike, f_crush: ArrayLike
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The weights and force limits of the law (eq. 5, eq. 11); alpha = 0 without a crush limit is refused:
    eps = beta / distance then falls for ever, so no finite f_n is optimal."""
    a, b = _weights(alpha, beta)
    lo, hi = _force_limits(f_min, f_crush)
    if np.any((a == 0.0) & np.isinf(hi)):
        raise ValueError(f"alpha={_shown(alpha)} with f_crush={_shown(f_crush)}: no finite normal force is optimal "
                         "(eps falls for ever as f_n grows); give alpha > 0 or a finite f_crush")
    return a, b, lo, hi


def _weights(alpha: ArrayLike, beta: ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = _floats("alpha", alpha, "finite and >= 0")
    b = _floats("beta", beta, "finite and >= 0")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise ValueError(f"alpha={_shown(alpha)}: must be finite and >= 0")
    if not np.all(np.isfinite(b)) or np.any(b < 0.0):
        raise ValueError(f"beta={_shown(beta)}: must be finite and >= 0 (beta = 0 means alpha/beta = inf)")
    if np.any((a == 0.0) & (b == 0.0)):
        raise ValueError("alpha=0 and beta=0: at least one weight must be positive")
    return a, b


def _beta_over_alpha(a: FloatArray, b: FloatArray) -> FloatArray:
    """beta/alpha with 0/alpha = 0 and beta/0 = inf."""
    safe_a = np.where(a > 0.0, a, 1.0)
    with np.errstate(over="ignore"):  # beta / alpha beyond the float range is inf, as beta / 0 is
        return np.where(a > 0.0, b / safe_a, np.inf)


def limit_surface_norm(mu: ArrayLike, torsion: ArrayLike) -> FloatArray:
    """N = sqrt(K'^2 + mu^2 + K'^2 mu^2), the numerator of eq. 10.

    N is the Euclidean norm of the limit-surface normal (K' mu, -K', -mu) in
    (f_n, f_t, m) space, so (K' mu f_n - mu |m| - K' f_t) / N is a distance.
    """
    mu = _floats("mu", mu, "numbers")
    k = _floats("torsion", torsion, "numbers")
    # hypot: no overflow of the squares for large K' or mu (k mu itself must be finite)
    return np.hypot(np.hypot(k, mu), k * mu)


def force_error(f_n: ArrayLike, f_nom: ArrayLike) -> FloatArray:
    """eps_f = |f_n - F_nom| (eq. 1), in N."""
    return np.abs(_floats("f_n", f_n, "numbers") - _floats("f_nom", f_nom, "numbers"))


def slip_margin_2d(f_n: ArrayLike, f_t: ArrayLike, mu: ArrayLike) -> FloatArray:
    """Signed distance of (f_n, f_t) from the slip line f_t = mu f_n, in N.

    Positive inside the friction cone, negative when slipping.
    """
    mu = _floats("mu", mu, "numbers")
    f_t, f_n = _floats("f_t", f_t, "numbers"), _floats("f_n", f_n, "numbers")
    h = np.hypot(mu, 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        out = (mu * f_n - np.abs(f_t)) / h
        if np.isfinite(out).all():  # the usual case, to the bit as the closed forms evaluate it
            return out
        # mu f_n overflowed (both ~1e154 or more) though the distance itself is a float: divided first
        return np.where(np.isfinite(out), out, (mu / h) * f_n - np.abs(f_t) / h)


def slip_margin_3d(
    f_n: ArrayLike, f_t: ArrayLike, m: ArrayLike, mu: ArrayLike, torsion: ArrayLike,
    norm: ArrayLike | None = None,
) -> FloatArray:
    """Signed distance of (f_n, f_t, m) from the linearised limit surface (eq. 9).

    ``(K' mu f_n - mu |m| - K' f_t) / N`` with N from :func:`limit_surface_norm`
    (``norm``, when the caller has it: it depends on mu and K' only); positive
    when slip-safe.
    """
    mu = _floats("mu", mu, "numbers")
    k = _floats("torsion", torsion, "numbers")
    f_t, m = _floats("f_t", f_t, "numbers"), _floats("m", m, "numbers")
    f_n = _floats("f_n", f_n, "numbers")
    N = limit_surface_norm(mu, k) if norm is None else np.asarray(norm, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.asarray((k * mu * f_n - mu * np.abs(m) - k * np.abs(f_t)) / N)
        if np.isfinite(out).all():  # the usual case, to the bit as the closed forms evaluate it
            return out
        # a product overflowed (inputs ~1e154 or more) though the distance itself is a float: divided first
        return np.asarray(np.where(np.isfinite(out), out,
                                   (k * mu / N) * f_n - (mu / N) * np.abs(m) - (k / N) * np.abs(f_t)))


def slip_margin(
    f_n: ArrayLike, f_t: ArrayLike, m: ArrayLike = 0.0, *, mu: ArrayLike, torsion: ArrayLike | None = None,
    norm: ArrayLike | None = None,
) -> FloatArray:
    """Signed distance of a contact state from slip, N, for either contact model (> 0: slip-safe).

    A soft contact (``torsion`` = K' > 0, m) is measured from the linearised limit surface
    (eq. 9, :func:`slip_margin_3d`), a point contact (``torsion`` None, or +inf) from the
    friction cone (eq. 2, :func:`slip_margin_2d`; ``m`` plays no part).  K' = inf is the
    point model's place in the soft one: as K' grows, eq. 10's distance tends to eq. 2's.
    So one array of K' (inf for the point contacts) evaluates a mixed grasp in one call.
    ``norm``: N of eq. 10 per contact when the caller has it (:func:`limit_surface_norm`;
    its point entries are not used).  An evaluation kernel: NaN in, NaN out, no checks.
    """
    if torsion is None:
        return slip_margin_2d(f_n, f_t, mu)
    k = _floats("torsion", torsion, "numbers")
    point = k == np.inf
    if not point.any():
        return slip_margin_3d(f_n, f_t, m, mu, k, norm)
    planar = slip_margin_2d(f_n, f_t, mu)
    if point.all():
        return planar
    soft = slip_margin_3d(f_n, f_t, m, mu, np.where(point, 1.0, k),
                          None if norm is None else np.where(point, 1.0, norm))
    return np.asarray(np.where(point, planar, soft))


def _inverse_margin(margin: FloatArray) -> FloatArray:
    safe = np.where(margin > 0.0, margin, 1.0)
    return np.where(margin > 0.0, 1.0 / safe, np.inf)


def slip_error_2d(f_n: ArrayLike, f_t: ArrayLike, mu: ArrayLike) -> FloatArray:
    """eps_s = sqrt(mu^2 + 1) / (mu f_n - f_t) (eq. 2), in 1/N; inf when slipping."""
    return _inverse_margin(slip_margin_2d(f_n, f_t, mu))


def slip_error_3d(
    f_n: ArrayLike, f_t: ArrayLike, m: ArrayLike, mu: ArrayLike, torsion: ArrayLike
) -> FloatArray:
    """eps_s = N / (K' mu f_n - mu |m| - K' f_t) (eq. 10); inf outside the limit surface."""
    return _inverse_margin(slip_margin_3d(f_n, f_t, m, mu, torsion))


def error_from_margin(alpha: FloatArray, beta: FloatArray, e_f: FloatArray, margin: FloatArray,
                      tolerance: float = 0.0) -> FloatArray:
    """eps = alpha eps_f + beta / margin (eq. 3) from a state's force error and slip margin (arrays).

    An evaluation kernel (no checks), for callers that already have the margins
    (:meth:`graspopt.layout.Layout.figures`).  ``tolerance`` (N) is how well the margin is
    known: a margin within it of zero is *on the slip boundary*, on either side, and its
    slip term is beta / ``tolerance`` (the distance the margin resolves), so eps is the
    same for a margin of -2e-13 N and one of +2e-13 N, and continuous where the band ends.
    Beyond the band, outside the slip-safe region (margin < -tolerance), eps = inf.  With
    the default ``tolerance=0`` (one exact state, the law functions): eps = inf on the
    boundary itself when beta > 0, while beta = 0 (regime a) admits it.
    """
    if np.size(margin) and np.ndim(margin) and margin.min() > tolerance:  # all strictly inside (the usual case)
        return alpha * e_f + beta / margin
    distance = np.maximum(margin, tolerance)  # the boundary band's margins read as the tolerance
    safe = np.where(distance > 0.0, distance, 1.0)
    beta_term = np.where(distance > 0.0, beta / safe, np.where(beta > 0.0, np.inf, 0.0))
    beta_term = np.where(margin < -tolerance, np.inf, beta_term)
    return alpha * e_f + beta_term


def error_figure_2d(
    f_n: ArrayLike,
    f_t: ArrayLike,
    *,
    mu: ArrayLike,
    f_nom: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
) -> FloatArray:
    """eps = alpha eps_f + beta eps_s (eq. 3 with eq. 1 and eq. 2).

    Returns inf outside the friction cone (and on its boundary when beta > 0).
    With beta = 0 the boundary itself is admissible (regime a).
    """
    a, b = _weights(alpha, beta)
    f_n, f_t, f_nom = _finite("f_n", f_n), _finite("f_t", f_t), _finite("f_nom", f_nom)
    mu = _positive("mu", mu)
    return error_from_margin(a, b, force_error(f_n, f_nom), slip_margin_2d(f_n, f_t, mu))


def error_figure_3d(
    f_n: ArrayLike,
    f_t: ArrayLike,
    m: ArrayLike,
    *,
    mu: ArrayLike,
    torsion: ArrayLike,
    f_nom: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
) -> FloatArray:
    """eps = alpha eps_f + beta eps_s (eq. 3 with eq. 1 and eq. 10), soft finger."""
    a, b = _weights(alpha, beta)
    f_n, f_t, m, f_nom = _finite("f_n", f_n), _finite("f_t", f_t), _finite("m", m), _finite("f_nom", f_nom)
    mu, torsion = _positive("mu", mu), _positive("torsion", torsion)
    return error_from_margin(a, b, force_error(f_n, f_nom), slip_margin_3d(f_n, f_t, m, mu, torsion))


def error_figure(
    f_n: ArrayLike,
    f_t: ArrayLike,
    m: ArrayLike = 0.0,
    *,
    mu: ArrayLike,
    f_nom: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
    torsion: ArrayLike | None = None,
) -> FloatArray:
    """eps of eq. 3 for either contact model: :func:`error_figure_3d` with ``torsion`` (K', m),
    :func:`error_figure_2d` without (a point contact; ``m`` plays no part)."""
    if torsion is None:
        return error_figure_2d(f_n, f_t, mu=mu, f_nom=f_nom, alpha=alpha, beta=beta)
    return error_figure_3d(f_n, f_t, m, mu=mu, torsion=torsion, f_nom=f_nom, alpha=alpha, beta=beta)


def slip_ratio(mu: ArrayLike, torsion: ArrayLike | None = None) -> FloatArray:
    """How far f_n must rise per N of slip distance: 1 / sin phi, tan phi = mu, for a point contact
    (eq. 2: d = sin phi (f_n - |f_t|/mu)), N / (K' mu) for a soft one (eq. 10: d = (K' mu / N)
    (f_n - |f_t|/mu - |m|/K')).  Written without mu^2 or K'^2, which overflow for large values;
    arguments are not checked."""
    mu = np.asarray(mu, dtype=float)
    if torsion is None:
        return np.asarray(np.sqrt(1.0 + (1.0 / mu) ** 2))  # 1 / sin phi
    return np.asarray(np.sqrt((1.0 / mu) ** 2 + (1.0 / np.asarray(torsion, dtype=float)) ** 2 + 1.0))  # N / (K' mu)


def optimum_offset(alpha: ArrayLike, beta: ArrayLike, mu: ArrayLike, torsion: ArrayLike | None = None) -> FloatArray:
    """How far the single-finger optimum f_n^ lies above the least slip-safe normal force, N.

    sqrt(beta/alpha) sqrt(N / (K' mu)) for a soft contact (eq. 12), sqrt(beta/alpha) /
    sqrt(sin phi), tan phi = mu, for a point contact (eq. 4: ``torsion`` None or inf,
    the limit of N / (K' mu) as K' grows); inf where alpha = 0.  The contact state there
    sits mu * offset / c from its slip boundary (c = N / K' soft, sqrt(mu^2 + 1) point).
    Written without mu^2 or K'^2, which overflow for large values.  Arguments are not
    checked (the law functions check theirs).
    """
    ratio = slip_ratio(mu, torsion)
    return np.asarray(np.sqrt(_beta_over_alpha(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float)) * ratio))


#: At most this many one-ulp steps move a closed-form f_n^ onto the safe side of
#: its slip boundary (measured: 1 for eq. 4, up to 3 for eq. 12 on 2e4 random inputs).
_BOUNDARY_STEPS = 8


def _onto_boundary(f_hat: FloatArray, margin: Callable[[FloatArray], FloatArray], beta: FloatArray) -> FloatArray:
    """f_hat moved up by whole ulps until ``margin(f_hat)`` (the kernel the classifier uses) is
    >= 0, or > 0 where beta > 0 (eps = inf on the boundary there).  f_hat is the exact optimum
    rounded; the rounding of the quotient f_t/mu (and of the margin's own arithmetic) can put it
    one to a few ulps outside the cone, which the law must not do."""
    f = np.asarray(f_hat, dtype=float)
    for _ in range(_BOUNDARY_STEPS):
        d = margin(f)
        out = np.isfinite(f) & ((d < 0.0) | ((d == 0.0) & (beta > 0.0)))
        if not out.any():
            break
        f = np.where(out, np.nextafter(f, np.inf), f)
    return f


def _clip_law(
    f_hat: FloatArray, f_min: FloatArray, f_crush: FloatArray
) -> FloatArray | np.float64:
    f_star = np.minimum(f_crush, f_hat)
    out = np.maximum(f_min, f_star)
    return out[()] if out.ndim == 0 else out


def optimal_normal_force_2d(
    f_t: ArrayLike,
    *,
    mu: ArrayLike,
    f_nom: ArrayLike,
    f_crush: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
    f_min: ArrayLike = 0.0,
) -> FloatArray | np.float64:
    """Optimal normal force of a planar contact, eq. 4-5, in N.

    f_n^ = max{F_nom, |f_t|/mu + sqrt(beta/alpha) / sqrt(sin phi)},  tan phi = mu   (eq. 4)
    f_n* = min{F_crush, f_n^}                                                      (eq. 5)

    At f_n^ the contact state sits at distance sqrt(beta/alpha) sqrt(sin phi)
    from the slip line.  When f_n* = F_crush < f_n^ the finger cannot reach its
    optimum (and may slip): :func:`classify_contact` tells.
    """
    mu = _positive("mu", mu)
    a, b, lo, hi = _law_inputs(alpha, beta, f_min, f_crush)
    load = _finite("f_t", f_t)
    nom = _finite("f_nom", f_nom)
    return _clip_law(unclipped_normal_force_2d(load, mu, nom, a, b), lo, hi)


def unclipped_normal_force_2d(load: ArrayLike, mu: ArrayLike, nom: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Eq. 4's f_n^ of a planar contact, N, before eq. 5's clip, on the safe side of the slip line.

    The kernel of :func:`optimal_normal_force_2d` without its input checks: the arguments
    (|f_t| N, mu, F_nom N, alpha, beta) must be valid already, as a control loop that checked
    them once has them (:class:`graspopt.control.AdaptiveGrip`, with a Contact's values).
    """
    b, mu = np.asarray(b, dtype=float), np.asarray(mu, dtype=float)
    with np.errstate(over="ignore"):  # |f_t|/mu beyond the float range: f_n^ = inf, clipped later
        f_hat = np.maximum(nom, np.abs(load) / mu + optimum_offset(a, b, mu))
        return _onto_boundary(f_hat, lambda f: slip_margin_2d(f, load, mu), b)


def optimal_normal_force_3d(
    f_t: ArrayLike,
    m: ArrayLike,
    *,
    mu: ArrayLike,
    torsion: ArrayLike,
    f_nom: ArrayLike,
    f_crush: ArrayLike,
    alpha: ArrayLike,
    beta: ArrayLike,
    f_min: ArrayLike = 0.0,
) -> FloatArray | np.float64:
    """Optimal normal force of a soft-finger contact, eq. 11-12, in N.

    f_n^ = max{F_nom, |f_t|/mu + |m|/K' + sqrt(beta/alpha) sqrt(N / (K' mu))}   (eq. 12)
    f_n* = min{F_crush, f_n^}                                                 (eq. 11)

    with N = sqrt(K'^2 + mu^2 + K'^2 mu^2) (:func:`limit_surface_norm`).
    """
    mu = _positive("mu", mu)
    k = _positive("torsion", torsion)
    a, b, lo, hi = _law_inputs(alpha, beta, f_min, f_crush)
    load = _finite("f_t", f_t)
    moment = _finite("m", m)
    nom = _finite("f_nom", f_nom)
    return _clip_law(unclipped_normal_force_3d(load, moment, mu, k, nom, a, b), lo, hi)


def unclipped_normal_force_3d(load: ArrayLike, moment: ArrayLike, mu: ArrayLike, k: ArrayLike, nom: ArrayLike,
                              a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Eq. 12's f_n^ of a soft-finger contact, N, before eq. 11's clip, on the safe side of the
    limit surface.

    The kernel of :func:`optimal_normal_force_3d` without its input checks (|f_t| N, |m| N*m,
    mu, K' m, F_nom N, alpha, beta valid already; see :func:`unclipped_normal_force_2d`).
    """
    b = np.asarray(b, dtype=float)
    mu, k = np.asarray(mu, dtype=float), np.asarray(k, dtype=float)
    n = limit_surface_norm(mu, k)
    with np.errstate(over="ignore"):  # loads beyond the float range: f_n^ = inf, clipped later
        f_hat = np.maximum(nom, np.abs(load) / mu + np.abs(moment) / k + optimum_offset(a, b, mu, k))
        return _onto_boundary(f_hat, lambda f: slip_margin_3d(f, load, moment, mu, k, n), b)


class ContactState(IntEnum):
    """Region of the f_n - f_t plane a contact state lies in (paper, Fig. 2)."""

    SAFE = 0
    SLIPPING = 1
    ABOVE_CRUSH = 2
    BELOW_NOISE = 3


def classify_contact(
    f_n: ArrayLike,
    f_t: ArrayLike,
    *,
    mu: ArrayLike,
    f_crush: ArrayLike,
    f_min: ArrayLike = 0.0,
    m: ArrayLike = 0.0,
    torsion: ArrayLike | None = None,
) -> FloatArray:
    """Classify contact states into the Fig. 2 regions.

    A state exactly on the slip boundary (margin 0, e.g. the beta = 0 optimum) is SAFE:
    the boundary belongs to the admissible set (regime a).

    Returns an integer array of :class:`ContactState` codes.  Where a state
    violates several limits the most urgent wins: slipping, then above
    F_crush, then below the sensor noise threshold F_min.  With ``torsion``
    given, slip is judged on the soft-finger limit surface (eq. 9), otherwise
    on the Coulomb cone (m ignored).
    """
    f_n, f_t, m = _finite("f_n", f_n), _finite("f_t", f_t), _finite("m", m)
    mu = _positive("mu", mu)
    f_min, f_crush = _force_limits(f_min, f_crush)
    margin = slip_margin(f_n, f_t, m, mu=mu, torsion=None if torsion is None else _positive("torsion", torsion))
    state = np.full(np.broadcast(f_n, margin).shape, int(ContactState.SAFE))
    state = np.where(f_n < f_min, int(ContactState.BELOW_NOISE), state)
    state = np.where(f_n > f_crush, int(ContactState.ABOVE_CRUSH), state)
    state = np.where(margin < 0.0, int(ContactState.SLIPPING), state)
    return state[()] if state.ndim == 0 else state


def regime(
    *,
    mu: float,
    f_nom: float,
    alpha: float,
    beta: float,
    torsion: float | None = None,
) -> str:
    """The Fig. 4 regime of a parameter set: ``"a"``, ``"b"`` or ``"c"``.

    (a) beta = 0: the optimal trajectory runs on the slip line (above F_nom);
    (b) alpha/beta >= 1/(F_nom^2 sin phi): it passes through F_nom at f_t = 0;
    (c) alpha/beta <  1/(F_nom^2 sin phi): even at rest the optimum is above F_nom.
    For a soft finger (``torsion`` given) 1/sin phi becomes N/(K' mu), from eq. 12.
    The boundary case (equality) counts as (b): the trajectory touches F_nom.
    """
    a, b = _weights(alpha, beta)
    mu_arr = _positive("mu", mu)
    nom = _finite("f_nom", f_nom)
    if a.size != 1 or b.size != 1 or mu_arr.size != 1 or nom.size != 1:
        raise ValueError(f"mu={_shown(mu)}, f_nom={_shown(f_nom)}, alpha={_shown(alpha)}, beta={_shown(beta)}: "
                         "must be single numbers")
    if float(b.reshape(())) == 0.0:
        return "a"
    k = None
    if torsion is not None:
        k = _positive("torsion", torsion)
        if k.size != 1:
            raise ValueError(f"torsion={_shown(torsion)}: must be a single number")
    # the optimum at f_t = 0 is F_nom exactly when its offset does not exceed F_nom
    offset = float(optimum_offset(a, b, mu_arr, k).reshape(()))
    return "b" if offset <= float(nom.reshape(())) else "c"
