"""The paper's single-finger problem solved as a cone program (the closed form's check).

:func:`solve_single_finger` chooses one finger's normal force from its measured
tangential load and torsional moment by minimising eps (eq. 3) under the force limits
and slip safety; the tests compare it with eq. 5 / eq. 11 (:mod:`graspopt.analytic`).

The program is written in the contact's slip distance rather than in f_n: with
f_slip = |f_t|/mu + |m|/K' (the least slip-safe normal force) and r the slip ratio
(:func:`graspopt.analytic.slip_ratio`: 1/sin phi, or N/(K' mu)), the distance is
d = (f_n - f_slip) / r, and eq. 3 reads alpha |f_slip + y - F_nom| + beta r / y in y = f_n - f_slip.
y is measured in units S = sqrt(beta r / alpha), where the two terms of eps weigh the same
(or in the size of the data where a weight is 0), so the solver sees numbers of order one
whatever the magnitudes of alpha, beta, mu, K' and F_crush (1e-12 to 1e12): written in f_n,
the program's numbers spanned 24 decades there and Clarabel answered wrongly.
"""

from __future__ import annotations

import math
import time

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike

from graspopt import analytic
from graspopt._validate import MAX_MAGNITUDE, finite_number, float_array, shown
from graspopt.contact import Contact
from graspopt.exceptions import SolverError
from graspopt.socp import solve_problem, value_of
from graspopt.solution import SingleFingerPlan
from graspopt.solvers.settings import SINGLE_FINGER_OPTIONS
from graspopt.status import ACCEPTED, INFEASIBLE, OPTIMAL_INACCURATE, SOLVER_ERROR

__all__ = ["solve_single_finger"]


def solve_single_finger(
    contact: Contact, f_t: ArrayLike, m: float = 0.0
) -> SingleFingerPlan:
    """The paper's single-finger problem, solved as a cone program (not the closed form).

    The tangential load ``f_t`` (magnitude in N, or a 2-vector in the contact's
    tangent plane) and the torsional moment ``m`` (N*m; ignored for a point
    contact) are measured; the normal force is chosen to minimise eps (eq. 3)
    subject to f_min <= f_n <= F_crush and slip safety.  The result matches
    eq. 5 / eq. 11 (checked in the tests to 1e-5 relative, on random cases and on a grid of
    the extremes the contact's ranges allow).

    When the required normal force is above F_crush the plan is F_crush,
    flagged ``crush_limited`` (and ``slipping`` when even F_crush cannot stop
    the slip); this never raises for valid input, so it can run in a loop.

    Raises
    ------
    ValueError
        ``contact`` is not a Contact, ``f_t`` is not one finite number or two, ``m`` is not a
        finite number, or the load's magnitude cannot be planned (outside
        ``graspopt._validate.MAX_MAGNITUDE``).
    """
    start = time.perf_counter()
    if not isinstance(contact, Contact):
        raise ValueError(f"contact={shown(contact)}: must be a graspopt.Contact")
    f_t_arr = np.atleast_1d(float_array("f_t", f_t, "a finite magnitude or 2-vector, N"))
    if f_t_arr.shape not in ((1,), (2,)) or not np.all(np.isfinite(f_t_arr)):
        raise ValueError(f"f_t={shown(f_t)}: must be a finite magnitude or 2-vector, N")
    m = finite_number("m", m)
    if max(float(np.abs(f_t_arr).max()), abs(m)) > MAX_MAGNITUDE:
        raise ValueError(f"f_t={shown(f_t)}, m={shown(m)}: magnitude must be <= {MAX_MAGNITUDE:g} (N, N*m); "
                         "larger loads cannot be planned reliably in double precision")
    load = float(np.linalg.norm(f_t_arr))
    moment = float(m) if contact.is_soft else 0.0
    torsion = contact.k_torsion if contact.is_soft else None
    alpha, beta = contact.alpha, contact.beta
    ratio = float(analytic.slip_ratio(contact.mu, torsion))
    with np.errstate(over="ignore"):  # a load beyond the float range: f_slip = inf, slipping
        f_slip = load / contact.mu + (abs(moment) / torsion if torsion is not None else 0.0)
    y_nom, y_hi = contact.f_nom - f_slip, contact.f_crush - f_slip
    y_lo = max(contact.f_min - f_slip, 0.0)
    if alpha > 0.0 and beta > 0.0:
        S = float(np.sqrt(beta * ratio / alpha))  # eps's two terms weigh the same at y = S
    elif beta > 0.0:  # alpha = 0: eps = beta r / y falls all the way to F_crush
        S = y_hi if y_hi > 0.0 else contact.f_crush
    else:  # beta = 0: eps = alpha |f_n - F_nom| on the closed cone
        S = max(abs(y_nom), f_slip, contact.f_nom) or contact.f_crush

    # the admissible set is empty exactly when F_crush itself is not slip-safe (by the margin kernel
    # the plan is judged with; with beta > 0 the boundary has eps = inf): that is the slipping case
    at_crush = float(contact.slip_margin(contact.f_crush, load, moment))
    if not (at_crush > 0.0 or (beta == 0.0 and at_crush == 0.0)):
        value, crush_limited, slipping, status = contact.f_crush, True, True, INFEASIBLE
    else:
        status, z_value, dual = _solve_scaled(alpha * S, beta * ratio / S, y_nom / S, y_lo / S, y_hi / S)
        slipping = False
        if status in ACCEPTED:
            # the solver's answer projected onto the program's interval, then onto the safe side of the
            # boundary by whole ulps (the rounding of f_slip + S z; analytic's rule for the closed forms)
            value = min(max(f_slip + S * z_value, f_slip, contact.f_min), contact.f_crush)
            value = float(analytic._onto_boundary(np.array(value), lambda f: contact.slip_margin(f, load, moment),
                                                  np.array(beta)))
            crush_limited = dual > 1e-7
            if crush_limited or value > contact.f_crush:  # on its active bound: F_crush itself (eq. 5's min)
                value = contact.f_crush
        else:
            # F_crush is slip-safe but the slip-safe interval [f_slip, F_crush] is below the rounding of
            # f_slip (a load on the slip limit at F_crush): F_crush, its one point, is the answer
            value, crush_limited, status = contact.f_crush, True, OPTIMAL_INACCURATE
    margin = float(contact.slip_margin(value, load, moment))
    eps = float(contact.error_figure(value, load, moment))
    return SingleFingerPlan(
        normal_force=value, epsilon=eps, margin=margin, crush_limited=crush_limited,
        slipping=slipping, status=status, solve_time=time.perf_counter() - start,
    )


