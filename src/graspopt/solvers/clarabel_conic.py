"""The min-max SOCP of :func:`graspopt.plan_forces`, assembled once and solved with Clarabel directly.

Same variables, cones and constants as :mod:`graspopt.planner` (scaled local
vector x, slip distance delta_i, u_i >= beta_i / delta_i through the balanced
rotated cone of :func:`graspopt.socp.error_expression`, eps_i =
alpha_i |f_n - F_nom| + u_i <= t), written as Clarabel's

    minimise 1/2 z'Pz + q'z   s.t.  A z + s = b,  s in K,   z = [x, delta, u, (t | e)]

with P = 0 except for "minmax" with the tie-break, where 1/2 z'Pz + q'z = t +
w_tb R(x) + const: R is plan_forces' second-stage distance from the nominal plan
and w_tb from :class:`graspopt.problem.TieBreakScale` (scaled by the optimum itself) is
small enough that max eps stays within ~4e-7 of the min-max optimum, so one
interior-point solve gives a unique plan where plan_forces needs two (docs/theory.md,
"One-solve tie-break").

The sparsity pattern of A is fixed when the backend is built; a tick only
overwrites the numeric values of the grip-transform block (and the torque
block with a hand) and the wrench in b, then calls ``solver.update`` (Clarabel
keeps its symbolic factorisation; an interior-point method has no warm start).
|f_n - F_nom| needs no variable: it enters as two linear rows per contact.
"""

from __future__ import annotations

import math
import time
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from graspopt.problem import (
    NONNEG_CONE,
    SOC_CONE,
    ZERO_CONE,
    ConicProgram,
    Layout,
    TieBreakScale,
    build_program,
    meets_bound,
    tie_break_terms,
)
from graspopt.solvers.base import (
    Backend,
    BackendResult,
    OutOfTime,
    certified_optimum,
    polish,
    project_equilibrium,
    restore_bound,
)
from graspopt.solvers.settings import CLARABEL_OPTIONS, PLAN_OPTIONS
from graspopt.status import (
    ACCEPTED,
    DEADLINE,
    INFEASIBLE,
    INFEASIBLE_INACCURATE,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    SOLVER_ERROR,
    UNBOUNDED,
    UNBOUNDED_INACCURATE,
    USER_LIMIT,
)

__all__ = ["ClarabelBackend", "STATUS_MAP", "clarabel_cones", "clarabel_settings", "SOLVE_OPTIONS", "REFINED_OPTIONS"]

FloatArray = NDArray[np.float64]

#: Clarabel's own ``max_iter`` (its default), what a solve gets without an iteration budget
DEFAULT_MAX_ITER = int(clarabel.DefaultSettings().max_iter)

#: Every tick: gaps and feasibility to 1e-9 without iterative refinement of the KKT solves
#: (docs/decisions.md, "Clarabel backend: 1e-9, no iterative refinement").  A min-max plan
#: whose true max eps exceeds the solver's bound t by more than problem.STAGE2_ACCEPT
#: (problem.meets_bound; near-slip grasps) is re-solved as REFINE_TRIES says, the best plan kept.
SOLVE_OPTIONS: dict[str, float | bool] = {
    "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "iterative_refinement_enable": False,
}
#: plan_forces' stage-one settings.
REFINED_OPTIONS: dict[str, float | bool] = dict(PLAN_OPTIONS)
#: The re-solves of a plan whose true max eps exceeds its bound, in order: (balance the
#: 1/delta cones at the last solution?, settings); no single setting closes every near-slip
#: case, so they are tried in turn (docs/decisions.md, "Clarabel backend: the re-solve ladder").
REFINE_TRIES: tuple[tuple[bool, dict[str, float | bool]], ...] = (
    (True, SOLVE_OPTIONS), (False, dict(CLARABEL_OPTIONS)), (True, REFINED_OPTIONS), (True, REFINED_OPTIONS),
)

