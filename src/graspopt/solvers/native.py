"""graspopt's own solver: the cone program of :mod:`graspopt.problem`, solved by :mod:`graspopt.solvers.ipm`.

The backend keeps the program's arrays in the layout the compiled kernel wants
(columns grouped per contact, each block's unknowns in elimination order) and,
every tick, writes the grip transform (and torque map) into them, calls the
kernel once, maps the answer back and projects it onto equilibrium.

Tie-break (objective "minmax", on by default): the kernel minimises
t + w R(x), R the distance from the nominal plan (:func:`graspopt.problem.tie_break_terms`),
with w from :class:`graspopt.problem.TieBreakScale` (scaled by the optimum itself).

Warm start (on by default): after a tick whose kernel answer was certified, the next
tick's kernel starts from that answer, its s and z moved WARM_START_SHIFT into their
cones (:data:`graspopt.solvers.ipm.SETTINGS` "warm_start"); a warm solve that does not end
certified is solved again from the cold start before anything else is tried.  On a
control loop's slowly varying ticks it takes ~5 iterations instead of ~15; a tick that is a
new grasp (Gs or w moved by more than NEW_GRASP_CHANGE) is moved NEW_GRASP_SHIFT in: ~14
iterations against ~18 cold (docs/decisions.md, "Native solver: warm start from the last tick").

Deadline (:attr:`graspopt.solvers.base.Backend.deadline_at`, written by ForcePlanner every tick):
the compiled kernel cannot be interrupted and cannot read a clock, so each kernel run gets an
iteration limit, the time left divided by COST_MARGIN times the measured cost of an iteration
(:attr:`NativeBackend.iteration_time`: measured by :meth:`NativeBackend.prepare_deadline`, then a
running mean over the runs, RUN_WEIGHT, a run slowed by the machine counted at most OUTLIER times the
estimate: a budget is a count of the kernel's iterations, which the machine's pauses do not change);
a run that the limit stopped, or a step that finds no time left
(a second run, the active set's Newton steps, the Clarabel fallback with its own iteration budget
FALLBACK_ITERATIONS), ends the tick with :data:`graspopt.status.DEADLINE`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt import problem
from graspopt.kernels import force_limits_missed_compiled, moved_beyond
from graspopt.layout import LIMIT_TOL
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
from graspopt.solvers import ipm
from graspopt.solvers.base import (
    Backend,
    BackendResult,
    OutOfTime,
    certified_optimum,
    polish,
    restore_bound,
    torque_limits_missed,
)
from graspopt.status import (
    ACCEPTED,
    DEADLINE,
    INFEASIBLE,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    SOLVER_ERROR,
    UNBOUNDED,
    USER_LIMIT,
)

__all__ = ["CALIBRATION_TOL", "CERTIFY_DUAL", "CERTIFY_GAP", "COST_MARGIN", "FALLBACK_ITERATIONS", "NativeBackend",
           "KernelProblem", "OUTLIER", "RUN_WEIGHT", "STATUS_MAP", "calibration_vector", "dual_certified"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: how far a warm start moves the last answer's s and z into their cones (the program's units:
#: newtons, its columns being scaled to them); measured: 5 iterations instead of 15 on the
#: Salisbury hand's ticks, 5 instead of 12 with forces 100x smaller, 10 instead of 14 100x larger
WARM_START_SHIFT = 1e-2

#: a tick whose grip transform or wrench moved by more than NEW_GRASP_CHANGE (relative, max norm) since
#: the last certified answer is a new grasp: its warm start moves s and z NEW_GRASP_SHIFT in instead
#: (measured on the benchmark's unrelated grasps: 13.9 iterations against 16.0 with WARM_START_SHIFT and
#: 17.9 cold, 4 contacts; a control loop's ticks change by ~1e-2 and keep WARM_START_SHIFT)
NEW_GRASP_CHANGE = 0.1
NEW_GRASP_SHIFT = 0.1

#: kernel status -> the status string plan_forces (cvxpy) uses for it
STATUS_MAP: dict[str, str] = {
    "solved": OPTIMAL, "almost_solved": OPTIMAL_INACCURATE, "primal_infeasible": INFEASIBLE,
    "dual_infeasible": UNBOUNDED, "max_iterations": USER_LIMIT, "numerical_error": SOLVER_ERROR,
}

#: an "almost solved" answer counts when its duality gap (relative) and dual residual are below these
CERTIFY_GAP = 1e-7
CERTIFY_DUAL = 1e-8

#: under a deadline: the estimate of an iteration's cost follows each run's cost (its wall time over its
#: iterations + 1) with this weight (a running mean over ~10 runs); a run that the machine paused counts
#: as at most OUTLIER times the estimate (measured on the shared 2-core machine: a 4-contact iteration
#: 25-45 us, single runs up to 20x that)
RUN_WEIGHT = 0.1
OUTLIER = 4.0
#: under a deadline: a run gets the iterations that the time left pays for at COST_MARGIN times the
#: estimated cost (the iterations near the solution refine their solves: up to ~2x the first ones)
COST_MARGIN = 1.5
#: under a deadline: the Clarabel fallback's iterations in one tick, all its solves together (its own
#: budget, besides the time left; ClarabelBackend's ``iteration_budget``)
FALLBACK_ITERATIONS = 100



def dual_certified(info: FloatArray) -> NDArray[np.bool_]:
    """Kernel infos (N_INFO,) or (B, N_INFO) whose gap (relative) and dual residual are within
    CERTIFY_GAP and CERTIFY_DUAL: "almost solved" answers that can be checked like solved ones.

    Near the solution the Newton systems lose digits and the kernel can stall with the primal
    residual a little above its tolerance while the gap and the dual residual are tiny.  The
    plan is then checked like a solved one (polished onto equilibrium, every limit, its true
    max eps against t), and t is within the gap of the dual objective, a lower bound on the
    optimum.
    """
    pobj, gap, res_d = info[..., 2], info[..., 4], info[..., 6]
    return np.asarray((gap <= CERTIFY_GAP * np.maximum(1.0, np.abs(pobj))) & (res_d <= CERTIFY_DUAL))


_CONE_CODE = {ZERO_CONE: ipm.ZERO, NONNEG_CONE: ipm.NONNEG, SOC_CONE: ipm.SOC}

#: The first tick's tie-break weight is set inside its solve once the residuals and the relative
#: gap of the pure min-max problem are below this (docs/decisions.md, "Native solver: the
#: tie-break calibrated inside the solve").
CALIBRATION_TOL = 3e-2


def calibration_vector(scale: TieBreakScale) -> FloatArray:
    """The kernel's in-solve calibration: (tolerance, weight per unit t, reference where t <= 0)."""
    return np.array([CALIBRATION_TOL, problem.TIE_BREAK_WEIGHT, scale.fallback])  # (read at call time)


