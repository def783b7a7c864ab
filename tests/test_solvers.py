"""The backend registry (graspopt.solvers): every name ForcePlanner accepts, unknown names, a new backend."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import ForcePlanner, solvers
from graspopt.solvers.clarabel_conic import ClarabelBackend
from graspopt.solvers.native import NativeBackend
from graspopt.solvers.qp import QPBackend
from graspopt.solvers.qp_daqp import DAQPBackend
from graspopt.solvers.qp_osqp import OSQPBackend
from graspopt.solvers.qp_proxqp import ProxQPBackend
from graspopt.solvers.qp_qpsolvers import QpsolversBackend
from graspopt.testing import random_grasp, random_wrench


@pytest.mark.parametrize(("name", "cls", "solver"), [
    ("native", NativeBackend, None), ("clarabel", ClarabelBackend, None), ("qp", OSQPBackend, "osqp"),
    ("qp:osqp", OSQPBackend, "osqp"), ("qp:daqp", DAQPBackend, "daqp"), ("qp:proxqp", ProxQPBackend, "proxqp"),
    ("qp:clarabel", QpsolversBackend, "clarabel"),
])
def test_every_backend_string_builds_its_adapter(rng, name, cls, solver):
    planner = ForcePlanner(random_grasp(rng, 3), backend=name)
    assert type(planner.backend) is cls
    if solver is not None:
        assert isinstance(planner.backend, QPBackend) and planner.backend.solver == solver
        assert planner.backend_name == f"qp:{solver}"
    assert planner.tie_break == (name in ("native", "clarabel"))


def test_unknown_names_are_refused_naming_the_value_and_the_known_ones(rng):
    grasp = random_grasp(rng, 3)
    for bad in ("gurobi-fast", "qp:", 3, None):
        with pytest.raises(ValueError, match=r"backend=.*must be one of .*'native'.*'qp:<solver>'"):
            ForcePlanner(grasp, backend=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not an installed qpsolvers solver"):
        ForcePlanner(grasp, backend="qp:nonexistent")


def test_a_registered_backend_plans_through_force_planner(rng):
    """A new name reaches ForcePlanner through register_backend alone (here: Clarabel without the
    tie-break under another name), and plans as the built-in it wraps."""
    def factory(layout, objective, **options):
        backend = ClarabelBackend(layout, objective, n_torque=options.get("n_torque", 0), tie_break=False,
                                  Gs=options.get("Gs"))
        backend.name = "clarabel-plain"
        return backend

    solvers.register_backend("clarabel-plain", factory)
    try:
        assert "clarabel-plain" in solvers.available_backends()
        grasp = random_grasp(rng, 4)
        w = random_wrench(rng, force=0.5, moment=0.005)
        mine = ForcePlanner(grasp, backend="clarabel-plain").solve(w)
        builtin = ForcePlanner(grasp, backend="clarabel", tie_break=False).solve(w)
        assert mine.status == builtin.status and mine.info["backend"] == "clarabel-plain"
        assert np.array_equal(mine.contact_vector, builtin.contact_vector)
    finally:
        solvers._REGISTRY.pop("clarabel-plain")
    with pytest.raises(ValueError, match="name="):
        solvers.register_backend("", factory)
