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

from graspopt.problem import Layout

__all__ = ["Backend", "BackendResult", "Layout", "ACCEPTED"]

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
