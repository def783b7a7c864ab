"""What every ForcePlanner backend shares: the contact layout and the backend interface.

A backend is built once for a contact layout (count, models and parameters of
the contacts, the objective) and then solves one tick at a time from the
numbers that change: the scaled grip transform ``Gs = G * scale`` (6, n), the
external wrench and, with a hand, the scaled torque map ``Ts = T * scale``.
It works in the planner's scaled local variables x (c = scale * x, see
:func:`graspopt.planner.torsion_scale`) and returns x, never raising for
numerical trouble: failures come back as a status string.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt.kernels import (
    polish_compiled,
    project_equilibrium_compiled,
    slack_weights_compiled,
    slip_slack_compiled,
)
from graspopt.problem import Layout

__all__ = ["Backend", "BackendResult", "Layout", "ACCEPTED", "polish", "project_equilibrium", "restore_bound",
           "slack_weights"]

FloatArray = NDArray[np.float64]

#: Statuses whose x is a usable plan (plan_forces accepts the same two).
ACCEPTED = ("optimal", "optimal_inaccurate")


@dataclass
class BackendResult:
    """One tick's answer: the scaled local vector x (None when unusable) and a status."""

    x: FloatArray | None
    status: str
    info: dict[str, object] = field(default_factory=dict)


class Backend:
    """Interface of a ForcePlanner backend (one per file in :mod:`graspopt.solvers`)."""

    #: backend name as given to ForcePlanner ("clarabel", "qp:osqp"...)
    name: str = "base"
    #: ticks this backend handed to another solver because it could not certify its own answer
    fallbacks: int = 0

    def __init__(self, layout: Layout, objective: str, *, n_torque: int = 0) -> None:
        self.layout = layout
        self.objective = objective
        self.n_torque = n_torque

    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:  # pragma: no cover - interface
        """Plan for the scaled grip transform ``Gs`` and wrench ``w``; never raises on bad numbers.

        ``true_eps(x)``, when given, evaluates the exact max eps (eq. 3) of a solution, so a
        backend can check its own answer against the cone program's optimum.
        """
        raise NotImplementedError


def project_equilibrium(x: FloatArray, Gs: FloatArray, w: FloatArray, weight: FloatArray | None = None) -> None:
    """x -= M^-1 Gs' (Gs M^-1 Gs')^-1 (Gs x + w) in place: the closest point (metric M) that balances w exactly.

    An interior-point iterate balances the wrench only to the solver's tolerance; the
    correction is of that order.  ``weight`` (the diagonal of M) keeps it off the
    contacts close to their slip boundary, whose eps a small move changes most.
    A rank-deficient Gs leaves x as it is (the caller's checks decide).  Compiled:
    :func:`graspopt.kernels.project_equilibrium_compiled`.
    """
    project_equilibrium_compiled(x, np.ascontiguousarray(Gs, dtype=float), np.asarray(w, dtype=float),
                                 np.ones_like(x) if weight is None else np.asarray(weight, dtype=float))


def slack_weights(layout: Layout, slack: FloatArray) -> FloatArray:
    """Per-variable weights 1 / slack_i^2 of contact i's variables (project_equilibrium's metric).

    The slacks are floored at 1e-6 of the largest, so that the 6 x 6 system of the
    projection stays well conditioned (a contact on its floor next to one far from
    slip made it singular: a 1e17 weight ratio, and the correction was lost).
    """
    out = np.empty(layout.n_vars)
    slack_weights_compiled(np.asarray(slack, dtype=float), layout.offsets, out)
    return out


def polish(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, slack: FloatArray) -> None:
    """A solver's answer put exactly onto equilibrium and back inside every slip floor, in place.

    1. :func:`project_equilibrium` in the metric of :func:`slack_weights` (``slack``: the
       solver's c delta per contact), so the correction goes to contacts far from slip;
    2. a contact that the tolerances left short of its floor (the cone's slack
       r_i = mu f_n - mu |m / K'| - ||f_t|| below c_i delta_floor_i, with a 1e-6 relative
       margin) gets the missing f_n, the smallest change that restores it, and equilibrium
       is projected again with that contact held (weight 1e8 x the heaviest other);
    3. a normal force the projection left above F_crush or below f_min is put back on the
       limit and held there (its f_n weighted as a held contact) in the next projection;
    at most three rounds.
    The caller's checks (ForcePlanner: solution.verdict) judge the result.  Compiled
    (:func:`graspopt.kernels.polish_compiled`): it runs every tick.
    """
    target = layout.floor * layout.slack_over_distance() * (1.0 + 1e-6)
    polish_compiled(x, np.ascontiguousarray(Gs, dtype=float), np.asarray(w, dtype=float), layout.offsets,
                    layout.soft, layout.mu, target, layout.f_min, layout.f_crush, np.asarray(slack, dtype=float))


def slip_slack(layout: Layout, x: FloatArray) -> FloatArray:
    """Per contact, the slack of the program's slip cone at x: mu f_n - mu |m / K'| - ||f_t|| (N)."""
    out = np.empty(layout.k)
    slip_slack_compiled(np.asarray(x, dtype=float), layout.offsets, layout.soft, layout.mu, out)
    return out


