"""Solver statuses and objective names, defined once (the strings every planner reports).

The status strings are cvxpy's (``cvxpy.settings``), so a plan from
:func:`graspopt.plan_forces` (cvxpy + Clarabel), from :class:`graspopt.ForcePlanner`
(any backend) and from :func:`graspopt.plan_batch` reads the same; each backend
maps its solver's own codes onto them (``STATUS_MAP`` of the Clarabel and native
backends).  graspopt adds ``"bad_input"`` (a tick whose numbers cannot be planned) and
``"deadline"`` (a tick whose solve could not finish within ForcePlanner's deadline).
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = [
    "ACCEPTED", "BAD_INPUT", "CONVERGED", "DEADLINE", "FLAGGED", "INFEASIBLE", "INFEASIBLE_INACCURATE", "NOT_CONVERGED",
    "NO_SOLUTION", "OBJECTIVES", "OPTIMAL", "OPTIMAL_INACCURATE", "Objective", "SOLVER_ERROR", "STATUSES", "UNBOUNDED",
    "UNBOUNDED_INACCURATE", "USER_LIMIT",
]

OPTIMAL = "optimal"
#: solved to the solver's looser tolerance; a plan that passes the checks still holds
OPTIMAL_INACCURATE = "optimal_inaccurate"
INFEASIBLE = "infeasible"
INFEASIBLE_INACCURATE = "infeasible_inaccurate"
UNBOUNDED = "unbounded"
UNBOUNDED_INACCURATE = "unbounded_inaccurate"
#: an iteration or time limit stopped the solver
USER_LIMIT = "user_limit"
SOLVER_ERROR = "solver_error"
#: graspopt's own: the input of a tick is not plannable (non-finite, a zero normal, too large)
BAD_INPUT = "bad_input"
#: graspopt's own: the solve could not finish within the tick's deadline (``ForcePlanner(deadline=...)``);
#: the plan is the last good one, flagged, never a fresh plan
DEADLINE = "deadline"
#: the analytic-law baseline's (:func:`graspopt.baseline.analytic_law_plan`): its fixed point found or not
CONVERGED = "converged"
NOT_CONVERGED = "not_converged"

#: Every status a planner reports.
STATUSES: tuple[str, ...] = (OPTIMAL, OPTIMAL_INACCURATE, INFEASIBLE, INFEASIBLE_INACCURATE, UNBOUNDED,
                             UNBOUNDED_INACCURATE, USER_LIMIT, SOLVER_ERROR, BAD_INPUT, DEADLINE, CONVERGED,
                             NOT_CONVERGED)
#: Statuses whose solution is a usable plan (cvxpy's SOLUTION_PRESENT less user_limit).
ACCEPTED: tuple[str, ...] = (OPTIMAL, OPTIMAL_INACCURATE)
#: Statuses of a ForcePlanner plan that is not a solution (its contact vector is the fallback).
FLAGGED: tuple[str, ...] = (BAD_INPUT, INFEASIBLE, INFEASIBLE_INACCURATE, SOLVER_ERROR, DEADLINE)
#: Statuses that say a plan is no solution: such a plan never holds (:func:`graspopt.solution.verdict`),
#: whatever its numbers (a flagged tick's fallback can pass every check on the last geometry).
NO_SOLUTION: tuple[str, ...] = (BAD_INPUT, INFEASIBLE, INFEASIBLE_INACCURATE, UNBOUNDED, UNBOUNDED_INACCURATE,
                                USER_LIMIT, SOLVER_ERROR, DEADLINE)

#: The planners' objectives: min max_i eps_i, min sum_i eps_i, least total normal force.
Objective = Literal["minmax", "sum", "min_normal"]
OBJECTIVES: tuple[str, ...] = get_args(Objective)
