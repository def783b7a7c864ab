"""``backend="qp:<name>"``: the QP of :mod:`graspopt.solvers.qp` through qpsolvers, any installed solver.

The QP is handed to ``qpsolvers.solve_problem`` as matrices every tick: no
persistent state (qpsolvers has no update interface), so every tick pays the
solver's set-up; the persistent adapters (OSQP, DAQP, ProxQP) avoid it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from graspopt.solvers.qp import QPBackend

__all__ = ["QpsolversBackend"]

FloatArray = NDArray[np.float64]


class QpsolversBackend(QPBackend):
    """The QP solved through ``qpsolvers.solve_problem`` with the solver named by ``solver``."""

    def _solve_qp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        self._fill(Gs, w, Ts)
        return self._solve_qpsolvers(self.solver)
