"""graspopt's own interior-point solver (backend="native") and bulk planning (plan_batch).

Checked against independent answers: Clarabel on the same cone program and
plan_forces' cvxpy model (optimum, infeasibility verdicts), the cone algebra's
own identities (Nesterov-Todd scaling), the Python grip transform, and single
calls for the batch.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from helpers import max_eps, plan_defects, tightened_torque_limits
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from graspopt import (
    ForcePlan,
    Grasp,
    Hand,
    InfeasibleGraspError,
    Sphere,
    load_capacity,
    plan_batch,
    plan_forces,
    plan_grasps,
)
from graspopt.contact import tangent_frames
from graspopt.force_planner import ForcePlanner
from graspopt.grasp import grip_transform
from graspopt.kernels import grip_transform_compiled
from graspopt.problem import STAGE2_ACCEPT, STAGE2_ATOL, Layout
from graspopt.solvers import ipm
from graspopt.solvers.base import active_set_optimum, restore_bound
from graspopt.solvers.native import NativeBackend
from graspopt.testing import near_limit_wrench, random_grasp, random_wrench


# -- the cone algebra -----------------------------------------------------------------------------
def _interior_soc(rng: np.random.Generator, depth: float) -> np.ndarray:
    """A point of the 3-D second-order cone at relative distance ``depth`` from its boundary."""
    v = rng.normal(size=2)
    head = np.linalg.norm(v) * (1.0 + depth)
    return np.concatenate([[head], v]) * rng.uniform(0.1, 10.0)


@pytest.mark.parametrize("depth", [1.0, 1e-3, 1e-8])
def test_nesterov_todd_scaling_maps_s_and_z_to_one_point(depth):
    """W z = W^-1 s (= lambda), W W^-1 = I and W symmetric, also next to the cone boundary."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        s, z = _interior_soc(rng, depth), _interior_soc(rng, depth)
        Ws, Wis, lam = np.zeros((1, 3, 3)), np.zeros((1, 3, 3)), np.zeros(3)
        assert ipm.soc_nt_scaling(s, z, 0, 3, Ws, Wis, 0, lam)
        W, Winv = Ws[0], Wis[0]
        assert np.allclose(W, W.T, rtol=0, atol=1e-12 * np.abs(W).max())
        assert np.allclose(W @ Winv, np.eye(3), atol=1e-9)
        assert np.allclose(W @ z, lam, rtol=1e-9, atol=1e-12 * np.abs(lam).max())
        assert np.allclose(Winv @ s, lam, rtol=1e-7, atol=1e-9 * np.abs(lam).max())


def test_compiled_grip_transform_equals_the_python_one():
    rng = np.random.default_rng(1)
    for k in (2, 5):
        grasp = random_grasp(rng, k)
        L = Layout.from_grasp(grasp)
        normals = grasp.normals * rng.uniform(0.5, 2.0, size=(k, 1))  # un-normalised on purpose
        frames, G = np.zeros((k, 3, 3)), np.zeros((6, L.n_vars))
        grip_transform_compiled(grasp.positions, normals, grasp.origin, L.soft, L.offsets, frames, G)
        _, want_frames = tangent_frames(normals)
        assert np.allclose(frames, want_frames, atol=1e-15)
        assert np.allclose(G, grip_transform(grasp.positions, want_frames, tuple(L.soft), grasp.origin), atol=1e-15)
        # a huge normal keeps its direction
        grip_transform_compiled(grasp.positions, normals * 1e200, grasp.origin, L.soft, L.offsets, frames, G)
        assert np.allclose(frames, want_frames, atol=1e-15)


