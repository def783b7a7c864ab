"""Plans near the load limit (every plan checked: equilibrium, limits, the optimum).

Random grasps (graspopt.testing.random_grasp) get a random load direction d
(graspopt.testing.random_wrench); s* = load_capacity(grasp, d).capacity is the largest holdable
multiple of d (cross-checked for a few grasps against test_capacity's bisection on an independent
world-frame feasibility model), and every backend plans the wrench (1 - e) s* d
(graspopt.testing.near_limit_wrench) for e in 1e-2, 1e-4, 1e-6.

Each returned plan must be either right or flagged:

- right: equilibrium residual <= 1e-9 max(1, |w|, |c|), every contact margin >= -1e-9 N and
  f_min - 1e-9 <= f_n <= F_crush + 1e-9 (helpers.plan_defects, computed independently of the
  planners' figures), and, for the SOCP backends (plan_forces, native, clarabel, plan_batch),
  max eps within 1e-6 relative of the program's optimum (the QP backends are not the exact
  min-max: feasibility only);
- the program's optimum of a case is the best max eps among the SOCP backends' optimal,
  defect-free plans that keep the program's slip floors (every slip distance delta_i >=
  (1 - FLOOR_RTOL) layout.distance_floor, helpers.below_floor; docs/theory.md, "The slip
  floors"), and among those first the plans exact to rounding (plan_defects at EXACT_TOL,
  1e-12: a plan that uses the checks' 1e-9 can beat the exact optimum near the limit); only when
  no plan keeps the floors, the best of all.  A plan below a floor is slip-safe
  but outside the program, and near the load limit the floors move the optimum by more than
  the 1e-6 checked: at 1 - 1e-4, 6.4e-6 (seed 7016), 7.9e-6 (7019), 2.3e-5 (7029), measured with
  the independent world-frame program of test_planner with and without them; such a plan
  (plan_forces' at seed 7016, 2.5e-6 below the optimum; at seed 7038 and 1 - 1e-6, 1.3e-6 below)
  made the other backends, at the program's optimum (plan_forces' own stage-one bound), look
  wrong.  A plan better than the optimum counts as right;
- flagged: status other than "optimal", or plan_forces raising InfeasibleGraspError /
  SolverError.  ForcePlanner.solve and plan_batch must not raise at all;
- refused at the limit (counted apart, "at limit"): plan_forces raising
  InfeasibleGraspError(reason="at_load_limit"), a ForcePlanner plan flagged with
  info["reason"] == "at_load_limit", both with the capacity ratio.

The promise: at 1 - 1e-4 every SOCP plan is right; at 1 - 1e-6 every SOCP plan that is
not right is refused at the limit or flagged with a reason (plan_batch: BatchPlan.reason).

The pass / flag counts per backend and level are printed at the end of the module (-s).  The
cases are the first 6 random grasps with a capacity plus REGRESSION_SEEDS, grasps where a
40-grasp exploration (GRASPOPT_NEAR_LIMIT_GRASPS=40) found wrong plans (pinned in
tests/data/regression_grasps.json), and EXPLORED_SEEDS, grasps of the current generator that the
exploration found flagged; the parametrizations that fail because of a bug are strict xfails
naming it (KNOWN_BUGS; none now).
"""

from __future__ import annotations

import os
import warnings
from collections import Counter

import cvxpy as cp
import numpy as np
import pytest
from helpers import below_floor, max_eps, plan_defects, regression_case, slip_distances
from test_capacity import bisection_capacity
from test_planner import true_objective, world_minmax_model

from graspopt import (
    ForcePlan,
    ForcePlanner,
    Grasp,
    InfeasibleGraspError,
    SolverError,
    load_capacity,
    plan_batch,
    plan_forces,
)
from graspopt.layout import Layout
from graspopt.testing import near_limit_wrench, random_contact, random_grasp, random_mixed_grasp, random_wrench

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long

LEVELS = (1e-2, 1e-4, 1e-6)
SOCP = ("plan_forces", "native", "clarabel", "plan_batch")
BACKENDS = SOCP + ("qp", "qp:daqp")
#: max eps of an SOCP plan within this of the program's optimum (what every plan promises; _optima)
EPS_RTOL = 1e-6
#: a plan counts as keeping the program's slip floors within this fraction of them (the
#: solvers' feasibility tolerance is the floors' size: the backends' plans sit up to 0.2% below
#: them at 1 - 1e-4, plan_forces' up to 17%; 1% below a floor moves max eps ~2e-7 there)
FLOOR_RTOL = 1e-2
#: the program's optimum is first that of plans exact to rounding (plan_defects at this tolerance):
#: at 1 - 1e-6 a plan that uses the checks' 1e-9 beats it (seed 7002: an equilibrium residual of
#: 8e-10 N, against equilibrium multipliers ~1e11 per N, buys 0.6% of max eps)
EXACT_TOL = 1e-12
# grasps per level (each with 2-4 contacts; a few ms to ~0.3 s per plan);
# GRASPOPT_NEAR_LIMIT_GRASPS=40 explores more (the strict xfails below are for the default 6)
SEEDS = tuple(range(int(os.environ.get("GRASPOPT_NEAR_LIMIT_GRASPS", "6"))))
#: Seeds where a 40-grasp exploration (GRASPOPT_NEAR_LIMIT_GRASPS=40, before main's 1725995 and
#: 0bdf633 fixed the native and Clarabel backends' certificates) found wrong plans, kept in
#: the suite so those bugs stay visible (the grasps and directions that seed drew from the
#: suite's former generator, pinned as data: graspopt.testing draws in another order; the counts
#: of the suite are therefore not an unbiased sample: the exploration's are, see the module
#: notes and docs/decisions.md's near-limit entries)
REGRESSION_SEEDS = (7010, 7017, 7022, 7027, 7035, 7045)
#: Seeds of the current generator that the 40-grasp exploration found flagged at 1 - 1e-4 (every
#: backend at 7025, the ForcePlanner backends at 7048, plan_forces at 7026 and 7042: docs/decisions.md,
#: "Near the load limit: the vertex step, the pure problem, plan_forces' direct rescue"), in the suite
EXPLORED_SEEDS = (7025, 7026, 7042, 7048)
BISECTED = 2  # the first cases whose capacity is cross-checked by bisection
COUNTS: dict[tuple[str, float], Counter[str]] = {}


