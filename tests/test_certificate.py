"""graspopt.certificate: the lower bound holds, proves optimal plans, refuses to prove wrong ones.

The reference optimum comes from outside the certificate: the independent world-frame model of
test_planner (cvxpy, no shared code) on bare grasps, and Clarabel on the cone program at tight
tolerances where torque rows enter.
"""

from __future__ import annotations

import dataclasses

import clarabel
import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp
from helpers import plan_defects, regression_case, tightened_torque_limits
from test_planner import independent_minmax

import graspopt
from graspopt import ForcePlanner, Hand, Sphere, plan_batch, plan_forces
from graspopt._certificate_kernels import _pairwise_sum, project_dual_compiled
from graspopt.certificate import (
    CERTIFY_ATOL,
    CERTIFY_RTOL,
    WIDTH_PAD,
    Certifier,
    _cone_arrays,
    _plan_and_box,
    box_bounds,
    complete,
    conic_of,
    dual_from_plan,
    force_rows,
    lower_bound,
    optimality_certificate,
    project_dual,
)
from graspopt.layout import Layout
from graspopt.problem import NONNEG_CONE, SOC_CONE, ZERO_CONE, build_program
from graspopt.testing import near_limit_wrench, random_grasp, random_wrench

_CONES = {ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT, SOC_CONE: clarabel.SecondOrderConeT}


def clarabel_solve(program, data, b, q=None, rows=None):
    """Clarabel on the filled cone program (or its ``rows``), tolerances 1e-11: (status, x, z)."""
    keep = np.arange(program.m) if rows is None else np.flatnonzero(rows)
    a = sp.csr_matrix((data, program.indices, program.indptr), shape=(program.m, program.n))[keep].tocsc()
    cones, o = [], 0
    for kind, d in program.cones:
        inside = int(np.isin(np.arange(o, o + d), keep).sum())
        if inside:
            cones.append(_CONES[kind](inside))
        o += d
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
    settings.max_iter = 400
    sol = clarabel.DefaultSolver(sp.csc_matrix((program.n, program.n)), program.q if q is None else q, a, b[keep],
                                 cones, settings).solve()
    return str(sol.status), np.array(sol.x), np.array(sol.z)


def filled(layout: Layout, grasp, w, objective="minmax"):
    program = build_program(layout, objective)
    data, b = program.data.copy(), program.b.copy()
    program.fill(data, b, grasp.G * layout.scale, w)
    return program, data, b


# -- the pieces ---------------------------------------------------------------------------------
def test_projection_onto_the_dual_cone_is_the_closest_point_and_idempotent():
    rng = np.random.default_rng(0)
    cones = ((ZERO_CONE, 2), (NONNEG_CONE, 3), (SOC_CONE, 3), (SOC_CONE, 3))
    for _ in range(200):
        y = rng.normal(size=11) * 10.0 ** rng.uniform(-3, 3)
        p = project_dual(y, cones)
        assert np.array_equal(project_dual(p, cones), p)
        assert np.array_equal(p[:2], y[:2])
        assert (p[2:5] >= 0).all()
        for o in (5, 8):
            assert np.linalg.norm(p[o + 1:o + 3]) <= p[o]
            # closest: no point of a fine sample of the cone is nearer to y (brute force)
            angle = rng.uniform(0, 2 * np.pi, 4000)
            head = rng.uniform(0, 2 * np.abs(y[o:o + 3]).max() + 1, 4000)
            radius = head * np.sqrt(rng.uniform(0, 1, 4000))
            sample = np.stack([head, radius * np.cos(angle), radius * np.sin(angle)], axis=1)
            best = np.linalg.norm(sample - y[o:o + 3], axis=1).min()
            assert np.linalg.norm(p[o:o + 3] - y[o:o + 3]) <= best * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("seed", range(6))
