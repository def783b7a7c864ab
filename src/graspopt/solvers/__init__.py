"""ForcePlanner backends, one per module: graspopt's own IPM (native), direct Clarabel (SOCP), qpsolvers (QP)."""

from __future__ import annotations

from typing import Any

from graspopt.problem import Layout
from graspopt.solvers.base import ACCEPTED, Backend, BackendResult

__all__ = ["ACCEPTED", "Backend", "BackendResult", "Layout", "make_backend", "BACKENDS"]

#: Backend names ForcePlanner accepts ("qp:<solver>" names any installed qpsolvers solver).
BACKENDS = ("native", "clarabel", "qp", "qp:<solver>")


def make_backend(spec: str, layout: Layout, objective: str, **kwargs: Any) -> Backend:
    """Build the backend named ``spec``; ValueError for an unknown or unavailable one."""
    if not isinstance(spec, str):
        raise ValueError(f"backend={spec!r}: must be one of {BACKENDS}")
    if spec == "native":
        from graspopt.solvers.native import NativeBackend

        return NativeBackend(layout, objective, n_torque=kwargs.get("n_torque", 0),
                             tie_break=kwargs.get("tie_break", True), Gs=kwargs.get("Gs"))
    if spec == "clarabel":
        from graspopt.solvers.clarabel_conic import ClarabelBackend

        return ClarabelBackend(layout, objective, n_torque=kwargs.get("n_torque", 0),
                               tie_break=kwargs.get("tie_break", True), Gs=kwargs.get("Gs"))
    if spec == "qp" or spec.startswith("qp:"):
        from graspopt.solvers.qp import DEFAULT_FACETS, QPBackend

        solver = spec[3:] if spec.startswith("qp:") else "osqp"
        return QPBackend(layout, objective, solver=solver, n_torque=kwargs.get("n_torque", 0),
                         facets=kwargs.get("facets", DEFAULT_FACETS),
                         solver_options=kwargs.get("solver_options"), Gs=kwargs.get("Gs"),
                         **({"regularization": kwargs["regularization"]} if "regularization" in kwargs else {}))
    raise ValueError(f"backend={spec!r}: must be one of {BACKENDS}")