#: Clarabel status -> the status string cvxpy (hence plan_forces) reports for it.
STATUS_MAP: dict[str, str] = {
    "Solved": OPTIMAL, "AlmostSolved": OPTIMAL_INACCURATE,
    "PrimalInfeasible": INFEASIBLE, "AlmostPrimalInfeasible": INFEASIBLE_INACCURATE,
    "DualInfeasible": UNBOUNDED, "AlmostDualInfeasible": UNBOUNDED_INACCURATE,
    "MaxIterations": USER_LIMIT, "MaxTime": USER_LIMIT,
    "NumericalError": SOLVER_ERROR, "InsufficientProgress": SOLVER_ERROR,
    "Unsolved": SOLVER_ERROR, "CallbackTerminated": SOLVER_ERROR,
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


def clarabel_cones(program: ConicProgram) -> list[object]:
    """The program's cones as Clarabel's cone objects."""
    kinds = {ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT, SOC_CONE: clarabel.SecondOrderConeT}
    return [kinds[kind](dim) for kind, dim in program.cones]


class ClarabelBackend(Backend):
    """Direct Clarabel for objectives "minmax" (with or without the tie-break), "sum", "min_normal".

    Under a deadline (:attr:`graspopt.solvers.base.Backend.deadline_at`) every Clarabel solve of a
    tick gets the time left as its ``time_limit``, the active set's Newton steps stop at the deadline,
    and with ``iteration_budget`` (the native backend's fallback: its FALLBACK_ITERATIONS) the tick's
    solves together get at most that many iterations (``max_iter``); a solve the limits stopped, or a
    step that finds no time left, ends the tick with :data:`graspopt.status.DEADLINE`.
    """

    name = "clarabel"
    keeps_deadline = True

    def __init__(
        self, layout: Layout, objective: str, *, n_torque: int = 0, tie_break: bool = True,
        Gs: FloatArray | None = None,
    ) -> None:
        super().__init__(layout, objective, n_torque=n_torque)
        self.tie_break = bool(tie_break) and objective == "minmax"
        program = build_program(layout, objective, n_torque=n_torque)
        self.program = program
        self.n_z, self.i_t = program.n, program.i_t
        self.last_farkas: FloatArray | None = None  # the last solve's certificate of infeasibility (Clarabel's z)
        self.q = program.q.copy()
        n_p = layout.n_vars if self.tie_break else 0
        # P's pattern: the diagonal of x with the tie-break (its values written by _set_weight)
        self.P = sp.csc_matrix((np.ones(n_p), (np.arange(n_p), np.arange(n_p))), shape=(program.n, program.n))
        self.scale = TieBreakScale(layout)
        self._weight = 0.0
        if self.tie_break:
            self._set_weight(self.scale.weight)
        # A as Clarabel's CSC; a tick writes the program's (CSR-ordered) data and gathers it
        marker = sp.csr_matrix((np.arange(1, len(program.data) + 1, dtype=float), program.indices, program.indptr),
                               shape=(program.m, program.n)).tocsc()
        marker.sort_indices()
        self._csc_order = marker.data.astype(np.int64) - 1
        self._csc = marker
        self.cones = clarabel_cones(program)
        self.A_data = program.data.copy()
        self.b = program.b.copy()
        if Gs is None:
            Gs = np.zeros((6, layout.n_vars))
        program.fill(self.A_data, self.b, Gs, np.zeros(6))
        self.solver = clarabel.DefaultSolver(self.P, self.q, self._matrix(self.A_data), self.b, self.cones,
                                             clarabel_settings(SOLVE_OPTIONS))
        self._refined: dict[int, clarabel.DefaultSolver] = {}
        self._answers: list[FloatArray] = []  # this tick's solves (z), for the active set's starts
        self._failed_iterate: FloatArray | None = None  # the last failed solve's finite iterate (this tick)
        self.last_iterations = 0
        #: Clarabel iterations one tick may spend, all its solves together (None: Clarabel's max_iter each)
        self.iteration_budget: int | None = None
        self._spent = 0  # this tick's iterations so far
        self._limited: set[int] = set()  # the solvers (id) whose settings carry a tick's limits
        self._Gs0 = Gs
        self._pure: ClarabelBackend | None = None  # the pure min-max program (second_opinions)

    def second_opinions(self, info: dict[str, object]) -> list[Backend]:
        """With the tie-break: the pure min-max program (no tie-break; its plan is not unique), built on first
        use.  Near the load limit the tie-break's thin level set can hold the solves above the optimum (seen:
        1.6e-4 above it on 14 contacts at 1 - 1e-3 of capacity, where the pure program's active set is proven)."""
        if not self.tie_break:
            return []
        if self._pure is None:
            self._pure = ClarabelBackend(self.layout, self.objective, n_torque=self.n_torque, tie_break=False,
                                         Gs=self._Gs0)
            self._pure.iteration_budget = self.iteration_budget
        return [self._pure]

    def _set_weight(self, weight: float) -> None:
        """The tie-break's weight w (problem.TieBreakScale): t + w R(x) in q and P."""
        self._weight = weight
        self.q[: self.layout.n_vars], self.P.data = tie_break_terms(self.layout, weight)

    def _matrix(self, data: FloatArray) -> sp.csc_matrix:
        A = self._csc.copy()
        A.data = data[self._csc_order]
        return A

    def _refine(self, x1: FloatArray, z1: FloatArray, status: str, true_eps: Any,
                info: dict[str, object]) -> tuple[FloatArray, str]:
        """Re-solve a plan that is "almost solved" or whose true max eps exceeds the solver's bound t.

        Tries REFINE_TRIES in order (cones re-balanced at the last solution or not,
        tighter or refined settings) and stops at the first solved plan within
        problem.STAGE2_ACCEPT of its bound; otherwise the best plan seen (within tolerance
        first, then the lowest true max eps) stands.
        """
        def rank(st: str, eps: float, t: float) -> tuple[bool, bool, float]:
            # a solved plan within tolerance of its bound beats any other, then the lower eps
            good = meets_bound(eps, t)
            return (not (good and st == OPTIMAL), not good, eps)

        best_x, best_status = x1, status
        best = rank(status, float(true_eps(x1)), float(z1[self.i_t]))
        iters = self.last_iterations
        z_last = z1
        self._answers = [z1]
        for which, (rebalance, _) in enumerate(REFINE_TRIES):
            solver = self._refine_solver(which)
            data = self.A_data
            if rebalance:
                data = self.A_data.copy()
                self.program.set_balance(data, self.program.balance_at(z_last))
            status_r, z = self._run(solver, data, self.b)
            iters += self.last_iterations
            if z is None:
                continue
            z_last = z
            self._answers.append(z)
            xr = z[: self.layout.n_vars].copy()
            r = rank(status_r, float(true_eps(xr)), float(z[self.i_t]))
            if r < best:
                best_x, best_status, best = xr, status_r, r
                info["t"] = float(z[self.i_t])
            if not best[0]:
                break
        info.update(refined=True, iterations=iters)
        return best_x, best_status

    def _restored(self, x: FloatArray, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None, bound: float,
                  true_eps: Any) -> FloatArray | None:
        """solvers.base.restore_bound's plan at a solved bound, when it meets it (else None)."""
        if Ts is not None:  # restore_bound knows no torque rows
            return None
        self._time_left()
        restored = restore_bound(x, Gs, w, self.layout, bound, deadline=self.deadline_at)
        if restored is None or not meets_bound(float(true_eps(restored)), bound):
            return None
        return restored

    def _active_set(self, x: FloatArray, bound: float, Gs: FloatArray, w: FloatArray, true_eps: Any,
                    Ts: FloatArray | None = None, torque_limits: FloatArray | None = None
                    ) -> tuple[FloatArray, float] | None:
        """solvers.base.certified_optimum from the chosen plan x, then from every other answer of this
        tick's solves, as the solver gave it and projected onto equilibrium: the plan ranked best
        (lowest true eps) is not always on the optimum's active set (seen at 1 - 1e-4 of capacity:
        the best plan's bound 8.5% below the optimum, the re-solves that found the optimum's bound
        leaving a beta = 0 contact 4e-8 N outside its cone; polished, they no longer converged).  With a
        hand (``Ts``, ``torque_limits``) its joint torques are rows of the set."""
        found = certified_optimum(x, bound, Gs, w, self.layout, true_eps, deadline=self.deadline_at, Ts=Ts,
                                  torque_limits=torque_limits)
        for z in self._answers if found is None else ():
            for project in (False, True):
                self._time_left()
                xz = z[: self.layout.n_vars].copy()
                if project:
                    project_equilibrium(xz, Gs, w)
                found = certified_optimum(xz, float(z[self.i_t]), Gs, w, self.layout, true_eps,
                                          deadline=self.deadline_at, Ts=Ts, torque_limits=torque_limits)
                if found is not None:
                    return found
        self._time_left()
        return found

    def _from_failed_iterate(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None, true_eps: Any
                             ) -> tuple[FloatArray, float] | None:
        """solvers.base.certified_optimum from the last iterate of this tick's failed solves (as Clarabel left
        it, then projected onto equilibrium), for a bare min-max tick; (x*, t*) or None.  Near the load limit
        Clarabel can fail outright ("NumericalError": seen at 1 - 1e-4 of capacity, two contacts and one
        internal force) where it stopped 2.5e-7 (relative) from the optimum's vertex; the certificate is the
        active set's KKT conditions, whatever the start."""
        z, self._failed_iterate = self._failed_iterate, None
        if z is None or self.objective != "minmax" or Ts is not None or true_eps is None:
            return None
        for project in (False, True):
            xz = z[: self.layout.n_vars].copy()
            if project:
                project_equilibrium(xz, Gs, w)
            found = certified_optimum(xz, float(z[self.i_t]), Gs, w, self.layout, true_eps)
            if found is not None:
                return found
        return None

    # -- solving -----------------------------------------------------------------------------
    def prepare_deadline(self, Gs: FloatArray, Ts: FloatArray | None = None,
                         torque_limits: FloatArray | None = None) -> None:
        """Every solver of the re-solve ladder (REFINE_TRIES) built now, not in the tick that first needs it
        (with the data the backend was built with: Clarabel equilibrates by it; built on first use, each
        takes that tick's), and the polish's compiled functions loaded (Backend.prepare_deadline)."""
        super().prepare_deadline(Gs, Ts, torque_limits)
        for which in range(len(REFINE_TRIES)):
            self._refine_solver(which)

    def _refine_solver(self, which: int) -> clarabel.DefaultSolver:
        """The solver of REFINE_TRIES[which] (built on first use)."""
        if which not in self._refined:
            self._refined[which] = clarabel.DefaultSolver(
                self.P, self.q, self._matrix(self.A_data), self.b, self.cones,
                clarabel_settings(REFINE_TRIES[which][1]),
            )
        return self._refined[which]

    def _limits(self, solver: clarabel.DefaultSolver) -> bool:
        """Write this tick's time left (``time_limit``) and iterations left (``max_iter``) into ``solver``'s
        settings; OutOfTime when none are left.  True when a limit was written."""
        limited = self.deadline_at is not None or self.iteration_budget is not None
        if not limited and id(solver) not in self._limited:
            return False
        settings = solver.get_settings()
        settings.time_limit, settings.max_iter = math.inf, DEFAULT_MAX_ITER  # (Clarabel's defaults)
        if self.deadline_at is not None:
            settings.time_limit = self.deadline_at - time.perf_counter()
            if not settings.time_limit > 0.0:
                raise OutOfTime
        if self.iteration_budget is not None:
            settings.max_iter = min(DEFAULT_MAX_ITER, self.iteration_budget - self._spent)
            if settings.max_iter < 1:
                raise OutOfTime
        solver.update(settings=settings)
        (self._limited.add if limited else self._limited.discard)(id(solver))
        return limited

    def _time_left(self) -> None:
        """OutOfTime when the deadline has passed (before a step that has no limit of its own)."""
        if self.deadline_at is not None and time.perf_counter() >= self.deadline_at:
            raise OutOfTime

    def _run(self, solver: clarabel.DefaultSolver, data: FloatArray, b: FloatArray
             ) -> tuple[str, FloatArray | None]:
        limited = self._limits(solver)
        try:
            if self.tie_break:
                solver.update(P=self.P.data, q=self.q, A=data[self._csc_order], b=b)
            else:
                solver.update(A=data[self._csc_order], b=b)
            sol = solver.solve()
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            return SOLVER_ERROR, None
        self.last_iterations = int(sol.iterations)
        self._spent += self.last_iterations
        if limited and str(sol.status) in ("MaxTime", "MaxIterations"):  # the tick's limits stopped it
            raise OutOfTime
        status = STATUS_MAP.get(str(sol.status), SOLVER_ERROR)
        if status == INFEASIBLE:  # Clarabel's certificate, checked by the caller (graspopt.certificate)
            self.last_farkas = np.asarray(sol.z, dtype=float)
        z = np.asarray(sol.x, dtype=float)
        if status not in ACCEPTED or z.shape != (self.n_z,) or not np.all(np.isfinite(z)):
            if z.shape == (self.n_z,) and np.all(np.isfinite(z)):
                self._failed_iterate = z  # where it stopped: a start for the active set (solve)
            return (status if status not in ACCEPTED else SOLVER_ERROR), None
        return status, z

    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:
        """One tick: Clarabel on the tick's numbers, the polish, and the re-solves of a plan whose true
        max eps misses the bound (:meth:`_refine`, the active set's Newton steps); never raises."""
        self._spent = 0
        try:
            return self._solve(Gs, w, Ts, torque_limits, true_eps)
        except OutOfTime:
            return BackendResult(None, DEADLINE, {
                "backend": self.name, "iterations": self._spent,
                "reason": "the deadline came before Clarabel could certify a plan"
                if self.deadline_at is not None and time.perf_counter() >= self.deadline_at else
                f"Clarabel's iteration budget ({self.iteration_budget}) ran out before it could certify a plan"})

    def _solve(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None, torque_limits: FloatArray | None,
               true_eps: Any) -> BackendResult:
        layout = self.layout
        n = layout.n_vars
        self.program.fill(self.A_data, self.b, Gs, w, Ts, torque_limits)
        self._failed_iterate = None
        iterations = 0
        if self.tie_break and not self.scale.calibrated:  # first tick: t* of the pure min-max problem
            self._set_weight(0.0)
            status, z = self._run(self.solver, self.A_data, self.b)
            iterations += self.last_iterations
            self.scale.calibrate(float(z[self.i_t]) if z is not None and status == OPTIMAL else None)
        if self.tie_break:
            self._set_weight(self.scale.weight)
        status, z = self._run(self.solver, self.A_data, self.b)
        info: dict[str, object] = {"backend": self.name, "iterations": iterations + self.last_iterations}
        if self.tie_break and z is not None and status == OPTIMAL and self.scale.rescale(float(z[self.i_t])):
            self._set_weight(self.scale.weight)
            status, z = self._run(self.solver, self.A_data, self.b)
            info.update(rescaled=True, iterations=int(info["iterations"]) + self.last_iterations)  # type: ignore[call-overload]
            if z is not None and status == OPTIMAL:
                self.scale.rescale(float(z[self.i_t]))
        unique = self.tie_break
        if z is None and self.tie_break and status not in (INFEASIBLE, UNBOUNDED):
            # the tie-break's problem failed (seen near the load limit, where its weight makes the thin level
            # set harder to reach): the pure min-max problem, with the checks below; the plan is not unique
            self._set_weight(0.0)
            status, z = self._run(self.solver, self.A_data, self.b)
            info.update(tie_break_failed=True, iterations=int(info["iterations"]) + self.last_iterations)  # type: ignore[call-overload]
            unique = False
        if z is None:
            found = self._from_failed_iterate(Gs, w, Ts, true_eps)
            if found is None:
                if status == INFEASIBLE and self.last_farkas is not None:
                    info["farkas_y"] = self.last_farkas
                return BackendResult(None, status, info)
            info.update(t=found[1], active_set=True, unique=False, clarabel_status=status)
            return BackendResult(found[0], OPTIMAL, info)
        x1 = z[:n].copy()
        polish(x1, Gs, w, layout, z[self.program.i_delta], Ts, torque_limits)
        if self.objective == "minmax":
            t_bound = float(z[self.i_t])
            info["t"] = t_bound
            if self.tie_break:
                info.update(unique=unique, tie_break_weight=self._weight)
            if true_eps is not None and (layout.active.any() or layout.with_u(self.objective).any()) and (
                    status != OPTIMAL or not meets_bound(true_eps(x1), t_bound)):
                x1, status = self._refine(x1, z, status, true_eps, info)
                polish(x1, Gs, w, layout, z[self.program.i_delta], Ts, torque_limits)
                eps, bound = float(true_eps(x1)), float(info["t"])  # type: ignore[arg-type]
                # the re-solves missed it (near the load limit): the active set's Newton steps at the bound
                restored = None if meets_bound(eps, bound) or status != OPTIMAL else \
                    self._restored(x1, Gs, w, Ts, bound, true_eps)
                if restored is not None:
                    x1, eps = restored, float(true_eps(restored))
                    info["restored"] = True
                found = None
                if not meets_bound(eps, bound) or status != OPTIMAL:
                    # Newton's method on the active set's optimality conditions, certified by them
                    found = self._active_set(x1, bound, Gs, w, true_eps, Ts, torque_limits)
                if found is not None:
                    x1, status = found[0], OPTIMAL
                    info.update(t=found[1], active_set=True, unique=False)
                elif not meets_bound(eps, bound):  # the best re-solve still misses: say so, with the gap
                    status = OPTIMAL_INACCURATE
                    info["bound_gap"] = eps / bound - 1.0 if bound > 0 else float("inf")
                elif unique and status == OPTIMAL:
                    self.scale.rescale(bound)  # the reference follows the optimum on this path too
        else:
            info["value"] = float(self.q @ z)
        return BackendResult(x1, status, info)