def test_the_box_holds_every_feasible_point_of_the_level_set(seed):
    """box_bounds' derivation against the program's rows: Clarabel maximises and minimises each column
    over {feasible, q'z <= V}; every extreme lies in [lo, hi]."""
    rng = np.random.default_rng(seed)
    grasp = random_grasp(rng, int(rng.integers(2, 5)), passive=seed % 2 == 1)
    w = random_wrench(rng)
    layout = Layout.from_grasp(grasp)
    for objective in ("minmax", "sum", "min_normal"):
        program, data, b = filled(layout, grasp, w, objective)
        status, z, _ = clarabel_solve(program, data, b)
        if status != "Solved":
            continue
        value = 1.5 * float(program.q @ z) + 0.1
        lo, hi = box_bounds(program, value)
        # the level set as one more row: q'z <= value
        a = sp.csr_matrix((data, program.indices, program.indptr), shape=(program.m, program.n)).toarray()
        a2 = np.vstack([a[:6], program.q[None, :], a[6:]])
        b2 = np.concatenate([b[:6], [value], b[6:]])
        cones = list(program.cones)
        cones[1] = (NONNEG_CONE, cones[1][1] + 1)
        rows = sp.csr_matrix(a2)
        level = dataclasses.replace(program, m=program.m + 1, indptr=rows.indptr.astype(np.int64),
                                    indices=rows.indices.astype(np.int64), data=rows.data, b=b2, cones=tuple(cones))
        for j in range(program.n):
            for sign in (1.0, -1.0):
                q = np.zeros(program.n)
                q[j] = sign
                status_j, zj, _ = clarabel_solve(level, level.data, b2, q=q)
                assert status_j in ("Solved", "AlmostSolved"), (objective, j, status_j)
                tol = 1e-7 * (1 + abs(zj[j]))
                assert lo[j] - tol <= zj[j] <= hi[j] + tol, (objective, j, lo[j], zj[j], hi[j])


def test_completion_is_feasible_and_its_value_is_the_plans_max_eps():
    rng = np.random.default_rng(3)
    for _ in range(20):
        grasp = random_grasp(rng, int(rng.integers(2, 6)), passive=bool(rng.random() < 0.4))
        w = random_wrench(rng)
        plan = ForcePlanner(grasp).solve(w)
        if plan.status != "optimal":
            continue
        layout = Layout.from_grasp(grasp)
        program, data, b = filled(layout, grasp, w)
        z = complete(program, plan.contact_vector)
        conic = conic_of(program, data, b)
        s = conic.b - conic.dense() @ z
        scale = 1.0 + np.abs(z).max()
        o = 0
        for kind, d in program.cones:
            if kind == ZERO_CONE:
                assert np.abs(s[o:o + d]).max() <= 1e-9 * scale
            elif kind == NONNEG_CONE:
                assert s[o:o + d].min() >= -1e-9 * scale
            else:
                assert np.linalg.norm(s[o + 1:o + d]) <= s[o] + 1e-9 * scale
            o += d
        assert float(program.q @ z) == pytest.approx(plan.objective, rel=1e-12)


# -- the bound ------------------------------------------------------------------------------------
def _check_bound(plan, reference: float, reference_tol: float, upper: float | None = None) -> None:
    """The certificate checks, lies below the reference optimum (or ``upper``, the reference's own
    feasible value) and the reference (its lower estimate) below the plan."""
    cert = plan.certificate
    assert cert is not None and cert.check() == cert.proven, plan.status
    # the reference's two estimates bracket its optimum as far as its own accuracy goes (near the load
    # limit its solution can miss its constraints, and its objective there is then below its optimum)
    low, top = (reference, reference) if upper is None else (min(reference, upper), max(reference, upper))
    assert cert.lower_bound <= top + reference_tol, (cert.lower_bound, top)
    assert low <= cert.value + reference_tol, (low, cert.value)
    if plan.status == "optimal":
        assert cert.proven and cert.gap <= CERTIFY_RTOL * abs(cert.value) + CERTIFY_ATOL


def reference_tolerance(plan, w) -> float:
    """What the independent model can promise: its constraints hold to ~1e-9 of the forces, and an eps
    term beta N / d moves by that over d, relative (a plan near the load limit has d ~ 1e-7 N)."""
    layout = Layout.from_grasp(plan.grasp)
    counted = layout.beta > 0
    d_min = float(plan.margins[counted].min()) if counted.any() else np.inf
    force = 1.0 + max(float(np.abs(w).max()), float(np.abs(plan.contact_vector).max()))
    return abs(plan.objective) * (1e-8 + 1e-9 * force / d_min) + 1e-9


