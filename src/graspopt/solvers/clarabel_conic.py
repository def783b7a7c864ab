"""The min-max SOCP of :func:`graspopt.plan_forces`, assembled once and solved with Clarabel directly.

Same variables, cones and constants as :mod:`graspopt.planner` (scaled local
vector x, slip distance delta_i, u_i >= beta_i / delta_i through the balanced
rotated cone of :func:`graspopt.planner.error_expression`, eps_i =
alpha_i |f_n - F_nom| + u_i <= t), written as Clarabel's

    minimise 1/2 z'Pz + q'z   s.t.  A z + s = b,  s in K,   z = [x, delta, u, (t | e)]

with P = 0 except for "minmax" with the tie-break, where 1/2 z'Pz + q'z = t +
w_tb R(x) + const: R is plan_forces' second-stage distance from the nominal plan
and w_tb = :func:`graspopt.planner.tie_break_weight` is small enough that max eps
stays within ~4e-7 of the min-max optimum, so one interior-point solve gives a
unique plan where plan_forces needs two (docs/theory.md, "One-solve tie-break").

The sparsity pattern of A is fixed when the backend is built; a tick only
overwrites the numeric values of the grip-transform block (and the torque
block with a hand) and the wrench in b, then calls ``solver.update`` (Clarabel
keeps its symbolic factorisation; an interior-point method has no warm start).
|f_n - F_nom| needs no variable: it enters as two linear rows per contact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from graspopt.planner import CLARABEL_OPTIONS, PLAN_OPTIONS, meets_bound
from graspopt.solvers.base import ACCEPTED, Backend, BackendResult, Layout

__all__ = ["ClarabelBackend", "STATUS_MAP", "clarabel_settings", "SOLVE_OPTIONS", "REFINED_OPTIONS"]

FloatArray = NDArray[np.float64]

#: Every tick: gaps and feasibility to 1e-9 without iterative refinement of the KKT
#: solves.  Measured on random grasps (2-8 contacts): the refinement is ~40% of
#: Clarabel's time on these tiny problems; without it the optimum agrees with
#: plan_forces' (1e-10, refined) to ~4e-8 relative on well-posed grasps, and Clarabel
#: reports "Solved" on every tick, where 1e-10 ends "AlmostSolved" on 10-30% of them.
#: A min-max plan whose true max eps exceeds the solver's bound t by more than
#: planner.STAGE2_ACCEPT (planner.meets_bound; near-slip grasps, eps ~ 20 and up) is re-solved as
#: REFINE_TRIES says and the best plan kept.
SOLVE_OPTIONS: dict[str, float | bool] = {
    "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "iterative_refinement_enable": False,
}
#: plan_forces' stage-one settings.
REFINED_OPTIONS: dict[str, float | bool] = dict(PLAN_OPTIONS)
#: The re-solves of a plan whose true max eps exceeds its bound, in order: (balance the
#: 1/delta cones at the last solution?, settings).  On a near-slip test grasp (eps ~ 1e3,
#: slip margins ~ 1e-8 N) the first solve was 40x off; the re-balanced 1e-9 solve left a
#: contact 1e-12 N outside its surface and the default-balance, refined 1e-8 solve was
#: within 2e-7 of plan_forces.  On another (eps ~ 1e3, a 1e-16 change of the frames decides
#: it) the first solve was 18x off and these three re-solves inf, 290x and 1.5% off;
#: re-balancing once more at the last of them closes the gap, so the last try is repeated.
REFINE_TRIES: tuple[tuple[bool, dict[str, float | bool]], ...] = (
    (True, SOLVE_OPTIONS), (False, dict(CLARABEL_OPTIONS)), (True, REFINED_OPTIONS), (True, REFINED_OPTIONS),
)

#: Clarabel status -> the status string cvxpy (hence plan_forces) reports for it.
STATUS_MAP: dict[str, str] = {
    "Solved": "optimal", "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible", "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded", "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit", "MaxTime": "user_limit",
    "NumericalError": "solver_error", "InsufficientProgress": "solver_error",
    "Unsolved": "solver_error", "CallbackTerminated": "solver_error",
}


def clarabel_settings(options: dict[str, float | bool]) -> clarabel.DefaultSettings:
    """Settings that allow data updates (no presolve, structural zeros kept), quiet."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.input_sparse_dropzeros = False
    for key, value in options.items():
        setattr(settings, key, value)
    return settings


