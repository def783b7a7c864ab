"""The grasp-force problem as a cvxpy model (plan_forces, its diagnosis, the single finger, load_capacity).

The cone program of :mod:`graspopt.problem` written with cvxpy expressions, for the
modelling-layer paths (they are not per tick): the slip cones (eq. 9 / eq. 7), the error
figure eps (eq. 3) with its rotated cone u delta >= beta, and the whole grasp's constraints
(:func:`build_model`), solved by Clarabel through cvxpy (:func:`solve_problem`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from graspopt._validate import shown
from graspopt.contact import Contact
from graspopt.exceptions import SolverError
from graspopt.grasp import Grasp
from graspopt.problem import distance_floor, torsion_scale
from graspopt.solvers.settings import CLARABEL_OPTIONS
from graspopt.status import SOLVER_ERROR

__all__ = ["Model", "build_model", "error_expression", "slip_constraints", "solve_problem", "value_of"]


def slip_constraints(
    contact: Contact, f_t: cp.Expression, f_n: cp.Expression, m_scaled: cp.Expression | None,
    delta: cp.Expression,
) -> list[cp.Constraint]:
    """Cones that make ``delta`` a lower bound on the contact's distance from slip.

    Soft (eq. 9 divided by K', one cone per sign of m, m_scaled = m / K'):
        ||f_t|| <= mu f_n -/+ mu m_scaled - (N / K') delta
    Point (eq. 7):  ||f_t|| <= mu f_n - sqrt(mu^2 + 1) delta.
    delta is then at most the Euclidean distance of eq. 10 / eq. 2.
    """
    mu = contact.mu
    if contact.is_soft:
        assert m_scaled is not None, "a soft contact needs its moment variable"
        n_over_k = contact.slip_norm / contact.k_torsion
        return [
            cp.norm(f_t, 2) <= mu * f_n - mu * m_scaled - n_over_k * delta,
            cp.norm(f_t, 2) <= mu * f_n + mu * m_scaled - n_over_k * delta,
        ]
    return [cp.norm(f_t, 2) <= mu * f_n - contact.slip_norm * delta]


def error_expression(
    contact: Contact, f_n: cp.Expression, delta: cp.Expression, balance: float | None = None,
    nominal: bool | None = None,
) -> tuple[cp.Expression, list[cp.Constraint], cp.Variable | None]:
    """eps = alpha |f_n - F_nom| + u with u >= beta / delta (eq. 3), the cone for u, and u.

    In a grasp a passive contact keeps only its slip term u (it is not asked to stay near
    F_nom): ``nominal`` defaults to ``contact.active``; the single-finger problem passes True.

    u delta >= beta is the rotated cone ||(2 sqrt(beta), a - b)|| <= a + b with
    a = s u, b = delta / s.  The cone is well conditioned only when a ~ b, so s
    ("balance") is chosen to make them equal near the solution: s = 1/sqrt(alpha)
    by default (exact at the single-finger optimum, where u / delta = alpha), or
    sqrt(delta / u) from a previous solve.
    """
    with_nominal = contact.active if nominal is None else nominal
    expr: cp.Expression = (contact.alpha * cp.abs(f_n - contact.f_nom) if with_nominal
                           else cp.Constant(0.0))
    cons: list[cp.Constraint] = []
    u = None
    if contact.beta > 0:
        if balance is None:
            balance = 1.0 / np.sqrt(contact.alpha) if contact.alpha > 0 else 1.0
        u = cp.Variable(nonneg=True)
        a, b = balance * u, delta / balance
        cons.append(cp.SOC(a + b, cp.hstack([cp.Constant(2.0 * np.sqrt(contact.beta)), a - b])))
        expr = expr + u
    return expr, cons, u


@dataclass
class Model:
    """The cvxpy pieces shared by every objective."""

    x: cp.Variable  # scaled local contact vector: c = scale * x
    scale: NDArray[np.float64]
    constraints: list[cp.Constraint]
    eps: list[cp.Expression]  # one per active contact
    eps_cones: list[cp.Constraint]  # r >= 1/delta; only with an objective that bounds r
    f_n: list[cp.Expression]
    delta: cp.Variable
    u: dict[int, cp.Variable]  # contact index -> u >= beta / delta (beta > 0, active)

    def balance(self) -> NDArray[np.float64]:
        """sqrt(delta / u) per contact at the current solution, to balance a re-solve's cones."""
        out = np.ones(self.delta.shape[0])
        for i, u in self.u.items():
            d = max(float(value_of(self.delta)[i]), 1e-15)
            out[i] = np.sqrt(d / max(float(value_of(u)), 1e-15))
        return out

    @property
    def c(self) -> cp.Expression:
        return cp.multiply(self.scale, self.x)

    def c_value(self) -> NDArray[np.float64]:
        return self.scale * value_of(self.x)


def build_model(
    grasp: Grasp, w: NDArray[np.float64], *, crush: bool = True,
    torque_map: NDArray[np.float64] | None = None,
    torque_limits: NDArray[np.float64] | None = None,
    balance: NDArray[np.float64] | None = None,
) -> Model:
    scale = torsion_scale(grasp)
    x = cp.Variable(grasp.n_vars)
    delta = cp.Variable(len(grasp))
    cons: list[cp.Constraint] = [(grasp.G * scale) @ x == -w]
    eps: list[cp.Expression] = []
    eps_cones: list[cp.Constraint] = []
    f_ns: list[cp.Expression] = []
    us: dict[int, cp.Variable] = {}
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        f_t, f_n = x[j : j + 2], x[j + 2]
        m = x[j + 3] if contact.is_soft else None
        cons += slip_constraints(contact, f_t, f_n, m, delta[i])
        cons += [delta[i] >= distance_floor(contact), f_n >= contact.f_min]
        if crush:
            cons.append(f_n <= contact.f_crush)
        f_ns.append(f_n)
        if contact.active or contact.beta > 0:  # passive: the slip term alone
            e, extra, u = error_expression(contact, f_n, delta[i],
                                           None if balance is None else float(balance[i]))
            eps.append(e)
            eps_cones += extra
            if u is not None:
                us[i] = u
    if torque_map is not None and torque_limits is not None:
        rows = np.isfinite(torque_limits)  # joints without a limit add no row
        if rows.any():
            cons += [cp.abs((torque_map[rows] * scale) @ x) <= torque_limits[rows]]
    return Model(x, scale, cons, eps, eps_cones, f_ns, delta, us)


def value_of(expr: cp.Expression | cp.Variable) -> NDArray[np.float64]:
    """The solved value of a cvxpy expression as an array (after a successful solve)."""
    if expr.value is None:
        raise SolverError("no solution value: the problem was not solved to optimality")
    return np.asarray(expr.value, dtype=float)


def solve_problem(problem: cp.Problem, options: dict[str, float] | None = None) -> str:
    """Solve with Clarabel; the status, or graspopt's SolverError for any failure of cvxpy or the
    solver (cvxpy's SolverError, its ValueError "Problem data contains NaN or Inf" when the
    problem's numbers overflow, an arithmetic error inside the solver)."""
    try:
        with warnings.catch_warnings():
            # cvxpy warns on "optimal_inaccurate"; the status is returned and handled
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **(options or CLARABEL_OPTIONS))
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed: {exc}", status=SOLVER_ERROR, problem=problem) from exc
    except (ValueError, ArithmeticError) as exc:  # the problem's data overflowed (inf/NaN entries)
        raise SolverError(f"the cone program could not be solved: {type(exc).__name__}: {shown(str(exc), 200)}",
                          status="bad_data", problem=problem) from exc
    return str(problem.status)
