"""The analytic-law baseline: closed form per finger, smallest correction back to equilibrium."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import Contact, Grasp, InfeasibleGraspError, analytic, plan_forces
from graspopt.baseline import analytic_law_normal_forces, analytic_law_plan
from graspopt.testing import random_grasp, random_wrench


def pinch(model: str = "soft", *, beta: float = 0.03, alpha: float = 1.0, f_crush: float = 30.0,
          mu: float = 0.6, torsion: float = 0.005, active: tuple[bool, bool] = (True, True)) -> Grasp:
    """Two identical opposed fingers on the x axis, 5 cm from the origin, pushing inwards."""
    contacts = [
        Contact(position=[sx * 0.05, 0.0, 0.0], normal=[-sx, 0.0, 0.0], mu=mu,
                torsion=torsion if model == "soft" else None, f_nom=2.0, f_crush=f_crush,
                f_min=0.1, alpha=alpha, beta=beta, model=model, active=act)
        for sx, act in zip((1.0, -1.0), active, strict=True)
    ]
    return Grasp(contacts)


def feasible(plan) -> bool:
    return bool(np.isfinite(plan.objective) and plan.is_slip_safe(0.0) and plan.within_force_limits()
                and plan.equilibrium_residual() < 1e-9)


@pytest.mark.parametrize("beta", [0.0, 0.003, 0.3])
@pytest.mark.parametrize("load", [(0.0, 0.0, -3.0, 0.0, 0.0, 0.0), (0.0, 1.0, -2.0, 0.0, 0.0, 0.0),
                                  (0.0, 0.0, -2.0, 0.02, 0.0, 0.0), (0.0, 0.0, 0.0, -0.03, 0.0, 0.0)])
def test_symmetric_pinch_equals_the_closed_form_soft(beta, load):
    """Identical opposed fingers share the load equally, so the law's normal forces are an
    internal force: the projection leaves them alone and the plan is the paper's closed form."""
    grasp = pinch("soft", beta=beta)
    w = np.array(load)
    plan = analytic_law_plan(grasp, w)
    assert plan.info["converged"] and plan.status == "converged"
    assert plan.equilibrium_residual() < 1e-12
    f_t = np.hypot(*plan.tangential_forces.T)
    np.testing.assert_allclose(f_t, np.linalg.norm(w[:3]) / 2.0 * np.ones(2), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.abs(plan.torsional_moments), abs(w[3]) / 2.0, atol=1e-12)
    c = grasp.contacts[0]
    expected = analytic.optimal_normal_force_3d(
        f_t[0], abs(w[3]) / 2.0, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom, f_crush=c.f_crush,
        alpha=c.alpha, beta=c.beta, f_min=c.f_min)
    np.testing.assert_allclose(plan.normal_forces, expected, rtol=1e-12)
    assert plan.info["law_residual"] < 1e-10
    assert plan.objective_name == "analytic_law"


@pytest.mark.parametrize("beta", [0.0, 0.03])
def test_symmetric_pinch_equals_the_closed_form_point(beta):
    grasp = pinch("point", beta=beta)
    w = np.array([0.0, 1.5, -2.5, 0.0, 0.0, 0.0])
    plan = analytic_law_plan(grasp, w)
    c = grasp.contacts[0]
    f_t = np.hypot(1.5, -2.5) / 2.0
    expected = analytic.optimal_normal_force_2d(f_t, mu=c.mu, f_nom=c.f_nom, f_crush=c.f_crush,
                                                alpha=c.alpha, beta=c.beta, f_min=c.f_min)
    assert plan.info["converged"]
    np.testing.assert_allclose(plan.normal_forces, expected, rtol=1e-12)
    np.testing.assert_allclose(plan.torsional_moments, 0.0)
    if beta == 0.0:  # regime a: on the slip line (or at F_nom when the load is light)
        assert np.all(plan.margins >= -1e-12)