def certificate_cases(rng: np.random.Generator, n: int):
    """Random bare grasps: 2-16 contacts of every model, passive ones, near-slip wrenches (large
    tangential loads) and loads near the load limit."""
    for i in range(n):
        k = int(rng.integers(2, 17)) if i % 4 == 0 else int(rng.integers(2, 7))
        grasp = random_grasp(rng, k, passive=bool(rng.random() < 0.3))
        kind = i % 5
        if kind == 3:
            w = random_wrench(rng, force=float(rng.uniform(5, 15)), moment=float(rng.uniform(0.05, 0.2)))
        elif kind == 4:
            try:
                capacity = graspopt.load_capacity(grasp, direction=random_wrench(rng))
            except graspopt.GraspOptError:
                continue
            w = near_limit_wrench(capacity, float(10.0 ** rng.uniform(-4, -1)))
        else:
            w = random_wrench(rng)
        yield grasp, w


def _cases_against_the_independent_model(seed: int, n: int) -> tuple[int, int, int]:
    """(plans proven, plans checked, plans compared with the independent model) over n cases.

    The independent model is the reference where it is accurate: its optimum and its objective at its
    own solution agree to 1e-6 (near the load limit its solves stall or fail, and its solution can miss
    its constraints by more than the slip distances: there only the certificate's own check and
    LB <= plan are asserted, the bound being proven by its construction and tested above)."""
    rng = np.random.default_rng(seed)
    proven = checked = compared = 0
    for grasp, w in certificate_cases(rng, n):
        layout = Layout.from_grasp(grasp)
        try:
            reference = independent_minmax(grasp, w, layout.floor)
        except cp.error.SolverError:
            reference = ()
        if reference is None:
            continue
        sound = bool(reference) and abs(reference[1] - reference[0]) <= 1e-6 * abs(reference[0])
        for backend in ("native", "clarabel"):
            plan = ForcePlanner(grasp, backend=backend).solve(w)
            if plan.status not in ("optimal", "optimal_inaccurate"):
                continue
            checked += 1
            proven += plan.status == "optimal"
            cert = plan.certificate
            assert cert is not None and cert.check() == cert.proven and cert.lower_bound <= cert.value * (1 + 1e-6)
            if sound:
                compared += 1
                _check_bound(plan, reference[0], reference_tolerance(plan, w), upper=reference[1])
    return proven, checked, compared


@pytest.mark.parametrize("seed", range(3))
def test_the_independent_optimum_lies_between_the_bound_and_the_plan(seed):
    proven, checked, compared = _cases_against_the_independent_model(seed, 16)
    assert checked >= 16 and compared >= 0.6 * checked
    assert proven >= 0.9 * checked  # a not-proven plan is flagged, never "optimal" (asserted per plan)


#: Plans of the 2,000-plan battery (below) that the certificate could not prove (pinned in
#: tests/data/regression_grasps.json as certificate_battery_<case>), and the second opinion that proves them:
SECOND_OPINIONS = [
    # 14 contacts at 1 - 1e-3 of capacity: the tie-break's solves 1.6e-4 above the optimum; the pure min-max
    # program's active set is proven
    # (14 and 15 contacts: their cvxpy references take ~5-15 s, so in the long run)
    pytest.param("certificate_battery_23", "native", marks=pytest.mark.long),
    pytest.param("certificate_battery_23", "clarabel", marks=pytest.mark.long),
    # the native kernel's bound t 2.6e-6 (450) and 2.5e-7 (871) above the optimum, met by its plan: Clarabel's
    ("certificate_battery_450", "native"), pytest.param("certificate_battery_871", "native", marks=pytest.mark.long),
    # a contact at F_crush with 9e-7 N of slip slack (eps 3.4e5): the active set's optimum breaks a second
    # contact's F_crush by 9%; that limit joins the set (and Newton's method ends at |h| ~ 1e-15 only with a
    # least-norm feasibility step, free of the multipliers ~1e9)
    ("certificate_battery_945", "native"), ("certificate_battery_945", "clarabel"),
    # 3 contacts, two at F_crush, a soft one with its moment at 0 (gap 1.29e-6): no active set converges and
    # Clarabel at 1e-11 ends AlmostSolved; plan_forces' plan is proven (the last second opinion)
    ("certificate_battery_629", "native"), ("certificate_battery_629", "clarabel"),
]


