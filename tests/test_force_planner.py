"""ForcePlanner: parity with plan_forces across geometry updates, the QP backend, flagged results."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import tightened_torque_limits

from graspopt import ForcePlan, Grasp, InfeasibleGraspError, plan_forces
from graspopt.force_planner import ForcePlanner
from graspopt.testing import random_grasp, random_wrench


def _moved(rng: np.random.Generator, grasp: Grasp) -> tuple[np.ndarray, np.ndarray]:
    """New contact points and (un-normalised) normals near the grasp's: one control tick's re-estimate."""
    return (grasp.positions + rng.normal(scale=2e-3, size=grasp.positions.shape),
            1.3 * (grasp.normals + rng.normal(scale=0.1, size=grasp.normals.shape)))


def _feasible_reference(grasp: Grasp, w: np.ndarray) -> ForcePlan | None:
    try:
        return plan_forces(grasp, w)
    except InfeasibleGraspError:
        return None


@pytest.mark.parametrize("k", [2, 3, 4])
def test_matches_plan_forces_across_geometry_updates(rng, k):
    compared = unique = 0
    for trial in range(3):
        grasp = random_grasp(rng, k, model="soft" if k == 2 else None, passive=(trial == 2 and k > 2))
        planner = ForcePlanner(grasp)
        for _ in range(3):
            P, N = _moved(rng, grasp)
            w = random_wrench(rng, force=1.5 if k > 2 else 0.5, moment=0.015 if k > 2 else 0.003)
            reference = _feasible_reference(Grasp.from_arrays(P, N, list(grasp.contacts), grasp.origin), w)
            plan = planner.solve(w, P, N)
            if reference is None:
                assert plan.status in ("infeasible", "solver_error")
                continue
            if reference.status != "optimal":  # ill-posed (eps ~ 1e6 at the slip boundary): skip
                continue
            compared += 1
            assert plan.status in ("optimal", "optimal_inaccurate"), plan.info
            if plan.status == "optimal":  # certified: the optimum; else flagged, with its gap
                assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-9), \
                    (plan.info, reference.info, reference.status)
            else:
                assert plan.info["bound_gap"] > 1e-6
            assert plan.equilibrium_residual() <= 1e-6
            assert plan.is_slip_safe() and plan.within_force_limits(1e-7)
            assert np.allclose(plan.grasp.G, reference.grasp.G, atol=1e-12)
            if plan.info["unique"] and reference.info["unique"]:
                # near plan_forces' lexicographic plan: that one sits at level t* (1 + 2e-7),
                # which lets flat directions drift ~1e-3 relative (measured max 1.8e-2 N over
                # 109 such ticks); tests/test_tie_break.py checks the one-solve tie-break itself
                unique += 1
                assert np.allclose(plan.contact_vector, reference.contact_vector, atol=5e-2)
    assert compared >= 5 and unique >= 3


def test_stage_one_only_gives_the_same_optimum(rng):
    grasp = random_grasp(rng, 4)
    fast = ForcePlanner(grasp, tie_break=False)
    assert not fast.tie_break
    for _ in range(5):
        P, N = _moved(rng, grasp)
        w = random_wrench(rng)
        reference = _feasible_reference(Grasp.from_arrays(P, N, list(grasp.contacts), grasp.origin), w)
        plan = fast.solve(w, P, N)
        if reference is None:
            continue
        assert plan.objective == pytest.approx(reference.objective, rel=1e-6, abs=1e-9)
        assert plan.equilibrium_residual() <= 1e-6 and plan.is_slip_safe()
        assert "unique" not in plan.info


@pytest.mark.parametrize("objective", ["sum", "min_normal"])
def test_other_objectives_match_plan_forces(rng, objective):
    for _ in range(3):
        grasp = random_grasp(rng, 3)
        w = random_wrench(rng)
        try:
            reference = plan_forces(grasp, w, objective)
        except InfeasibleGraspError:
            continue
        plan = ForcePlanner(grasp, objective).solve(w)
        active = [c.active for c in grasp.contacts]
        value = {"sum": lambda p, a=active: float(p.epsilon[a].sum()),
                 "min_normal": lambda p: float(p.normal_forces.sum())}[objective]
        assert value(plan) == pytest.approx(value(reference), rel=1e-6, abs=1e-9)
        assert plan.objective_name == objective and plan.equilibrium_residual() <= 1e-6


def test_fast_geometry_and_figures_equal_the_library_constructors(rng):
    grasp = random_grasp(rng, 5)
    planner = ForcePlanner(grasp)
    P, N = _moved(rng, grasp)
    plan = planner.solve(random_wrench(rng, force=0.5, moment=0.005), P, N)
    assert plan.status in ("optimal", "optimal_inaccurate")
    slow = Grasp.from_arrays(P, N, list(grasp.contacts), grasp.origin)
    assert np.allclose(plan.grasp.G, slow.G, atol=1e-14)
    assert np.allclose(plan.grasp.frames, slow.frames, atol=1e-15)
    assert np.allclose(plan.grasp.normals, slow.normals, atol=1e-15)
    for a, b in zip(plan.grasp.contacts, slow.contacts, strict=True):
        assert (a.mu, a.torsion, a.f_nom, a.alpha, a.beta, a.model, a.active) == \
               (b.mu, b.torsion, b.f_nom, b.alpha, b.beta, b.model, b.active)
        assert not a.position.flags.writeable and not a.frame.flags.writeable
        assert np.allclose(a.position, b.position, atol=1e-15) and np.allclose(a.frame, b.frame, atol=1e-15)
    assert isinstance(plan.grasp, Grasp) and plan.grasp.contacts is plan.grasp.contacts  # built once
    assert np.allclose(plan.grasp.positions, slow.positions, atol=1e-15)
    assert plan.within_force_limits(1e-7) and plan.equilibrium_residual() <= 1e-6
    ref = ForcePlan.from_contact_vector(slow, plan.wrench, plan.contact_vector, status="optimal",
                                        solve_time=0.0)
    for name in ("forces_world", "moments_world", "normal_forces", "tangential_forces",
                 "torsional_moments", "epsilon", "margins"):
        assert np.allclose(getattr(plan, name), getattr(ref, name), rtol=1e-12, atol=1e-13), name
    assert plan.objective == pytest.approx(ref.objective, rel=1e-12)




def _socp_and_qp(rng, backend, n, **kw):
    pairs = []
    for _ in range(n):
        grasp = random_grasp(rng, int(rng.integers(2, 5)))
        w = random_wrench(rng)
        socp = ForcePlanner(grasp, tie_break=False).solve(w)
        if socp.status != "optimal":
            continue
        pairs.append((socp, ForcePlanner(grasp, backend=backend, **kw).solve(w)))
    return pairs


@pytest.mark.parametrize("backend", ["qp", "qp:proxqp", "qp:daqp"])
def test_qp_plans_are_slip_safe_for_the_conic_surface_and_in_equilibrium(rng, backend):
    pairs = _socp_and_qp(rng, backend, 25)
    solved = [(s, q) for s, q in pairs if q.status == "optimal"]
    assert len(solved) >= 0.7 * len(pairs) and len(solved) >= 10
    losses = []
    for socp, qp in solved:
        assert qp.is_slip_safe(tol=0.0) and np.all(qp.margins > 0)
        assert qp.equilibrium_residual() <= 1e-9
        assert qp.within_force_limits(1e-7)
        # an inner approximation can never beat the exact optimum
        assert qp.objective >= socp.objective * (1 - 1e-6)
        losses.append(qp.objective / socp.objective - 1.0)
    assert np.median(losses) < 0.5
    for _socp, qp in pairs:
        if qp.status != "optimal":
            assert qp.status in ("infeasible", "solver_error")


def test_qp_polygon_is_inside_the_disc_with_few_facets(rng):
    # with 3 facets the inscribed triangle is a coarse inner approximation: still slip-safe
    for _socp, qp in _socp_and_qp(rng, "qp:proxqp", 8, facets=3):
        if qp.status == "optimal":
            assert qp.is_slip_safe(tol=0.0) and qp.equilibrium_residual() <= 1e-9


def test_never_throws_and_flags(rng):
    grasp = random_grasp(rng, 4, model="soft")
    planner = ForcePlanner(grasp)
    nan = planner.solve([np.nan, 0, 0, 0, 0, 0])
    assert nan.status == "bad_input" and not nan.is_optimal()
    assert nan.info["fallback"] == "zeros" and np.all(nan.contact_vector == 0)
    w = random_wrench(rng, force=0.5, moment=0.005)
    good = planner.solve(w)
    assert good.status == "optimal"
    huge = planner.solve([1e6, 0, 0, 0, 0, 0])
    assert huge.status == "infeasible" and huge.info["fallback"] == "last_good"
    assert np.array_equal(huge.contact_vector, good.contact_vector)
    bad_normals = grasp.normals.copy()
    bad_normals[1] = 0.0
    zero = planner.solve(w, normals=bad_normals)
    assert zero.status == "bad_input" and zero.grasp is planner.grasp
    inf_pos = planner.solve(w, positions=np.full((4, 3), np.inf))
    assert inf_pos.status == "bad_input"
    again = planner.solve(w)  # geometry untouched by the bad calls
    assert again.status == "optimal" and again.objective == pytest.approx(good.objective, rel=1e-6)
    qp = ForcePlanner(grasp, backend="qp")
    assert qp.solve([0, 0, np.inf, 0, 0, 0]).status == "bad_input"
    assert qp.solve([1e6, 0, 0, 0, 0, 0]).status in ("infeasible", "solver_error")
    with pytest.raises(ValueError):
        planner.solve(np.zeros(5))  # wrong shape is a programming error
    with pytest.raises(ValueError):
        planner.solve(w, positions=np.zeros((3, 3)))


def test_solve_checked_raises_like_plan_forces(rng):
    grasp = random_grasp(rng, 3)
    planner = ForcePlanner(grasp)
    with pytest.raises(InfeasibleGraspError) as err:
        planner.solve_checked([1e6, 0, 0, 0, 0, 0])
    assert err.value.reason in ("crush", "friction")
    with pytest.raises(ValueError):
        planner.solve_checked([np.nan] * 6)


@pytest.mark.parametrize("kwargs", [
    {"backend": "gurobi-fast"}, {"backend": "qp:nonexistent"}, {"backend": 3},
    {"objective": "max"}, {"backend": "qp", "objective": "sum"}, {"backend": "qp", "facets": 2},
    {"backend": "qp", "regularization": -1.0}, {"tie_break": "yes"}, {"q": np.zeros(3)},
])
def test_bad_constructor_arguments_raise_value_error(rng, kwargs):
    with pytest.raises(ValueError):
        ForcePlanner(random_grasp(rng, 3), **kwargs)


def test_bad_grasp_raises_value_error():
    with pytest.raises(ValueError):
        ForcePlanner("not a grasp")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        ForcePlanner(Grasp([]))


# -- QP reliability over many random grasps ------------------------------------------------------


@pytest.mark.parametrize("backend", ["qp", "qp:proxqp", "qp:daqp"])
def test_qp_returns_a_safe_plan_on_every_feasible_random_grasp(backend):
    """>= 100 random grasps (2-8 mixed contacts) whose SOCP is feasible: the QP always plans.

    Every plan: slip-safe for the true conic surface (margins > 0), in equilibrium,
    within the force limits and never better than the exact optimum.
    """
    rng = np.random.default_rng(4)
    feasible = retried = 0
    while feasible < 100:
        grasp = random_grasp(rng, int(rng.integers(2, 9)), passive=bool(rng.random() < 0.15))
        w = random_wrench(rng)
        socp = ForcePlanner(grasp, tie_break=False).solve(w)
        if socp.status != "optimal":
            continue
        feasible += 1
        qp = ForcePlanner(grasp, backend=backend).solve(w)
        retried += "osqp_retry" in qp.info
        assert qp.status == "optimal", qp.info
        assert qp.is_slip_safe(tol=0.0) and np.all(qp.margins > 0)
        assert qp.equilibrium_residual() <= 1e-9
        assert qp.within_force_limits(1e-9)
        assert qp.objective >= socp.objective * (1 - 1e-6)
    if backend == "qp":  # OSQP's warm re-solve of a loose iterate is among the plans checked
        assert retried > 0


@pytest.mark.parametrize("backend", ["qp", "qp:daqp"])
def test_persistent_qp_across_geometry_updates(rng, backend):
    """One OSQP / DAQP object re-used tick after tick (new geometry and wrench): every plan safe."""
    grasp = random_grasp(rng, 4, model="soft")
    planner = ForcePlanner(grasp, backend=backend)
    reference = ForcePlanner(grasp, tie_break=False)
    for _ in range(30):
        P, N = _moved(rng, grasp)
        w = random_wrench(rng, force=1.5, moment=0.015)
        socp = reference.solve(w, P, N)
        plan = planner.solve(w, P, N)
        if socp.status != "optimal":
            continue
        assert plan.status == "optimal", plan.info
        assert plan.is_slip_safe(tol=0.0) and plan.equilibrium_residual() <= 1e-9
        assert np.allclose(plan.grasp.G, socp.grasp.G, atol=1e-14)


# -- torque limits (a real hand) -----------------------------------------------------------------


@pytest.fixture(scope="module")
def salisbury_grasp():
    from graspopt import Hand, Sphere

    hand = Hand.salisbury()
    ball = Sphere([0.0, 0.0, 0.105], 0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    return hand, q, grasp


HAND_WRENCH = np.array([0.3, 0.0, -0.2 * 9.81, 0.0, 0.004, 0.0])


@pytest.mark.parametrize("tie_break", [True, False])
def test_torque_limited_planner_matches_plan_forces(salisbury_grasp, tie_break):
    hand, q, grasp = salisbury_grasp
    reference = plan_forces(grasp, HAND_WRENCH, hand=hand, q=q)
    plan = ForcePlanner(grasp, hand=hand, q=q, tie_break=tie_break).solve(HAND_WRENCH)
    assert plan.status == "optimal", plan.info
    assert plan.objective == pytest.approx(reference.objective, rel=1e-6)
    assert plan.joint_torques is not None
    np.testing.assert_allclose(plan.joint_torques, hand.joint_torques(q, plan), atol=1e-9)
    assert np.all(np.abs(plan.joint_torques) <= hand.torque_limits * (1 + 1e-6))
    assert plan.equilibrium_residual() <= 1e-6 and plan.is_slip_safe()
    if tie_break and plan.info.get("unique") and reference.info.get("unique"):
        assert np.allclose(plan.contact_vector, reference.contact_vector, atol=5e-2)  # as above


def test_lowered_torque_limit_binds_in_both(salisbury_grasp):
    hand, q, grasp = salisbury_grasp
    free, j, limits = tightened_torque_limits(hand, q, grasp, HAND_WRENCH)
    tight = hand.with_torque_limits(limits)
    reference = plan_forces(grasp, HAND_WRENCH, hand=tight, q=q)
    assert reference.objective > free.objective * (1 + 1e-4)  # the limit costs eps: it binds
    for tie_break in (True, False):
        plan = ForcePlanner(grasp, hand=tight, q=q, tie_break=tie_break).solve(HAND_WRENCH)
        assert plan.status == "optimal", plan.info
        assert plan.objective == pytest.approx(reference.objective, rel=1e-6)
        assert abs(plan.joint_torques[j]) == pytest.approx(limits[j], rel=1e-5)  # on the limit
        assert np.all(np.abs(plan.joint_torques) <= limits * (1 + 1e-6))
    # the QP backend honours the lowered limit too
    for backend in ("qp", "qp:daqp"):
        qp = ForcePlanner(grasp, backend=backend, hand=tight, q=q).solve(HAND_WRENCH)
        assert qp.status == "optimal", qp.info
        assert "fallback_solver" not in qp.info, qp.info
        assert np.all(np.abs(qp.joint_torques) <= limits * (1 + 1e-9)) and qp.is_slip_safe(tol=0.0)


@pytest.mark.parametrize("backend", ["native", "clarabel"])
@pytest.mark.parametrize("option", [{"solver_options": {"max_iter": 5}}, {"regularization": 1.0}, {"facets": 8}])
def test_cone_backends_refuse_qp_options_instead_of_ignoring_them(backend, option):
    """facets, regularization and solver_options are QP options: a cone backend used to drop them
    silently, so a user tuning them saw no effect and no reason."""
    grasp = random_grasp(np.random.default_rng(0), 3)
    name = next(iter(option))
    with pytest.raises(ValueError, match=f"{name}: taken by the QP backends only \\(backend='{backend}'"):
        ForcePlanner(grasp, backend=backend, **option)
    ForcePlanner(grasp, backend=backend)  # the defaults are no option given
    if name != "solver_options":  # (OSQP's own option names differ)
        assert ForcePlanner(grasp, backend="qp", **option).backend_name == "qp:osqp"  # the QP backends take it


# --------------------------------------------------------------------------- hostile input


def _good_planner(backend: str = "native") -> tuple[ForcePlanner, np.ndarray]:
    rng = np.random.default_rng(11)
    planner = ForcePlanner(random_grasp(rng, 3), backend=backend)
    w = random_wrench(rng)
    assert planner.solve(w).status == "optimal"
    return planner, w


def test_a_flagged_tick_is_never_held():
    """After a good tick, a tick with an infinite wrench (or non-finite positions, which keep the last
    geometry and plan) is bad_input and its fallback plan does not hold: inf <= inf once made it "held"."""
    planner, w = _good_planner()
    plan = planner.solve([np.inf, 0, 0, 0, 0, 0])
    assert plan.status == "bad_input" and not plan.is_held()
    assert "wrench" in str(plan.verdict())
    plan = planner.solve(w, positions=np.full((3, 3), np.nan))  # the fallback: the last good plan, same wrench
    assert plan.status == "bad_input" and plan.info["fallback"] == "last_good"
    assert not plan.is_held() and "bad_input" in str(plan.verdict())


@pytest.mark.parametrize("backend", ["native", "clarabel", "qp:osqp"])
def test_an_integer_beyond_the_float_range_is_bad_input(backend):
    planner, _ = _good_planner(backend)
    plan = planner.solve([10**400, 0, 0, 0, 0, 0])  # raised OverflowError
    assert plan.status == "bad_input" and not plan.is_held()
    assert "real numbers" in plan.info["reason"]


@pytest.mark.parametrize("kind", [complex, bool, str])
@pytest.mark.parametrize("field", ["wrench", "positions", "normals"])
def test_entries_that_are_not_real_numbers_are_bad_input(kind, field):
    """complex (imaginary part dropped with a ComplexWarning), bool (True read as 1.0) and str ("1.5"
    parsed) arrays were planned; now a flagged tick naming the field, with no warning."""
    import warnings

    planner, w = _good_planner()
    good = {"wrench": w, "positions": planner.grasp.positions, "normals": planner.grasp.normals}
    args = dict(good, **{field: good[field].astype(kind)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plan = planner.solve(args["wrench"], args["positions"], args["normals"])
    assert plan.status == "bad_input" and not plan.is_held()
    assert plan.info["reason"].startswith(f"{field} must be real numbers, not "), plan.info["reason"]


def test_qp_osqp_with_a_narrow_force_band_neither_raises_nor_prints(capfd):
    """f_crush - f_min <= 2e-6 f_crush: the QP's shrunk force bounds crossed, OSQP printed its
    validation error to stdout and raised OSQPException from the constructor."""
    grasp = random_grasp(np.random.default_rng(3), 3)
    narrow = Grasp([c.replace(f_min=c.f_crush * (1 - 1e-7), f_nom=c.f_crush) for c in grasp.contacts], grasp.origin)
    planner = ForcePlanner(narrow, backend="qp:osqp")
    plan = planner.solve(np.zeros(6))
    assert plan.status in ("optimal", "optimal_inaccurate", "infeasible", "solver_error")
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_a_qp_solver_that_fails_its_setup_raises_a_graspopt_error(monkeypatch, capfd):
    import osqp

    from graspopt import SolverError

    def failing_setup(self, *args, **kwargs):
        raise osqp.OSQPException(1)

    monkeypatch.setattr(osqp.OSQP, "setup", failing_setup)
    with pytest.raises(SolverError, match="qp:osqp"):
        ForcePlanner(random_grasp(np.random.default_rng(4), 3), backend="qp:osqp")
