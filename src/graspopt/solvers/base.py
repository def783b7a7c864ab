"""What every ForcePlanner backend shares: the backend interface and the polish of an answer.

A backend is built once for a contact layout (count, models and parameters of
the contacts, the objective) and then solves one tick at a time from the
numbers that change: the scaled grip transform ``Gs = G * scale`` (6, n), the
external wrench and, with a hand, the scaled torque map ``Ts = T * scale``.
It works in the planner's scaled local variables x (c = scale * x, see
:func:`graspopt.planner.torsion_scale`) and returns x, never raising for
numerical trouble: failures come back as a status string (:mod:`graspopt.status`).
A backend is made known to ForcePlanner by :func:`graspopt.solvers.register_backend`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt.kernels import (
    polish_compiled,
    project_equilibrium_compiled,
    slack_weights_compiled,
    slip_slack_compiled,
    torque_limits_missed_compiled,
)
from graspopt.layout import LIMIT_TOL, Layout, outside_torque_limits
from graspopt.problem import STAGE2_ACCEPT, meets_bound
from graspopt.status import ACCEPTED

__all__ = ["ACCEPTED", "Backend", "BackendResult", "Layout", "OutOfTime", "active_set_optimum", "certified_optimum",
           "hold_torque_limits", "polish", "project_equilibrium", "restore_bound", "slack_weights", "slip_slack"]

FloatArray = NDArray[np.float64]


@dataclass
class BackendResult:
    """One tick's answer: the scaled local vector x (None when unusable) and a status."""

    x: FloatArray | None
    status: str
    info: dict[str, object] = field(default_factory=dict)


class OutOfTime(Exception):
    """Raised inside a backend whose deadline (:attr:`Backend.deadline_at`) leaves no time for its next
    solver run, or whose run the deadline's budget stopped; its ``solve`` catches it and returns
    :data:`graspopt.status.DEADLINE`.  Never leaves a backend."""


class Backend:
    """Interface of a ForcePlanner backend (one per file in :mod:`graspopt.solvers`)."""

    #: backend name as given to ForcePlanner ("clarabel", "qp:osqp"...)
    name: str = "base"
    #: ticks this backend handed to another solver because it could not certify its own answer
    fallbacks: int = 0
    #: True when the backend's plans are unique by the one-solve tie-break (problem.TieBreakScale)
    tie_break: bool = False
    #: True when ``solve`` keeps :attr:`deadline_at` (budgets its solver runs by it)
    keeps_deadline: bool = False
    #: the ``time.perf_counter()`` by which ``solve`` must have finished its solver runs (None: no
    #: deadline); ForcePlanner writes it before every tick
    deadline_at: float | None = None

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

    def second_opinions(self, info: dict[str, object]) -> list[Backend]:
        """Other backends on the same program, in the order to try, for an answer of this one (its ``info``) that
        graspopt's certificate could not prove optimal (ForcePlanner's second opinion); none here."""
        return []

    def prepare_deadline(self, Gs: FloatArray, Ts: FloatArray | None = None,
                         torque_limits: FloatArray | None = None) -> None:
        """Make ready now what a tick under a deadline may need, so that no tick pays for it; ForcePlanner
        calls it once when it has a deadline, with arrays of a tick's types (numba loads a compiled function
        per argument type).  Here: the polish's compiled functions, loaded from numba's cache (~5-20 ms in all
        the first time in a process, else ~1 ms: they are otherwise loaded by the first tick that needs each);
        a backend adds its own (a fallback solver, the measured cost of an iteration)."""
        L = self.layout
        x, w = np.ones(L.n_vars), np.zeros(6)
        slip_slack(L, x)
        project_equilibrium(x.copy(), Gs, w, slack_weights(L, np.ones(L.k)))
        polish(x.copy(), Gs, w, L, np.ones(L.k))
        if Ts is not None and torque_limits is not None:
            torque_limits_missed(Ts, x, torque_limits)
            polish(x.copy(), Gs, w, L, np.ones(L.k), Ts, torque_limits)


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