@pytest.mark.parametrize("name, backend", SECOND_OPINIONS)
def test_an_unproven_answer_gets_a_second_opinion(name: str, backend: str) -> None:
    """These plans were "optimal_inaccurate" (gaps 1.3e-6 to 1.9e-3): now each is proven, holds, and
    brackets the independent world-frame optimum with its bound (where that model solves)."""
    grasp, vectors = regression_case(name)
    w = vectors["w"]
    plan = ForcePlanner(grasp, backend=backend).solve(w)
    assert plan.status == "optimal", plan.info
    assert plan.info["first_opinion"]["certificate_gap"] > CERTIFY_RTOL  # the first answer was not proven
    assert plan_defects(plan, grasp, w) == [] and plan.certificate.check()
    try:
        reference = independent_minmax(grasp, w, Layout.from_grasp(grasp).floor)
    except cp.error.SolverError:  # (seen with the lowest declared cvxpy and Clarabel: no reference there)
        return
    assert reference is not None
    _check_bound(plan, reference[0], reference_tolerance(plan, w), upper=reference[1])


_BATTERY: dict[str, tuple[int, int, int]] = {}


def _battery() -> tuple[int, int, int]:
    """The 2,000-plan battery, run once for the two tests below."""
    if "result" not in _BATTERY:
        _BATTERY["result"] = _cases_against_the_independent_model(100, 1250)
    return _BATTERY["result"]


@pytest.mark.long
def test_two_thousand_grasps_bound_the_independent_optimum():
    """Every certificate checks and brackets the independent optimum with the plan (asserted per plan)."""
    proven, checked, compared = _battery()
    print(f"\ncertificates: {proven} of {checked} plans proven, {compared} compared with the independent model")
    assert checked >= 2000 and compared >= 1500


@pytest.mark.long
def test_every_one_of_two_thousand_plans_is_proven_within_1e6():
    proven, checked, _compared = _battery()
    assert proven == checked, f"{checked - proven} of {checked} plans not proven within {CERTIFY_RTOL:g}"


def test_plan_forces_and_plan_batch_plans_carry_proven_certificates():
    rng = np.random.default_rng(11)
    grasp = random_grasp(rng, 4)
    W = np.array([random_wrench(rng) for _ in range(12)])
    batch = plan_batch(np.repeat(grasp.positions[None], 12, 0), np.repeat(grasp.normals[None], 12, 0), W, grasp)
    for i in range(12):
        plan = plan_forces(grasp, W[i])
        assert plan.certificate is not None and plan.certificate.check()
        reference = independent_minmax(grasp, W[i], Layout.from_grasp(grasp).floor)
        assert reference is not None
        tol = reference_tolerance(plan, W[i])
        _check_bound(plan, reference[0], tol, upper=reference[1])
        if batch.status[i] == "optimal":
            assert batch.lower_bound[i] <= reference[1] + tol and reference[0] <= batch.objective[i] + tol
            assert batch.objective[i] - batch.lower_bound[i] <= CERTIFY_RTOL * batch.objective[i] + CERTIFY_ATOL


def test_other_objectives_are_certified_too():
    rng = np.random.default_rng(5)
    for objective in ("sum", "min_normal"):
        for _ in range(6):
            grasp = random_grasp(rng, int(rng.integers(2, 6)))
            w = random_wrench(rng)
            plan = ForcePlanner(grasp, objective).solve(w)
            if plan.status not in ("optimal", "optimal_inaccurate"):
                continue
            layout = Layout.from_grasp(grasp)
            program, data, b = filled(layout, grasp, w, objective)
            status, z, _ = clarabel_solve(program, data, b)
            assert status in ("Solved", "AlmostSolved")
            value = float(program.q @ z)
            _check_bound(plan, value, 1e-7 * (1 + abs(value)))