def _case(seed: int):
    if seed in REGRESSION_SEEDS:
        grasp, vectors = regression_case(f"near_limit_{seed}")
        d = vectors["direction"]
    else:
        rng = np.random.default_rng(seed)
        grasp = random_grasp(rng, int(rng.integers(2, 5)), passive=seed % 3 == 2)
        d = random_wrench(rng)
    return grasp, d, load_capacity(grasp, d)


@pytest.fixture(scope="module")
def cases():
    """The first len(SEEDS) seeds from 7000 whose grasp holds no load and some load along d
    (random grasps that cannot squeeze the object, or only along a subspace, are skipped)."""
    out = []
    seed = 7000
    while len(out) < len(SEEDS):
        if seed not in REGRESSION_SEEDS:
            try:
                grasp, d, cap = _case(seed)
            except InfeasibleGraspError:
                cap = None
            if cap is not None and cap.capacity > 1e-3:
                out.append((seed, grasp, d, cap))
        seed += 1
        assert seed < 7200, "too few random grasps with a load capacity"
    for seed in REGRESSION_SEEDS + tuple(s for s in EXPLORED_SEEDS if s not in {case[0] for case in out}):
        grasp, d, cap = _case(seed)
        out.append((seed, grasp, d, cap))
    return out


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    print("\nnear-limit plans (right / flagged / refused / refused at the load limit / wrong), "
          "per backend and 1 - s/s*:")
    for (backend, e), c in sorted(COUNTS.items(), key=lambda kv: (BACKENDS.index(kv[0][0]), -kv[0][1])):
        print(f"  {backend:12s} e={e:.0e}: right {c['right']:2d}  flagged {c['flagged']:2d}  "
              f"refused {c['refused']:2d}  at limit {c['at limit']:2d}  wrong {c['wrong']:2d}  "
              + ", ".join(f"{k[7:]} {v}" for k, v in sorted(c.items()) if k.startswith("status ")))
    print(f"  plan_forces refusals (all calls, reference optima included): {dict(REFUSALS)}")


def test_capacity_against_bisection(cases) -> None:
    """The capacity the levels are built on is the independent bisection's (to 1e-6 relative)."""
    for seed, grasp, d, cap in cases[:BISECTED]:
        ref = bisection_capacity(grasp, d, rtol=1e-9)
        assert abs(cap.capacity - ref) <= 1e-6 * ref, (seed, cap.capacity, ref)
        # just below it plan_forces holds the load; just above no backend may
        below = near_limit_wrench(cap, 1e-3)
        assert plan_defects(plan_forces(grasp, below), grasp, below) == []
        with pytest.raises(InfeasibleGraspError):
            plan_forces(grasp, near_limit_wrench(cap, -1e-3))


REFUSALS: Counter[str] = Counter()


def _plan(backend: str, grasp, w) -> ForcePlan | None:
    """The backend's plan, or None when it refused (plan_forces' documented exceptions)."""
    return _attempt(backend, grasp, w)[0]


def _attempt(backend: str, grasp, w) -> tuple[ForcePlan | None, str | None]:
    """(the backend's plan, None) or (None, the refusal's reason: plan_forces' documented exceptions)."""
    if backend == "plan_forces":
        try:
            return plan_forces(grasp, w), None
        except InfeasibleGraspError as exc:
            REFUSALS[f"InfeasibleGraspError({exc.reason})"] += 1
            if exc.reason == "at_load_limit":
                assert abs(exc.details["capacity_ratio"] - 1.0) <= 1e-4
            return None, str(exc.reason)
        except SolverError as exc:
            REFUSALS[f"SolverError({exc.status})"] += 1
            return None, "solver_error"
    if backend == "plan_batch":
        b = plan_batch(grasp.positions[None], grasp.normals[None], w[None], grasp)
        c, reason = b.contact_vector[0], str(b.reason[0])
        assert (reason == "") == (b.status[0] == "optimal"), (b.status[0], reason)
        info: dict[str, object] = {"reason": reason} if reason else {}
        if reason == "at_load_limit":  # BatchPlan has no ratio: the capacity along w, independently
            info["capacity_ratio"] = float(load_capacity(grasp, w).capacity)
            assert abs(info["capacity_ratio"] - 1.0) <= 1e-4, info
        if not np.all(np.isfinite(c)):
            assert b.status[0] != "optimal", "an optimal batch plan without a contact vector"
            return None, reason
        return ForcePlan.from_contact_vector(grasp, w, c, status=str(b.status[0]), solve_time=0.0, info=info), None
    return ForcePlanner(grasp, backend=backend).solve(w), None


