"""``backend="qp:daqp"``: the QP of :mod:`graspopt.solvers.qp` on one persistent DAQP model.

DAQP is a dual active-set solver for small dense QPs: its answer is the exact QP
optimum (no polishing or tolerance involved), the fastest QP path.  The rows that
bound a single variable (f_n, delta') are given to it as simple bounds, every
other row as a general constraint, the 6 equilibrium rows as equalities.  Every
tick writes Gs (and Ts) into the dense constraint matrix and the wrench into the
bounds and calls ``update(A=..., bupper=..., blower=..., sense=...)`` and
``solve()``; passing ``sense`` every tick starts each solve from the empty active
set (a cold start: plans do not depend on the previous tick).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from graspopt.solvers.qp import QPBackend

__all__ = ["DAQPBackend"]

FloatArray = NDArray[np.float64]

#: DAQP's infinity.
_DAQP_INF = 1e30
#: DAQP's sense code of an equality row.
_EQUALITY = 5


class DAQPBackend(QPBackend):
    """The QP on one persistent ``daqp.Model``, cold-started every tick."""

    def _setup(self, Gs0: FloatArray) -> None:
        import daqp

        self._fill(Gs0, np.zeros(6), None)
        # the plain-bound rows as simple bounds on z, every other row general
        general = np.setdiff1d(np.arange(self.m), self.bound_rows)
        self._torque = np.searchsorted(general, self.torque_rows)
        lb = np.full(self.n_z, -_DAQP_INF)
        ub = np.full(self.n_z, _DAQP_INF)
        np.maximum.at(lb, self.bound_var, self.l0[self.bound_rows])
        np.minimum.at(ub, self.bound_var, self.u0[self.bound_rows])
        self._lb0 = lb
        self._guard_var = self.bound_var[np.searchsorted(self.bound_rows, self.guard_rows)]
        self._dense_A = np.ascontiguousarray(self._A[general])
        self._bu = np.concatenate([ub, self._finite(self._u[general], _DAQP_INF)])
        self._bl = np.concatenate([lb, self._finite(self._l[general], _DAQP_INF)])
        self._sense = np.zeros(self.n_z + len(general), dtype=np.int32)
        self._sense[self.n_z:self.n_z + 6] = _EQUALITY
        model = daqp.Model()
        model.setup(np.diag(self.P_diag), self.q, self._dense_A, self._bu, self._bl, self._sense)
        settings = {key: v for key, v in self.options.items() if key in model.settings}
        if settings:
            model.settings = settings
        self._model = model

    def _solve_qp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        nz = self.n_z
        A, bu, bl = self._dense_A, self._bu, self._bl
        if first:
            A[:6, : self.layout.n_vars] = Gs
            np.negative(w, out=bu[nz:nz + 6])
            bl[nz:nz + 6] = bu[nz:nz + 6]
            if self._lim is not None and Ts is not None:
                A[self._torque, : self.layout.n_vars] = Ts
                lim = np.minimum(self._lim, _DAQP_INF)
                bu[nz + self._torque] = lim
                bl[nz + self._torque] = -lim
            if len(self.guard_rows):
                bl[self._guard_var] = self._lb0[self._guard_var]
            self._model.update(A=A, bupper=bu, blower=bl, sense=self._sense)
        else:
            bl[self._guard_var] = np.maximum(self.guard_relaxed, -_DAQP_INF)
            self._model.update(blower=bl, sense=self._sense)
        x, _fval, flag, _info = self._model.solve()
        return x if flag == 1 else None  # type: ignore[no-any-return]