def polish(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, slack: FloatArray,
           Ts: FloatArray | None = None, torque_limits: FloatArray | None = None) -> None:
    """A solver's answer put exactly onto equilibrium and back inside every slip floor, in place.

    1. :func:`project_equilibrium` in the metric of :func:`slack_weights` (``slack``: the
       solver's c delta per contact), so the correction goes to contacts far from slip;
    2. a contact that the tolerances left short of its floor (the cone's slack
       r_i = mu f_n - mu |m / K'| - ||f_t|| below c_i delta_floor_i, with a 1e-6 relative
       margin) gets the missing f_n, the smallest change that restores it, and equilibrium
       is projected again with that contact held (weight 1e8 x the heaviest other);
    3. a normal force the projection left above F_crush or below f_min is put back on the
       limit and held there (its f_n weighted as a held contact) in the next projection;
    at most three rounds;
    4. with a hand's torque rows (``Ts``, ``torque_limits``): :func:`hold_torque_limits`.
    The caller's checks (ForcePlanner: solution.verdict) judge the result.  Compiled
    (:func:`graspopt.kernels.polish_compiled`): it runs every tick.
    """
    target = layout.floor * layout.slack_over_distance() * (1.0 + 1e-6)
    polish_compiled(x, np.ascontiguousarray(Gs, dtype=float), np.asarray(w, dtype=float), layout.offsets,
                    layout.soft, layout.mu, target, layout.f_min, layout.f_crush, np.asarray(slack, dtype=float))
    if Ts is not None and torque_limits is not None:
        hold_torque_limits(x, Gs, w, Ts, torque_limits, layout, slack)


def torque_limits_missed(Ts: FloatArray, x: FloatArray, limits: ArrayLike) -> tuple[int, bool]:
    """(how many joints of tau = Ts x lie outside their limit by more than layout.LIMIT_TOL, whether
    every tau_j is finite): the verdict's torque rule in one compiled call
    (:func:`graspopt.kernels.torque_limits_missed_compiled`); ``limits`` one per joint or one for all."""
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (Ts.shape[0],):
        lim = np.broadcast_to(lim, (Ts.shape[0],))
    return torque_limits_missed_compiled(Ts, x, lim, LIMIT_TOL)


def hold_torque_limits(x: FloatArray, Gs: FloatArray, w: FloatArray, Ts: FloatArray, limits: FloatArray,
                       layout: Layout, slack: FloatArray) -> None:
    """A polished answer whose joint torques the solver's tolerance left above a limit (by more than
    layout.LIMIT_TOL), in place: projected onto equilibrium with those joints held at their limit
    (1e-12 inside it), in :func:`slack_weights`' metric; unchanged where no joint is over.

    The last step of :func:`polish` with a hand (its compiled part knows no torque rows; without this the
    soak saw 4 of 30,000 controller ticks flagged "|tau| = 0.7 N*m > limit 0.7 N*m").  The caller's checks
    judge the result.
    """
    over_count, finite = torque_limits_missed(Ts, x, limits)
    if over_count == 0 or not finite:  # the usual tick: the rounds below would return at once
        return
    held = np.zeros(len(limits), dtype=bool)
    sign = np.zeros(len(limits))
    weight = None
    for _ in range(3):  # holding one joint can push another over: hold it too
        tau = Ts @ x
        over = outside_torque_limits(tau, limits) & ~held
        if not over.any() or not np.isfinite(tau).all():
            return
        sign[over] = np.sign(tau[over])
        held |= over
        weight = slack_weights(layout, slack) if weight is None else weight
        target = sign[held] * limits[held] * (1.0 - 1e-12)
        project_equilibrium(x, np.vstack([Gs, Ts[held]]), np.concatenate([w, -target]), weight)


def slip_slack(layout: Layout, x: FloatArray) -> FloatArray:
    """Per contact, the slack of the program's slip cone at x: mu f_n - mu |m / K'| - ||f_t|| (N)."""
    out = np.empty(layout.k)
    slip_slack_compiled(np.asarray(x, dtype=float), layout.offsets, layout.soft, layout.mu, out)
    return out


#: restore_bound's singular-value cut-offs, in order (see there)
RESTORE_RCOND = (1e-10, 1e-14, 0.0)