# -- the same optimum as Clarabel and plan_forces ---------------------------------------------------
def _draws(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for i in range(n):
        grasp = random_grasp(rng, int(rng.integers(2, 9)), model=[None, "soft", "point"][i % 3],
                             passive=bool(i % 4 == 3))
        yield grasp, random_wrench(rng, force=1.5, moment=0.015)


@pytest.mark.parametrize("objective", ["minmax", "sum", "min_normal"])
def test_native_and_clarabel_agree_on_the_cone_program(objective):
    """Same program, two solvers: same verdict, same optimal value (1e-6), native's plan within
    the limits and balanced to 1e-9 (it is projected onto equilibrium)."""
    compared = 0
    for grasp, w in _draws(7, 60):
        L = Layout.from_grasp(grasp)
        native = ForcePlanner(grasp, objective, backend="native", tie_break=False)
        clarabel = ForcePlanner(grasp, objective, backend="clarabel", tie_break=False)
        a, b = native.solve(w), clarabel.solve(w)
        assert (a.status == "infeasible") == (b.status == "infeasible"), (a.info, b.info)
        if b.status != "optimal":
            continue
        assert a.status == "optimal", a.info
        assert a.equilibrium_residual() <= 1e-9 * (1.0 + np.abs(w).max() + np.abs(a.contact_vector).max())
        assert a.is_slip_safe() and a.within_force_limits(1e-9)
        if objective == "minmax":
            assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-9)
        else:
            value = native.backend.program.q[: L.n_vars] @ (a.contact_vector / L.scale)
            if objective == "min_normal":
                assert value == pytest.approx(np.sum(b.normal_forces), rel=1e-6, abs=1e-9)
            assert a.info["value"] == pytest.approx(b.info["value"], rel=1e-6, abs=1e-8)
        compared += 1
    assert compared >= 30


