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