_OPTIMA: dict[tuple[int, float], dict[str, float]] = {}


def _optima(cases, e: float) -> dict[str, float]:
    """Per seed: the program's optimum, the best max eps of the SOCP backends' optimal, defect-free
    plans that keep the slip floors (of all of them when none does; see the module notes)."""
    if e not in _OPTIMA:
        best: dict = {}
        for seed, grasp, _d, cap in cases:
            w = near_limit_wrench(cap, e)
            exact, inside, outside = [], [], []
            for backend in SOCP:
                plan = _plan(backend, grasp, w)
                if plan is not None and plan.status == "optimal" and not plan_defects(plan, grasp, w):
                    if below_floor(grasp, plan, FLOOR_RTOL):
                        outside.append(max_eps(grasp, plan))
                    else:
                        (inside if plan_defects(plan, grasp, w, EXACT_TOL) else exact).append(max_eps(grasp, plan))
            best[seed] = min(exact or inside or outside, default=np.nan)
        _OPTIMA[e] = best
    return _OPTIMA[e]


# Parametrizations that fail because of a bug in a backend: listed here with the bug, strict.
# Cases: w = near_limit_wrench(cap, e) of _case(seed).  The native and Clarabel backends certify
# limits and fall back or flag, plan_forces and plan_batch check their plans by solution.verdict
# (plan_batch polishes and certifies as single native calls do): no wrong plan but these.
# (plan_forces certifies its min-max plan against stage one's bound or the active set's KKT
# conditions, planner._certified: seed 7010's plan 4.4e-6 above the optimum at 1 - 1e-4 was the last
# entry here)
KNOWN_BUGS: dict[tuple[str, float], str] = {}
# The promise that every SOCP plan is right at 1 - 1e-4 is not met yet where listed here, strict.
# (met: seed 7000, where the kernel and Clarabel stalled at a bound 8.5% below the optimum, is
# certified by solvers.base.active_set_optimum holding its torsion-only contact's f_t at 0, from the
# Clarabel re-solves that reach the optimum's bound: ClarabelBackend._active_set)
#: backends whose plans at 1 - 1e-6 are flagged without a reason (strict)
UNEXPLAINED: dict[str, str] = {}
NOT_YET_EXACT: dict[str, str] = {}


def _params():
    for backend in BACKENDS:
        for e in LEVELS:
            bug = KNOWN_BUGS.get((backend, e))
            marks = [pytest.mark.xfail(strict=True, reason=bug)] if bug else []
            yield pytest.param(backend, e, marks=marks, id=f"{backend}-{e:.0e}")


def _said_params():
    for backend in SOCP:
        bug = UNEXPLAINED.get(backend)
        marks = [pytest.mark.xfail(strict=True, reason=bug)] if bug else []
        yield pytest.param(backend, marks=marks, id=backend)


def _exact_params():
    for backend in SOCP:
        bug = NOT_YET_EXACT.get(backend)
        marks = [pytest.mark.xfail(strict=True, reason=bug)] if bug else []
        yield pytest.param(backend, marks=marks, id=backend)


@pytest.mark.parametrize(("backend", "e"), list(_params()))
def test_near_limit_plan_is_right_or_flagged(cases, backend: str, e: float) -> None:
    counts = COUNTS.setdefault((backend, e), Counter())
    counts.clear()
    optima = _optima(cases, e) if backend in SOCP else {}
    wrong = []
    for seed, grasp, _d, cap in cases:
        w = near_limit_wrench(cap, e)
        plan, refusal = _attempt(backend, grasp, w)
        if plan is None:
            counts["at limit" if refusal == "at_load_limit" else "refused"] += 1
            continue
        if plan.status != "optimal":
            if plan.info.get("reason") == "at_load_limit":
                assert abs(plan.info["capacity_ratio"] - 1.0) <= 1e-4, (seed, plan.info)
                counts["at limit"] += 1
            else:
                counts["flagged"] += 1
                if plan.info.get("reason") or plan.info.get("checks"):
                    counts["flagged with reason"] += 1
            counts[f"status {plan.status}"] += 1
            continue
        defects = plan_defects(plan, grasp, w)
        if backend in SOCP and not defects:
            best, mine = optima[seed], max_eps(grasp, plan)
            if not mine <= best * (1 + EPS_RTOL):
                defects.append(f"max eps {mine!r} > the program's optimum {best!r} (1 + {EPS_RTOL:g})")
        if defects:
            counts["wrong"] += 1
            wrong.append(f"seed {seed} ({len(grasp)} contacts, s* = {cap.capacity!r}): " + "; ".join(defects))
        else:
            counts["right"] += 1
    assert not wrong, f"{backend} at 1 - {e:g} of capacity:\n" + "\n".join(wrong)


