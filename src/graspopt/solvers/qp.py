"""A QP counterpart of plan_forces' min-max SOCP: persistent OSQP / DAQP / ProxQP, or any qpsolvers solver.

Backend strings (ForcePlanner(backend=...)) and the path each takes
-------------------------------------------------------------------
* ``"qp"`` or ``"qp:osqp"``: one ``osqp.OSQP`` object, set up once with the
  fixed sparsity pattern below; every tick writes Gs (and Ts) straight into
  their pre-computed positions of A's CSC data and overwrites the wrench (and
  torque-limit) entries of l, u and updates them on OSQP's extension object
  (OSQP re-factorises its KKT matrix, ~20 us), and OSQP starts from the previous
  tick's primal and dual solution (warm start, on by default in OSQP).  The
  first solve is loose (DEFAULT_QP_OPTIONS: ~30 ADMM iterations on the
  benchmark's ticks, no polishing); an iterate that misses the true limits is
  re-solved warm at OSQP_RETRY, then the guard is dropped, then the Clarabel
  fallback.  Per-call qpsolvers setup (matrix conversion, KKT setup and
  factorisation, settings parsing) was ~10x the cost of the solve itself, hence
  this path.  OSQP's C-level printing is off (``verbose=False``).
* ``"qp:daqp"``: one ``daqp.Model`` (DAQP, a dual active-set solver for small
  dense QPs), set up once; the rows that bound a single variable (f_n, delta')
  are given to it as simple bounds, every other row as a general constraint,
  the 6 equilibrium rows as equalities.  Every tick writes Gs (and Ts) into the
  dense constraint matrix and the wrench into the bounds and calls
  ``update(A=..., bupper=..., blower=..., sense=...)`` and ``solve()``; passing
  ``sense`` every tick starts each solve from the empty active set (a cold
  start: plans do not depend on the previous tick).  The answer is the exact
  QP optimum (no polishing or tolerance involved): on the benchmark's 4-soft-
  contact ticks ~35 active-set iterations, ~40 us in C, the fastest path.
* ``"qp:proxqp"``: one ``proxsuite.proxqp.dense.QP`` (dense: the problem has
  a few dozen variables), ``init`` once, then ``update(A=..., b=..., l=..., u=...)``
  and a warm start from the previous result every tick; same reason.
* ``"qp:<name>"`` for any other installed qpsolvers solver: the same QP built
  as matrices and solved through ``qpsolvers.solve_problem`` every tick (no
  persistent state: qpsolvers has no update interface).

Formulation (the same for every path)
-------------------------------------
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
  facets + 2 rows per soft contact (2 * facets without s), ``facets`` per point
  contact.  Every polygon point lies in the disc, so delta is a lower bound on
  the true distance from the conic limit surface of eq. 9 / eq. 7, and delta is
  kept at least ``QP_FLOOR_FACTOR`` times planner.distance_floor.  The solver's
  tolerance and the equilibrium projection can still move a plan across the
  true surface (OSQP's loose first solve does, on ~30% of random mixed grasps
  solved cold), so every plan is checked against the true limits
  (:meth:`QPBackend._accept`) and re-solved when it misses them; ForcePlanner
  checks it once more against the conic surface and flags it ``solver_error``
  otherwise (not seen on the random grasps of the tests).
* Objective, the quadratic counterpart of eq. 3 (a sum of squares rather than
  the min-max): each active contact with beta > 0 is asked to keep its slip
  distance at the single-finger optimum of eq. 4 / eq. 12, delta* =
  sqrt(beta/alpha) sqrt(mu / c) (c = N/K' soft, sqrt(mu^2+1) point; the largest
  distance when alpha = 0), as a soft requirement, and never to drop below
  MIN_DISTANCE_FRACTION * delta* (a lower bound, relaxed to the floor and the
  QP re-solved only when it makes the problem infeasible: beta/delta explodes
  near the floor); the QP minimises

      sum_active alpha_i^2 (f_n,i - F_nom,i)^2 + SHORTFALL_WEIGHT sum_i (beta_i/delta*_i (1 - delta'_i))^2
      + regularization sum_j (w_j (x_j - nominal_j))^2

  (the last term is the second stage's distance from the nominal plan, w_j =
  1/F_crush; it makes the plan unique).  The first term is eq. 1 squared; the
  second is the first-order growth of beta/delta below delta*, squared.  Min-max
  written with t linear and tangent cuts of
  beta/delta was tried: OSQP and ProxQP do not converge on that nearly-LP (they
  hit the iteration limit or report it infeasible), so this backend gives up
  exact min-max for a well-conditioned QP.  The plan's reported objective is
  eq. 3 evaluated exactly (graspopt.analytic via ForcePlan); the benchmark and
  the tests measure the loss against the SOCP.
  With delta'_i = delta_i / delta*_i (contacts with beta > 0), delta' is only
  bounded from above, by the distance the polygon rows allow, so at the optimum
  delta' = min(1, distance / delta*) and the second term is SHORTFALL_WEIGHT
  (beta/delta* shortfall')^2 with shortfall' = max(0, 1 - distance / delta*):
  the same optimum as an explicit shortfall' variable with delta' + shortfall'
  >= 1, shortfall' >= 0 (the earlier formulation, whose 2 rows and 1 variable per
  contact cost OSQP ~40% more iterations).  ``info["shortfall"]`` reports
  max(0, 1 - delta').  delta' and s also get a pull (``regularization``, tiny
  except with OSQP: SOLVER_REGULARIZATION) so that the QP is strongly convex in
  every variable (ADMM converges faster, DAQP needs a positive definite Hessian).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs

from graspopt.problem import Layout
from graspopt.solvers.base import Backend, BackendResult

__all__ = ["QPBackend", "QP_FLOOR_FACTOR", "DEFAULT_QP_OPTIONS", "DEFAULT_FACETS", "SHORTFALL_WEIGHT"]

FloatArray = NDArray[np.float64]

#: The QP keeps delta >= this times planner.distance_floor (absorbs the QP solver's tolerance).
QP_FLOOR_FACTOR = 1e3
#: Each contact with beta > 0 first keeps at least this fraction of its single-finger optimum
#: distance (beta / delta would explode near the floor); the QP is re-solved without it if infeasible.
MIN_DISTANCE_FRACTION = 0.25
#: Weight of a contact's (relative) shortfall from its single-finger optimum distance.
SHORTFALL_WEIGHT = 10.0
#: Solver options used unless overridden (persistent OSQP settings / qpsolvers keyword arguments).
DEFAULT_QP_OPTIONS: dict[str, dict[str, Any]] = {
    # a loose first solve, termination checked every 10 iterations (median 30 ADMM iterations on
    # the benchmark's ticks; 50 checked every 25, 125 at eps_rel 1e-3), no polishing (it failed on
    # ~90% of those loose iterates, ~25 us each); every iterate is checked against the true limits
    # (QPBackend._accept), and one that fails is re-solved warm at OSQP_RETRY before anything else
    "osqp": {"eps_abs": 1e-3, "eps_rel": 1e-2, "polishing": False, "max_iter": 4000, "verbose": False,
             "check_termination": 10},
    "proxqp": {"eps_abs": 1e-7, "eps_rel": 0.0, "max_iter": 1000},  # stalls run long: cap, then fall back
}
#: OSQP settings of the warm re-solve of an iterate that misses the true limits (capped: an
#: uncapped 1e-5 re-solve was slower than the Clarabel fallback it is meant to avoid).
OSQP_RETRY: dict[str, Any] = {"eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 400}
#: Facets of the inscribed polygon (cos(pi/16) = 0.981 of the friction disc).  Measured: 12
#: cuts OSQP's iterations by ~20-25% on the benchmark's ticks (~10 us a tick) at an unchanged
#: objective loss, but on one near-slip random grasp of the tests (SOCP eps 117, the 16-gon's
#: QP eps 1.7e6) the 12-gon's QP is infeasible; at 8 (with the earlier OSQP settings) one
#: benchmark tick in 200 needed 3775 OSQP iterations.
DEFAULT_FACETS = 16
#: Weight of the distance-from-nominal term (weights 1/F_crush), per solver.  Below ~1 it
#: adds nothing to a Hessian whose f_n and delta' entries are ~2 and ~100, which suits the
#: exact solvers (DAQP, ProxQP, the qpsolvers path); OSQP (ADMM) converges faster on a better
#: conditioned QP: at 10 it needs fewer iterations and re-solves less (measured on 200 random
#: mixed grasps: 64 instead of 80 retries, 17 instead of 25 fallbacks, objective loss median
#: 5.7% instead of 7.0%), while DAQP's worst eps ratio to the SOCP grew from 2.9 to 12.3 at 10,
#: hence 1e-4 there.
DEFAULT_REGULARIZATION = 1e-4
SOLVER_REGULARIZATION = {"osqp": 10.0}
#: Solvers that want scipy.sparse matrices (the qpsolvers path).
_SPARSE = ("osqp", "scs", "clarabel", "highs", "piqp", "qpalm", "mosek", "gurobi", "cvxopt", "ecos")
#: The QP's force bounds and torque limits are shrunk by this fraction (an inner approximation
#: again), so that a first-order solver's tolerance (~1e-7) cannot cross the true limits.
BOUND_MARGIN = 1e-6
#: Re-solves the same QP (through qpsolvers, an interior-point method) when the persistent
#: solver's answers (OSQP: the loose solve, its warm re-solve, the guard dropped) do not
#: meet the true limits.  Measured on 200 random feasible grasps (2-8 mixed contacts, a
#: fresh planner each, so OSQP starts cold): needed on 21 with OSQP, 0 with DAQP, 2 with
#: ProxQP; on none of the benchmark's 4-soft-contact ticks.
FALLBACK_SOLVER = "clarabel"
#: OSQP statuses whose iterate is checked and used: solved, solved inaccurate, iteration limit.
#: The check (:meth:`QPBackend._accept`) is on the true limits, not the solver's word.
_OSQP_USABLE = (1, 2, 7)
#: Gs is taken as rank-deficient when the Cholesky factor of Gs Gs' has a diagonal ratio below this
#: (about cond(Gs) > 1e7; an exactly rank-deficient Gs gives ~1e-8 in floating point).
RANK_TOL = 1e-7
#: DAQP's infinity.
_DAQP_INF = 1e30


class QPBackend(Backend):
    """Polygonal inner limit surface and a sum-of-squares counterpart of eq. 3 (see the module notes)."""

    def __init__(
        self, layout: Layout, objective: str, *, solver: str = "osqp", n_torque: int = 0,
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
            raise ValueError(f"facets={facets!r}: must be an integer >= 3")
        if regularization is None:
            regularization = SOLVER_REGULARIZATION.get(solver, DEFAULT_REGULARIZATION)
        if not np.isfinite(regularization) or regularization <= 0:
            raise ValueError(f"regularization={regularization!r}: must be > 0")
        super().__init__(layout, objective, n_torque=n_torque)
        self.solver = solver
        self.name = f"qp:{solver}"
        self.facets = int(facets)
        self.regularization = float(regularization)
        self.options = {**DEFAULT_QP_OPTIONS.get(solver, {}), **(solver_options or {})}
        self._qpsolvers = qpsolvers
        self._has_fallback = solver != FALLBACK_SOLVER and FALLBACK_SOLVER in qpsolvers.available_solvers
        self._build()
        self._persistent: Any = None
        Gs0 = np.zeros((6, layout.n_vars)) if Gs is None else np.asarray(Gs, dtype=float)
        if solver == "osqp":
            self._setup_osqp(Gs0)
        elif solver == "proxqp":
            self._setup_proxqp(Gs0)
        elif solver == "daqp":
            self._setup_daqp(Gs0)

    # -- the QP, built once ------------------------------------------------------------------
    def _build(self) -> None:
        L = self.layout
        n, k = L.n_vars, L.k
        c_delta = L.slack_over_distance()
        d_max = L.mu * L.f_crush / c_delta  # distance at F_crush with no load
        required = L.active & (L.beta > 0)
        safe_alpha = np.where(L.alpha > 0, L.alpha, 1.0)
        # eq. 4 / eq. 12: the single-finger optimum sits sqrt(beta/alpha) sqrt(mu / c) from the surface
        d_star = np.where(L.alpha > 0, np.sqrt(L.beta * L.mu / (safe_alpha * c_delta)), d_max)
        d_star = np.minimum(d_star, d_max)
        #: the QP variable delta' is delta / d_ref: 1 means "at the single-finger optimum distance"
        self.d_ref = np.where(required, d_star, d_max)
        i_d = n + np.arange(k)
        s_of = -np.ones(k, dtype=np.int64)
        s_of[L.soft] = n + k + np.arange(int(L.soft.sum()))
        n_z = n + k + int(L.soft.sum())
        self.n_z, self.i_d = n_z, i_d
        self._i_required = i_d[required]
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
        fn = L.fn_index
        guard_rows, guard_relaxed = [], []
        for i in range(k):
            j, mu = int(L.offsets[i]), float(L.mu[i])
            for th in theta:
                e = {j: float(np.cos(th)), j + 1: float(np.sin(th)), j + 2: -kappa * mu,
                     int(i_d[i]): kappa * float(c_delta[i] * self.d_ref[i])}
                if L.soft[i]:
                    e[int(s_of[i])] = kappa * mu
                row(e, -inf, 0.0)
            if L.soft[i]:
                row({j + 3: 1.0, int(s_of[i]): -1.0}, -inf, 0.0)
                row({j + 3: -1.0, int(s_of[i]): -1.0}, -inf, 0.0)
            # f_min <= f_n <= F_crush, shrunk by BOUND_MARGIN so that the solver's tolerance stays inside
            pad = BOUND_MARGIN * float(L.f_crush[i])
            row({int(fn[i]): 1.0}, float(L.f_min[i]) + pad, float(L.f_crush[i]) - pad)
            floor = float(L.floor[i]) * QP_FLOOR_FACTOR / float(self.d_ref[i])
            if required[i]:
                guard_rows.append(row({int(i_d[i]): 1.0}, max(floor, MIN_DISTANCE_FRACTION), inf))
                guard_relaxed.append(floor)
            else:
                row({int(i_d[i]): 1.0}, floor, inf)
        self.torque_rows = np.arange(len(rows), len(rows) + self.n_torque)
        for _ in range(self.n_torque):
            row({}, -inf, inf)  # |T x| <= limits (values and bounds set per tick)
        self.guard_rows = np.asarray(guard_rows, dtype=np.int64)
        self.guard_relaxed = np.asarray(guard_relaxed, dtype=float)
        self.m = len(rows)
        # dense templates (the pattern: constant entries plus the full Gs / Ts blocks)
        A = np.zeros((self.m, n_z))
        for r, e in enumerate(rows):
            for c, v in e.items():
                A[r, c] += v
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
        act = L.active
        P[fn[act]] += 2.0 * L.alpha[act] ** 2
        q[fn[act]] -= 2.0 * L.alpha[act] ** 2 * L.f_nom[act]
        P[:n] += 2.0 * self.regularization * L.weight**2
        q[:n] -= 2.0 * self.regularization * L.weight**2 * L.nominal
        # delta' is only bounded above by the distance the polygon rows allow, so at the optimum
        # delta' = min(1, that distance / d*) and the term is SHORTFALL_WEIGHT (beta/d* shortfall')^2
        w_sh = 2.0 * SHORTFALL_WEIGHT * (L.beta[required] / d_star[required]) ** 2
        P[i_d[required]] += w_sh
        q[i_d[required]] -= w_sh
        # s (>= |m/K'|, a force) like x; delta' towards 1: both otherwise free, a tiny pull
        # makes the QP strongly convex in every variable
        P[s_of[L.soft]] += 2.0 * self.regularization * L.weight[L.offsets[L.soft] + 3] ** 2
        P[i_d] += 2.0 * self.regularization
        q[i_d] -= 2.0 * self.regularization
        self.P_diag, self.q = P, q
        self._l, self._u = self.l0.copy(), self.u0.copy()
        self._A = A.copy()
        self._lim: FloatArray | None = None
        # index arrays of the acceptance check
        o = L.offsets
        self._ix_t1, self._ix_t2, self._ix_fn = o, o + 1, o + 2
        self._ix_m = o[L.soft] + 3 if L.soft.any() else None
        self._mu_soft = L.mu[L.soft]
        self._soft_index = np.flatnonzero(L.soft)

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

    # -- persistent solvers ------------------------------------------------------------------
    def _setup_osqp(self, Gs0: FloatArray) -> None:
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
        settings = dict(self.options)
        solver.setup(P, self.q, A, self._lf, self._uf, **settings)
        self._persistent = solver
        # osqp >= 1.0's extension object, called directly when it is there: the wrapper's update
        # and solve re-import constants, clip and copy the bounds and rebuild an info namespace
        # (~15 us a tick, measured); the bounds here are already finite (_finite)
        raw = getattr(solver, "_solver", None)
        has_raw = all(hasattr(raw, a) for a in ("update_data_vec", "update_data_mat", "solve", "solution"))
        self._osqp_raw = raw if has_raw else None

    def _setup_proxqp(self, Gs0: FloatArray) -> None:
        import proxsuite

        self._fill(Gs0, np.zeros(6), None)
        n_in = self.m - 6
        qp = proxsuite.proxqp.dense.QP(self.n_z, 6, n_in)
        qp.settings.eps_abs = float(self.options.get("eps_abs", 1e-9))
        qp.settings.eps_rel = float(self.options.get("eps_rel", 0.0))
        if "max_iter" in self.options:
            qp.settings.max_iter = int(self.options["max_iter"])
        # warm starting from the previous tick made ProxQP stall (geometry jumps between ticks);
        # the equality-constrained initial guess converges in ~20 iterations on every tick measured
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.settings.verbose = False
        qp.init(np.diag(self.P_diag), self.q, self._A[:6], self._l[:6], self._A[6:],
                self._finite(self._l[6:]), self._finite(self._u[6:]))
        self._persistent = qp
        self._prox = proxsuite

    def _setup_daqp(self, Gs0: FloatArray) -> None:
        import daqp

        self._fill(Gs0, np.zeros(6), None)
        # DAQP: the plain-bound rows as simple bounds on z, every other row general
        general = np.setdiff1d(np.arange(self.m), self.bound_rows)
        self._dq_torque = np.searchsorted(general, self.torque_rows)
        lb = np.full(self.n_z, -_DAQP_INF)
        ub = np.full(self.n_z, _DAQP_INF)
        np.maximum.at(lb, self.bound_var, self.l0[self.bound_rows])
        np.minimum.at(ub, self.bound_var, self.u0[self.bound_rows])
        self._dq_lb0 = lb
        self._dq_guard = np.searchsorted(self.bound_rows, self.guard_rows)
        self._dq_guard_var = self.bound_var[self._dq_guard]
        self._dq_A = np.ascontiguousarray(self._A[general])
        self._dq_bu = np.concatenate([ub, self._finite(self._u[general], _DAQP_INF)])
        self._dq_bl = np.concatenate([lb, self._finite(self._l[general], _DAQP_INF)])
        self._dq_sense = np.zeros(self.n_z + len(general), dtype=np.int32)
        self._dq_sense[self.n_z:self.n_z + 6] = 5  # equality rows
        model = daqp.Model()
        model.setup(np.diag(self.P_diag), self.q, self._dq_A, self._dq_bu, self._dq_bl, self._dq_sense)
        settings = {key: v for key, v in self.options.items() if key in model.settings}
        if settings:
            model.settings = settings
        self._persistent = model

    @staticmethod
    def _finite(v: FloatArray, big: float = 1e20) -> FloatArray:
        return np.clip(v, -big, big)

    def _run_osqp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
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
            self._osqp_update(Ax=self._ax, l=lf, u=uf)
        else:
            lf[self.guard_rows] = self.guard_relaxed
            self._osqp_update(l=lf, u=uf)  # l alone fails OSQP's data validation
        return self._osqp_solve()

    def _osqp_update(self, **data: FloatArray) -> None:
        raw = self._osqp_raw
        if raw is None:
            self._persistent.update(**data)
            return
        raw.update_data_vec(q=None, l=data.get("l"), u=data.get("u"))
        if "Ax" in data:
            raw.update_data_mat(P_x=None, P_i=None, A_x=data["Ax"], A_i=None)

    def _osqp_solve(self) -> FloatArray | None:
        raw = self._osqp_raw
        if raw is None:
            res = self._persistent.solve(raise_error=False)
            status, x = res.info.status_val, res.x
        else:
            raw.solve()
            status, x = raw.info.status_val, raw.solution.x
        return np.array(x, dtype=float) if status in _OSQP_USABLE else None

    def _osqp_retry(self) -> FloatArray | None:
        """Re-solve the current OSQP problem warm at OSQP_RETRY's tolerances, then restore the settings."""
        solver = self._persistent
        saved = {key: getattr(solver.settings, key) for key in OSQP_RETRY}
        solver.update_settings(**OSQP_RETRY)
        try:
            return self._osqp_solve()
        finally:
            solver.update_settings(**saved)

    def _run_daqp(self, first: bool, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None) -> FloatArray | None:
        model = self._persistent
        nz = self.n_z
        A, bu, bl = self._dq_A, self._dq_bu, self._dq_bl
        if first:
            A[:6, : self.layout.n_vars] = Gs
            np.negative(w, out=bu[nz:nz + 6])
            bl[nz:nz + 6] = bu[nz:nz + 6]
            if self._lim is not None and Ts is not None:
                A[self._dq_torque, : self.layout.n_vars] = Ts
                lim = np.minimum(self._lim, _DAQP_INF)
                bu[nz + self._dq_torque] = lim
                bl[nz + self._dq_torque] = -lim
            if len(self.guard_rows):
                bl[self._dq_guard_var] = self._dq_lb0[self._dq_guard_var]
            model.update(A=A, bupper=bu, blower=bl, sense=self._dq_sense)
        else:
            bl[self._dq_guard_var] = np.maximum(self.guard_relaxed, -_DAQP_INF)
            model.update(blower=bl, sense=self._dq_sense)
        x, _fval, flag, _info = model.solve()
        return x if flag == 1 else None  # type: ignore[no-any-return]

    def _run_proxqp(self, first: bool) -> FloatArray | None:
        qp = self._persistent
        if first:
            qp.update(A=self._A[:6], b=self._l[:6], C=self._A[6:], l=self._finite(self._l[6:]),
                      u=self._finite(self._u[6:]), update_preconditioner=True)
        else:
            qp.update(l=self._finite(self._l[6:]), u=self._finite(self._u[6:]))
        qp.solve()
        if qp.results.info.status != self._prox.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.asarray(qp.results.x, dtype=float)

    def _run_qpsolvers(self, solver: str | None = None) -> FloatArray | None:
        A, lower, upper = self._A, self._l, self._u
        ineq = np.arange(6, self.m)
        up = ineq[np.isfinite(upper[ineq])]
        low = ineq[np.isfinite(lower[ineq])]
        G = np.vstack([A[up], -A[low]])
        h = np.concatenate([upper[up], -lower[low]])
        P = np.diag(self.P_diag)
        solver = solver or self.solver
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
        if fallback or self.solver not in ("osqp", "daqp"):  # these two write their own data
            self._fill(Gs, w, Ts)
        if fallback:
            z = self._run_qpsolvers(FALLBACK_SOLVER)
        elif self.solver == "osqp":
            z = self._run_osqp(first, Gs, w, Ts)
        elif self.solver == "daqp":
            z = self._run_daqp(first, Gs, w, Ts)
        elif self.solver == "proxqp":
            z = self._run_proxqp(first)
        else:
            z = self._run_qpsolvers()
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
            return BackendResult(None, "solver_error", info)

    def _accept(self, z: FloatArray, Gs: FloatArray, GG: FloatArray, w: FloatArray,
                Ts: FloatArray | None, limits: FloatArray | None) -> FloatArray | None:
        """Project x onto Gs x = -w exactly; None unless the plan then meets the TRUE limits.

        True limits: strictly inside the conic limit surface (eq. 9 / eq. 7) at every
        contact, f_min <= f_n <= F_crush and |T x| <= limits.  The polygon rows are not
        checked: they are an inner approximation, so a plan may cross one by the
        solver's tolerance and still be safe; what is returned is checked against the
        surfaces it must respect.  ``GG`` is the lower Cholesky factor of Gs Gs'.
        """
        L = self.layout
        x = z[: L.n_vars]
        y, _ = _potrs(GG, (Gs @ x + w)[:, None], lower=1)  # GG: Cholesky factor of Gs Gs'
        x = x - Gs.T @ y[:, 0]
        f_n = x[self._ix_fn]
        radius = L.mu * f_n
        if self._ix_m is not None:
            radius[self._soft_index] -= self._mu_soft * np.abs(x[self._ix_m])
        if not (np.hypot(x[self._ix_t1], x[self._ix_t2]) < radius).all():
            return None
        if not ((f_n >= L.f_min) & (f_n <= L.f_crush)).all():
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
            return BackendResult(None, "infeasible", info)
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
            if x is None and self.solver == "osqp" and not fallback:
                info["osqp_retry"] = True
                z = self._osqp_retry()
                x = None if z is None else self._accept(z, Gs, GG, w, Ts, limits)
            if x is None and guarded:
                self._l[self.guard_rows] = self.guard_relaxed
                info["guard_dropped"] = True
                z = self._run(False, Gs, w, Ts, fallback)
                x = None if z is None else self._accept(z, Gs, GG, w, Ts, limits)
            if x is not None:
                break
        if x is None or z is None:
            return BackendResult(None, "infeasible", info)
        info["shortfall"] = np.maximum(0.0, 1.0 - z[self._i_required])
        return BackendResult(x, "optimal", info)