def restore_bound(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, t: float,
                  rounds: int = 12, deadline: float | None = None) -> FloatArray | None:
    """A plan near x with equilibrium exact and every eps_i <= t, by Newton steps on the active set; None if none.

    Near the load limit the slip distances r_i are tiny (1e-5 ... 1e-10 N) and eps_i ~ beta c / r_i
    changes by the relative amount of a move of r_i: an equilibrium projection of the solver's
    1e-9 N residual can put a contact's eps well above the bound t (polish's weights cannot help
    when every contact is close to slip).  Here the constraints that bind at x are linearised and
    met together, the smallest step (least norm) each round:

    - equilibrium, Gs x = -w;
    - contact i with beta > 0 (counted by the objective) whose eps_i is within 1e-4 of t or above:
      r_i(x) = beta c / (t' - alpha |f_n - F_nom|) (1 + 1e-8), i.e. eps_i just below t' = t (1 + 2.5e-7),
      a quarter of meets_bound's acceptance above t (a solver's t can lie that little below the
      optimum, where eps_i <= t cannot be met), written on the slack r_i (linear in the cone
      geometry, so a step from a slipping contact is defined);
    - contact with beta = 0 on its slip floor (r_i below 1.001 x polish's target): r_i = the target;
    - f_n within 1e-7 (relative) of F_crush or f_min, or past it: f_n = that limit;
    - a soft contact's moment within 1e-8 of the force scale of 0: m = 0 (|m| has a kink there).
    A row once in the set stays (a step that ignores it can undo it: the sets oscillated).

    Stops when every row is met to 1e-14 of the force scale 1 + max |w|, |x| or after ``rounds``
    (the steps converge only linearly where rows are nearly dependent: ~x0.2 a round measured on
    the near-limit regression grasp 7017, which needed 12).
    The least-norm steps are solved equilibrated with singular values below 1e-10 dropped (the
    active rows are nearly dependent: unfiltered, a 1e-10 N perturbation moved x by 1e-2 N and
    took 20 rounds); where that plan misses the bound, again keeping them all (1e-14: slip distances of
    ~1e-9 N need them), then unscaled (numpy's lstsq: 2 of the 12 suite cases at 1 - 1e-6 are met
    only so); the plan closest to the bound is returned.  None when no step is defined (a bound t
    at or below a contact's force term, NaN) or when every plan found leaves equilibrium (1e-10
    relative), a slip cone or a normal-force limit.  The caller's checks (the limits, meets_bound)
    decide whether the result is accepted.

    ``deadline``: a ``time.perf_counter()`` after which no further round is started (None: no limit);
    the method then gives up (None).  (Seen without it: 9 ms of rounds in a tick whose deadline was 4.25 ms.)
    """
    best, best_excess = None, np.inf
    for rcond in RESTORE_RCOND:
        out, _worst = _restore_once(x, Gs, w, layout, t, rounds, rcond, deadline)
        if out is None:
            return None
        excess = _bound_excess(out, Gs, w, layout, t)
        if excess < best_excess or best is None:
            best, best_excess = out, excess
        if excess <= 0.0:
            break
    # a plan out of equilibrium, a slip cone or a normal-force limit is no restored plan (seen: a
    # two-contact grasp left 5.7e-8 N out of equilibrium, which the caller's bound check cannot see)
    return best if best_excess < np.inf else None


def _bound_excess(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, t: float) -> float:
    """How far x is from restore_bound's goal: max over counted contacts of eps_i / t - 1 - 5e-7, or
    inf when x leaves a slip cone, a normal-force limit (1e-9 N) or equilibrium (1e-10 relative)."""
    L = layout
    r = slip_slack(L, x)
    fn = x[L.fn_index]
    scale = 1.0 + max(float(np.abs(w).max()), float(np.abs(x).max()))
    if np.any(r < 0.0) or np.any(fn > L.f_crush + 1e-9) or np.any(fn < L.f_min - 1e-9) or \
            float(np.abs(Gs @ x + w).max()) > 1e-10 * scale:
        return np.inf
    counted = L.active | (L.beta > 0)
    eps = np.where(L.active, L.alpha, 0.0) * np.abs(fn - L.f_nom) + np.where(
        L.beta > 0, L.beta * L.slack_over_distance() / np.where(r > 0.0, r, 1.0), 0.0)
    return float(eps[counted].max()) / t - 1.0 - 5e-7 if counted.any() else -1.0