def _counts(cases, backend: str, e: float) -> Counter[str]:
    if (backend, e) not in COUNTS:  # run alone: count first
        test_near_limit_plan_is_right_or_flagged(cases, backend, e)
    return COUNTS[(backend, e)]


@pytest.mark.parametrize("backend", list(_exact_params()))
def test_every_plan_is_right_at_1e4(cases, backend: str) -> None:
    """At 1 - 1e-4 of capacity every SOCP backend plans exactly (right, as above)."""
    c = _counts(cases, backend, 1e-4)
    assert c["right"] == len(cases), f"{backend} at 1 - 1e-4: {dict(c)}"


@pytest.mark.parametrize("backend", list(_said_params()))
def test_every_plan_at_1e6_is_right_or_says_why(cases, backend: str) -> None:
    """At 1 - 1e-6 an SOCP plan is right, refused at the limit (reason
    "at_load_limit", see the module notes) or flagged with a reason."""
    c = _counts(cases, backend, 1e-6)
    unexplained = c["flagged"] - c["flagged with reason"]
    assert c["wrong"] == 0 and unexplained == 0, \
        f"{backend} at 1 - 1e-6: {unexplained} flagged plans say not why ({dict(c)})"


def test_a_failure_at_the_load_limit_says_so(cases):
    """Within 1e-6 of capacity plan_forces either plans (checked above) or refuses; a refusal of a
    solver that gave up there names the load limit, never a bare solver error."""
    reasons = Counter()
    for _seed, grasp, _d, cap in cases:
        try:
            plan_forces(grasp, near_limit_wrench(cap, 1e-6))
        except InfeasibleGraspError as exc:
            reasons[exc.reason] += 1
            if exc.reason == "at_load_limit":
                assert abs(exc.details["capacity_ratio"] - 1.0) <= 1e-4
        except SolverError:
            reasons["solver_error"] += 1
    assert reasons["solver_error"] == 0, reasons


def test_a_two_finger_vertex_at_1e4_is_the_exact_optimum() -> None:
    """Seed 7025 (a point contact and a passive soft one, 1 - 1e-4 of capacity): equilibrium leaves one
    internal force, and along it the optimum is where the point contact reaches F_crush (the passive
    contact's slip term falls towards it).  Found independently here (the null space of G, f_n = F_crush
    solved for, eps = beta / slip distance from helpers), every SOCP backend plans it to within that
    computation's own rounding (~1e-6 here).  Before, every backend flagged it: the interior-point bounds
    were 13% below it and the active set's Newton steps stalled at this vertex
    (solvers.base.active_set_optimum now solves H dy = -h there)."""
    import scipy.linalg
    from helpers import slip_distances

    grasp, _d, cap = _case(7025)
    w = near_limit_wrench(cap, 1e-4)
    point, passive = grasp.contacts
    assert point.model == "point" and not passive.active and len(grasp) == 2
    G = grasp.G
    basis = scipy.linalg.null_space(G)
    assert basis.shape[1] == 1
    particular = np.linalg.lstsq(G, -w, rcond=None)[0]
    fn = grasp.offsets[0] + 2
    lam = (point.f_crush - particular[fn]) / basis[fn, 0]
    def passive_eps(shift: float) -> float:
        c = particular + (lam + shift) * basis[:, 0]
        return passive.beta / float(slip_distances(grasp, c)[1])
    optimum = passive_eps(0.0)
    # the vertex is the optimum: inside F_crush the passive contact's term is larger (the other
    # direction is infeasible), and the point contact's own eps is far below it
    assert passive_eps(-1e-6 * np.sign(basis[fn, 0])) > optimum
    c_opt = particular + lam * basis[:, 0]
    assert point.alpha * abs(c_opt[fn] - point.f_nom) + point.beta / slip_distances(grasp, c_opt)[0] < optimum
    # How exact the independent optimum itself is: the least-squares point is backward stable, so c is off by
    # ~u * cond(G) * |c|, and the passive slip distance (a difference of terms ~1e5 times larger than it at
    # this load) carries that error, relative to itself, into eps = beta / distance.
    terms = np.abs(c_opt).max() * np.linalg.cond(G) + np.abs(c_opt).sum()
    rtol = 8 * np.finfo(float).eps * terms / float(slip_distances(grasp, c_opt)[1])
    assert rtol < 1e-5  # still far tighter than the 13% the backends missed this vertex by before
    for backend in SOCP:
        plan = _plan(backend, grasp, w)
        assert plan is not None and plan.status == "optimal", (backend, plan and plan.info)
        assert plan_defects(plan, grasp, w) == [], backend
        assert abs(max_eps(grasp, plan) - optimum) <= rtol * optimum, (backend, max_eps(grasp, plan), optimum)


# ------------------------------------------------------------------ the exactness battery at 1 - 1e-4

