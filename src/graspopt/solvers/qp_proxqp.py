"""``backend="qp:proxqp"``: the QP of :mod:`graspopt.solvers.qp` on one persistent dense ProxQP.

Dense, because the problem has a few dozen variables; ``init`` once, then
``update(A=..., b=..., l=..., u=...)`` every tick from ProxQP's
equality-constrained initial guess (docs/decisions.md, "QP backend: ProxQP's
initial guess").
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from graspopt.solvers.qp import QPBackend

__all__ = ["ProxQPBackend"]

FloatArray = NDArray[np.float64]


class ProxQPBackend(QPBackend):
    """The QP on one persistent ``proxsuite.proxqp.dense.QP``."""

    #: stalls run long: capped, then the fallback takes the tick
    default_options: ClassVar[dict[str, Any]] = {"eps_abs": 1e-7, "eps_rel": 0.0, "max_iter": 1000}

    def _setup(self, Gs0: FloatArray) -> None:
        import proxsuite

        self._fill(Gs0, np.zeros(6), None)
        qp = proxsuite.proxqp.dense.QP(self.n_z, 6, self.m - 6)
        qp.settings.eps_abs = float(self.options.get("eps_abs", 1e-9))
        qp.settings.eps_rel = float(self.options.get("eps_rel", 0.0))
        if "max_iter" in self.options:
            qp.settings.max_iter = int(self.options["max_iter"])
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.settings.verbose = False
        qp.init(np.diag(self.P_diag), self.q, self._A[:6], self._l[:6], self._A[6:],
                self._finite(self._l[6:]), self._finite(self._u[6:]))
        self._model = qp
        self._solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED

    def _solve_qp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        self._fill(Gs, w, Ts)
        qp = self._model
        if first:
            qp.update(A=self._A[:6], b=self._l[:6], C=self._A[6:], l=self._finite(self._l[6:]),
                      u=self._finite(self._u[6:]), update_preconditioner=True)
        else:
            qp.update(l=self._finite(self._l[6:]), u=self._finite(self._u[6:]))
        qp.solve()
        if qp.results.info.status != self._solved:
            return None
        return np.asarray(qp.results.x, dtype=float)