def _restore_once(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, t: float, rounds: int,
                  rcond: float, deadline: float | None = None) -> tuple[FloatArray | None, float]:
    """:func:`restore_bound` with one rcond: (x, the largest row residual / force scale at x)."""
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
        return None, np.inf
    scale = 1.0 + max(float(np.abs(w).max()), float(np.abs(xx).max()))
    # aim a quarter of the acceptance (problem.meets_bound) above t: a solver's t is itself only as
    # exact as its tolerances and can lie a little below the optimum, where eps_i <= t is infeasible
    t_goal = t * (1.0 + 0.25 * STAGE2_ACCEPT)
    # a row once met stays in the set (a step that ignores it would undo it: the sets oscillated)
    bound_row = np.zeros(L.k, dtype=bool)
    pin = np.zeros(L.k)  # the limit f_n is held at (0: free)
    pinned = np.zeros(L.k, dtype=bool)
    zero_m = np.zeros(L.k, dtype=bool)
    for round_ in range(rounds + 1):
        if deadline is not None and time.perf_counter() > deadline:
            return None, np.inf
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
                room = t_goal - alpha[i] * abs(fn[i] - L.f_nom[i])
                if not room > 0.0:
                    return None, np.inf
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
        if worst <= 1e-14 or round_ == rounds:
            return xx, worst
        E = np.array(rows)
        if rcond > 0.0:
            step = _equilibrated_solve(E, np.array(rhs), rcond=rcond)
        else:  # unscaled, numpy's default cut-off
            step = np.linalg.lstsq(E, np.array(rhs), rcond=None)[0]
        if not np.all(np.isfinite(step)):
            return None, np.inf
        xx += step
    return xx, np.inf  # pragma: no cover - the loop returns


def _equilibrated_solve(J: FloatArray, rhs: FloatArray, rcond: float = 1e-14) -> FloatArray:
    """lstsq of J d = rhs after scaling J's rows and columns to max |entry| 1 (Ruiz, 8 passes):
    the active set's Newton systems mix entries from 1e-9 to 1e9.  NaNs when J or rhs is not finite
    (a diverging Newton iterate overflows) or LAPACK's SVD does not converge: every caller reads a
    non-finite step as "no step" (numpy's LinAlgError escaped ForcePlanner.solve, 1 - 1e-4 of capacity)."""
    nan = np.full(J.shape[1], np.nan)
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(rhs))):
        return nan
    r = np.ones(J.shape[0])
    c = np.ones(J.shape[1])
    M = J.copy()
    for _ in range(8):
        rm = np.sqrt(np.abs(M).max(axis=1))
        cm = np.sqrt(np.abs(M).max(axis=0))
        rm[rm == 0.0] = 1.0
        cm[cm == 0.0] = 1.0
        M /= rm[:, None]
        M /= cm[None, :]
        r /= rm
        c /= cm
    try:
        step, *_ = np.linalg.lstsq(M, rhs * r, rcond=rcond)
    except np.linalg.LinAlgError:
        return nan
    return step * c


#: How close (relative to F_crush) f_n must be to F_crush or f_min for active_set_optimum to put that
#: limit in its first active set, tried in turn: the first as tight as the stalled answers usually are,
#: the second for a vertex the interior-point answer stopped farther from (seen at 1 - 1e-4 of capacity:
#: two contacts, one internal force, the kernel's f_n 7e-4 below F_crush at a bound 2.5x below the
#: optimum, Clarabel failing outright).  A limit in the set that does not bind at the optimum gets a
#: multiplier of the wrong sign and is dropped, so a wider first guess costs rounds, never the certificate.
ACTIVE_SET_NEAR: tuple[float, ...] = (1e-4, 1e-2)


def active_set_optimum(x: FloatArray, t: float, Gs: FloatArray, w: FloatArray, layout: Layout,
                       rounds: int = 12, deadline: float | None = None, Ts: FloatArray | None = None,
                       torque_limits: FloatArray | None = None) -> tuple[FloatArray, float] | None:
    """:func:`_active_set_optimum_near` (the method, documented there) from each first active set of
    ACTIVE_SET_NEAR in turn: the first certified (x*, t*), or None."""
    for near in ACTIVE_SET_NEAR:
        found = _active_set_optimum_near(x, t, Gs, w, layout, rounds, near, deadline, Ts, torque_limits)
        if found is not None:
            return found
    return None