def test_native_matches_plan_forces_with_torque_limits():
    """With the Salisbury hand and torque limits tightened until they bind: the native plan's max
    eps is plan_forces' optimum (1e-6), and every joint torque is within its limit."""
    hand = Hand.salisbury()
    ball = Sphere(center=[0, 0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(6):
        grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
        w = random_wrench(rng, force=0.8, moment=0.004)
        try:
            _, _, limits = tightened_torque_limits(hand, q, grasp, w)
        except InfeasibleGraspError:
            continue
        tight = hand.with_torque_limits(limits)
        try:
            reference = plan_forces(grasp, w, hand=tight, q=q)
        except InfeasibleGraspError:
            continue
        if reference.status != "optimal":
            continue
        plan = ForcePlanner(grasp, backend="native", hand=tight, q=q).solve(w)
        assert plan.status == "optimal", plan.info
        assert plan.objective == pytest.approx(reference.objective, rel=1e-6)
        assert np.all(np.abs(plan.joint_torques) <= limits * (1 + 1e-9) + 1e-12)
        checked += 1
    assert checked >= 3


def test_infeasibility_comes_with_a_certificate():
    """A wrench no contact set can hold: the kernel stops with z in K*, A'z ~ 0 and b'z = -1
    (Farkas: no x has A x + s = b, s in K), and ForcePlanner flags it."""
    rng = np.random.default_rng(4)
    grasp = random_grasp(rng, 3, model="soft")
    w = np.array([0.0, 0.0, -500.0, 0.0, 0.0, 0.0])  # far beyond F_crush * mu
    planner = ForcePlanner(grasp, backend="native")
    plan = planner.solve(w)
    assert plan.status == "infeasible" and not plan.is_optimal()
    with pytest.raises(InfeasibleGraspError):
        plan_forces(grasp, w)
    backend = planner.backend
    assert ipm.STATUS[int(backend._info[0])] == "primal_infeasible"
    prog, kp = backend.program, backend.kp
    z = backend._z
    A = np.zeros((prog.m, prog.n))
    for r in range(prog.m):
        A[r, kp.indices[prog.indptr[r]:prog.indptr[r + 1]]] = backend._data[prog.indptr[r]:prog.indptr[r + 1]]
    assert backend._b @ z == pytest.approx(-1.0)
    assert np.abs(A.T @ z).max() <= 1e-6
    for (kind, d), o in zip(prog.cones, kp.cone_start, strict=True):  # z in the dual cone
        if kind == "nonneg":
            assert z[o:o + d].min() >= -1e-12
        elif kind == "soc":
            assert z[o] >= np.linalg.norm(z[o + 1:o + d]) - 1e-12


def test_uncertified_answers_go_to_clarabel(monkeypatch):
    """A kernel stopped after 3 iterations cannot certify its plan: ForcePlanner's answer is then
    Clarabel's (info says so), still the optimum, and the backend counts the fallback."""
    rng = np.random.default_rng(5)
    grasp = random_grasp(rng, 4, model="soft")
    w = random_wrench(rng, force=1.0, moment=0.01)
    reference = plan_forces(grasp, w)
    planner = ForcePlanner(grasp, backend="native")
    planner.backend.settings[ipm.SETTINGS["max_iter"][0]] = 3
    plan = planner.solve(w)
    assert plan.status == "optimal"
    assert plan.info["fallback_solver"] == "clarabel" and planner.backend.fallbacks == 1
    assert plan.objective == pytest.approx(reference.objective, rel=1e-6)


@settings(max_examples=int(os.environ.get("GRASPOPT_PROPERTY_EXAMPLES", "25")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(2, 6), scale=st.floats(0.05, 3.0))
# found by hypothesis: restore_bound returned a plan 5.7e-8 N out of equilibrium, which the kernel's
# bound check let through and the verdict then refused (now None: the active set certifies it)
@example(seed=4384, k=2, scale=2.6747929262183625)
def test_property_native_is_a_checked_optimum_or_says_why(seed, k, scale):
    """Any grasp and wrench: the native answer is either flagged, or balanced, inside every limit
    and at plan_forces' optimum (1e-6)."""
    rng = np.random.default_rng(seed)
    grasp = random_grasp(rng, k)
    w = random_wrench(rng, force=scale, moment=0.01 * scale)
    plan = ForcePlanner(grasp, backend="native").solve(w)
    try:
        reference = plan_forces(grasp, w)
    except InfeasibleGraspError:
        assert plan.status in ("infeasible", "solver_error")
        return
    if reference.status != "optimal":
        return
    assert plan.status == "optimal", plan.info
    assert plan.equilibrium_residual() <= 1e-9 * (1.0 + np.abs(w).max() + np.abs(plan.contact_vector).max())
    assert plan.is_slip_safe() and plan.within_force_limits(1e-9)
    # both plans are checked feasible, so each objective bounds the optimum from above: native
    # must be within 1e-6 of plan_forces' or better (plan_forces is itself certified only to
    # 1e-6 of its bound; hypothesis found native 1.0e-6 below it); far below would be a wrong figure
    assert plan.objective <= reference.objective * (1 + 1e-6) + 1e-9
    assert plan.objective >= reference.objective * (1 - 1e-5) - 1e-9


# -- every backend: one battery ---------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["native", "clarabel", "qp", "qp:daqp"])
class TestBackendConformance:
    """What every ForcePlanner backend promises (a new backend gets the whole battery)."""

    def test_plans_are_checked_or_flagged(self, backend):
        for grasp, w in _draws(11, 25):
            plan = ForcePlanner(grasp, backend=backend).solve(w)
            if plan.status not in ("optimal", "optimal_inaccurate"):
                assert plan.status in ("infeasible", "solver_error") and "fallback" in plan.info
                continue
            assert plan.equilibrium_residual() <= 1e-9 * (1.0 + np.abs(w).max()
                                                          + np.abs(plan.contact_vector).max())
            assert plan.is_slip_safe() and plan.within_force_limits(1e-9)
            assert np.isfinite(plan.objective)

    def test_bad_numbers_are_flagged_not_raised(self, backend):
        rng = np.random.default_rng(12)
        grasp = random_grasp(rng, 3, model="soft")
        planner = ForcePlanner(grasp, backend=backend)
        good = planner.solve(random_wrench(rng, force=0.5, moment=0.005))
        for w, P, N in ((np.full(6, np.nan), None, None), (np.zeros(6), np.full((3, 3), np.inf), None),
                        (np.zeros(6), None, np.zeros((3, 3)))):
            plan = planner.solve(w, P, N)
            assert plan.status == "bad_input" and not plan.is_optimal()
        if good.is_optimal():  # the flagged plans fall back to the last good one
            assert plan.info["fallback"] == "last_good"

    def test_infeasible_is_flagged(self, backend):
        rng = np.random.default_rng(13)
        grasp = random_grasp(rng, 3, model="soft")
        plan = ForcePlanner(grasp, backend=backend).solve([0.0, 0.0, -500.0, 0.0, 0.0, 0.0])
        assert plan.status in ("infeasible", "solver_error") and not plan.is_optimal()


# -- bulk planning ---------------------------------------------------------------------------------
def _batch(rng: np.random.Generator, grasp: Grasp, B: int, jitter: float = 2e-3):
    P = grasp.positions + rng.normal(scale=jitter, size=(B, len(grasp), 3))
    N = grasp.normals + rng.normal(scale=0.1, size=(B, len(grasp), 3))
    W = np.stack([random_wrench(rng, force=1.0, moment=0.01) for _ in range(B)])
    return P, N, W


@pytest.mark.parametrize("model", ["soft", None])
def test_plan_batch_equals_single_calls(model):
    rng = np.random.default_rng(21)
    grasp = random_grasp(rng, 4, model=model)
    P, N, W = _batch(rng, grasp, 40)
    W[3] *= 400.0  # one infeasible load
    batch = plan_batch(P, N, W, grasp)
    assert len(batch) == 40 and batch.status[3] == "infeasible" and batch.objective[3] == np.inf
    assert batch.reason[3] == "infeasible"
    assert all((r == "") == (st == "optimal") for r, st in zip(batch.reason, batch.status, strict=True))
    for i in range(40):
        single = ForcePlanner(grasp, backend="native").solve(W[i], P[i], N[i])  # fresh: the same tie-break weight
        assert batch.status[i] == single.status
        if single.status == "optimal":
            assert batch.objective[i] == pytest.approx(single.objective, rel=1e-9)
            assert np.allclose(batch.forces_world[i], single.forces_world, rtol=1e-9, atol=1e-12)
            assert batch.equilibrium_residual[i] <= 1e-9 * (1.0 + np.abs(W[i]).max() + 15.0)
            assert batch.margins[i].min() >= -1e-9
    order = batch.ranking()
    ranked = batch.objective[order][batch.is_optimal()[order]]
    assert np.all(np.diff(ranked) >= 0)  # the most robust first
    n_optimal = int(batch.is_optimal().sum())
    assert batch.is_optimal()[order[:n_optimal]].all()  # grasps without a plan last
    assert 3 in order[n_optimal:]


def test_plan_batch_flags_bad_rows_and_plans_the_rest():
    rng = np.random.default_rng(22)
    grasp = random_grasp(rng, 3, model="soft")
    P, N, W = _batch(rng, grasp, 6)
    W *= 0.1
    N[1] = 0.0  # zero normals
    P[2, 0, 0] = np.nan
    P[4] = P[4, 0]  # every contact at one point: rank < 6, no plan
    N[4] = N[4, 0]
    batch = plan_batch(P, N, W, grasp)
    assert list(batch.status[[1, 2]]) == ["bad_input", "bad_input"]
    assert list(batch.reason[[1, 2]]) == ["bad_input", "bad_input"] and batch.reason[4] != ""
    assert batch.status[4] != "optimal" and not np.isfinite(batch.objective[4])
    for i in (0, 3, 5):  # the good rows: as single calls
        assert batch.status[i] == ForcePlanner(grasp, backend="native").solve(W[i], P[i], N[i]).status
    assert batch.is_optimal().any()


def test_plan_batch_flags_magnitudes_beyond_the_plannable_range_as_a_single_call_does():
    """A wrench or a position beyond 1e12 (N, m) is "bad_input" in plan_batch as in ForcePlanner.solve
    (before: the kernel certified the 1e13 N wrench "infeasible"), a huge origin too (Grasp refuses it;
    before: the row's re-plan raised), and an overflowing row is flagged without a NumPy warning."""
    import warnings

    rng = np.random.default_rng(22)
    grasp = random_grasp(rng, 3, model="soft")
    P, N, W = _batch(rng, grasp, 5)
    W *= 0.1
    origins = np.zeros((5, 3))
    W[1, 0] = 1e13
    P[2, 1, 2] = 1e13
    origins[3, 0] = 1e13
    P[4, 0, 0] = 1e300  # its square overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = plan_batch(P, N, W, grasp, origins=origins)
    assert list(batch.status[1:]) == ["bad_input"] * 4 and list(batch.reason[1:]) == ["bad_input"] * 4
    for i in (1, 2, 4):  # what a single call says
        assert ForcePlanner(grasp, backend="native").solve(W[i], P[i], N[i]).status == "bad_input"
    assert batch.status[0] == ForcePlanner(grasp, backend="native").solve(W[0], P[0], N[0]).status


def test_plan_batch_says_why_at_the_load_limit():
    """BatchPlan.reason: a grasp loaded to 1 - 1e-6 of its capacity (graspopt.load_capacity) that gets
    no optimal plan says "at_load_limit", and the capacity along its wrench (load_capacity again,
    not the batch's figure) is within 1e-4 of it; the same grasp at 1 - 1e-2 plans optimally with
    reason "".  (Seed 7000 of the near-limit suite: its native kernel gives up at 1 - 1e-6.)"""
    rng = np.random.default_rng(7000)
    grasp = random_grasp(rng, int(rng.integers(2, 5)), passive=False)
    cap = load_capacity(grasp, random_wrench(rng))
    W = np.stack([near_limit_wrench(cap, e) for e in (1e-2, 1e-6)])
    batch = plan_batch(np.stack([grasp.positions] * 2), np.stack([grasp.normals] * 2), W, grasp)
    assert batch.status[0] == "optimal" and batch.reason[0] == ""
    assert batch.status[1] != "optimal" and batch.reason[1] == "at_load_limit", (batch.status, batch.reason)
    assert abs(load_capacity(grasp, W[1]).capacity - 1.0) <= 1e-4


def test_plan_grasps_takes_a_list_and_refuses_mixed_layouts():
    rng = np.random.default_rng(23)
    grasp = random_grasp(rng, 3, model="soft")
    moved = [Grasp.from_arrays(grasp.positions + 1e-3 * i, grasp.normals, list(grasp.contacts), grasp.origin)
             for i in range(4)]
    W = np.stack([random_wrench(rng, force=0.5, moment=0.005) for _ in range(4)])
    batch = plan_grasps(moved, W)
    for g, w, value in zip(moved, W, batch.objective, strict=True):
        assert value == pytest.approx(ForcePlanner(g, backend="native").solve(w).objective, rel=1e-9)
    other = random_grasp(rng, 3, model="soft")
    with pytest.raises(ValueError, match=r"grasps\[1\]"):
        plan_grasps([grasp, other], W[:2])
    with pytest.raises(ValueError, match="positions"):
        plan_batch(np.zeros((2, 4, 3)), np.ones((2, 3, 3)), np.zeros((2, 6)), grasp)


def test_native_backend_rejects_unknown_settings():
    grasp = random_grasp(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="tol_gapp"):
        NativeBackend(Layout.from_grasp(grasp), "minmax", settings={"tol_gapp": 1e-9})


def test_active_set_optimum_is_the_optimum_when_it_certifies():
    """solvers.base.active_set_optimum from a perturbed optimum (forces moved 1e-7 N, t 1e-4 too high):
    where it certifies (x*, t*), the plan passes the independent checks (helpers.plan_defects), its
    true max eps is t* (1e-9) and t* is at most the Clarabel plan's max eps and within 1e-6 of it;
    a wrong Newton system, multiplier sign or active set would break one of these."""
    rng = np.random.default_rng(5)
    certified = 0
    for i in range(30):
        grasp = random_grasp(rng, int(rng.integers(2, 6)), passive=i % 3 == 2)
        w = random_wrench(rng)
        planner = ForcePlanner(grasp, backend="clarabel")
        plan = planner.solve(w)
        if plan.status != "optimal":
            continue
        ref = max_eps(grasp, plan)
        x0 = plan.contact_vector / planner.layout.scale + 1e-7 * rng.standard_normal(planner.layout.n_vars)
        found = active_set_optimum(x0, ref * (1 + 1e-4), grasp.G * planner.layout.scale, w, planner.layout)
        if found is None:
            continue
        x, t = found
        mine = ForcePlan.from_contact_vector(grasp, w, planner.layout.scale * x, status="optimal", solve_time=0.0)
        assert plan_defects(mine, grasp, w) == [], i
        assert max_eps(grasp, mine) <= t * (1 + 1e-9), i
        assert ref * (1 - 1e-6) <= t <= ref * (1 + 1e-9), (i, t, ref)
        certified += 1
    assert certified >= 5, certified  # 12 of these 30 (measured): the others are left to the solvers


def test_restore_bound_meets_the_bound_after_a_perturbation():
    """solvers.base.restore_bound on a near-limit plan (regression grasp 7017 at 1 - 1e-4) moved off
    equilibrium by 1e-8 N: the restored plan balances the wrench to 1e-12 and its max eps is within
    1e-6 of the plan's bound t (the perturbed plan's is not)."""
    from helpers import regression_case

    from graspopt import load_capacity
    from graspopt.testing import near_limit_wrench

    grasp, vectors = regression_case("near_limit_7017")
    w = near_limit_wrench(load_capacity(grasp, vectors["direction"]), 1e-4)
    planner = ForcePlanner(grasp, backend="native")
    plan = planner.solve(w)
    assert plan.status == "optimal", plan.info
    t = float(plan.info["t"])
    x = plan.contact_vector / planner.layout.scale
    x += 1e-8 * np.random.default_rng(0).standard_normal(x.size)
    Gs = grasp.G * planner.layout.scale
    before = ForcePlan.from_contact_vector(grasp, w, planner.layout.scale * x, status="optimal", solve_time=0.0)
    assert not max_eps(grasp, before) <= t * (1 + 1e-6)  # the perturbation matters near the limit
    restored = restore_bound(x, Gs, w, planner.layout, t)
    assert restored is not None
    after = ForcePlan.from_contact_vector(grasp, w, planner.layout.scale * restored, status="optimal",
                                          solve_time=0.0)
    assert plan_defects(after, grasp, w) == []
    assert after.equilibrium_residual() <= 1e-12 * (1 + np.abs(w).max())
    assert max_eps(grasp, after) <= t * (1 + 1e-6)


def test_native_kernel_certifies_its_own_answers_on_well_posed_grasps():
    """Without this, a broken kernel would go unseen: every answer it cannot certify goes to
    Clarabel (backend.fallbacks), so its plans would still be right.  On 60 random grasps
    (2-8 contacts, point, soft, passive, fresh planners: the in-solve calibration) every optimal
    plan is defect-free and at Clarabel's optimum, and most are the kernel's own.  How many the
    kernel certifies itself depends on the CPU and its rounding (one grasp in 60 has been seen
    to need Clarabel on one machine, none on another): "most" is 3/4, which a kernel that fails
    systematically (a wrong step, a wrong certificate) cannot reach."""
    own = optimal = 0
    for grasp, w in _draws(11, 60):
        planner = ForcePlanner(grasp, backend="native")
        plan = planner.solve(w)
        if not plan.is_optimal():
            continue
        optimal += 1
        assert plan_defects(plan, grasp, w) == [], plan.info
        reference = ForcePlanner(grasp, backend="clarabel").solve(w)
        assert reference.is_optimal(), reference.info
        # each is certified within STAGE2_ACCEPT (relative) and STAGE2_ATOL of its own bound
        assert max_eps(grasp, plan) <= max_eps(grasp, reference) * (1 + 2 * STAGE2_ACCEPT) + STAGE2_ATOL, plan.info
        if planner.backend.fallbacks == 0 and "fallback_solver" not in plan.info:
            assert plan.info["iterations"] > 0, plan.info
            own += 1
    assert optimal >= 30, optimal
    assert own >= 0.75 * optimal, (own, optimal)


def _slow_ticks(grasp, ticks: int, seed: int):
    """A control loop's ticks: the weight swinging +-20% (5 Hz at 1 kHz), force noise 5 mN, the contact
    points jittering 10 um."""
    rng = np.random.default_rng(seed)
    weight = np.array([0.0, 0.0, -0.981, 0.0, 0.0, 0.0])
    for t in range(ticks):
        w = weight * (1.0 + 0.2 * np.sin(2 * np.pi * t / 200.0))
        w[:3] += rng.normal(scale=0.005, size=3)
        yield w, grasp.positions + rng.normal(scale=1e-5, size=(len(grasp), 3)), grasp.normals


@pytest.mark.parametrize("with_hand", [False, True], ids=["bare", "hand"])
def test_native_warm_start_plans_what_the_cold_start_plans(with_hand: bool) -> None:
    """A warm-started native planner (the default) and a cold one on the same 150 slowly varying ticks of the
    Salisbury hand's grasp: every plan of both optimal and defect-free, max eps within 2e-6 (each is
    certified within 1e-6 of the optimum), and the warm one needs far fewer iterations (measured: ~5
    against ~15 a tick); a warm start that were ignored, or started from a wrong point, fails one of these."""
    from graspopt.robot import Hand, Sphere

    salisbury = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = salisbury.grasp_configuration(ball)
    grasp = salisbury.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    kw = {"hand": salisbury, "q": q} if with_hand else {}
    warm, cold = (ForcePlanner(grasp, backend="native", **kw) for _ in range(2))
    cold.backend.warm_start = False
    assert warm.backend.warm_start
    iterations = {"warm": 0, "cold": 0}
    for w, P, N in _slow_ticks(grasp, 150, seed=3):
        plans = {}
        for name, planner in (("warm", warm), ("cold", cold)):
            plan = planner.solve(w, P, N, q=q) if with_hand else planner.solve(w, P, N)
            assert plan.status == "optimal", (name, plan.info)
            assert plan_defects(plan, plan.grasp, w) == [], name
            assert "fallback_solver" not in plan.info, (name, plan.info)
            iterations[name] += int(plan.info["iterations"])
            plans[name] = plan
        a, b = (max_eps(plans[n].grasp, plans[n]) for n in ("warm", "cold"))
        assert abs(a - b) <= 2e-6 * b, (a, b)
    assert iterations["warm"] <= 0.6 * iterations["cold"], iterations


def test_native_warm_start_on_a_new_grasp_moves_further_in(monkeypatch) -> None:
    """One planner re-used on 40 unrelated grasps (the benchmark's pool: new geometry and wrench every call):
    each warm start sees a new grasp (Gs or w moved by more than NEW_GRASP_CHANGE) and moves s and z
    NEW_GRASP_SHIFT in; the plans equal a cold planner's within 2e-6 in max eps, and it takes fewer
    iterations than the same warm starts with the control loop's WARM_START_SHIFT (measured: 13.9 against
    16.0 a grasp).  A control loop's nearby tick keeps WARM_START_SHIFT."""
    from graspopt.bench.cases import speed_pool
    from graspopt.solvers import native

    pool = speed_pool(np.random.default_rng(5), 4, 40)
    iterations = {}
    plans: dict[str, list[float]] = {}
    for name, shift in (("new_grasp", native.NEW_GRASP_SHIFT), ("tick_shift", native.WARM_START_SHIFT),
                        ("cold", None)):
        monkeypatch.setattr(native, "NEW_GRASP_SHIFT", shift or native.NEW_GRASP_SHIFT)
        planner = ForcePlanner(pool[0]["grasp"], backend="native")
        planner.backend.warm_start = shift is not None
        iterations[name], plans[name] = 0, []
        for case in pool:
            plan = planner.solve(case["w"], case["p"], case["n"])
            assert plan.status == "optimal" and "fallback_solver" not in plan.info, (name, plan.info)
            iterations[name] += int(plan.info["iterations"])
            plans[name].append(max_eps(plan.grasp, plan))
    monkeypatch.undo()
    for name in ("new_grasp", "tick_shift"):
        assert np.allclose(plans[name], plans["cold"], rtol=2e-6, atol=0.0), name
    assert iterations["new_grasp"] < 0.95 * iterations["tick_shift"] < iterations["cold"], iterations
    last = pool[-1]
    nearby = ForcePlanner(last["grasp"], backend="native")
    nearby.solve(last["w"])
    assert nearby.backend._warm_shift(nearby._Gs, 1.001 * last["w"]) == native.WARM_START_SHIFT
    assert nearby.backend._warm_shift(nearby._Gs, -last["w"]) == native.NEW_GRASP_SHIFT


def test_native_warm_start_that_fails_is_solved_cold() -> None:
    """A warm start from a corrupt last answer (NaN, as if memory were overwritten) or after an infeasible
    tick ends certified all the same: the kernel's failure sends the tick to the cold start (info
    "warm_start_failed"), never to a wrong plan."""
    rng = np.random.default_rng(4)
    grasp = random_grasp(rng, 4)
    planner = ForcePlanner(grasp, backend="native")
    w = random_wrench(rng)
    first = planner.solve(w)
    assert first.status == "optimal"
    planner.backend._x[:] = np.nan
    again = planner.solve(w)
    assert again.status == "optimal" and again.info.get("warm_start_failed"), again.info
    assert abs(max_eps(grasp, again) - max_eps(grasp, first)) <= 2e-6 * max_eps(grasp, first)
    heavy = planner.solve(1e4 * w)  # far beyond what the grasp holds: a certificate, no plan
    assert heavy.status == "infeasible", heavy.info
    after = planner.solve(w)
    assert after.status == "optimal" and plan_defects(after, grasp, w) == [], after.info


@pytest.mark.parametrize("field", ["positions", "normals", "wrenches", "origins"])
@pytest.mark.parametrize("kind", [complex, bool, str])
def test_plan_batch_refuses_arrays_of_other_than_real_numbers_by_name(field, kind):
    """complex arrays lost their imaginary part (a ComplexWarning), bool ones were read as 0/1, str ones parsed."""
    import warnings

    rng = np.random.default_rng(8)
    grasp = random_grasp(rng, 3)
    P, N, W = _batch(rng, grasp, 2)
    args = {"positions": P, "normals": N, "wrenches": W, "origins": np.zeros((2, 3))}
    args[field] = args[field].astype(kind)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^{field}=.*: must be real numbers, not "):
            plan_batch(args["positions"], args["normals"], args["wrenches"], grasp, origins=args["origins"])