def test_torque_limits_enter_the_bound():
    """Limits that bind (0.7 x the most loaded joint's torque in the least-torque plan): the bound
    against Clarabel on the program with its torque rows."""
    hand = Hand.salisbury()
    obj = Sphere([0.0, 0.0, 0.105], 0.03)
    q = hand.grasp_configuration(obj)
    grasp = hand.grasp(q, obj, mu=0.8, torsion=0.005, f_nom=1.0, f_crush=20.0, beta=0.01)
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(6):
        w = np.array([0.0, 0.0, -0.98, 0.0, 0.0, 0.0]) + random_wrench(rng, force=0.3, moment=0.003)
        try:
            _free, _j, limits = tightened_torque_limits(hand, q, grasp, w)
        except graspopt.GraspOptError:
            continue
        limited = hand.with_torque_limits(limits)
        plan = ForcePlanner(grasp, hand=limited, q=q).solve(w)
        if plan.status not in ("optimal", "optimal_inaccurate"):
            continue
        layout = Layout.from_grasp(grasp)
        program = build_program(layout, "minmax", n_torque=hand.nv)
        data, b = program.data.copy(), program.b.copy()
        T = limited.torque_map(q, grasp)
        program.fill(data, b, grasp.G * layout.scale, w, T * layout.scale, limited.torque_limits)
        status, z, _ = clarabel_solve(program, data, b)
        assert status in ("Solved", "AlmostSolved")
        _check_bound(plan, float(z[program.i_t]), 1e-7 * (1 + abs(z[program.i_t])))
        assert plan.status == "optimal"
        checked += 1
    assert checked >= 4


def test_a_plan_that_is_not_optimal_is_not_proven_and_its_bound_still_holds():
    """The finding: a solver's "optimal" 45x above the optimum.  A plan moved off the optimum along the
    grasp's internal forces (more squeeze) keeps equilibrium and its limits, but not its proof."""
    rng = np.random.default_rng(8)
    done = 0
    for _ in range(40):
        grasp = random_grasp(rng, int(rng.integers(3, 6)))
        w = random_wrench(rng)
        plan = ForcePlanner(grasp, backend="clarabel").solve(w)
        if plan.status != "optimal":
            continue
        layout = Layout.from_grasp(grasp)
        Gs = grasp.G * layout.scale
        x = plan.contact_vector / layout.scale
        null = np.linalg.svd(Gs)[2][6:]
        for direction in null:
            moved = x + 0.05 * np.abs(x).max() * direction
            c = layout.scale * moved
            figures = layout.figures(c)
            eps = layout.max_eps(figures, tolerance=0.0)
            low, high = layout.force_limits_missed(figures.normal_forces)
            if not np.isfinite(eps) or low.any() or high.any() or eps < plan.objective * (1 + 1e-3):
                continue
            certifier = Certifier(build_program(layout, "minmax"))
            certifier.fill(Gs, w)
            cert = certifier.optimal(c)
            assert not cert.check() and not cert.proven
            assert cert.lower_bound <= plan.objective * (1 + 1e-9) + 1e-12  # still a valid bound
            done += 1
            break
    assert done >= 5


def test_check_recomputes_and_refuses_a_tampered_certificate():
    rng = np.random.default_rng(4)
    grasp = random_grasp(rng, 4)
    plan = ForcePlanner(grasp).solve(random_wrench(rng))
    cert = plan.certificate
    assert plan.status == "optimal" and cert.check()
    assert not dataclasses.replace(cert, lower_bound=cert.lower_bound + 1e-3 * abs(cert.value)).check()
    y = cert.y.copy()
    y[np.argmax(np.abs(y))] *= 1.01
    assert not dataclasses.replace(cert, y=y).check()
    hi = cert.hi.copy()
    hi[0] = cert.lo[0] - 1.0
    assert not dataclasses.replace(cert, hi=hi).check()
    assert not dataclasses.replace(cert, value=cert.lower_bound * 0.5 - 1.0).check()


# -- infeasibility --------------------------------------------------------------------------------
def test_a_load_beyond_capacity_is_proven_infeasible_with_its_reasons():
    rng = np.random.default_rng(6)
    proven = tried = 0
    for _ in range(30):
        grasp = random_grasp(rng, int(rng.integers(2, 6)))
        try:
            capacity = graspopt.load_capacity(grasp, direction=random_wrench(rng))
        except graspopt.GraspOptError:
            continue
        w = near_limit_wrench(capacity, -0.05)  # 5% beyond the limit
        for backend in ("native", "clarabel"):
            plan = ForcePlanner(grasp, backend=backend).solve(w)
            tried += 1
            if plan.status.startswith("infeasible"):
                cert = plan.certificate
                assert cert is not None
                assert cert.check() == cert.proven
                if cert.proven:
                    proven += 1
                    assert plan.status == "infeasible" and plan.info["infeasible_because"]
                    assert all(r.split(" of ")[0] in ("slip limit", "f_crush", "f_min", "torque limit")
                               for r in cert.reasons), cert.reasons
            assert not plan.is_held()
        if tried <= 10:  # plan_forces raises, with the same certificate in its details
            with pytest.raises(graspopt.InfeasibleGraspError) as raised:
                plan_forces(grasp, w)
            cert = raised.value.details["certificate"]
            assert cert.check() == cert.proven == raised.value.details["certified"]
            assert raised.value.details["infeasible_because"] == list(cert.reasons)
    assert tried >= 30 and proven >= 0.9 * tried


