"""The paper's single-finger problem solved as a cone program (the closed form's check).

:func:`solve_single_finger` chooses one finger's normal force from its measured
tangential load and torsional moment by minimising eps (eq. 3) under the force limits
and slip safety; the tests compare it with eq. 5 / eq. 11 (:mod:`graspopt.analytic`).
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike

from graspopt._validate import MAX_MAGNITUDE, finite_number, float_array, shown
from graspopt.contact import Contact
from graspopt.exceptions import SolverError
from graspopt.problem import distance_floor
from graspopt.socp import error_expression, slip_constraints, solve_problem, value_of
from graspopt.solution import SingleFingerPlan
from graspopt.solvers.settings import SINGLE_FINGER_OPTIONS
from graspopt.status import ACCEPTED, INFEASIBLE, SOLVER_ERROR

__all__ = ["solve_single_finger"]


def solve_single_finger(
    contact: Contact, f_t: ArrayLike, m: float = 0.0
) -> SingleFingerPlan:
    """The paper's single-finger problem, solved as a cone program (not the closed form).

    The tangential load ``f_t`` (magnitude in N, or a 2-vector in the contact's
    tangent plane) and the torsional moment ``m`` (N*m; ignored for a point
    contact) are measured; the normal force is chosen to minimise eps (eq. 3)
    subject to f_min <= f_n <= F_crush and slip safety.  The result matches
    eq. 5 / eq. 11 (checked in the tests to 1e-5 relative).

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

    f_n = cp.Variable()
    delta = cp.Variable()
    m_scaled = cp.Constant(moment / contact.k_torsion if contact.is_soft else 0.0)
    cons = slip_constraints(contact, cp.Constant(np.array([load, 0.0])), f_n, m_scaled, delta)
    cons += [delta >= distance_floor(contact), f_n >= contact.f_min]
    upper = f_n <= contact.f_crush
    eps_expr, extra, _ = error_expression(contact, f_n, delta, nominal=True)
    problem = cp.Problem(cp.Minimize(eps_expr), cons + extra + [upper])
    # f_n is fixed by a flat minimum (eps - eps* ~ (f_n - f_n*)^2): tight gaps
    # are needed for 1e-5 in f_n, and this tiny problem reaches them.
    try:
        status = solve_problem(problem, SINGLE_FINGER_OPTIONS)
    except SolverError:
        # e.g. f_t exactly mu F_crush with beta > 0: the slip-safe set is empty
        # up to rounding and Clarabel gives up; that is the slipping case
        status = SOLVER_ERROR

    if status in ACCEPTED:
        value = float(value_of(f_n))
        dual = float(upper.dual_value) if upper.dual_value is not None else 0.0
        crush_limited = dual > 1e-9 * (1.0 + contact.alpha)
        slipping = False
    else:
        value, crush_limited, slipping, status = contact.f_crush, True, True, INFEASIBLE
    margin = float(contact.slip_margin(value, load, moment))
    eps = float(contact.error_figure(value, load, moment))
    return SingleFingerPlan(
        normal_force=value, epsilon=eps, margin=margin, crush_limited=crush_limited,
        slipping=slipping, status=status, solve_time=time.perf_counter() - start,
    )
