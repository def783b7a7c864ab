"""graspopt.status: the statuses and objective names every planner reports, defined once."""

from __future__ import annotations

import cvxpy as cp

from graspopt import status
from graspopt.solvers.clarabel_conic import STATUS_MAP as CLARABEL_STATUS_MAP
from graspopt.solvers.native import STATUS_MAP as NATIVE_STATUS_MAP


def test_statuses_are_cvxpys_strings():
    """plan_forces compares cvxpy's status strings with these: they must be the same strings."""
    for name in ("OPTIMAL", "OPTIMAL_INACCURATE", "INFEASIBLE", "INFEASIBLE_INACCURATE", "UNBOUNDED",
                 "UNBOUNDED_INACCURATE", "USER_LIMIT", "SOLVER_ERROR"):
        assert getattr(status, name) == getattr(cp, name), name


def test_every_backend_maps_onto_known_statuses():
    for table in (CLARABEL_STATUS_MAP, NATIVE_STATUS_MAP):
        assert set(table.values()) <= set(status.STATUSES)
    assert set(status.ACCEPTED) | set(status.FLAGGED) <= set(status.STATUSES)
    assert not set(status.ACCEPTED) & set(status.FLAGGED)


def test_objective_names_match_the_literal_type():
    from typing import get_args

    assert status.OBJECTIVES == get_args(status.Objective) == ("minmax", "sum", "min_normal")


def test_a_plan_whose_status_says_no_solution_never_holds():
    """verdict's rule: a flagged planner's fallback may pass every check on numbers (the last good plan on
    the last geometry) but is no solution; and a non-finite wrench fails it (inf <= inf passed)."""
    import numpy as np

    from graspopt import ForcePlan, plan_forces
    from graspopt.testing import random_grasp, random_wrench

    rng = np.random.default_rng(2)
    grasp = random_grasp(rng, 3)
    plan = plan_forces(grasp, random_wrench(rng))
    assert plan.is_held()
    assert set(status.NO_SOLUTION) <= set(status.STATUSES)
    assert not set(status.NO_SOLUTION) & set(status.ACCEPTED) and set(status.FLAGGED) <= set(status.NO_SOLUTION)
    for flagged in status.NO_SOLUTION:
        same = ForcePlan.from_contact_vector(grasp, plan.wrench, plan.contact_vector, status=flagged, solve_time=0.0)
        assert not same.is_held() and flagged in str(same.verdict())
    for bad in (np.inf, -np.inf, np.nan):
        w = plan.wrench.copy()
        w[0] = bad
        off = ForcePlan.from_contact_vector(grasp, w, plan.contact_vector, status="optimal", solve_time=0.0)
        assert not off.is_held() and "wrench is not finite" in str(off.verdict())