#: Random grasps of graspopt.testing.random_mixed_grasp (2-8 contacts, point and soft, the last passive
#: one time in three), each loaded to 1 - 1e-4 of its own capacity along a random direction;
#: GRASPOPT_NEAR_LIMIT_BATTERY sets how many seeds are drawn (those with a capacity above 1e-3 are kept).
BATTERY_SEEDS = tuple(range(10_000, 10_000 + int(os.environ.get("GRASPOPT_NEAR_LIMIT_BATTERY", "240"))))
#: Salisbury-hand grasps with random contact parameters and one or two joints' torque limits at 0.6-0.9
#: of what the hand-free capacity plan needs, so that they bind (ForcePlanner and plan_forces; plan_batch
#: plans bare grasps only).
HAND_SEEDS = tuple(range(20_000, 20_000 + int(os.environ.get("GRASPOPT_NEAR_LIMIT_HAND_BATTERY", "24"))))
BATTERY_GAP = 1e-4
BATTERY_COUNTS: dict[str, Counter[str]] = {}
#: the best reference found per case (independent_optimum balanced at a plan, when that did better)
REFERENCES: dict[str, tuple[float, float]] = {}


def independent_optimum(grasp, w, jac=None, limits=None, balance=None) -> tuple[float, float]:
    """The min-max optimum of the program, written in world coordinates (test_planner's model, eq. 3 with
    eq. 10 / eq. 2 literally) with the program's slip floors (every slip slack, in force units, at least
    MARGIN_FLOOR mu F_crush: docs/theory.md, "The slip floors") and, with a hand, |tau| <= limits,
    tau = sum_i J_i' [f_i; m_i n_i].  Solved twice by Clarabel at 1e-10, the second time with each
    inv_pos scaled by its slack from the first (test_planner.independent_minmax's balancing).

    Returns (t*, the reference's own uncertainty, relative): t* is the solver's objective, and the
    uncertainty the larger of (a) the relative difference between t* and max eps evaluated literally at
    the reference's own solution and (b) sum_j |lambda_j| |residual_j| / t*, the first-order move of the
    optimum that the solution's equilibrium residuals (dual values lambda_j, per N or N*m) account for;
    infinite (no reference) when Clarabel calls the solve inaccurate or the solution's own forces leave a
    slip floor by more than FLOOR_RTOL.  ``balance``: the slacks to balance with (e.g. a plan's,
    helpers.slip_distances times each contact's norm), one solve at 1e-10; a reformulation that leaves the
    optimum where it is."""
    k = len(grasp)
    scale = np.ones(k) if balance is None else np.maximum(np.asarray(balance, dtype=float), 1e-12)
    floors = Layout.from_grasp(grasp).floor  # the program's slip floors (MARGIN_FLOOR mu F_crush, in distances)
    found = (np.nan, np.inf)  # no answer: no reference
    for tol in (1e-8, 1e-10) if balance is None else (1e-10,):
        problem, f, m, slacks, equilibrium, moment = world_minmax_model(grasp, w, scale, floors, jac, limits)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
        except cp.error.SolverError:
            continue  # (the balanced solve's failure leaves the first's answer and its uncertainty)
        assert problem.status in ("optimal", "optimal_inaccurate"), problem.status
        scale = np.maximum(np.array([float(d.value) for d in slacks]), 1e-12)
        value = float(problem.value)
        literal = true_objective(grasp, f.value, m.value)
        residual = np.concatenate([np.sum(f.value, axis=0) + w[:3], np.atleast_1d(moment.value)])
        duals = np.concatenate([np.atleast_1d(e.dual_value) for e in equilibrium])
        moved = float(np.abs(duals) @ np.abs(residual))
        # a solve Clarabel itself calls inaccurate is no reference (seen: equilibrium missed by 2e-7 to 1e-5 N and
        # slip slacks of -4e-7 N at 1 - 1e-4, its value 2x-300x below plans whose certificates prove them)
        inaccurate = np.inf if problem.status != "optimal" else 0.0
        # ...and neither is a solution whose own forces leave a slip floor (seen: Clarabel "optimal", a contact's
        # margin -1.2e-9 N, 8 floors below its own, the value 2.8e-6 below a plan whose certificate proves it)
        local = np.concatenate([np.append(grasp.frames[i].T @ f.value[i], [m.value[i]] if c.is_soft else [])
                                for i, c in enumerate(grasp.contacts)])
        if np.any(slip_distances(grasp, local) < (1.0 - FLOOR_RTOL) * floors):
            inaccurate = np.inf
        found = value, max(abs(literal - value) / value, moved / value, inaccurate)
    return found


