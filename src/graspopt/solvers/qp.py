"""The QP counterpart of plan_forces' min-max SOCP: its formulation, shared by every QP backend.

:class:`QPBackend` builds the QP once for a contact layout and runs the checks
every tick's answer must pass; one adapter per solver supplies the solve
(``ForcePlanner(backend=...)`` picks it through :mod:`graspopt.solvers`):

* ``"qp"`` / ``"qp:osqp"``: :class:`graspopt.solvers.qp_osqp.OSQPBackend`, one persistent
  OSQP object, warm-started, loose first solve;
* ``"qp:daqp"``: :class:`graspopt.solvers.qp_daqp.DAQPBackend`, one persistent DAQP model
  (dual active set: the exact QP optimum, the fastest path);
* ``"qp:proxqp"``: :class:`graspopt.solvers.qp_proxqp.ProxQPBackend`, one persistent dense ProxQP;
* ``"qp:<name>"``, any other installed qpsolvers solver:
  :class:`graspopt.solvers.qp_qpsolvers.QpsolversBackend`, the QP handed to
  ``qpsolvers.solve_problem`` every tick (no persistent state).

Formulation (the same for every solver)
---------------------------------------
Variables z = [x (scaled local contact vector, c = scale * x), delta' (k; the slip
distance over a reference distance d_ref), s (soft contacts: s >= |m / K'|)].

* Rank: Gs Gs' is Cholesky-factorised every tick; a grip transform whose factor
  has a diagonal ratio below ``RANK_TOL`` (or no factor) is reported
  ``infeasible`` ("rank < 6") without calling a solver.
* Equilibrium: Gs x = -w as equality rows; after the solve x is projected
  onto Gs x = -w exactly (x -= Gs' (Gs Gs')^-1 (Gs x + w), a change of the
  order of the solver tolerance), so plans balance the wrench to machine
  precision whatever the solver's tolerance.
* Limit surface, polyhedral INNER approximation with a safety margin: the
  tangential disc ||f_t|| <= R (R = mu f_n - mu s - (N/K') delta soft, mu f_n -
  sqrt(mu^2+1) delta point) is replaced by its inscribed regular polygon with
  ``facets`` sides, a_j . f_t <= cos(pi/facets) R, and |m| <= s by two rows, so
  facets + 2 rows per soft contact, ``facets`` per point contact.  Every polygon
  point lies in the disc, so delta is a lower bound on the true distance from the
  conic limit surface of eq. 9 / eq. 7, and delta is kept at least
  ``QP_FLOOR_FACTOR`` times the layout's distance floor.  The solver's tolerance
  and the equilibrium projection can still move a plan across the true surface,
  so every plan is checked against the true limits (:meth:`QPBackend._accept`)
  and re-solved when it misses them; ForcePlanner checks it once more against
  the conic surface and flags it ``solver_error`` otherwise.
* Objective, the quadratic counterpart of eq. 3 (a sum of squares rather than
  the min-max, which first-order QP solvers do not converge on: docs/decisions.md,
  "QP backend: a sum of squares"): each active contact with beta > 0 is asked to
  keep its slip distance at the single-finger optimum of eq. 4 / eq. 12,
  delta* = mu * offset / c (:func:`graspopt.analytic.optimum_offset`; c = N/K' soft,
  sqrt(mu^2+1) point; the largest distance when alpha = 0), as a soft requirement,
  and never to drop below MIN_DISTANCE_FRACTION * delta* (a lower bound, relaxed
  to the floor and the QP re-solved only when it makes the problem infeasible:
  beta/delta explodes near the floor); the QP minimises

      sum_active alpha_i^2 (f_n,i - F_nom,i)^2 + SHORTFALL_WEIGHT sum_i (beta_i/delta*_i (1 - delta'_i))^2
      + regularization sum_j (w_j (x_j - nominal_j))^2

  (the last term is the second stage's distance from the nominal plan, w_j =
  1/F_crush; it makes the plan unique).  The first term is eq. 1 squared; the
  second is the first-order growth of beta/delta below delta*, squared.  The
  plan's reported objective is eq. 3 evaluated exactly (graspopt.analytic via
  ForcePlan); the benchmark and the tests measure the loss against the SOCP.
  With delta'_i = delta_i / delta*_i (contacts with beta > 0), delta' is only
  bounded from above, by the distance the polygon rows allow, so at the optimum
  delta' = min(1, distance / delta*) and the second term is SHORTFALL_WEIGHT
  (beta/delta* shortfall')^2 with shortfall' = max(0, 1 - distance / delta*).
  ``info["shortfall"]`` reports max(0, 1 - delta').  delta' and s also get a pull
  (``regularization``) so that the QP is strongly convex in every variable
  (ADMM converges faster, DAQP needs a positive definite Hessian).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import warnings
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs

from graspopt._validate import shown
from graspopt.analytic import optimum_offset
from graspopt.exceptions import SolverError
from graspopt.layout import Layout
from graspopt.solvers.base import Backend, BackendResult, slip_slack
from graspopt.status import INFEASIBLE, OPTIMAL, SOLVER_ERROR

__all__ = ["QPBackend", "QP_FLOOR_FACTOR", "DEFAULT_FACETS", "DEFAULT_REGULARIZATION", "SHORTFALL_WEIGHT"]

FloatArray = NDArray[np.float64]

#: The QP keeps delta >= this times the layout's distance floor (absorbs the QP solver's tolerance).
QP_FLOOR_FACTOR = 1e3
#: Each contact with beta > 0 first keeps at least this fraction of its single-finger optimum
#: distance (beta / delta would explode near the floor); the QP is re-solved without it if infeasible.
MIN_DISTANCE_FRACTION = 0.25
#: Weight of a contact's (relative) shortfall from its single-finger optimum distance.
SHORTFALL_WEIGHT = 10.0
#: Facets of the inscribed polygon (cos(pi/16) = 0.981 of the friction disc; docs/decisions.md,
#: "QP backend: 16 facets").
DEFAULT_FACETS = 16
#: Weight of the distance-from-nominal term (weights 1/F_crush) unless an adapter sets its own
#: (QPBackend.default_regularization; docs/decisions.md, "QP backend: regularization per solver").
DEFAULT_REGULARIZATION = 1e-4
#: Solvers that want scipy.sparse matrices (the qpsolvers path).
_SPARSE = ("osqp", "scs", "clarabel", "highs", "piqp", "qpalm", "mosek", "gurobi", "cvxopt", "ecos")
#: The QP's force bounds and torque limits are shrunk by this fraction (an inner approximation
#: again), so that a first-order solver's tolerance (~1e-7) cannot cross the true limits.
BOUND_MARGIN = 1e-6
#: Re-solves the same QP (through qpsolvers, an interior-point method) when the adapter's answers
#: do not meet the true limits (docs/decisions.md, "QP backend: an interior-point fallback").
FALLBACK_SOLVER = "clarabel"
#: Gs is taken as rank-deficient when the Cholesky factor of Gs Gs' has a diagonal ratio below this
#: (about cond(Gs) > 1e7; an exactly rank-deficient Gs gives ~1e-8 in floating point).
RANK_TOL = 1e-7


@contextlib.contextmanager
def c_stdout_silenced() -> Iterator[None]:
    """File descriptor 1 on the null device meanwhile: a C library's printf (OSQP prints its
    setup errors to stdout whatever ``verbose`` says) never reaches the console.  Process-wide
    while it lasts (the construction of a backend, never a tick); a no-op where it cannot be done."""
    try:
        libc = ctypes.CDLL(None)
        sys.stdout.flush()
        saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    except (OSError, AttributeError, ValueError):
        yield
        return
    try:
        os.dup2(null, 1)
        yield
    finally:
        libc.fflush(None)  # what the C library buffered goes to the null device too
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


class QPBackend(Backend):
    """Polygonal inner limit surface and a sum-of-squares counterpart of eq. 3 (see the module notes).

    The base of the QP adapters: it builds the QP (:meth:`_build`) and runs the ladder of
    a tick (solve, check against the true limits, the adapter's retry, the distance guard
    dropped, the FALLBACK_SOLVER); an adapter implements :meth:`_setup` and :meth:`_solve_qp`.
    """

    #: settings the adapter's solver gets unless ``solver_options`` overrides them
    default_options: ClassVar[dict[str, Any]] = {}
    #: weight of the distance-from-nominal term unless ``regularization`` is given
    default_regularization: ClassVar[float] = DEFAULT_REGULARIZATION

    def __init__(
        self, layout: Layout, objective: str, *, solver: str, n_torque: int = 0,
        facets: int = DEFAULT_FACETS, regularization: float | None = None,
        solver_options: dict[str, Any] | None = None, Gs: FloatArray | None = None,
    ) -> None:
        import qpsolvers

        if objective != "minmax":
            raise ValueError(f"objective={objective!r}: the QP backend supports 'minmax' only")
        if solver not in qpsolvers.available_solvers:
            raise ValueError(f"backend='qp:{solver}': not an installed qpsolvers solver "
                             f"(installed: {sorted(qpsolvers.available_solvers)})")
        if isinstance(facets, bool) or not isinstance(facets, int | np.integer) or facets < 3:
            raise ValueError(f"facets={shown(facets)}: must be an integer >= 3")
        if regularization is None:
            regularization = self.default_regularization
        if not np.isfinite(regularization) or regularization <= 0:
            raise ValueError(f"regularization={shown(regularization)}: must be > 0")
        super().__init__(layout, objective, n_torque=n_torque)
        self.solver = solver
        self.name = f"qp:{solver}"
        self.facets = int(facets)
        self.regularization = float(regularization)
        self.options = {**self.default_options, **(solver_options or {})}
        self._qpsolvers = qpsolvers
        self._has_fallback = solver != FALLBACK_SOLVER and FALLBACK_SOLVER in qpsolvers.available_solvers
        self._build()
        try:
            with c_stdout_silenced():  # a C solver's own error printout (OSQP's validate_data) stays off the console
                self._setup(np.zeros((6, layout.n_vars)) if Gs is None else np.asarray(Gs, dtype=float))
        except Exception as exc:  # noqa: BLE001 - no third-party exception escapes: graspopt's own
            raise SolverError(f"backend={self.name!r}: {self.solver} could not set up the QP "
                              f"({type(exc).__name__}: {exc})", status=SOLVER_ERROR) from exc

    # -- what an adapter implements ----------------------------------------------------------
    def _setup(self, Gs0: FloatArray) -> None:
        """Set up a persistent solver for the QP built by :meth:`_build` (``Gs0``: a first grip transform)."""

    def _solve_qp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        """The QP's z for this tick's numbers, or None.  ``first``: the tick's first solve (new
        numbers, distance guard on); False: the same numbers with the guard relaxed
        (self._l[guard_rows] already set to guard_relaxed)."""
        raise NotImplementedError  # pragma: no cover - interface

    def _retry(self, info: dict[str, object]) -> FloatArray | None:
        """A second z for the same numbers when the first misses the true limits (None: no retry)."""
        return None

    # -- the QP, built once ------------------------------------------------------------------
    def _build(self) -> None:
        layout = self.layout
        n, k = layout.n_vars, layout.k
        c_delta = layout.slack_over_distance()
        d_max = layout.mu * layout.f_crush / c_delta  # distance at F_crush with no load
        required = layout.active & (layout.beta > 0)
        # eq. 4 / eq. 12: the single-finger optimum's distance from the surface (inf where alpha = 0)
        offset = optimum_offset(layout.alpha, layout.beta, layout.mu, np.where(layout.soft, layout.torsion, np.inf))
        d_star = np.minimum(layout.mu * offset / c_delta, d_max)
        #: the QP variable delta' is delta / d_ref: 1 means "at the single-finger optimum distance"
        self.d_ref = np.where(required, d_star, d_max)
        i_delta = n + np.arange(k)
        i_s = -np.ones(k, dtype=np.int64)  # column of s per soft contact (-1: a point contact)
        i_s[layout.soft] = n + k + np.arange(int(layout.soft.sum()))
        n_z = n + k + int(layout.soft.sum())
        self.n_z, self.i_d = n_z, i_delta
        self._i_required = i_delta[required]
        rows: list[dict[int, float]] = []
        lo: list[float] = []
        hi: list[float] = []

        def row(entries: dict[int, float], lower: float, upper: float) -> int:
            rows.append(entries)
            lo.append(lower)
            hi.append(upper)
            return len(rows) - 1

        inf = np.inf
        for _ in range(6):
            row({}, 0.0, 0.0)  # equilibrium (values and bounds set per tick)
        theta = 2.0 * np.pi * np.arange(self.facets) / self.facets
        kappa = float(np.cos(np.pi / self.facets))
        fn = layout.fn_index
        guard_rows, guard_relaxed = [], []
        for i in range(k):
            j, mu = int(layout.offsets[i]), float(layout.mu[i])
            for th in theta:
                e = {j: float(np.cos(th)), j + 1: float(np.sin(th)), j + 2: -kappa * mu,
                     int(i_delta[i]): kappa * float(c_delta[i] * self.d_ref[i])}
                if layout.soft[i]:
                    e[int(i_s[i])] = kappa * mu
                row(e, -inf, 0.0)
            if layout.soft[i]:
                row({j + 3: 1.0, int(i_s[i]): -1.0}, -inf, 0.0)
                row({j + 3: -1.0, int(i_s[i]): -1.0}, -inf, 0.0)
            # f_min <= f_n <= F_crush, shrunk by BOUND_MARGIN so that the solver's tolerance stays inside
            # (by at most a quarter of the band: f_crush - f_min <= 2e-6 f_crush gave lower > upper)
            pad = min(BOUND_MARGIN * float(layout.f_crush[i]), 0.25 * float(layout.f_crush[i] - layout.f_min[i]))
            row({int(fn[i]): 1.0}, float(layout.f_min[i]) + pad, float(layout.f_crush[i]) - pad)
            floor = float(layout.floor[i]) * QP_FLOOR_FACTOR / float(self.d_ref[i])
            if required[i]:
                guard_rows.append(row({int(i_delta[i]): 1.0}, max(floor, MIN_DISTANCE_FRACTION), inf))
                guard_relaxed.append(floor)
            else:
                row({int(i_delta[i]): 1.0}, floor, inf)
        self.torque_rows = np.arange(len(rows), len(rows) + self.n_torque)
        for _ in range(self.n_torque):
            row({}, -inf, inf)  # |T x| <= limits (values and bounds set per tick)
        self.guard_rows = np.asarray(guard_rows, dtype=np.int64)
        self.guard_relaxed = np.asarray(guard_relaxed, dtype=float)
        self.m = len(rows)
        # dense templates (the pattern: constant entries plus the full Gs / Ts blocks)
        A = np.zeros((self.m, n_z))
        for r, e in enumerate(rows):
            for col, v in e.items():
                A[r, col] += v
        self.l0 = np.asarray(lo, dtype=float)
        self.u0 = np.asarray(hi, dtype=float)
        pattern = A != 0
        pattern[:6, :n] = True
        pattern[self.torque_rows, :n] = True
        self.pattern = pattern
        #: rows that are plain variable bounds (one entry, 1.0): f_n and delta' (DAQP takes them as bounds)
        self.bound_rows = np.array([r for r, e in enumerate(rows) if len(e) == 1 and list(e.values()) == [1.0]],
                                   dtype=np.int64)
        self.bound_var = np.array([next(iter(rows[r])) for r in self.bound_rows], dtype=np.int64)
        # objective 1/2 z'Pz + q'z: alpha^2 (f_n - F_nom)^2 on active contacts,
        # SHORTFALL_WEIGHT (beta/d* (1 - delta'))^2, regularization (w (x - nominal))^2 (all doubled)
        P = np.zeros(n_z)
        q = np.zeros(n_z)
        act = layout.active
        P[fn[act]] += 2.0 * layout.alpha[act] ** 2
        q[fn[act]] -= 2.0 * layout.alpha[act] ** 2 * layout.f_nom[act]
        P[:n] += 2.0 * self.regularization * layout.weight**2
        q[:n] -= 2.0 * self.regularization * layout.weight**2 * layout.nominal
        # delta' is only bounded above by the distance the polygon rows allow, so at the optimum
        # delta' = min(1, that distance / d*) and the term is SHORTFALL_WEIGHT (beta/d* shortfall')^2
        w_sh = 2.0 * SHORTFALL_WEIGHT * (layout.beta[required] / d_star[required]) ** 2
        P[i_delta[required]] += w_sh
        q[i_delta[required]] -= w_sh
        # s (>= |m/K'|, a force) like x; delta' towards 1: both otherwise free, a tiny pull
        # makes the QP strongly convex in every variable
        P[i_s[layout.soft]] += 2.0 * self.regularization * layout.weight[layout.offsets[layout.soft] + 3] ** 2
        P[i_delta] += 2.0 * self.regularization
        q[i_delta] -= 2.0 * self.regularization
        self.P_diag, self.q = P, q
        self._l, self._u = self.l0.copy(), self.u0.copy()
        self._A = A.copy()
        self._lim: FloatArray | None = None

    def _set_limits(self, Ts: FloatArray | None, limits: FloatArray | None) -> None:
        """The QP's torque bounds: the limits shrunk by BOUND_MARGIN (None without a hand)."""
        self._lim = None
        if self.n_torque and Ts is not None and limits is not None:
            self._lim = np.where(np.isfinite(limits), limits * (1.0 - BOUND_MARGIN), np.inf)

    def _fill(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> None:
        """Write the tick's numbers into the matrix form (A, l, u) that ProxQP and qpsolvers take."""
        n = self.layout.n_vars
        self._A[:6, :n] = Gs
        self._l[:6] = -w
        self._u[:6] = -w
        if self._lim is not None and Ts is not None:
            self._A[self.torque_rows, :n] = Ts
            self._l[self.torque_rows] = -self._lim
            self._u[self.torque_rows] = self._lim

    @staticmethod
    def _finite(v: FloatArray, big: float = 1e20) -> FloatArray:
        return np.clip(v, -big, big)

    def _solve_qpsolvers(self, solver: str) -> FloatArray | None:
        """The QP of the last :meth:`_fill` as matrices, solved through ``qpsolvers.solve_problem``."""
        A, lower, upper = self._A, self._l, self._u
        ineq = np.arange(6, self.m)
        up = ineq[np.isfinite(upper[ineq])]
        low = ineq[np.isfinite(lower[ineq])]
        G = np.vstack([A[up], -A[low]])
        h = np.concatenate([upper[up], -lower[low]])
        P = np.diag(self.P_diag)
        options = self.options if solver == self.solver else {}
        if solver in _SPARSE:
            P_, G_, A_ = sp.csc_matrix(P), sp.csc_matrix(G), sp.csc_matrix(A[:6])
        else:
            P_, G_, A_ = P, G, A[:6]
        problem = self._qpsolvers.Problem(P_, self.q, G_, h, A_, lower[:6])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = self._qpsolvers.solve_problem(problem, solver=solver, **options)
        if not sol.found or sol.x is None:
            return None
        return np.asarray(sol.x, dtype=float)

    def _run(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None,
             fallback: bool = False) -> FloatArray | None:
        if fallback:
            self._fill(Gs, w, Ts)
            z = self._solve_qpsolvers(FALLBACK_SOLVER)
        else:
            z = self._solve_qp(first, Gs, w, Ts)
        if z is None or z.shape != (self.n_z,) or not np.isfinite(z).all():
            return None
        return z

    # -- one tick ----------------------------------------------------------------------------
    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:
        info: dict[str, object] = {"backend": self.name}
        try:
            return self._solve(Gs, w, Ts, torque_limits, info)
        except Exception as exc:  # noqa: BLE001 - a solver failure is a status, never an exception
            info["error"] = f"{type(exc).__name__}: {exc}"
            return BackendResult(None, SOLVER_ERROR, info)

    def _accept(self, z: FloatArray, Gs: FloatArray, GG: FloatArray, w: FloatArray,
                Ts: FloatArray | None, limits: FloatArray | None) -> FloatArray | None:
        """Project x onto Gs x = -w exactly; None unless the plan then meets the TRUE limits.

        True limits: strictly inside the conic limit surface (eq. 9 / eq. 7) at every
        contact, f_min <= f_n <= F_crush and |T x| <= limits.  The polygon rows are not
        checked: they are an inner approximation, so a plan may cross one by the
        solver's tolerance and still be safe; what is returned is checked against the
        surfaces it must respect.  ``GG`` is the lower Cholesky factor of Gs Gs'.
        """
        layout = self.layout
        x = z[: layout.n_vars]
        y, _ = _potrs(GG, (Gs @ x + w)[:, None], lower=1)  # GG: Cholesky factor of Gs Gs'
        x = x - Gs.T @ y[:, 0]
        if not (slip_slack(layout, x) > 0.0).all():
            return None
        f_n = x[layout.fn_index]
        if not ((f_n >= layout.f_min) & (f_n <= layout.f_crush)).all():
            return None
        if Ts is not None and limits is not None and (np.abs(Ts @ x) > limits).any():
            return None
        return x

    def _solve(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None,
               limits: FloatArray | None, info: dict[str, object]) -> BackendResult:
        # rank check on the Cholesky factor of Gs Gs' (the projection in _accept reuses it);
        # LAPACK directly: numpy.linalg's wrappers cost ~15 us a call on a 6 x 6
        GG, fail = _potrf(Gs @ Gs.T, lower=1, clean=1)
        d = GG.diagonal().tolist() if fail == 0 else [0.0]
        if not min(d) > RANK_TOL * max(d):
            info["reason"] = "the grip transform has rank < 6"
            return BackendResult(None, INFEASIBLE, info)
        self._set_limits(Ts, limits)
        guarded = len(self.guard_rows) > 0
        z = x = None
        for fallback in ((False, True) if self._has_fallback else (False,)):
            if fallback:
                info["fallback_solver"] = FALLBACK_SOLVER
            if guarded:
                self._l[self.guard_rows] = self.l0[self.guard_rows]
            z = self._run(True, Gs, w, Ts, fallback)
            x = None if z is None else self._accept(z, Gs, GG, w, Ts, limits)
            if x is None and not fallback:
                retried = self._retry(info)
                if retried is not None:
                    z = retried
                    x = self._accept(z, Gs, GG, w, Ts, limits)
            if x is None and guarded:
                self._l[self.guard_rows] = self.guard_relaxed
                info["guard_dropped"] = True
                z = self._run(False, Gs, w, Ts, fallback)
                x = None if z is None else self._accept(z, Gs, GG, w, Ts, limits)
            if x is not None:
                break
        if x is None or z is None:
            return BackendResult(None, INFEASIBLE, info)
        info["shortfall"] = np.maximum(0.0, 1.0 - z[self._i_required])
        return BackendResult(x, OPTIMAL, info)