@dataclass
class KernelProblem:
    """A ConicProgram's arrays in the kernel's layout (see :func:`graspopt.solvers.ipm.conic_solve`)."""

    program: ConicProgram
    cols: IntArray  # kernel column -> program column
    new_of: IntArray  # program column -> kernel column
    indices: IntArray  # CSR column indices, kernel numbering
    cone_type: IntArray
    cone_start: IntArray
    cone_dim: IntArray
    blk_start: IntArray
    row_kind: IntArray
    twin: IntArray  # twin[r]: the -a'z <= b row beside coupling row r (a joint's other torque limit), else -1
    upos: IntArray
    q: FloatArray  # kernel order
    p_diag: FloatArray  # kernel order
    x_new: IntArray  # kernel columns of x (the scaled contact vector)

    @classmethod
    def from_program(cls, program: ConicProgram) -> KernelProblem:
        n, m, k = program.n, program.m, program.layout.k
        block = program.column_block
        order = np.lexsort((np.arange(n), np.where(block < 0, k, block)))  # by block, then column
        cols = order.astype(np.int64)
        new_of = np.empty(n, dtype=np.int64)
        new_of[cols] = np.arange(n)
        counts = np.bincount(block[block >= 0], minlength=k)
        blk_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        cone_of = program.cone_of_rows()
        kinds = [c for c, _ in program.cones]
        row_kind = np.full(m, -1, dtype=np.int64)
        for r in range(m):
            blocks = set(block[program.indices[program.indptr[r]:program.indptr[r + 1]]].tolist()) - {-1}
            if kinds[cone_of[r]] == ZERO_CONE or len(blocks) > 1:
                row_kind[r] = -2
            elif len(blocks) == 1:
                row_kind[r] = blocks.pop()
        dims = np.array([d for _, d in program.cones], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(np.int64)
        for (kind, d), o in zip(program.cones, starts, strict=True):
            if kind == SOC_CONE:  # a cone's rows (its constant row too) belong to its contact
                owners = set(row_kind[o:o + d].tolist()) - {-1}
                if len(owners) != 1:  # pragma: no cover - a formulation error
                    raise RuntimeError("a second-order cone spans several contacts")
                row_kind[o:o + d] = owners.pop()
        # a joint's two torque-limit rows (+T then -T, problem.build_program) enter the kernel's
        # Schur complement as one unknown (kkt.factor_kkt): the second is the first's twin
        twin = -np.ones(m, dtype=np.int64)
        nv = program.n_torque
        for j in range(nv):
            plus, minus = int(program.t_rows[j]), int(program.t_rows[nv + j])
            # (rows that touch one contact only are local: eliminated in their block, no twin needed)
            if row_kind[plus] == -2 and row_kind[minus] == -2:
                twin[plus] = minus
                row_kind[minus] = -3
        upos = _elimination_order(program, cols, blk_start, row_kind, cone_of)
        x_new = new_of[: program.layout.n_vars]
        return cls(
            program=program, cols=cols, new_of=new_of, indices=new_of[program.indices], cone_type=np.array(
                [_CONE_CODE[c] for c, _ in program.cones], dtype=np.int64), cone_start=starts, cone_dim=dims,
            blk_start=blk_start, row_kind=row_kind, twin=twin, upos=upos, q=program.q[cols].copy(),
            p_diag=program.p_diag[cols].copy(), x_new=x_new,
        )


def _elimination_order(program: ConicProgram, cols: IntArray, blk_start: IntArray, row_kind: IntArray,
                       cone_of: IntArray) -> IntArray:
    """Each block's unknowns in elimination order: its auxiliary columns (delta, s, u, e), its
    cone rows, then its force columns (f_t, f_n, m), which are all the coupling rows touch.

    The block's non-negative rows are eliminated before the factorisation (a_r a_r' / W_r^2
    added to the columns' block); eliminating a cone's rows that way loses the accuracy
    near the solution (docs/decisions.md, "Native solver: what the blocks keep").
    """
    n, m = program.n, program.m
    upos = -np.ones(n + m, dtype=np.int64)
    is_force = cols < program.layout.n_vars
    kinds = [c for c, _ in program.cones]
    for bk in range(len(blk_start) - 1):
        own = np.arange(blk_start[bk], blk_start[bk + 1])
        rows = [int(r) for r in np.flatnonzero(row_kind == bk) if kinds[cone_of[r]] == SOC_CONE]
        sequence = [int(j) for j in own if not is_force[j]] + [n + r for r in rows] + \
                   [int(j) for j in own if is_force[j]]
        upos[sequence] = np.arange(len(sequence))
    return upos


class NativeBackend(Backend):
    """graspopt's compiled interior-point solver for every objective (``backend="native"``)."""

    name = "native"
    keeps_deadline = True

    def __init__(
        self, layout: Layout, objective: str, *, n_torque: int = 0, tie_break: bool = True,
        Gs: FloatArray | None = None, settings: dict[str, float] | None = None, warm_start: bool = True,
    ) -> None:
        super().__init__(layout, objective, n_torque=n_torque)
        self.tie_break = bool(tie_break) and objective == "minmax"
        #: start each tick's kernel from the last certified answer (see the module notes)
        self.warm_start = bool(warm_start)
        self._warm_ready = False
        self._warm_data: tuple[FloatArray, FloatArray] | None = None  # the certified answer's Gs and w
        self.program = build_program(layout, objective, n_torque=n_torque)
        self.kp = KernelProblem.from_program(self.program)
        self.settings = ipm.default_settings()
        for key, value in (settings or {}).items():
            if key == "warm_start":
                raise ValueError("settings['warm_start']: written by the backend every tick; "
                                 "pass warm_start=True or False instead")
            if key not in ipm.SETTINGS:
                raise ValueError(f"settings[{key!r}]: unknown; known: {sorted(ipm.SETTINGS)}")
            self.settings[ipm.SETTINGS[key][0]] = float(value)
        self._data = self.program.data.copy()
        self._b = self.program.b.copy()
        self._q = self.kp.q.copy()
        self._p = self.kp.p_diag.copy()
        self._x = np.zeros(self.program.n)
        self._s = np.zeros(self.program.m)
        self._z = np.zeros(self.program.m)
        self._info = np.zeros(ipm.N_INFO)
        self._tb_q, self._tb_p = tie_break_terms(layout, 1.0)  # the tie-break per unit weight
        # whether max eps counts any contact (else there is no bound to check)
        self._counted = bool(layout.active.any() or layout.with_u(objective).any())
        self._no_calibration = np.zeros(3)
        self.scale = TieBreakScale(layout)
        self._weight = 0.0
        self._clarabel: Any = None
        #: ticks handed to Clarabel because the kernel could not certify its answer
        self.fallbacks = 0
        self.last_iterations = 0
        #: under a deadline: the estimated wall time of one kernel iteration, s (its run's fixed cost
        #: counted as one more iteration); measured by prepare_deadline and after every run
        self.iteration_time = 0.0
        self._max_iter = float(self.settings[ipm.SETTINGS["max_iter"][0]])  # the limit without a deadline
        self._Gs0 = np.zeros((6, layout.n_vars)) if Gs is None else np.array(Gs, dtype=float)
        # the warm start's test, for both of its argument types, loaded from numba's cache now rather
        # than inside a control loop's second tick (~5 ms each, once a process)
        for shape in ((6, layout.n_vars), (6,)):
            moved_beyond(np.zeros(shape), np.zeros(shape), NEW_GRASP_CHANGE)

    def _set_weight(self, weight: float) -> None:
        # weight times the unit terms: problem.tie_break_terms' arithmetic, without rebuilding them every tick
        self._weight = weight
        self._q[self.kp.x_new] = weight * self._tb_q
        self._p[self.kp.x_new] = weight * self._tb_p

    def run(self, calibration: FloatArray | None = None) -> tuple[str, FloatArray]:
        """One kernel call on the current data; (status, z in program order).

        ``calibration``: the kernel's in-solve tie-break calibration
        (:func:`calibration_vector`; None: the weight already written).
        """
        kp = self.kp
        capped = False
        if self.deadline_at is not None:
            # the iterations the time left pays for (the run's fixed cost: one more); none: the tick is over
            budget = math.floor((self.deadline_at - time.perf_counter()) / (COST_MARGIN * self.iteration_time)) - 1
            if not budget >= 1:
                raise OutOfTime
            capped = budget < self._max_iter
            self.settings[ipm.SETTINGS["max_iter"][0]] = min(float(budget), self._max_iter)
            begin = time.perf_counter()
        ipm.conic_solve(self.program.indptr, kp.indices, self._data, self._b, self._q, self._p, kp.x_new,
                        self._tb_q, self._tb_p, self._no_calibration if calibration is None else calibration,
                        kp.cone_type, kp.cone_start, kp.cone_dim, kp.blk_start, kp.row_kind, kp.twin, kp.upos,
                        self.settings, self._x, self._s, self._z, self._info)
        self.last_iterations = int(self._info[1])
        status = STATUS_MAP[ipm.STATUS[int(self._info[0])]]
        if self.deadline_at is not None:
            self.settings[ipm.SETTINGS["max_iter"][0]] = self._max_iter
            cost = (time.perf_counter() - begin) / (self.last_iterations + 1)
            cost = min(cost, OUTLIER * self.iteration_time)
            self.iteration_time += RUN_WEIGHT * (cost - self.iteration_time)
            if capped and status == USER_LIMIT:  # the deadline's budget stopped it
                raise OutOfTime
        return status, self._x[kp.new_of]

    def prepare_deadline(self, Gs: FloatArray, Ts: FloatArray | None = None,
                         torque_limits: FloatArray | None = None) -> None:
        """The Clarabel fallback built now, with the grip transform the backend was built with (under a
        deadline it gets FALLBACK_ITERATIONS a tick), and
        :attr:`iteration_time` measured: cold kernel runs on the layout's program with the grip
        transform the backend was built with and no wrench (the first loads the kernel from numba's
        cache), the median of three more; the polish's compiled functions loaded (Backend.prepare_deadline)."""
        super().prepare_deadline(Gs, Ts, torque_limits)
        self._limits_missed(np.ones(self.layout.n_vars), Ts, torque_limits)  # (its compiled check)
        fallback = self.fallback_backend(self._Gs0)
        fallback.iteration_budget = FALLBACK_ITERATIONS
        fallback.prepare_deadline(Gs, Ts, torque_limits)
        data, b = self.program.data.copy(), self.program.b.copy()
        self.program.fill(data, b, self._Gs0, np.zeros(6))
        settings = self.settings.copy()
        settings[ipm.SETTINGS["warm_start"][0]] = 0.0
        settings[ipm.SETTINGS["max_iter"][0]] = self._max_iter
        kp = self.kp
        n, m = self.program.n, self.program.m
        x, s, z, info = np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(ipm.N_INFO)
        costs = []
        for _ in range(4):
            begin = time.perf_counter()
            ipm.conic_solve(self.program.indptr, kp.indices, data, b, self.kp.q.copy(), self.kp.p_diag.copy(),
                            kp.x_new, self._tb_q, self._tb_p, self._no_calibration, kp.cone_type, kp.cone_start,
                            kp.cone_dim, kp.blk_start, kp.row_kind, kp.twin, kp.upos, settings, x, s, z, info)
            costs.append((time.perf_counter() - begin) / (int(info[1]) + 1))
        self.iteration_time = float(np.median(costs[1:]))

    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:
        """One tick: the kernel, then the certificate; Clarabel when the kernel cannot certify its answer.

        Certified: the kernel reports "solved", the plan (projected onto equilibrium)
        has a true max eps (``true_eps``) within problem.STAGE2_ACCEPT of the bound t.
        Otherwise the same problem goes to :class:`ClarabelBackend` (with its own
        checks and re-solves) and ``info["fallback_solver"]`` says so.  Under a deadline (the module
        notes) a tick that runs out of time is :data:`graspopt.status.DEADLINE`, ``info["reason"]``
        saying where.
        """
        info: dict[str, object] = {"backend": self.name}
        try:
            return self._solve(Gs, w, Ts, torque_limits, true_eps, info)
        except OutOfTime:
            self._warm_ready = False  # (a tick the deadline ended leaves no answer to start from)
            info["reason"] = "the deadline came before the native solver could certify a plan"
            return BackendResult(None, DEADLINE, info)

    def _solve(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None, torque_limits: FloatArray | None,
               true_eps: Any, info: dict[str, object]) -> BackendResult:
        self.program.fill(self._data, self._b, Gs, w, Ts, torque_limits)
        shift = self._warm_shift(Gs, w) if self.warm_start and self._warm_ready else 0.0
        warm = shift > 0.0
        self._warm_ready = False
        status, x, z, accepted, missed = self._checked_kernel(Gs, w, info, shift, Ts, torque_limits, true_eps)
        if warm and missed is not None and status not in (INFEASIBLE, UNBOUNDED) and "warm_start_failed" not in info:
            # the warm start ended accepted but not certified: this tick from the cold start, as without it
            # (a warm run that failed outright was already solved again cold, in _solve_kernel)
            info["warm_start_failed"] = True
            status, x, z, accepted, missed = self._checked_kernel(Gs, w, info, 0.0, Ts, torque_limits, true_eps)
        if accepted and x is not None:
            if missed is not None and self.objective == "minmax" and Ts is None:
                # near the load limit: the active set's Newton steps (solvers.base.restore_bound,
                # which knows no torque rows)
                self._time_left()
                restored = restore_bound(x, Gs, w, self.layout, float(z[self.program.i_t]),
                                         deadline=self.deadline_at)
                if restored is not None and self._missed(restored, z, Ts, torque_limits, true_eps) is None:
                    x, missed = restored, None
                    info["restored"] = True
            if missed is None:
                if status != OPTIMAL:
                    info["kernel_status"] = status
                self._warm_ready = status == OPTIMAL  # the kernel's own answer: the next tick may start there
                if self._warm_ready:
                    self._warm_data = (Gs.copy(), np.array(w, dtype=float))
                return BackendResult(x, OPTIMAL, info)
            info["native_status"] = missed
        elif status in (INFEASIBLE, UNBOUNDED):
            if status == INFEASIBLE:  # the kernel's certificate (A'z = 0, b'z = -1, z in K*), checked by the caller
                info["farkas_y"] = self._z.copy()
            return BackendResult(None, status, info)  # a certificate: no fallback needed
        else:
            info["native_status"] = status
        if x is not None and self.objective == "minmax" and Ts is None and true_eps is not None:
            # the kernel stalled (near the load limit): Newton's method on the optimality conditions
            # of the active set at its answer, certified by them (solvers.base.active_set_optimum)
            found = certified_optimum(x, float(z[self.program.i_t]), Gs, w, self.layout, true_eps,
                                      deadline=self.deadline_at)
            if found is not None:
                info.update(t=found[1], active_set=True, unique=False, kernel_status=status)
                return BackendResult(found[0], OPTIMAL, info)
        self._time_left()
        return self._fallback(Gs, w, Ts, torque_limits, true_eps, info)

    def _time_left(self) -> None:
        """OutOfTime when the deadline has passed (before a step that has no iteration budget of its own)."""
        if self.deadline_at is not None and time.perf_counter() >= self.deadline_at:
            raise OutOfTime

    def _warm_shift(self, Gs: FloatArray, w: FloatArray) -> float:
        """How far this tick's warm start moves s and z into their cones: WARM_START_SHIFT after a
        nearby tick, NEW_GRASP_SHIFT when Gs or w moved by more than NEW_GRASP_CHANGE (relative)."""
        last_G, last_w = self._warm_data  # type: ignore[misc]
        if Gs.shape != last_G.shape or np.shape(w) != last_w.shape:  # (moved_beyond reads both by one shape)
            return NEW_GRASP_SHIFT
        moved = moved_beyond(Gs, last_G, NEW_GRASP_CHANGE) or moved_beyond(w, last_w, NEW_GRASP_CHANGE)
        return NEW_GRASP_SHIFT if moved else WARM_START_SHIFT

    def _checked_kernel(self, Gs: FloatArray, w: FloatArray, info: dict[str, object], shift: float,
                        Ts: FloatArray | None, torque_limits: FloatArray | None, true_eps: Any
                        ) -> tuple[str, FloatArray | None, FloatArray, bool, str | None]:
        """The kernel's (status, polished x, z), whether it accepted that answer (solved, or almost solved
        with a certified dual: :func:`dual_certified`) and why the answer is not certified (None when it
        is; the status when not accepted; else :meth:`_missed`'s reason)."""
        status, x, z = self._solve_kernel(Gs, w, info, shift, Ts, torque_limits)
        if x is None or not (status == OPTIMAL or bool(dual_certified(self._info))):
            return status, x, z, False, status
        return status, x, z, True, self._missed(x, z, Ts, torque_limits, true_eps)

    def _missed(self, x: FloatArray, z: FloatArray, Ts: FloatArray | None, limits: FloatArray | None,
                true_eps: Any) -> str | None:
        """Why the (projected) plan x is not certified: a limit missed, "bound_missed"; None when it is."""
        missed = self._limits_missed(x, Ts, limits)
        if missed is None and self.objective == "minmax" and true_eps is not None and self._counted \
                and not meets_bound(float(true_eps(x)), float(z[self.program.i_t])):
            return "bound_missed"
        return missed

    def _limits_missed(self, x: FloatArray, Ts: FloatArray | None, limits: FloatArray | None) -> str | None:
        """Which limit the (projected) plan misses by more than layout.LIMIT_TOL (the verdict's rules), or None."""
        lay = self.layout
        if force_limits_missed_compiled(x, lay.fn_index, lay.f_min, lay.f_crush, LIMIT_TOL):  # the verdict's rule
            return "force_limits_missed"
        if Ts is not None and limits is not None and torque_limits_missed(Ts, x, limits)[0] > 0:  # the verdict's rule
            return "torque_limits_missed"
        return None

    def _solve_kernel(self, Gs: FloatArray, w: FloatArray, info: dict[str, object], shift: float = 0.0,
                      Ts: FloatArray | None = None, torque_limits: FloatArray | None = None,
                      ) -> tuple[str, FloatArray | None, FloatArray]:
        iterations = int(info.get("iterations", 0))  # type: ignore[call-overload]
        if self.tie_break and not self.scale.calibrated:
            # first tick: the kernel solves the pure min-max problem until its residuals and gap are
            # below CALIBRATION_TOL, then goes on with the tie-break at w(t) of its t there (~t*)
            self.settings[ipm.SETTINGS["warm_start"][0]] = shift
            self._set_weight(0.0)
            status, z = self.run(calibration_vector(self.scale))
            iterations += self.last_iterations
            weight = float(self._info[11])
            self.scale.calibrate(weight / problem.TIE_BREAK_WEIGHT if weight > 0.0 else None)
            self._weight = weight
        else:
            if self.tie_break:
                self._set_weight(self.scale.weight)
            status, z, its, failed = self._run_warm_or_cold(shift)
            iterations += its
            if failed:
                info["warm_start_failed"] = True
        if self.tie_break:
            if status == OPTIMAL and self.scale.rescale(float(z[self.program.i_t])):
                # the weight was off: the same tick again at w(t), from its own answer (a nearby
                # problem: WARM_START_SHIFT, 4.4 iterations against 6.1 from NEW_GRASP_SHIFT)
                self._set_weight(self.scale.weight)
                status, z, its, _failed = self._run_warm_or_cold(WARM_START_SHIFT)
                iterations += its
                info["rescaled"] = True
                if status == OPTIMAL:
                    self.scale.rescale(float(z[self.program.i_t]))
            info.update(unique=True, tie_break_weight=self._weight)
            if status not in ACCEPTED and status not in (INFEASIBLE, UNBOUNDED):
                # the tie-break's problem failed (seen near the load limit, where its weight makes the thin
                # level set harder to reach): the pure min-max problem, certified as usual; not unique
                self._set_weight(0.0)
                status, z, its, _failed = self._run_warm_or_cold(0.0)  # not from the failed iterate
                iterations += its
                info.update(unique=False, tie_break_failed=True)
        info["iterations"] = iterations
        info["gap"] = float(self._info[4])
        if status not in ACCEPTED:
            return status, None, z
        x = z[: self.layout.n_vars].copy()
        if self.objective == "minmax":
            info["t"] = float(z[self.program.i_t])
        else:
            info["value"] = float(self.program.q @ z)
        polish(x, Gs, w, self.layout, z[self.program.i_delta], Ts, torque_limits)
        return status, x, z

    def _run_warm_or_cold(self, shift: float) -> tuple[str, FloatArray, int, bool]:
        """One kernel run from the last answer moved ``shift`` in (0: the cold start); a warm run that
        fails (neither accepted nor a certificate) runs again from the cold start.
        (status, z, the iterations of both runs, whether the warm run failed)."""
        self.settings[ipm.SETTINGS["warm_start"][0]] = shift
        status, z = self.run()
        iterations = self.last_iterations
        if shift > 0.0 and status not in ACCEPTED and status not in (INFEASIBLE, UNBOUNDED):
            self.settings[ipm.SETTINGS["warm_start"][0]] = 0.0
            status, z = self.run()
            return status, z, iterations + self.last_iterations, True
        return status, z, iterations, False

    def fallback_backend(self, Gs: FloatArray) -> Any:
        """The Clarabel backend the kernel's uncertified answers go to, built on first use with ``Gs`` (Clarabel
        equilibrates its problem by the data it is built with)."""
        if self._clarabel is None:
            from graspopt.solvers.clarabel_conic import ClarabelBackend

            self._clarabel = ClarabelBackend(self.layout, self.objective, n_torque=self.n_torque,
                                             tie_break=self.tie_break, Gs=Gs)
        return self._clarabel

    def second_opinions(self, info: dict[str, object]) -> list[Backend]:
        """The Clarabel fallback (unless it gave this answer), then its own second opinions: the kernel's bound t
        can sit above the optimum (near the load limit, where a plan that meets it is then not optimal)."""
        clarabel = self.fallback_backend(self._Gs0)
        return ([] if info.get("fallback_solver") == "clarabel" else [clarabel]) + clarabel.second_opinions({})

    def _fallback(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None, torque_limits: FloatArray | None,
                  true_eps: Any, info: dict[str, object]) -> BackendResult:
        clarabel = self.fallback_backend(Gs)
        clarabel.deadline_at = self.deadline_at
        result = clarabel.solve(Gs, w, Ts, torque_limits, true_eps=true_eps)
        self.fallbacks += 1
        result.info.update({key: v for key, v in info.items() if key not in result.info}, backend=self.name,
                           fallback_solver="clarabel")
        return result
