"""A grasp's contacts as arrays: the one per-contact type every planner, solver and result uses.

:class:`Layout` holds the contacts' models and parameters in contact order (what a
:class:`graspopt.ForcePlanner` is built for and keeps fixed), the per-contact
constants of the formulation (the slip-distance floor, the variable scale, the
nominal plan of the tie-break), and evaluates a plan's per-contact figures
(:class:`ContactFigures`: normal and tangential forces, moments, slip margins, eps)
and its true max eps (:meth:`Layout.max_eps`) in a few NumPy calls, for one plan
or a batch.  Every figure comes from :mod:`graspopt.analytic`, the one
implementation of the law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from graspopt import analytic
from graspopt._validate import readonly
from graspopt.contact import Contact
from graspopt.grasp import Grasp

__all__ = ["LIMIT_TOL", "MARGIN_FLOOR", "ContactFigures", "Layout", "distance_floor", "nominal_plan",
           "on_slip_boundary", "outside_force_limits", "outside_torque_limits", "torsion_scale"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The one tolerance of "inside a limit": slip margins (N), f_min / f_crush (N) and joint
#: torques (N*m) may pass their limit by this much and still count as inside.  A slip margin
#: within it of zero, on either side, is *on the slip boundary* (:func:`on_slip_boundary`):
#: slip-safe, with eps's slip term beta / LIMIT_TOL (docs/theory.md, "When a plan holds").
LIMIT_TOL = 1e-9

#: The friction-cone slack is kept at least this fraction of mu F_crush, so that a
#: plan on the slip boundary (beta = 0) still reads as slip-safe after the
#: solver's rounding.  Larger floors measurably move the optimum (the slack of a
#: soft contact is amplified by N / K' ~ 100 in the torsion direction).
MARGIN_FLOOR = 1e-9


def distance_floor(contact: Contact) -> float:
    """Smallest slip distance delta the planner accepts for ``contact`` (units of eq. 10 / eq. 2)."""
    slack = MARGIN_FLOOR * contact.mu * contact.f_crush
    if contact.is_soft:
        return slack * float(contact.torsion) / contact.slip_norm  # type: ignore[arg-type]
    return slack / contact.slip_norm


def torsion_scale(grasp: Grasp) -> FloatArray:
    """Diagonal of S with c = S x: the solver works with m / K' (a force) for soft contacts.

    Forces and moments / K' then have the same magnitude, which keeps the cone
    program well conditioned (K' is a few millimetres).
    """
    scale = np.ones(grasp.n_vars)
    for contact, j in zip(grasp.contacts, grasp.offsets, strict=True):
        if contact.is_soft:
            scale[j + 3] = contact.k_torsion
    return scale


def nominal_plan(grasp: Grasp) -> tuple[FloatArray, FloatArray]:
    """The nominal scaled contact vector (F_nom, no friction load) and per-entry weights 1/F_crush.

    The tie-break minimises R(x) = sum_j (weight_j (x_j - nominal_j))^2, x = c / scale.
    """
    nominal = np.zeros(grasp.n_vars)
    weight = np.ones(grasp.n_vars)
    for contact, j in zip(grasp.contacts, grasp.offsets, strict=True):
        nominal[j + 2] = contact.f_nom
        weight[j : j + contact.dim] = 1.0 / contact.f_crush
    return nominal, weight


class ContactFigures(NamedTuple):
    """Per-contact figures of one plan (arrays (k,), f_t (k, 2)) or of a batch (leading axes first).

    Unpacks as ``f_n, f_t, m, margins, eps`` in this order.
    """

    #: f_n, N (along the inward normal)
    normal_forces: FloatArray
    #: (f_t1, f_t2) in the contact frame, N
    tangential_forces: FloatArray
    #: signed moment about the inward normal, N*m (0 for point contacts)
    torsional_moments: FloatArray
    #: signed distance from the slip limit (eq. 10 / eq. 2), N; >= 0 when slip-safe
    margins: FloatArray
    #: eps of eq. 3 (inf outside the limit surface); a passive contact's slip term alone
    epsilon: FloatArray


def outside_torque_limits(tau: FloatArray, limits: FloatArray, tolerance: float = LIMIT_TOL) -> NDArray[np.bool_]:
    """Per joint, |tau_j| above its limit by more than ``tolerance`` N*m (NaN counts as outside):
    the joint-torque rule of the verdict and of the solvers' own checks."""
    return ~(np.abs(tau) <= limits + tolerance)


def on_slip_boundary(margins: FloatArray, tolerance: float = LIMIT_TOL) -> NDArray[np.bool_]:
    """Per contact, a slip margin within ``tolerance`` N of zero on either side (|margin| <= tolerance):
    the contact is on its slip boundary, slip-safe to the verdict's tolerance with no reserve against
    more load (NaN is not on it).  The verdict's boundary rule."""
    return np.abs(margins) <= tolerance


def outside_force_limits(f_n: FloatArray, f_min: FloatArray, f_crush: FloatArray, tolerance: float = LIMIT_TOL
                         ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(below f_min, above F_crush) per contact, each by more than ``tolerance`` N: the one
    normal-force rule of the verdict and of the solvers' own checks."""
    return f_n < f_min - tolerance, f_n > f_crush + tolerance


@dataclass(frozen=True)
class Layout:
    """Per-contact parameters of a grasp as arrays, in contact order, and the figures of its plans."""

    k: int
    n_vars: int
    offsets: IntArray
    soft: NDArray[np.bool_]
    active: NDArray[np.bool_]
    mu: FloatArray
    torsion: FloatArray  # K'; 1.0 for point contacts (unused there)
    slip_norm: FloatArray  # N of eq. 10 (soft) or sqrt(mu^2 + 1)
    f_nom: FloatArray
    f_crush: FloatArray
    f_min: FloatArray
    alpha: FloatArray
    beta: FloatArray
    floor: FloatArray  # distance_floor per contact
    scale: FloatArray  # torsion_scale (n_vars,)
    nominal: FloatArray  # nominal_plan (scaled x)
    weight: FloatArray  # nominal_plan weights (n_vars,)
    # derived once (not constructor arguments): where each contact's numbers sit in x (or c)
    #: index of each contact's f_n
    fn_index: IntArray = field(init=False, repr=False, compare=False)
    #: (k, 2): indices of each contact's (f_t1, f_t2)
    ft_index: IntArray = field(init=False, repr=False, compare=False)
    #: index of each soft contact's moment (m / K' in x); a point contact's f_n, to be masked by ``soft``
    m_index: IntArray = field(init=False, repr=False, compare=False)
    _law_torsion: FloatArray = field(init=False, repr=False, compare=False)
    _law_norm: FloatArray = field(init=False, repr=False, compare=False)
    _counted: NDArray[np.bool_] = field(init=False, repr=False, compare=False)
    _slack_over_distance: FloatArray = field(init=False, repr=False, compare=False)
    _eps_alpha: FloatArray = field(init=False, repr=False, compare=False)

    @classmethod
    def from_grasp(cls, grasp: Grasp) -> Layout:
        cs = grasp.contacts
        nominal, weight = nominal_plan(grasp)

        def arr(values: list[float]) -> FloatArray:
            return np.array(values, dtype=float)

        return cls(
            k=len(cs), n_vars=grasp.n_vars, offsets=np.array(grasp.offsets, dtype=np.int64),
            soft=np.array([c.is_soft for c in cs], dtype=bool),
            active=np.array([c.active for c in cs], dtype=bool),
            mu=arr([c.mu for c in cs]),
            torsion=arr([float(c.torsion) if c.is_soft else 1.0 for c in cs]),  # type: ignore[arg-type]
            slip_norm=arr([c.slip_norm for c in cs]), f_nom=arr([c.f_nom for c in cs]),
            f_crush=arr([c.f_crush for c in cs]), f_min=arr([c.f_min for c in cs]),
            alpha=arr([c.alpha for c in cs]), beta=arr([c.beta for c in cs]),
            floor=arr([distance_floor(c) for c in cs]), scale=torsion_scale(grasp),
            nominal=nominal, weight=weight,
        )

    def __post_init__(self) -> None:
        o, soft = self.offsets, self.soft
        derived = {
            "fn_index": o + 2,
            "ft_index": np.stack((o, o + 1), axis=1),
            # m of every contact as one gather: a point contact reads its f_n, replaced by 0
            "m_index": np.where(soft, o + 3, o + 2),
            # analytic.slip_margin's convention: K' = inf is a point contact
            "_law_torsion": np.where(soft, self.torsion, np.inf),
            "_law_norm": analytic.limit_surface_norm(self.mu, self.torsion),
            # the contacts the objective counts: every active one (eq. 3), and every passive one with
            # beta > 0 by its slip term beta / d alone (docs/theory.md, "Passive contacts")
            "_counted": self.active | (self.beta > 0),
            "_eps_alpha": np.where(self.active, self.alpha, 0.0),
            "_slack_over_distance": readonly(np.where(soft, self.slip_norm / self.torsion, self.slip_norm)),
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    def slack_over_distance(self) -> FloatArray:
        """Coefficient of delta in the scaled slip cones: N / K' (soft) or sqrt(mu^2+1) (point); read-only
        (computed once: every tick's polish reads it)."""
        return self._slack_over_distance

    def default_balance(self) -> FloatArray:
        """Balance b of each rotated cone (b u ~ c delta / b): sqrt(c / alpha), exact at the single-finger optimum."""
        c = self.slack_over_distance()
        return np.sqrt(c) * np.where(self.alpha > 0, 1.0 / np.sqrt(np.where(self.alpha > 0, self.alpha, 1.0)), 1.0)

    def with_u(self, objective: str) -> NDArray[np.bool_]:
        """Contacts that carry the barrier term u >= beta / delta: active or passive, beta > 0."""
        return (self.beta > 0) & (objective != "min_normal")

    # -- the figures of a plan ----------------------------------------------------------------
    def figures(self, c: FloatArray) -> ContactFigures:
        """The per-contact figures of a stacked local vector c (n_vars,) or of a batch (..., n_vars).

        Margins by :func:`graspopt.analytic.slip_margin` (eq. 10 soft, eq. 2 point), eps as
        :func:`graspopt.analytic.error_figure` from the same margins (a passive contact: its
        slip term alone), so the result equals the per-contact scalar calls.
        """
        if c.shape == (self.n_vars,) and c.dtype == np.float64:  # one plan (every tick): one compiled call
            from graspopt.kernels import contact_figures_compiled  # numba: not at ``import graspopt``

            k = self.k
            f_n, f_t, m, margins, eps = np.empty(k), np.empty((k, 2)), np.empty(k), np.empty(k), np.empty(k)
            contact_figures_compiled(c, self.offsets, self.soft, self.mu, self.torsion, self._law_norm,
                                     self._eps_alpha, self.beta, self.f_nom, f_n, f_t, m, margins, eps, LIMIT_TOL)
            return ContactFigures(f_n, f_t, m, margins, eps)
        f_t = c[..., self.ft_index]
        f_n = c[..., self.fn_index]
        m = np.where(self.soft, c[..., self.m_index], 0.0)
        margins = self.slip_margins(f_n, np.hypot(f_t[..., 0], f_t[..., 1]), m)
        # error_figure's arithmetic without re-validating alpha, beta (checked by Contact)
        eps = analytic.error_from_margin(self._eps_alpha, self.beta, analytic.force_error(f_n, self.f_nom), margins,
                                         LIMIT_TOL)
        return ContactFigures(f_n, f_t, m, margins, eps)

    def slip_margins(self, f_n: FloatArray, load: FloatArray, m: FloatArray) -> FloatArray:
        """Every contact's slip margin, N (> 0: slip-safe), at normal forces ``f_n``, tangential loads
        ``load`` = |f_t| and moments ``m`` (arrays (k,) or (..., k)): :meth:`Contact.slip_margin` of all
        contacts in one call (:func:`graspopt.analytic.slip_margin`, eq. 10 soft, eq. 2 point)."""
        return analytic.slip_margin(f_n, load, m, mu=self.mu, torsion=self._law_torsion, norm=self._law_norm)

    def max_eps(self, figures: ContactFigures, tolerance: float = LIMIT_TOL) -> float:
        """A plan's true max eps (eq. 3 evaluated): the largest eps over the contacts the objective counts.

        The counted contacts are the active ones and the passive ones with beta > 0 (by
        their slip term); 0 when there is none.  inf when any contact, passive ones
        included, is more than ``tolerance`` N outside its limit surface (``margins <
        -tolerance``; the default is :data:`LIMIT_TOL`, the verdict's).  A counted contact
        more than LIMIT_TOL outside it has eps = inf whatever the tolerance; ``tolerance=0`` makes every
        contact strictly keep its surface (a solver's own check of its answer),
        ``tolerance=inf`` checks nothing (the objective a plan reports).
        """
        margins, eps = figures.margins, figures.epsilon
        if margins.shape == eps.shape == (self.k,) and eps.dtype == np.float64 and margins.dtype == np.float64:
            # one plan: one compiled call
            from graspopt.kernels import max_eps_compiled  # numba: not at ``import graspopt``

            return float(max_eps_compiled(margins, eps, self._counted, tolerance))
        if tolerance < math.inf and bool((margins < -tolerance).any()):
            return math.inf
        return self.objective(eps)

    def force_limits_missed(self, f_n: FloatArray, tolerance: float = LIMIT_TOL
                            ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """:func:`outside_force_limits` with this layout's f_min and F_crush."""
        return outside_force_limits(f_n, self.f_min, self.f_crush, tolerance)

    def objective(self, eps: FloatArray) -> float:
        """:meth:`max_eps` without the limit check, from eps (k,) alone."""
        return float(eps[self._counted].max()) if self._counted.any() else 0.0

    def objectives(self, eps: FloatArray) -> FloatArray:
        """:meth:`objective` of each row of a batch eps (B, k)."""
        if not self._counted.any():
            return np.zeros(eps.shape[0])
        return eps[:, self._counted].max(axis=1)  # type: ignore[no-any-return]