def test_no_farkas_point_proves_a_feasible_grasp_infeasible():
    """Soundness: on feasible grasps no candidate y (a solver's for another wrench, random ones)
    passes the check."""
    rng = np.random.default_rng(9)
    for _ in range(10):
        grasp = random_grasp(rng, int(rng.integers(2, 6)))
        w = random_wrench(rng)
        if ForcePlanner(grasp).solve(w).status != "optimal":
            continue
        layout = Layout.from_grasp(grasp)
        certifier = Certifier(build_program(layout, "minmax"))
        certifier.fill(grasp.G * layout.scale, w)
        m = certifier.program.m
        for y in [rng.normal(size=m) for _ in range(50)] + [None]:
            cert = certifier.infeasible(y)
            assert not cert.proven and not cert.check()


def test_the_force_rows_leave_out_the_objective():
    rng = np.random.default_rng(1)
    grasp = random_grasp(rng, 3, passive=True)
    program = build_program(Layout.from_grasp(grasp), "minmax")
    rows = force_rows(program)
    labels = np.array(program.row_labels)
    assert all(label.startswith("eps") or label == "t >= 0" for label in labels[~rows])
    assert not any(label.startswith("eps") for label in labels[rows])


def test_the_rounding_allowance_makes_the_bound_no_larger_than_exact_arithmetic():
    """lower_bound's float result against the same sums in exact rational arithmetic."""
    from fractions import Fraction

    rng = np.random.default_rng(12)
    grasp = random_grasp(rng, 3)
    w = random_wrench(rng)
    plan = ForcePlanner(grasp).solve(w)
    cert = plan.certificate
    conic = cert.conic
    rows = conic.rows()
    exact_r = [Fraction(float(conic.q[j])) for j in range(conic.n)]
    for entry, (r, j) in enumerate(zip(rows, conic.indices, strict=True)):
        exact_r[j] += Fraction(float(conic.data[entry])) * Fraction(float(cert.y[r]))
    exact = -sum(Fraction(float(bi)) * Fraction(float(yi)) for bi, yi in zip(conic.b, cert.y, strict=True))
    exact += sum(min(rj * Fraction(float(lo)), rj * Fraction(float(hi)))
                 for rj, lo, hi in zip(exact_r, cert.lo, cert.hi, strict=True))
    bound, _ = lower_bound(conic, cert.y, cert.lo, cert.hi)
    assert Fraction(bound) <= exact
    assert float(exact) - bound <= 1e-12 * (1 + abs(float(exact)))


# -- the compiled path against the plain reference ----------------------------------------------
def _pure_optimum(prog, data, b) -> float:
    """p* of the filled cone program (no tie-break) by Clarabel at tight tolerances: the independent optimum."""
    a = sp.csc_matrix(sp.csr_matrix((data, prog.indices, prog.indptr), shape=(prog.m, prog.n)))
    kinds = {ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT, SOC_CONE: clarabel.SecondOrderConeT}
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    sol = clarabel.DefaultSolver(sp.csc_matrix((prog.n, prog.n)), prog.q, a, b,
                                 [kinds[kind](d) for kind, d in prog.cones], settings).solve()
    assert str(sol.status) in ("Solved", "AlmostSolved"), sol.status
    return float(sol.obj_val)