def _solve_scaled(a: float, b: float, z_nom: float, z_lo: float, z_hi: float) -> tuple[str, float, float]:
    """minimise a |z - z_nom| + b w  subject to  w z >= 1 (b > 0),  z_lo <= z <= z_hi  (z >= 0).

    eq. 3 in the scaled slip distance z = y / S (see the module): the rotated cone w z >= 1 is
    the slip term's epigraph.  The objective is divided by its size (a + b), so its duals are of
    order one.  A feasible point z0 (z_nom, or 1, moved into the interval) conditions the
    program: z is measured in units of z0 and its cone balanced there (and again at the first
    solution, solved once more), and
    since eps >= a (z - z_nom) every optimum has z <= z_nom + eps(z0) / a, so an F_crush bound
    beyond that is left out (it cannot bind: a bound 1e12 times the answer stalls the solver).
    Returns (status, z, the dual of z <= z_hi: > 0 when F_crush binds); a failed solve is
    SOLVER_ERROR, an empty interval ``"infeasible"``.
    """
    z0 = min(max(z_nom, 1.0 if b > 0.0 else 0.0, z_lo), z_hi)
    if not z0 > (0.0 if b > 0.0 else -math.inf) or z_lo > z_hi:
        return INFEASIBLE, math.nan, 0.0  # the interval has no slip-safe point
    # z in units of z0 (when > 0), so the feasible point is 1: answers far from S (F_nom = 1e12 N) stay O(1)
    unit = z0 if z0 > 0.0 else 1.0
    a, b, z_nom, z_lo, z_hi, z0 = a * unit, b / unit, z_nom / unit, z_lo / unit, z_hi / unit, z0 / unit
    size = a + b
    a, b = a / size, b / size
    z = cp.Variable()
    cons: list[cp.Constraint] = [z >= z_lo]
    upper = z <= z_hi
    # z <= z_nom + eps(z0) / a, written without the cancellation of a far z_nom
    implied = ((z0 if z0 >= z_nom else 2.0 * z_nom - z0) + (b / (a * z0) if b > 0.0 else 0.0)) if a > 0.0 \
        else math.inf
    if z_hi <= implied:
        cons.append(upper)
    # a |z - z_nom| up to a constant on the interval: linear where F_nom lies outside it (a huge
    # constant a |z_nom| would swamp the solver's tolerances)
    objective: cp.Expression = cp.Constant(0.0)
    if a > 0.0:
        objective = a * z if z_nom < z_lo else -a * z if z_nom > z_hi else a * cp.abs(z - z_nom)
    status, balance = SOLVER_ERROR, z0  # p = q at (z0, w = 1 / z0)
    for _ in range(2):
        extra: list[cp.Constraint] = []
        expr = objective
        if b > 0.0:
            w = cp.Variable(nonneg=True)
            p, q = balance * w, z / balance  # p q = w z >= 1: ||(2, p - q)|| <= p + q
            extra.append(cp.SOC(p + q, cp.hstack([cp.Constant(2.0), p - q])))
            expr = expr + b * w
        problem = cp.Problem(cp.Minimize(expr), cons + extra)
        try:
            status = solve_problem(problem, SINGLE_FINGER_OPTIONS)
        except SolverError:
            # e.g. f_t exactly mu F_crush with beta > 0: the slip-safe set is empty up to
            # rounding and Clarabel gives up; that is the slipping case
            return SOLVER_ERROR, math.nan, 0.0
        if status not in ACCEPTED or b == 0.0:
            break
        zv, wv = float(value_of(z)), float(value_of(w))
        if not (zv > 0.0 and wv > 0.0):
            break
        balance = math.sqrt(zv / wv)  # p = q at this solution
    if status not in ACCEPTED:
        return status, math.nan, 0.0
    dual = float(upper.dual_value) if any(c is upper for c in cons) and upper.dual_value is not None else 0.0
    return status, float(value_of(z)) * unit, dual