@dataclass
class _Structure:
    """A fixed sparsity pattern plus the positions (in A.data) of the values that change."""

    A: sp.csc_matrix
    b: FloatArray
    cones: list[object]
    n_z: int
    g_pos: NDArray[np.int64]  # A.data positions of the grip-transform entries
    g_src: tuple[NDArray[np.int64], NDArray[np.int64]]  # (row, col) of Gs for each
    t_pos: NDArray[np.int64]  # torque entries: +T rows then -T rows
    t_src: tuple[NDArray[np.int64], NDArray[np.int64]]
    t_sign: FloatArray
    t_rows: NDArray[np.int64]  # b rows of the torque limits (2 nv)
    bal_pos: NDArray[np.int64]  # rotated-cone entries: (u row0, delta row0, u row2, delta row2) per cone
    bal_contacts: NDArray[np.int64]


class _Builder:
    def __init__(self) -> None:
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []
        self.b: list[float] = []

    def row(self, entries: list[tuple[int, float]], rhs: float) -> int:
        r = len(self.b)
        for col, val in entries:
            self.rows.append(r)
            self.cols.append(col)
            self.vals.append(val)
        self.b.append(rhs)
        return r

    def entry_index(self) -> int:
        return len(self.vals)


class ClarabelBackend(Backend):
    """Direct Clarabel for objectives "minmax" (with or without the tie-break), "sum", "min_normal"."""

    name = "clarabel"

    def __init__(
        self, layout: Layout, objective: str, *, n_torque: int = 0, tie_break: bool = True,
        Gs: FloatArray | None = None,
    ) -> None:
        super().__init__(layout, objective, n_torque=n_torque)
        self.tie_break = bool(tie_break) and objective == "minmax"
        L = layout
        n, k = L.n_vars, L.k
        self.i_delta = n + np.arange(k)
        # s_i >= |m_i / K'| per soft contact: one slip cone instead of one per sign of m
        self.s_of = -np.ones(k, dtype=np.int64)
        self.s_of[L.soft] = n + k + np.arange(int(L.soft.sum()))
        nz = n + k + int(L.soft.sum())
        with_u = L.active & (L.beta > 0) & (objective != "min_normal")
        self.u_of = -np.ones(k, dtype=np.int64)
        self.u_of[with_u] = nz + np.arange(int(with_u.sum()))
        nz += int(with_u.sum())
        self.i_t = -1
        self.e_of = -np.ones(k, dtype=np.int64)
        if objective == "minmax":
            self.i_t = nz
            nz += 1
        elif objective == "sum":
            with_e = L.active & (L.alpha > 0)
            self.e_of[with_e] = nz + np.arange(int(with_e.sum()))
            nz += int(with_e.sum())
        self.n_z = nz
        q = np.zeros(nz)
        if objective == "minmax":
            q[self.i_t] = 1.0
        elif objective == "sum":
            for i in range(k):
                if self.e_of[i] >= 0:
                    q[self.e_of[i]] = L.alpha[i]
                if self.u_of[i] >= 0:
                    q[self.u_of[i]] = 1.0
        else:
            q[L.fn_index] = 1.0
        n_p = 0
        if self.tie_break:
            # t + w_tb sum_j (weight_j (x_j - nominal_j))^2 = t + 1/2 x'Px + q'x + const
            w2 = L.tie_break_weight * L.weight**2
            q[:n] -= 2.0 * w2 * L.nominal
            n_p = n
        self.q = q
        diag = 2.0 * L.tie_break_weight * L.weight**2 if self.tie_break else np.zeros(0)
        self.P = sp.csc_matrix((diag, (np.arange(n_p), np.arange(n_p))), shape=(nz, nz))
        default_balance = np.where(L.alpha > 0, 1.0 / np.sqrt(np.where(L.alpha > 0, L.alpha, 1.0)), 1.0)
        self.structure = self._structure()
        self.A_data = self.structure.A.data.copy()
        self._set_balance(self.structure, self.A_data, default_balance)
        if Gs is None:
            Gs = np.zeros((6, n))
        self._fill(self.structure, self.A_data, self.structure.b, Gs, np.zeros(6), None, None)
        self.solver = clarabel.DefaultSolver(
            self.P, self.q, self._matrix(self.structure, self.A_data), self.structure.b, self.structure.cones,
            clarabel_settings(SOLVE_OPTIONS),
        )
        self._refined: dict[int, clarabel.DefaultSolver] = {}
        self.last_iterations = 0

    # -- structure ---------------------------------------------------------------------------
    def _structure(self) -> _Structure:
        L = self.layout
        n = L.n_vars
        bld = _Builder()
        g_idx, g_r, g_c = [], [], []
        # equilibrium G S x = -w: dense 6 x dim blocks (rows 0-2 of a moment column stay empty)
        for r in range(6):
            entries: list[tuple[int, float]] = []
            for i in range(L.k):
                j = int(L.offsets[i])
                for col in range(j, j + (4 if L.soft[i] else 3)):
                    if r < 3 and col == j + 3:
                        continue
                    g_idx.append(bld.entry_index() + len(entries))
                    g_r.append(r)
                    g_c.append(col)
                    entries.append((col, 0.0))
            bld.row(entries, 0.0)
        cones: list[object] = [clarabel.ZeroConeT(6)]
        n_nonneg0 = len(bld.b)
        fn = L.fn_index
        for i in range(L.k):
            bld.row([(int(self.i_delta[i]), -1.0)], -float(L.floor[i]))
            bld.row([(int(fn[i]), -1.0)], -float(L.f_min[i]))
            bld.row([(int(fn[i]), 1.0)], float(L.f_crush[i]))
            if L.soft[i]:  # |m / K'| <= s_i as two linear rows
                j, si = int(L.offsets[i]), int(self.s_of[i])
                bld.row([(j + 3, 1.0), (si, -1.0)], 0.0)
                bld.row([(j + 3, -1.0), (si, -1.0)], 0.0)
        if self.objective == "minmax":
            t = self.i_t
            bld.row([(t, -1.0)], 0.0)
            for i in range(L.k):
                if not L.active[i]:
                    continue
                a = float(L.alpha[i])
                u = [(int(self.u_of[i]), 1.0)] if self.u_of[i] >= 0 else []
                if a > 0:
                    bld.row([(int(fn[i]), a), *u, (t, -1.0)], a * float(L.f_nom[i]))
                    bld.row([(int(fn[i]), -a), *u, (t, -1.0)], -a * float(L.f_nom[i]))
                else:
                    bld.row([*u, (t, -1.0)], 0.0)
        elif self.objective == "sum":
            for i in range(L.k):
                if self.e_of[i] >= 0:
                    e = int(self.e_of[i])
                    bld.row([(int(fn[i]), 1.0), (e, -1.0)], float(L.f_nom[i]))
                    bld.row([(int(fn[i]), -1.0), (e, -1.0)], -float(L.f_nom[i]))
        t_idx, t_r, t_c, t_sign, t_rows = [], [], [], [], []
        for sign in (1.0, -1.0):
            for r in range(self.n_torque):
                entries = []
                for col in range(n):
                    t_idx.append(bld.entry_index() + len(entries))
                    t_r.append(r)
                    t_c.append(col)
                    t_sign.append(sign)
                    entries.append((col, 0.0))
                t_rows.append(bld.row(entries, 0.0))
        cones.append(clarabel.NonnegativeConeT(len(bld.b) - n_nonneg0))
        c_delta = L.slack_over_distance()
        for i in range(L.k):
            j = int(L.offsets[i])
            mu = float(L.mu[i])
            d = int(self.i_delta[i])
            head = [(j + 2, -mu), (d, float(c_delta[i]))]
            if L.soft[i]:
                head.append((int(self.s_of[i]), mu))
            bld.row(head, 0.0)
            bld.row([(j, -1.0)], 0.0)
            bld.row([(j + 1, -1.0)], 0.0)
            cones.append(clarabel.SecondOrderConeT(3))
        bal_idx, bal_contacts = [], []
        for i in range(L.k):
            if self.u_of[i] < 0:
                continue
            ui, di = int(self.u_of[i]), int(self.i_delta[i])
            e0 = bld.entry_index()
            bld.row([(ui, -1.0), (di, -1.0)], 0.0)
            bld.row([], 2.0 * float(np.sqrt(L.beta[i])))
            bld.row([(ui, -1.0), (di, 1.0)], 0.0)
            bal_idx.append([e0, e0 + 1, e0 + 2, e0 + 3])
            bal_contacts.append(i)
            cones.append(clarabel.SecondOrderConeT(3))
        m = len(bld.b)
        nnz = len(bld.vals)
        # positions of each triplet in the CSC data (markers survive the conversion: no duplicates)
        marker = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (bld.rows, bld.cols)),
                               shape=(m, self.n_z)).tocsc()
        marker.sort_indices()
        order = marker.data.astype(np.int64) - 1
        pos = np.empty(nnz, dtype=np.int64)
        pos[order] = np.arange(nnz)
        A = marker.copy()
        A.data = np.asarray(bld.vals, dtype=float)[order]
        bal = pos[np.asarray(bal_idx, dtype=np.int64)] if bal_idx else np.zeros((0, 4), dtype=np.int64)
        return _Structure(
            A=A, b=np.asarray(bld.b, dtype=float), cones=cones, n_z=self.n_z,
            g_pos=pos[np.asarray(g_idx, dtype=np.int64)],
            g_src=(np.asarray(g_r, dtype=np.int64), np.asarray(g_c, dtype=np.int64)),
            t_pos=pos[np.asarray(t_idx, dtype=np.int64)] if t_idx else np.zeros(0, dtype=np.int64),
            t_src=(np.asarray(t_r, dtype=np.int64), np.asarray(t_c, dtype=np.int64)),
            t_sign=np.asarray(t_sign, dtype=float),
            t_rows=np.asarray(t_rows, dtype=np.int64),
            bal_pos=bal, bal_contacts=np.asarray(bal_contacts, dtype=np.int64),
        )

    @staticmethod
    def _matrix(s: _Structure, data: FloatArray) -> sp.csc_matrix:
        A = s.A.copy()
        A.data = data.copy()
        return A

    @staticmethod
    def _set_balance(s: _Structure, data: FloatArray, balance: FloatArray) -> None:
        if len(s.bal_contacts) == 0:
            return
        b = balance[s.bal_contacts]
        data[s.bal_pos[:, 0]] = -b
        data[s.bal_pos[:, 1]] = -1.0 / b
        data[s.bal_pos[:, 2]] = -b
        data[s.bal_pos[:, 3]] = 1.0 / b

    @staticmethod
    def _fill(
        s: _Structure, data: FloatArray, b: FloatArray, Gs: FloatArray, w: FloatArray,
        Ts: FloatArray | None, limits: FloatArray | None,
    ) -> None:
        data[s.g_pos] = Gs[s.g_src]
        b[:6] = -w
        if Ts is not None and limits is not None and len(s.t_pos):
            data[s.t_pos] = s.t_sign * Ts[s.t_src]
            b[s.t_rows] = np.concatenate([limits, limits])

    def _refine(self, x1: FloatArray, z1: FloatArray, status: str, true_eps: Any,
                info: dict[str, object]) -> tuple[FloatArray, str]:
        """Re-solve a plan that is "almost solved" or whose true max eps exceeds the solver's bound t.

        Tries REFINE_TRIES in order (cones re-balanced at the last solution or not,
        tighter or refined settings) and stops at the first solved plan within
        planner.STAGE2_ACCEPT of its bound; otherwise the best plan seen (within tolerance
        first, then the lowest true max eps) stands.
        """
        def rank(st: str, eps: float, t: float) -> tuple[bool, bool, float]:
            # a solved plan within tolerance of its bound beats any other, then the lower eps
            good = meets_bound(eps, t)
            return (not (good and st == "optimal"), not good, eps)

        best_x, best_status = x1, status
        best = rank(status, float(true_eps(x1)), float(z1[self.i_t]))
        iters = self.last_iterations
        z_last = z1
        for which, (rebalance, _) in enumerate(REFINE_TRIES):
            if which not in self._refined:
                self._refined[which] = clarabel.DefaultSolver(
                    self.P, self.q, self._matrix(self.structure, self.A_data), self.structure.b, self.structure.cones,
                    clarabel_settings(REFINE_TRIES[which][1]),
                )
            data = self.A_data
            if rebalance:
                balance = np.ones(self.layout.k)
                has_u = self.u_of >= 0
                d = np.maximum(z_last[self.i_delta[has_u]], 1e-15)
                balance[has_u] = np.sqrt(d / np.maximum(z_last[self.u_of[has_u]], 1e-15))
                data = self.A_data.copy()
                self._set_balance(self.structure, data, balance)
            status_r, z = self._run(self._refined[which], data, self.structure.b)
            iters += self.last_iterations
            if z is None:
                continue
            z_last = z
            xr = z[: self.layout.n_vars].copy()
            r = rank(status_r, float(true_eps(xr)), float(z[self.i_t]))
            if r < best:
                best_x, best_status, best = xr, status_r, r
                info["t"] = float(z[self.i_t])
            if not best[0]:
                break
        info.update(refined=True, iterations=iters)
        return best_x, best_status

    # -- solving -----------------------------------------------------------------------------
    def _run(self, solver: clarabel.DefaultSolver, data: FloatArray, b: FloatArray
             ) -> tuple[str, FloatArray | None]:
        try:
            solver.update(A=data, b=b)
            sol = solver.solve()
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            return "solver_error", None
        self.last_iterations = int(sol.iterations)
        status = STATUS_MAP.get(str(sol.status), "solver_error")
        z = np.asarray(sol.x, dtype=float)
        if status not in ACCEPTED or z.shape != (self.n_z,) or not np.all(np.isfinite(z)):
            return (status if status not in ACCEPTED else "solver_error"), None
        return status, z

    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:
        L = self.layout
        n = L.n_vars
        s = self.structure
        self._fill(s, self.A_data, s.b, Gs, w, Ts, torque_limits)
        status, z = self._run(self.solver, self.A_data, s.b)
        info: dict[str, object] = {"backend": self.name, "iterations": self.last_iterations}
        if z is None:
            return BackendResult(None, status, info)
        x1 = z[:n].copy()
        if self.objective == "minmax":
            t_bound = float(z[self.i_t])
            info["t"] = t_bound
            if self.tie_break:
                info.update(unique=True, tie_break_weight=L.tie_break_weight)
            if true_eps is not None and L.active.any() and (
                    status != "optimal" or not meets_bound(true_eps(x1), t_bound)):
                x1, status = self._refine(x1, z, status, true_eps, info)
        else:
            info["value"] = float(self.q @ z)
        return BackendResult(x1, status, info)
