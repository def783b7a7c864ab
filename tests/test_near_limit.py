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
from collections import Counter

import numpy as np
import pytest
from helpers import below_floor, max_eps, plan_defects, regression_case
from test_capacity import bisection_capacity

from graspopt import ForcePlan, ForcePlanner, InfeasibleGraspError, SolverError, load_capacity, plan_batch, plan_forces
from graspopt.testing import near_limit_wrench, random_grasp, random_wrench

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