def _optimal_plans(seed: int, count: int):
    """(program, data, b, contact vector) of ``count`` random grasps (2-6 contacts, some with a passive
    contact) whose Clarabel plan is optimal."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        k = int(rng.integers(2, 7))
        g = random_grasp(rng, k, passive=bool(rng.random() < 0.3))
        w = random_wrench(rng)
        fp = graspopt.ForcePlanner(g, backend="clarabel")
        plan = fp.solve(w)
        if plan.status != "optimal":
            continue
        prog = build_program(fp.layout, "minmax")
        data, b = prog.data.copy(), prog.b.copy()
        prog.fill(data, b, g.G * fp.layout.scale, w)
        out.append((prog, data, b, plan.contact_vector))
    return out


class TestCompiledMatchesReference:
    """optimality_certificate's compiled kernels (graspopt._certificate_kernels) against the plain
    reference functions (dual_from_plan, project_dual, lower_bound) and an independent optimum."""

    def test_pairwise_sum_is_numpys_to_the_bit(self):
        """The bound's sums in numpy's order: Certificate.check recomputes them with np.sum."""
        rng = np.random.default_rng(0)
        for size in [*range(0, 300), 511, 512, 1000, 1023, 4097]:
            a = rng.standard_normal(size) * 10.0 ** rng.integers(-8, 8, size)
            assert _pairwise_sum(a) == float(a.sum()), size

    def test_projection_is_the_references_and_stays_in_the_cone(self):
        """Random points (most outside K*): the compiled projection is the reference's up to rounding, and
        the reference projection keeps it as it is (in K* however its norms round)."""
        prog, *_ = _optimal_plans(1, 1)[0]
        kinds, starts, dims, _ = _cone_arrays(prog.cones)
        rng = np.random.default_rng(2)
        for _ in range(200):
            y = rng.standard_normal(prog.m) * 10.0 ** rng.integers(-6, 6)
            mine = y.copy()
            project_dual_compiled(kinds, starts, dims, mine)
            ref = project_dual(y, prog.cones)
            assert np.abs(mine - ref).max() <= 1e-14 * np.abs(y).max()
            assert np.array_equal(project_dual(mine, prog.cones), mine)

    @pytest.mark.parametrize("seed,count", [(0, 25)])
    def test_compiled_bound_is_a_bound_and_as_tight_as_the_reference(self, seed, count):
        self._compare(seed, count)

    @pytest.mark.long
    def test_compiled_bound_on_300_grasps(self):
        self._compare(7, 300)

    @staticmethod
    def _compare(seed: int, count: int) -> None:
        """Both bounds below the independent optimum p* (Clarabel on the pure program); the compiled one
        within 1e-6 of the plan's value (as the reference's is) and recomputed to the bit by check()."""
        for prog, data, b, c in _optimal_plans(seed, count):
            p_star = _pure_optimum(prog, data, b)
            slack = 1e-8 * abs(p_star) + 1e-9  # Clarabel's own accuracy
            cert = optimality_certificate(prog, data, b, c)
            conic, z, value, lo, hi = _plan_and_box(prog, data, b, c)
            ref, _ = lower_bound(conic, dual_from_plan(conic, z, hi - lo + WIDTH_PAD), lo, hi)
            assert cert.value == value
            assert cert.lower_bound <= p_star + slack and ref <= p_star + slack
            assert p_star <= value + slack
            assert cert.relative_gap <= CERTIFY_RTOL, (cert.relative_gap, (value - ref) / value)
            assert cert.check()

    def test_a_solvers_dual_point_is_projected_and_bounded_as_the_reference_does(self):
        """y given: the compiled projection and bound agree with project_dual + lower_bound (to rounding),
        and the bound is below the independent optimum."""
        rng = np.random.default_rng(3)
        for prog, data, b, c in _optimal_plans(4, 5):
            p_star = _pure_optimum(prog, data, b)
            conic, _, value, lo, hi = _plan_and_box(prog, data, b, c)
            y = rng.standard_normal(prog.m)  # far from optimal: its own (weak) bound is kept only if better
            cert = optimality_certificate(prog, data, b, c, y=y)
            ref, _ = lower_bound(conic, project_dual(y, conic.cones), lo, hi)
            assert cert.lower_bound >= ref - 1e-12 * max(1.0, abs(ref))
            assert cert.lower_bound <= p_star + 1e-8 * abs(p_star) + 1e-9
            assert cert.check()

    def test_a_dual_point_of_the_wrong_shape_is_refused(self):
        prog, data, b, c = _optimal_plans(5, 1)[0]
        with pytest.raises(ValueError, match="y: shape"):
            optimality_certificate(prog, data, b, c, y=np.zeros(prog.m + 1))