def _hand_case(seed: int):
    """(grasp, d, capacity, hand with its torque limits, q): the Salisbury hand on a sphere, random contact
    parameters per fingertip (graspopt.testing.random_contact's ranges), one or two joints limited."""
    from graspopt import Hand, Sphere

    rng = np.random.default_rng(seed)
    hand = _salisbury()
    obj = Sphere([0.0, 0.0, 0.105], 0.03)
    q = _salisbury_q()
    placed = hand.grasp(q, obj, mu=0.5, f_nom=1.0, f_crush=20.0, model="point")  # the geometry; parameters drawn below
    contacts = [random_contact(rng, c.position, c.normal, active=not (i == 2 and seed % 3 == 0))
                for i, c in enumerate(placed.contacts)]
    grasp = Grasp(contacts, origin=placed.origin)
    d = random_wrench(rng)
    free = load_capacity(grasp, d)
    tau = np.abs(hand.torque_map(q, grasp) @ free.plan.contact_vector)
    limits = np.full(hand.nv, 100.0)
    for j in rng.choice(np.flatnonzero(tau > 1e-6), size=int(rng.integers(1, 3)), replace=False):
        limits[j] = rng.uniform(0.6, 0.9) * tau[j]
    tight = hand.with_torque_limits(limits)
    assert isinstance(tight, Hand)
    return grasp, d, load_capacity(grasp, d, hand=tight, q=q), tight, q


_HAND: dict[str, object] = {}


def _salisbury():
    from graspopt import Hand

    if "hand" not in _HAND:
        _HAND["hand"] = Hand.salisbury()
    return _HAND["hand"]


def _salisbury_q():
    from graspopt import Sphere

    if "q" not in _HAND:
        _HAND["q"] = _salisbury().grasp_configuration(Sphere([0.0, 0.0, 0.105], 0.03))
    return _HAND["q"]


@pytest.fixture(scope="module")
def battery():
    """Per case: (label, grasp, w, hand, q, jac, the independent optimum, its uncertainty)."""
    out = []
    for seed in BATTERY_SEEDS:
        rng = np.random.default_rng(seed)
        grasp = random_mixed_grasp(rng)
        d = random_wrench(rng)
        try:
            cap = load_capacity(grasp, d)
        except InfeasibleGraspError:
            continue
        if cap.capacity <= 1e-3:
            continue
        w = near_limit_wrench(cap, BATTERY_GAP)
        out.append((f"seed {seed} ({len(grasp)} contacts)", grasp, w, None, None, None,
                    *independent_optimum(grasp, w)))
    for seed in HAND_SEEDS:
        try:
            grasp, d, cap, hand, q = _hand_case(seed)
        except InfeasibleGraspError:
            continue
        if cap.capacity <= 1e-3:
            continue
        w = near_limit_wrench(cap, BATTERY_GAP)
        jac = hand.contact_jacobians(q, grasp.positions)
        ref = independent_optimum(grasp, w, jac, np.asarray(hand.torque_limits))
        out.append((f"hand seed {seed} (limits binding: {[b.name for b in cap.binding if b.kind == 'torque']})",
                    grasp, w, hand, q, jac, *ref))
    return out


def _battery_plan(backend: str, grasp, w, hand, q) -> tuple[ForcePlan | None, str]:
    """The backend's plan (None and why when it refused or flagged it)."""
    if backend == "plan_forces":
        try:
            plan = plan_forces(grasp, w, hand=hand, q=q)
        except (InfeasibleGraspError, SolverError) as exc:
            return None, f"raised {type(exc).__name__}({getattr(exc, 'reason', None) or exc.status})"
    elif backend == "plan_batch":
        b = plan_batch(grasp.positions[None], grasp.normals[None], w[None], grasp)
        if b.status[0] != "optimal":
            return None, f"flagged {b.status[0]} ({b.reason[0]})"
        plan = ForcePlan.from_contact_vector(grasp, w, b.contact_vector[0], status="optimal", solve_time=0.0)
    else:
        plan = ForcePlanner(grasp, backend=backend, hand=hand, q=q).solve(w)
    if plan.status != "optimal":
        return None, f"flagged {plan.status} ({plan.info.get('reason')})"
    return plan, ""