def restore_bound(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, t: float,
                  rounds: int = 6) -> FloatArray | None:
    """A plan near x with equilibrium exact and every eps_i <= t, by Newton steps on the active set; None if none.

    Near the load limit the slip distances r_i are tiny (1e-5 ... 1e-10 N) and eps_i ~ beta c / r_i
    changes by the relative amount of a move of r_i: an equilibrium projection of the solver's
    1e-9 N residual can put a contact's eps well above the bound t (polish's weights cannot help
    when every contact is close to slip).  Here the constraints that bind at x are linearised and
    met together, the smallest step (least norm) each round:

    - equilibrium, Gs x = -w;
    - contact i with beta > 0 (counted by the objective) whose eps_i is within 1e-4 of t or above:
      r_i(x) = beta c / (t - alpha |f_n - F_nom|) (1 + 1e-8), i.e. eps_i just below t, written on the
      slack r_i (linear in the cone geometry, so a step from a slipping contact is defined);
    - contact with beta = 0 on its slip floor (r_i below 1.001 x polish's target): r_i = the target;
    - f_n within 1e-7 (relative) of F_crush or f_min, or past it: f_n = that limit.

    Stops when every row is met to 1e-14 of the force scale 1 + max |w|, |x| or after ``rounds``;
    None only when no step is defined (a bound t at or below a contact's force term, NaN).
    The caller's checks (the limits, meets_bound) decide whether the result is accepted.
    """
    L = layout
    c = L.slack_over_distance()
    alpha = np.where(L.active, L.alpha, 0.0)
    has_u = L.beta > 0
    target = L.floor * c * (1.0 + 1e-6)
    off = L.offsets
    fn_i = L.fn_index
    xx = np.array(x, dtype=float)
    n = xx.shape[0]
    if not (t > 0.0 and np.isfinite(t)) or not np.all(np.isfinite(xx)):
        return None
    scale = 1.0 + max(float(np.abs(w).max()), float(np.abs(xx).max()))
    # a row once met stays in the set (a step that ignores it would undo it: the sets oscillated)
    bound_row = np.zeros(L.k, dtype=bool)
    pin = np.zeros(L.k)  # the limit f_n is held at (0: free)
    pinned = np.zeros(L.k, dtype=bool)
    zero_m = np.zeros(L.k, dtype=bool)
    for _ in range(rounds):
        r = slip_slack(L, xx)
        fn = xx[fn_i]
        rows: list[FloatArray] = [Gs[i] for i in range(6)]
        rhs: list[float] = list(-(Gs @ xx + w))
        worst = float(np.abs(rhs).max()) / scale
        for i in range(L.k):
            j = int(off[i])
            g = np.zeros(n)
            ft = xx[j:j + 2]
            nt = float(np.hypot(ft[0], ft[1]))
            g[j + 2] = L.mu[i]
            if nt > 0.0:
                g[j:j + 2] = -ft / nt
            if L.soft[i] and not zero_m[i]:
                g[j + 3] = -L.mu[i] * np.sign(xx[j + 3])
            if L.soft[i] and (zero_m[i] or abs(xx[j + 3]) <= 1e-8 * scale):
                # |m| has a kink at 0, where the steps oscillated: a moment ~0 is held at 0
                zero_m[i] = True
                h = np.zeros(n)
                h[j + 3] = 1.0
                rows.append(h)
                rhs.append(-xx[j + 3])
                worst = max(worst, abs(xx[j + 3]) / scale)
            if has_u[i]:
                room = t - alpha[i] * abs(fn[i] - L.f_nom[i])
                if not room > 0.0:
                    return None
                need = L.beta[i] * c[i] / room
                if r[i] >= need * (1.0 + 1e-4) and not bound_row[i]:
                    continue
                bound_row[i] = True
                # h = r - beta c / (t - alpha |f_n - F_nom|): its f_n derivative has the second term too
                g[j + 2] -= need / room * alpha[i] * np.sign(fn[i] - L.f_nom[i])
                goal = need * (1.0 + 1e-8)
                rows.append(g)
                rhs.append(goal - r[i])
                worst = max(worst, abs(goal - r[i]) / scale)
            elif r[i] < target[i] * 1.001 or bound_row[i]:
                bound_row[i] = True
                rows.append(g)
                rhs.append(target[i] - r[i])
                worst = max(worst, abs(target[i] - r[i]) / scale)
        for i in range(L.k):
            if not pinned[i]:
                near = 1e-7 * L.f_crush[i]
                if fn[i] >= L.f_crush[i] - near:
                    pinned[i], pin[i] = True, L.f_crush[i]
                elif fn[i] <= L.f_min[i] + near:
                    pinned[i], pin[i] = True, L.f_min[i]
            if pinned[i]:
                g = np.zeros(n)
                g[fn_i[i]] = 1.0
                rows.append(g)
                rhs.append(pin[i] - fn[i])
                worst = max(worst, abs(pin[i] - fn[i]) / scale)
        if worst <= 1e-14:
            return xx
        E = np.array(rows)
        step, *_ = np.linalg.lstsq(E, np.array(rhs), rcond=None)
        if not np.all(np.isfinite(step)):
            return None
        xx += step
    return xx
