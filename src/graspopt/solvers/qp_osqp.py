"""``backend="qp"`` / ``"qp:osqp"``: the QP of :mod:`graspopt.solvers.qp` on one persistent OSQP object.

Set up once with the QP's fixed sparsity pattern; every tick writes Gs (and Ts)
straight into their positions of A's CSC data and overwrites the wrench (and
torque-limit) entries of l and u (OSQP re-factorises its KKT matrix), and OSQP
starts from the previous tick's primal and dual solution (warm start, OSQP's
default).  The first solve is loose (:attr:`OSQPBackend.default_options`); an
iterate that misses the true limits is re-solved warm at OSQP_RETRY, then the
QP's distance guard is dropped, then the fallback solver takes it
(:class:`graspopt.solvers.qp.QPBackend`).  The numbers behind these settings are
in docs/decisions.md ("QP backend: OSQP's loose first solve").
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from graspopt.solvers.qp import QPBackend

__all__ = ["OSQPBackend", "OSQP_RETRY"]

FloatArray = NDArray[np.float64]

#: OSQP settings of the warm re-solve of an iterate that misses the true limits (capped: it must
#: cost less than the fallback it is meant to avoid).
OSQP_RETRY: dict[str, Any] = {"eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 400}
#: OSQP statuses whose iterate is checked and used: solved, solved inaccurate, iteration limit.
#: The check (QPBackend._accept) is on the true limits, not the solver's word.
_OSQP_USABLE = (1, 2, 7)


class OSQPBackend(QPBackend):
    """The QP on one persistent ``osqp.OSQP`` object, warm-started tick after tick."""

    #: a loose first solve, termination checked every 10 iterations, no polishing; every iterate
    #: is checked against the true limits and re-solved at OSQP_RETRY when it misses them
    default_options: ClassVar[dict[str, Any]] = {
        "eps_abs": 1e-3, "eps_rel": 1e-2, "polishing": False, "max_iter": 4000, "verbose": False,
        "check_termination": 10,
    }
    #: ADMM converges faster on a better conditioned QP (docs/decisions.md)
    default_regularization: ClassVar[float] = 10.0

    def _setup(self, Gs0: FloatArray) -> None:
        import osqp

        self._fill(Gs0, np.zeros(6), None)
        r, c = np.nonzero(self.pattern.T)  # column-major: CSC data order
        A = sp.csc_matrix((self._A[c, r], (c, r)), shape=(self.m, self.n_z))
        A.sort_indices()
        assert A.nnz == len(r)
        # position of each (row, column) of A in A.data: Gs and Ts are written straight into Ax
        pos = np.full((self.m, self.n_z), -1, dtype=np.int64)
        pos[c, r] = np.arange(len(r))
        n = self.layout.n_vars
        self._ax = A.data.copy()
        self._ax_gs = pos[:6, :n].ravel()
        self._ax_ts = pos[self.torque_rows, :n].ravel()
        self._lf, self._uf = self._finite(self._l), self._finite(self._u)
        P = sp.triu(sp.diags(self.P_diag), format="csc")
        solver = osqp.OSQP()
        solver.setup(P, self.q, A, self._lf, self._uf, **dict(self.options))
        self._model = solver
        # osqp >= 1.0's extension object, called directly when it is there: the wrapper's update
        # and solve re-import constants, clip and copy the bounds and rebuild an info namespace
        # each call; the bounds here are already finite (_finite)
        raw = getattr(solver, "_solver", None)
        has_raw = all(hasattr(raw, a) for a in ("update_data_vec", "update_data_mat", "solve", "solution"))
        self._raw = raw if has_raw else None

    def _solve_qp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        lf, uf = self._lf, self._uf
        if first:
            self._ax[self._ax_gs] = Gs.ravel()
            np.negative(w, out=lf[:6])
            uf[:6] = lf[:6]
            if self._lim is not None and Ts is not None:
                self._ax[self._ax_ts] = Ts.ravel()
                lim = np.minimum(self._lim, 1e20)
                uf[self.torque_rows] = lim
                lf[self.torque_rows] = -lim
            if len(self.guard_rows):
                lf[self.guard_rows] = self.l0[self.guard_rows]
            self._update(Ax=self._ax, l=lf, u=uf)
        else:
            lf[self.guard_rows] = self.guard_relaxed
            self._update(l=lf, u=uf)  # l alone fails OSQP's data validation
        return self._iterate()

    def _retry(self, info: dict[str, object]) -> FloatArray | None:
        """Re-solve the current problem warm at OSQP_RETRY's tolerances, then restore the settings."""
        info["osqp_retry"] = True
        solver = self._model
        saved = {key: getattr(solver.settings, key) for key in OSQP_RETRY}
        solver.update_settings(**OSQP_RETRY)
        try:
            return self._iterate()
        finally:
            solver.update_settings(**saved)

    def _update(self, **data: FloatArray) -> None:
        raw = self._raw
        if raw is None:
            self._model.update(**data)
            return
        raw.update_data_vec(q=None, l=data.get("l"), u=data.get("u"))
        if "Ax" in data:
            raw.update_data_mat(P_x=None, P_i=None, A_x=data["Ax"], A_i=None)

    def _iterate(self) -> FloatArray | None:
        raw = self._raw
        if raw is None:
            res = self._model.solve(raise_error=False)
            status, x = res.info.status_val, res.x
        else:
            raw.solve()
            status, x = raw.info.status_val, raw.solution.x
        return np.array(x, dtype=float) if status in _OSQP_USABLE else None