@pytest.mark.parametrize("backend", SOCP)
def test_every_battery_plan_is_exact_at_1e4(battery, backend: str) -> None:
    """At 1 - 1e-4 of its capacity every grasp of the battery gets an optimal plan that holds (plan_defects,
    the joint torques within their limits), proven by its certificate (graspopt.certificate: "optimal" means
    a checked lower bound within 1e-6 of the plan; ``check()`` recomputes it; plan_batch's rows the same,
    BatchPlan.lower_bound), and, where the independent reference is sound (independent_optimum's uncertainty
    <= EPS_RTOL: Clarabel calls its solve optimal and the solution's own figures agree), whose max eps is
    its optimum t* within EPS_RTOL plus that uncertainty.  A plan below t* by more than that must have used
    the checks' 1e-9 (N) slack: counted right (as in the module notes), never below t* (1 - 1e-3)."""
    counts = BATTERY_COUNTS.setdefault(backend, Counter())
    counts.clear()
    wrong = []
    for label, grasp, w, hand, q, _jac, optimum, uncertainty in battery:
        if backend == "plan_batch" and hand is not None:
            continue  # plan_batch plans bare grasps only
        optimum, uncertainty = REFERENCES.get(label, (optimum, uncertainty))
        plan, why = _battery_plan(backend, grasp, w, hand, q)
        if plan is None:
            counts["not planned"] += 1
            wrong.append(f"{label}: {why}")
            continue
        defects = plan_defects(plan, grasp, w)
        if hand is not None:
            tau = hand.torque_map(q, grasp) @ plan.contact_vector
            over = np.abs(tau) - np.asarray(hand.torque_limits)
            if over.max() > 1e-9 * np.asarray(hand.torque_limits).max():
                defects.append(f"a joint torque {over.max():.3g} N*m over its limit")
        mine = max_eps(grasp, plan)
        cert = plan.certificate
        if cert is not None and not (cert.proven and cert.check()):
            defects.append("its certificate does not prove it")
        if not uncertainty <= EPS_RTOL:  # the reference balanced at this plan's slacks instead (it may do better)
            norms = np.array([np.sqrt(c.torsion**2 + c.mu**2 + (c.torsion * c.mu) ** 2) if c.is_soft
                              else np.hypot(c.mu, 1.0) for c in grasp.contacts])
            again = independent_optimum(grasp, w, _jac, None if hand is None else np.asarray(hand.torque_limits),
                                        balance=slip_distances(grasp, plan.contact_vector) * norms)
            if again[1] < uncertainty:
                optimum, uncertainty = again
                REFERENCES[label] = again
        rtol = EPS_RTOL + uncertainty
        sound = uncertainty <= EPS_RTOL
        if not defects and sound and not (optimum * (1 - 1e-3) <= mine <= optimum * (1 + rtol)):
            defects.append(f"max eps {mine!r} against the independent optimum {optimum!r} "
                           f"(1 + {rtol:.3g} allowed)")
        # where the reference cannot say, the plan's checked certificate is the proof (its bound is proven by
        # construction, against exact rational arithmetic and the sound references in tests/test_certificate.py)
        counts["proven by the certificate alone (no sound reference)"] += not sound
        if defects:
            counts["wrong"] += 1
            wrong.append(f"{label}: " + "; ".join(defects))
        else:
            counts["right"] += 1
    print(f"\nbattery at 1 - {BATTERY_GAP:g}, {backend}: {dict(counts)} of {len(battery)} grasps")
    assert not wrong, f"{backend}: {len(wrong)} grasps not exact:\n" + "\n".join(wrong)


def _mixed_case(seed: int):
    """graspopt.testing.random_mixed_grasp's grasp of ``seed``, its direction and capacity."""
    rng = np.random.default_rng(seed)
    grasp = random_mixed_grasp(rng)
    d = random_wrench(rng)
    return grasp, d, load_capacity(grasp, d)


def test_a_converged_active_set_is_certified_at_1e4() -> None:
    """Seed 0 of random_mixed_grasp (7 contacts, five at F_crush, one at f_min, one on its slip floor) at
    1 - 1e-4: the native and Clarabel backends flagged it ("bound_missed", Clarabel's bound 3e-5 below the
    optimum) because the active set's certificate held its own converged eps rows to 1e-9 of t, where
    rounding leaves 5e-9 (eps = t (1 + h / r), slack r ~ 4e-7 N against forces ~30 N).  Now both certify
    plan_forces' optimum (its stage-one bound and plan agree to 2e-10 here) within EPS_RTOL."""
    grasp, _d, cap = _mixed_case(0)
    w = near_limit_wrench(cap, 1e-4)
    reference = plan_forces(grasp, w)
    assert reference.status == "optimal" and plan_defects(reference, grasp, w) == []
    optimum = max_eps(grasp, reference)
    for backend in ("native", "clarabel"):
        plan = ForcePlanner(grasp, backend=backend).solve(w)
        assert plan.status == "optimal", (backend, plan.info)
        assert plan_defects(plan, grasp, w) == [], backend
        assert abs(max_eps(grasp, plan) - optimum) <= EPS_RTOL * optimum, (backend, max_eps(grasp, plan), optimum)


def test_a_diverging_active_set_step_never_raises() -> None:
    """Seed 137 of random_mixed_grasp at 1 - 1e-4: the active set's Newton step overflowed and numpy's
    lstsq raised LinAlgError ("SVD did not converge") out of ForcePlanner.solve and plan_batch, which never
    raise; a non-finite system is now "no step" and the plan is certified another way."""
    grasp, _d, cap = _mixed_case(137)
    w = near_limit_wrench(cap, 1e-4)
    plan = ForcePlanner(grasp, backend="native").solve(w)
    batch = plan_batch(grasp.positions[None], grasp.normals[None], w[None], grasp)
    assert plan.status == "optimal" and plan_defects(plan, grasp, w) == [], plan.info
    assert batch.status[0] == "optimal", batch.reason[0]