def _active_set_optimum_near(x: FloatArray, t: float, Gs: FloatArray, w: FloatArray, layout: Layout,
                             rounds: int = 12, near: float = 1e-4, deadline: float | None = None,
                             Ts: FloatArray | None = None, torque_limits: FloatArray | None = None
                             ) -> tuple[FloatArray, float] | None:
    """The min-max optimum (x*, t*) near an approximate solution (x, t), certified by its KKT conditions; None if not.

    For an interior-point answer that stalled near the load limit (its KKT solves lost their
    digits; "almost solved", or solved at a bound t that its plan cannot meet): the constraints
    that bind at (x, t) are taken as the active set and Newton's method is run on the optimality
    conditions of min t over them, in (x, t) and their multipliers lambda:

        e_t = sum_j lambda_j grad h_j(x, t),   h_j(x, t) = 0 for j in the set,

    with the rows (every h concave, so the program is convex): equilibrium Gs x + w (lambda free);
    per counted contact with beta > 0 whose eps is within 1e-3 of t, h = r(x) - beta c / (t - alpha
    |f_n - F_nom|) (r the slip cone's slack, eps <= t); with beta = 0 and alpha > 0, h = t - alpha
    |f_n - F_nom|; a contact on its slip floor, h = r - floor target; f_n within ``near`` F_crush of F_crush
    or f_min, h = f_n - that limit; with a hand (the scaled torque map ``Ts`` and ``torque_limits``, N*m), a
    joint torque within ``near`` of its limit, h = limit -+ Ts_j x.  A
    soft contact's moment ~0 is held at 0, its |m| term replaced by a free multiplier sigma
    (a supergradient of -mu |m| at 0 is any value in [-mu, mu]); a tangential force ~0 likewise
    (f_t = 0 held, a free 2-vector sigma: a supergradient of -||f_t|| at 0 is any vector of norm
    <= 1; seen: a soft contact at F_crush held by torsion alone, where the norm's curvature 1 / ||f_t||
    ~ 1e11 stalled Newton's method).

    Certified when the conditions hold to 1e-9 (relative), every inequality's lambda >= 0,
    |sigma| <= mu times its contact's lambdas (||sigma|| <= them for f_t), and every constraint outside the
    set holds at (x*, t*) (the set's own rows hold by |h| <= 1e-14 of the force scale): the KKT conditions
    of a convex program, so t* is the optimum whatever the solver that gave (x, t).  A multiplier of the
    wrong sign drops its row and the method goes on.

    ``deadline``: a ``time.perf_counter()`` after which no further Newton round or step halving is
    started (None: no limit); the method then gives up (None).
    """
    L = layout
    n = L.n_vars
    if not (t > 0.0 and np.isfinite(t)) or not np.all(np.isfinite(x)):
        return None
    c = L.slack_over_distance()
    alpha = np.where(L.active, L.alpha, 0.0)
    counted = L.active | (L.beta > 0)
    B = L.beta * c
    target = L.floor * c  # the program's floor itself (polish's is 1e-6 above: a tighter program)
    off = L.offsets
    fni = L.fn_index
    y = np.append(np.array(x, dtype=float), float(t))
    scale = 1.0 + max(float(np.abs(w).max()), float(np.abs(x).max()))

    def slack(yy: FloatArray, i: int, zero_m: bool, zero_ft: bool = False) -> tuple[float, FloatArray, FloatArray]:
        """r_i, its gradient and Hessian in y (the |m| term left out when zero_m, ||f_t|| when zero_ft)."""
        j = int(off[i])
        g = np.zeros(n + 1)
        Hm = np.zeros((n + 1, n + 1))
        ft = yy[j:j + 2]
        nt = 0.0 if zero_ft else float(np.hypot(ft[0], ft[1]))
        r = L.mu[i] * yy[j + 2] - nt
        g[j + 2] = L.mu[i]
        if nt > 0.0:
            u = ft / nt
            g[j:j + 2] = -u
            Hm[j:j + 2, j:j + 2] = -(np.eye(2) - np.outer(u, u)) / nt
        if L.soft[i] and not zero_m:
            r -= L.mu[i] * abs(yy[j + 3])
            g[j + 3] = -L.mu[i] * np.sign(yy[j + 3])
        return r, g, Hm

    # the active set at (x, t)
    eps_rows, lin_rows, floor_rows, crush_rows, fmin_rows, m_rows, ft_rows = [], [], [], [], [], [], []
    # joint torque rows: +1 for Ts_j x <= limit_j, -1 for -Ts_j x <= limit_j (a hand's torque limits)
    tau_rows: list[int] = []
    tau_sign = np.zeros(0 if Ts is None else Ts.shape[0])
    if Ts is not None and torque_limits is not None:
        tau0 = Ts @ y[:n]
        for j in range(Ts.shape[0]):
            if abs(tau0[j]) >= torque_limits[j] * (1.0 - near):
                tau_rows.append(j)
                tau_sign[j] = 1.0 if tau0[j] > 0.0 else -1.0
    r0 = slip_slack(L, y[:n])
    fn0 = y[fni]
    sign = np.where(fn0 >= L.f_nom, 1.0, -1.0)
    for i in range(L.k):
        j = int(off[i])
        if L.soft[i] and abs(y[j + 3]) <= 1e-8 * scale:
            m_rows.append(i)
        if float(np.hypot(y[j], y[j + 1])) <= 1e-8 * scale:
            ft_rows.append(i)  # ||f_t|| has a kink at 0 (seen: a soft contact held by torsion alone)
        if counted[i] and B[i] > 0.0:
            eps_i = alpha[i] * abs(fn0[i] - L.f_nom[i]) + (B[i] / r0[i] if r0[i] > 0.0 else np.inf)
            if eps_i >= t * (1.0 - 1e-3):
                eps_rows.append(i)
        elif counted[i] and alpha[i] > 0.0 and alpha[i] * abs(fn0[i] - L.f_nom[i]) >= t * (1.0 - 1e-3):
            lin_rows.append(i)
        if B[i] == 0.0 and r0[i] <= target[i] * 10.0:
            floor_rows.append(i)
        if fn0[i] >= L.f_crush[i] * (1.0 - near):
            crush_rows.append(i)
        elif fn0[i] <= L.f_min[i] + near * L.f_crush[i]:
            fmin_rows.append(i)
    for _attempt in range(6):
        kinds = ([("eq", r) for r in range(6)] + [("eps", i) for i in eps_rows] + [("lin", i) for i in lin_rows]
                 + [("floor", i) for i in floor_rows] + [("crush", i) for i in crush_rows]
                 + [("fmin", i) for i in fmin_rows] + [("tau", j) for j in tau_rows] + [("m0", i) for i in m_rows]
                 + [(kind, i) for i in ft_rows for kind in ("ft1", "ft2")])
        na = len(kinds)
        lam = np.zeros(na)
        zero_m = np.zeros(L.k, dtype=bool)
        zero_m[m_rows] = True
        zero_ft = np.zeros(L.k, dtype=bool)
        zero_ft[ft_rows] = True

        def evaluate(yy: FloatArray, kinds: list[tuple[str, int]] = kinds, zero_m: NDArray[np.bool_] = zero_m,
                     zero_ft: NDArray[np.bool_] = zero_ft) -> tuple[FloatArray, FloatArray, list[FloatArray | None]]:
            na = len(kinds)
            h = np.zeros(na)
            Hrows = np.zeros((na, n + 1))
            hess: list[FloatArray | None] = []
            for a, (kind, i) in enumerate(kinds):
                g = np.zeros(n + 1)
                Hm = None
                if kind == "eq":
                    h[a] = float(Gs[i] @ yy[:n] + w[i])
                    g[:n] = Gs[i]
                elif kind in ("eps", "floor"):
                    r, g, Hm = slack(yy, i, bool(zero_m[i]), bool(zero_ft[i]))
                    if kind == "floor":
                        h[a] = r - target[i]
                    else:
                        s = 1.0 if yy[fni[i]] >= L.f_nom[i] else -1.0
                        D = yy[n] - alpha[i] * s * (yy[fni[i]] - L.f_nom[i])
                        if not D > 0.0:
                            return h, Hrows, []
                        h[a] = r - B[i] / D
                        dD = np.zeros(n + 1)
                        dD[n] = 1.0
                        dD[fni[i]] = -alpha[i] * s
                        g = g + B[i] / D**2 * dD
                        Hm = Hm - 2.0 * B[i] / D**3 * np.outer(dD, dD)
                elif kind == "lin":
                    s = float(sign[i])
                    h[a] = yy[n] - alpha[i] * s * (yy[fni[i]] - L.f_nom[i])
                    g[n] = 1.0
                    g[fni[i]] = -alpha[i] * s
                elif kind == "crush":
                    h[a] = L.f_crush[i] - yy[fni[i]]
                    g[fni[i]] = -1.0
                elif kind == "fmin":
                    h[a] = yy[fni[i]] - L.f_min[i]
                    g[fni[i]] = 1.0
                elif kind == "tau":  # limit_j - sign Ts_j x >= 0
                    assert Ts is not None and torque_limits is not None
                    h[a] = torque_limits[i] - tau_sign[i] * float(Ts[i] @ yy[:n])
                    g[:n] = -tau_sign[i] * Ts[i]
                elif kind == "m0":
                    h[a] = yy[int(off[i]) + 3]
                    g[int(off[i]) + 3] = 1.0
                else:  # ft1, ft2: f_t held at 0
                    col = int(off[i]) + (0 if kind == "ft1" else 1)
                    h[a] = yy[col]
                    g[col] = 1.0
                Hrows[a] = g
                hess.append(Hm)
            return h, Hrows, hess

        yy = y.copy()
        e_t = np.zeros(n + 1)
        e_t[n] = 1.0
        h, Hrows, hess = evaluate(yy)
        if len(hess) != na:
            return None
        lam = _equilibrated_solve(Hrows.T, e_t)  # multipliers at the start: stationarity in lambda alone
        ok = False
        for _ in range(rounds):
            if deadline is not None and time.perf_counter() > deadline:
                return None
            h, Hrows, hess = evaluate(yy)
            if len(hess) != na:
                return None
            F1 = e_t - Hrows.T @ lam
            big = 1.0 + float(np.abs(lam[:, None] * Hrows).max())
            stationary = float(np.abs(F1).max()) <= 1e-10 * big
            if stationary and float(np.abs(h).max()) <= 1e-14 * scale:
                ok = True
                break
            if stationary:
                # feasibility alone is left: a least-norm Gauss-Newton step on h, free of the multipliers (seen:
                # lambda ~ 1e9 next to H ~ 1 stalled the full step at |h| ~ 1e-12 on a contact at F_crush whose
                # slack is 9e-7 N, where |h| = 1e-12 is 1e-6 of its eps)
                dy = _equilibrated_solve(Hrows, -h)
                h2, H2, hess2 = evaluate(yy + dy) if np.all(np.isfinite(dy)) else (h, Hrows, [])
                if len(hess2) == na and float(np.abs(h2).max()) < float(np.abs(h).max()):
                    yy = yy + dy
                    lam = _equilibrated_solve(H2.T, e_t)
                    continue
            if na == n + 1:
                # a vertex: the active set alone fixes (x, t), so Newton's step is H dy = -h and the
                # multipliers follow from H' lambda = e_t (seen: near the load limit the full system's
                # lambda W ~ 1e8 next to H ~ 1 stalled it 13% below a passive contact's optimum)
                dy = _equilibrated_solve(Hrows, -h)
                _h, H_next, hess_next = evaluate(yy + dy)
                lam_next = _equilibrated_solve((H_next if len(hess_next) == na else Hrows).T, e_t)
                step = np.concatenate([dy, lam_next - lam])
            else:
                W = np.zeros((n + 1, n + 1))
                for a, Hm in enumerate(hess):
                    if Hm is not None:
                        W -= lam[a] * Hm
                J = np.block([[W, -Hrows.T], [Hrows, np.zeros((na, na))]])
                step = _equilibrated_solve(J, -np.concatenate([F1, h]))
            if not np.all(np.isfinite(step)):
                return None
            # damped: the full step can leave the domain (t below a contact's force term) or the merit
            merit = max(float(np.abs(F1).max()) / big, float(np.abs(h).max()) / scale)
            frac = 1.0
            for _half in range(40):
                if deadline is not None and time.perf_counter() > deadline:
                    return None
                y_try = yy + frac * step[: n + 1]
                lam_try = lam + frac * step[n + 1:]
                h2, H2, hess2 = evaluate(y_try)
                if len(hess2) == na:
                    F2 = e_t - H2.T @ lam_try
                    big2 = 1.0 + float(np.abs(lam_try[:, None] * H2).max())
                    if max(float(np.abs(F2).max()) / big2, float(np.abs(h2).max()) / scale) < merit or frac < 1e-6:
                        break
                frac *= 0.5
            else:
                return None
            if len(hess2) != na:
                return None
            yy, lam = y_try, lam_try
        if not ok:
            return None
        # the signs: an inequality with lambda < 0 is not active at the optimum
        wrong = [a for a, (kind, _i) in enumerate(kinds)
                 if kind not in ("eq", "m0", "ft1", "ft2") and lam[a] < -1e-9 * big]
        if wrong:
            a = min(wrong, key=lambda q: lam[q])
            kind, i = kinds[a]
            {"eps": eps_rows, "lin": lin_rows, "floor": floor_rows, "crush": crush_rows, "fmin": fmin_rows,
             "tau": tau_rows}[kind].remove(i)
            y = yy
            continue
        released = False
        for a, (kind, i) in enumerate(kinds):  # |sigma_i| <= mu (lambda of i's slack rows)
            if kind == "m0":
                held = sum(lam[b] for b, (k2, i2) in enumerate(kinds) if i2 == i and k2 in ("eps", "floor"))
                if abs(lam[a]) > L.mu[i] * held * (1.0 + 1e-9) + 1e-9 * big:
                    # m = 0 is not optimal: m leaves 0 on the side the multiplier points to
                    m_rows.remove(i)
                    yy[int(off[i]) + 3] = -np.sign(lam[a]) * 1e-7 * scale
                    released = True
                    break
        for i in list(ft_rows) if not released else []:  # ||sigma_i|| <= lambda of i's slack rows
            a1 = kinds.index(("ft1", i))
            sigma = lam[[a1, a1 + 1]]
            held = sum(lam[b] for b, (k2, i2) in enumerate(kinds) if i2 == i and k2 in ("eps", "floor"))
            if float(np.hypot(*sigma)) > held * (1.0 + 1e-9) + 1e-9 * big:
                # f_t = 0 is not optimal: f_t leaves 0 along -sigma
                ft_rows.remove(i)
                yy[int(off[i]):int(off[i]) + 2] = -sigma / float(np.hypot(*sigma)) * 1e-7 * scale
                released = True
                break
        if released:
            y = yy
            continue
        # the constraints outside the set hold at (x*, t*).  A contact whose eps row is in the set holds
        # it by |h| <= 1e-14 scale (above), which is all rounding allows: its eps = t (1 + h / r), and
        # near the load limit r is a difference of terms 1e8 times larger (seen: eps / t - 1 = 5e-9 at
        # a converged row, 1 - 1e-4 of capacity), so it is not held to 1e-9 again here
        x_opt, t_opt = yy[:n], float(yy[n])
        r = slip_slack(L, x_opt)
        fn = x_opt[fni]
        in_set = set(eps_rows) | set(lin_rows)
        violated = False
        for i in range(L.k):
            # a limit outside the set that the set's optimum breaks joins it, and the method starts again (seen:
            # the set at a stalled answer optimal with a second contact's f_n 9% over its F_crush)
            for broken, rows in ((r[i] < target[i] - 1e-13 * scale and B[i] == 0.0, floor_rows),
                                 (fn[i] > L.f_crush[i] * (1.0 + 1e-12), crush_rows),
                                 (fn[i] < L.f_min[i] - 1e-12 * L.f_crush[i], fmin_rows)):
                if broken and i not in rows:
                    rows.append(i)
                    violated = True
                elif broken:
                    return None
            if r[i] < target[i] - 1e-13 * scale and B[i] > 0.0:
                return None
            if counted[i] and i not in in_set:
                eps_i = alpha[i] * abs(fn[i] - L.f_nom[i]) + (B[i] / r[i] if B[i] > 0.0 else 0.0)
                if eps_i > t_opt * (1.0 + 1e-9):
                    (eps_rows if B[i] > 0.0 else lin_rows).append(i)
                    violated = True
        if Ts is not None and torque_limits is not None:
            tau = Ts @ x_opt
            for over in np.flatnonzero(np.abs(tau) > torque_limits * (1.0 + 1e-12)).tolist():
                if over in tau_rows:
                    return None
                tau_rows.append(over)
                tau_sign[over] = 1.0 if tau[over] > 0.0 else -1.0
                violated = True
        if violated:  # from the set's optimum: the new row's limit is where Newton's step takes it
            y = yy
            continue
        return x_opt, t_opt
    return None



#: Newton rounds an active set when the active set is a second opinion (ForcePlanner's, plan_forces'): a
#: limit the set's optimum breaks joins the set, and the method starts again from that infeasible point
SECOND_OPINION_ROUNDS = 40


def certified_optimum(x: FloatArray, t: float, Gs: FloatArray, w: FloatArray, layout: Layout, true_eps: Any,
                      deadline: float | None = None, rounds: int = 12, Ts: FloatArray | None = None,
                      torque_limits: FloatArray | None = None) -> tuple[FloatArray, float] | None:
    """:func:`active_set_optimum` from (x, t), kept when the plan's true max eps (``true_eps``) meets
    its certified t* (problem.meets_bound); (x*, t*) or None.  ``deadline``, ``rounds`` (Newton rounds an
    active set), ``Ts`` and ``torque_limits`` (a hand's): as active_set_optimum's."""
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging start overflows: None, never a warning
        found = active_set_optimum(x, t, Gs, w, layout, rounds=rounds, deadline=deadline, Ts=Ts,
                                   torque_limits=torque_limits)
    if found is None or not meets_bound(float(true_eps(found[0])), found[1]):
        return None
    return found