def test_crush_limited_law_is_reported_as_slipping_not_hidden():
    grasp = pinch("soft", beta=0.03, f_crush=5.0)
    plan = analytic_law_plan(grasp, [0.0, 0.0, -8.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(plan.normal_forces, 5.0)
    assert not plan.is_slip_safe()
    assert np.isinf(plan.objective)
    with pytest.raises(InfeasibleGraspError):
        plan_forces(grasp, [0.0, 0.0, -8.0, 0.0, 0.0, 0.0])


def test_passive_contact_gets_the_beta_zero_law():
    grasp = pinch("soft", beta=0.3, active=(True, False))
    a, p = grasp.contacts
    f_n = analytic_law_normal_forces(grasp, [1.0, 1.0], [0.001, 0.001])
    np.testing.assert_allclose(f_n[0], analytic.optimal_normal_force_3d(
        1.0, 0.001, mu=a.mu, torsion=a.torsion, f_nom=a.f_nom, f_crush=a.f_crush, alpha=a.alpha,
        beta=a.beta, f_min=a.f_min))
    np.testing.assert_allclose(f_n[1], max(p.f_nom, 1.0 / p.mu + 0.001 / p.torsion))


@pytest.mark.parametrize("seed", range(12))
def test_equilibrium_at_convergence_random_grasps(seed):
    rng = np.random.default_rng(1000 + seed)
    grasp = random_grasp(rng, 2 + seed % 7, model=[None, "soft", "point"][seed % 3], passive=seed % 4 == 0)
    w = random_wrench(rng)
    plan = analytic_law_plan(grasp, w, max_iter=2000)
    assert plan.equilibrium_residual() < 1e-9 * (1.0 + np.abs(plan.contact_vector).max())
    assert plan.info["equilibrium_residual"] == pytest.approx(plan.equilibrium_residual())
    if plan.info["converged"]:
        again = analytic_law_plan(grasp, w, max_iter=2000, anderson=0)
        assert again.equilibrium_residual() < 1e-9 * (1.0 + np.abs(again.contact_vector).max())


def test_most_random_grasps_converge_and_plain_repetition_agrees():
    converged = agree = both = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        grasp = random_grasp(rng, 2 + seed % 7, model=[None, "soft", "point"][seed % 3])
        w = random_wrench(rng)
        fast = analytic_law_plan(grasp, w, max_iter=200)
        converged += fast.info["converged"]
        plain = analytic_law_plan(grasp, w, max_iter=5000, anderson=0)
        if fast.info["converged"] and plain.info["converged"]:
            both += 1
            # plain repetition contracts slowly: its error is ~ tol / (1 - rate)
            agree += np.abs(fast.contact_vector - plain.contact_vector).max() < 1e-4
    assert converged >= 34
    assert agree >= both - 2


def test_non_convergence_is_reported():
    rng = np.random.default_rng(5)
    grasp = random_grasp(rng, 7, model="soft")
    plan = analytic_law_plan(grasp, random_wrench(rng), max_iter=1)
    assert plan.info["iterations"] == 1
    assert not plan.info["converged"]
    assert plan.status == "not_converged"
    assert plan.info["law_residual"] > 0.0
    assert plan.equilibrium_residual() < 1e-9  # still balanced: every round ends with the projection


@pytest.mark.parametrize("seed", range(30))
def test_minmax_planner_is_never_worse_than_a_feasible_baseline(seed):
    """Optimality: the baseline's plan is a feasible point of the min-max problem whenever it is
    slip-safe, within [f_min, F_crush] and balanced, so the planner's optimum is no larger."""
    rng = np.random.default_rng(2000 + seed)
    grasp = random_grasp(rng, 2 + seed % 7, model=[None, "soft", "point"][seed % 3], passive=seed % 5 == 0)
    w = random_wrench(rng, force=1.5, moment=0.015)
    base = analytic_law_plan(grasp, w, max_iter=500)
    try:
        plan = plan_forces(grasp, w)
    except InfeasibleGraspError:
        assert not feasible(base)
        return
    if feasible(base):
        assert plan.objective <= base.objective * (1.0 + 1e-6) + 1e-8
    else:
        assert not base.is_slip_safe(0.0) or not base.within_force_limits() or np.isinf(base.objective)


def test_enough_feasible_baselines_for_the_property_to_bite():
    count = 0
    for seed in range(30):
        rng = np.random.default_rng(2000 + seed)
        grasp = random_grasp(rng, 2 + seed % 7, model=[None, "soft", "point"][seed % 3],
                             passive=seed % 5 == 0)
        count += feasible(analytic_law_plan(grasp, random_wrench(rng, force=1.5, moment=0.015),
                                            max_iter=500))
    assert count >= 8


def test_metrics_and_bad_input():
    grasp = pinch("soft")
    w = [0.0, 0.0, -3.0, 0.0, 0.0, 0.0]
    raw = analytic_law_plan(grasp, w, metric="raw")
    assert raw.info["metric"] == "raw" and raw.equilibrium_residual() < 1e-12
    with pytest.raises(ValueError):
        analytic_law_plan(grasp, w, metric="l1")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        analytic_law_plan(grasp, w, max_iter=0)
    with pytest.raises(ValueError):
        analytic_law_plan(grasp, [1.0, 2.0])
    with pytest.raises(ValueError):
        analytic_law_plan(grasp, w, anderson=-1)