def test_a_one_internal_force_vertex_far_from_the_solver_is_the_exact_optimum() -> None:
    """Seed 123 of random_mixed_grasp (a soft contact and a beta = 0 point contact, 1 - 1e-4 of a capacity of
    5 mN): equilibrium leaves one internal force, and the optimum is where the point contact reaches F_crush.
    Every SOCP backend flagged it or raised (solver_error): the kernel stopped with f_n 7e-4 below F_crush at a
    bound 2.5x below the optimum, outside the active set's first guess (1e-4), and Clarabel failed outright
    (NumericalError), in cvxpy too.  The optimum is found independently as in the seed 7025 test (the null
    space of G); every backend plans it within that computation's rounding."""
    import scipy.linalg

    grasp, _d, cap = _mixed_case(123)
    w = near_limit_wrench(cap, 1e-4)
    soft, point = grasp.contacts
    assert soft.is_soft and point.model == "point" and point.beta == 0.0
    basis = scipy.linalg.null_space(grasp.G)
    assert basis.shape[1] == 1
    particular = np.linalg.lstsq(grasp.G, -w, rcond=None)[0]
    fn = grasp.offsets[1] + 2
    lam = (point.f_crush - particular[fn]) / basis[fn, 0]

    def soft_eps(shift: float) -> float:
        c = particular + (lam + shift) * basis[:, 0]
        return soft.alpha * abs(c[2] - soft.f_nom) + soft.beta / float(slip_distances(grasp, c)[0])

    optimum = soft_eps(0.0)
    # the vertex is the optimum: away from F_crush the soft contact's eps grows (past it, infeasible)
    assert soft_eps(-1e-6 * np.sign(basis[fn, 0])) > optimum
    c_opt = particular + lam * basis[:, 0]
    assert point.alpha * abs(c_opt[fn] - point.f_nom) < optimum
    # its own rounding: c is off by ~u cond(G) |c|, carried into eps by the soft slip distance
    terms = np.abs(c_opt).max() * np.linalg.cond(grasp.G) + np.abs(c_opt).sum()
    rtol = 8 * np.finfo(float).eps * terms / float(slip_distances(grasp, c_opt)[0])
    assert rtol < 1e-4  # (1.1e-5 here) far tighter than the factor 2.5 the solvers stopped at
    for backend in SOCP:
        plan = _plan(backend, grasp, w)
        assert plan is not None and plan.status == "optimal", (backend, plan and plan.info)
        assert plan_defects(plan, grasp, w) == [], backend
        assert abs(max_eps(grasp, plan) - optimum) <= rtol * optimum, (backend, max_eps(grasp, plan), optimum)


@pytest.mark.parametrize("seed", [20004, 20005, 20007, 20008, 20009, 20010, 20014, 20015, 20018, 20020])
def test_a_hand_grasp_near_its_torque_limits_is_proven(seed: int) -> None:
    """Hand grasps of the battery (random mixed contacts on the Salisbury hand, one or two joint limits at
    0.6-0.9 of the free plan's torque) at 1 - 1e-4 of capacity, that both SOCP backends flagged: the
    active set's Newton steps knew no torque rows (Clarabel's plans 2% to 4x above its bound t, or not
    proven: gaps -5e-6 and 1.1e-6).  With the binding joint torques in the set, in the tick (Clarabel's
    answers) or as the second opinion (from the plan), each plan is optimal, holds every limit and agrees
    with the independent optimum where that is sound.  plan_forces flagged 8 of them ("checks_failed",
    "bound_missed", "not_certified"): its direct rescue now runs for every unproven min-max plan, the active
    set from the plan first."""
    grasp, _d, cap, hand, q = _hand_case(seed)
    w = near_limit_wrench(cap, BATTERY_GAP)
    jac = hand.contact_jacobians(q, grasp.positions)
    limits = np.asarray(hand.torque_limits)
    optimum, uncertainty = independent_optimum(grasp, w, jac, limits)
    for backend in ("native", "clarabel", "plan_forces"):
        if backend == "plan_forces":
            plan = plan_forces(grasp, w, hand=hand, q=q)
        else:
            plan = ForcePlanner(grasp, backend=backend, hand=hand, q=q).solve(w)
        assert plan.status == "optimal", (backend, plan.info)
        assert plan.certificate.proven and plan.certificate.check()
        assert plan_defects(plan, grasp, w) == []
        assert np.all(np.abs(hand.torque_map(q, grasp) @ plan.contact_vector) <= limits * (1 + 1e-9))
        if uncertainty <= EPS_RTOL:
            assert abs(max_eps(grasp, plan) - optimum) <= (EPS_RTOL + uncertainty) * optimum


def test_a_kkt_point_the_certificate_cannot_bound_gets_plan_forces_opinion() -> None:
    """Seed 10147 of random_mixed_grasp (8 contacts, six at F_crush or f_min, three on their slip floors) at
    1 - 1e-4: the active set's Newton steps reach its KKT point, but the certificate's dual point from that
    plan bounds it 9.5e-4 below, so the native and Clarabel backends and plan_batch flagged it
    "not_certified"; plan_forces' plan of the same optimum (1.2e-9 away) is proven, and is now the last
    second opinion (without a deadline) and plan_batch's re-plan."""
    grasp, _d, cap = _mixed_case(10147)
    w = near_limit_wrench(cap, 1e-4)
    for backend in ("native", "clarabel"):
        plan = ForcePlanner(grasp, backend=backend).solve(w)
        assert plan.status == "optimal" and plan.info["second_opinion"] == "plan_forces", plan.info
        assert plan.certificate.proven and plan.certificate.check() and plan_defects(plan, grasp, w) == []
    batch = plan_batch(grasp.positions[None], grasp.normals[None], w[None], grasp)
    assert batch.status[0] == "optimal" and batch.replanned == 1
    assert batch.objective[0] == pytest.approx(plan.objective, rel=1e-6)
