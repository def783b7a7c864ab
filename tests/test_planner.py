"""plan_forces and solve_single_finger against independent formulations and closed forms."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import pytest

from graspopt import Contact, Grasp, InfeasibleGraspError, analytic, plan_forces, solve_single_finger
from graspopt.testing import random_contact, random_grasp, random_wrench


def independent_minmax(grasp: Grasp, wrench: np.ndarray, floors: np.ndarray | None = None
                       ) -> tuple[float, float] | None:
    """The min-max problem written in world coordinates, with cvxpy's own inv_pos.

    Shares no code with the planner: forces are world 3-vectors, the normal and
    tangential parts are projections, eq. 10 / eq. 2 are written out literally.
    inv_pos(d) is poorly conditioned when d is far from 1, so the problem is
    solved twice, the second time as inv_pos(d / s) / s with s = d from the first.
    Returns the optimum and the objective evaluated at the solution (an upper
    bound on the optimum), or None when infeasible.  ``floors`` (per contact, N): the slip
    distances are kept at least that far from zero (the planner's own floors, which near the
    load limit move the optimum).
    """
    s = np.ones(len(grasp))
    # the first solve only finds the scales: at 1e-8, since unscaled inv_pos can stop Clarabel
    # short of 1e-10 (a contact 1e-4 N from slip beside one at F_crush)
    for tol in (1e-8, 1e-10):
        result = _independent_minmax(grasp, wrench, s, tol, floors)
        if result is None:
            return None
        value, at_solution, d = result
        s = np.maximum(d, 1e-9)
    return value, at_solution


def world_minmax_model(grasp: Grasp, wrench: np.ndarray, s: np.ndarray, floors: np.ndarray | None = None,
                       jac: list[np.ndarray] | None = None, limits: np.ndarray | None = None):
    """The min-max problem in world coordinates (eq. 3 with eq. 10 / eq. 2 written out literally), each
    inv_pos scaled by its slack ``s``; ``floors`` (per contact, slip distances); with ``jac`` (per contact,
    the fingertip Jacobian) |tau| <= ``limits``, tau = sum_i J_i' [f_i; m_i n_i].

    Returns (problem, f, m, the slacks d_i, the equilibrium constraints, the moment expression)."""
    k = len(grasp)
    f = cp.Variable((k, 3))
    m = cp.Variable(k)
    o = grasp.origin
    cons = []
    moment = wrench[3:]
    t = cp.Variable()
    margins = []
    for i, c in enumerate(grasp.contacts):
        r = c.position - o
        moment = moment + cp.hstack([r[1] * f[i, 2] - r[2] * f[i, 1], r[2] * f[i, 0] - r[0] * f[i, 2],
                                     r[0] * f[i, 1] - r[1] * f[i, 0]]) + m[i] * c.normal
        f_n = f[i] @ c.normal
        f_t = cp.norm((np.eye(3) - np.outer(c.normal, c.normal)) @ f[i], 2)
        if c.model == "soft":
            K = c.torsion
            d = K * c.mu * f_n - c.mu * cp.abs(m[i]) - K * f_t
            N = np.sqrt(K**2 + c.mu**2 + K**2 * c.mu**2)
        else:
            cons.append(m[i] == 0)
            d = c.mu * f_n - f_t
            N = np.sqrt(c.mu**2 + 1)
        margins.append(d)
        floor = 0.0 if floors is None else float(floors[i]) * N  # d is N times the slip distance
        cons += [d >= floor, f_n >= c.f_min, f_n <= c.f_crush]
        slip = c.beta * N / s[i] * cp.inv_pos(d / s[i]) if c.beta > 0 else 0.0
        if c.active:
            cons.append(c.alpha * cp.abs(f_n - c.f_nom) + slip <= t)
        elif c.beta > 0:  # a passive contact: its slip term alone
            cons.append(slip <= t)
    equilibrium = [cp.sum(f, axis=0) + wrench[:3] == 0, moment == 0]
    cons += equilibrium
    if jac is not None:
        tau = sum(jac[i].T @ cp.hstack([f[i], m[i] * grasp.contacts[i].normal]) for i in range(k))
        rows = np.isfinite(limits)
        cons.append(cp.abs(tau[rows]) <= limits[rows])
    return cp.Problem(cp.Minimize(t), cons), f, m, margins, equilibrium, moment


def _independent_minmax(grasp, wrench, s, tol, floors=None):
    # the reference's own "inaccurate" warnings: its value is checked against ours anyway
    prob, f, m, margins, _equilibrium, _moment = world_minmax_model(grasp, wrench, s, floors)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        return None
    assert prob.status in ("optimal", "optimal_inaccurate"), prob.status
    return float(prob.value), true_objective(grasp, f.value, m.value), np.array([float(d.value) for d in margins])


def true_objective(grasp: Grasp, f: np.ndarray, m: np.ndarray) -> float:
    """max eps_i evaluated literally (eq. 3 with eq. 10 / eq. 2) at world forces f, moments m."""
    worst = 0.0
    for i, c in enumerate(grasp.contacts):
        f_n = f[i] @ c.normal
        f_t = np.linalg.norm(f[i] - f_n * c.normal)
        if c.model == "soft":
            K = c.torsion
            d = K * c.mu * f_n - c.mu * abs(m[i]) - K * f_t
            N = np.sqrt(K**2 + c.mu**2 + K**2 * c.mu**2)
        else:
            d, N = c.mu * f_n - f_t, np.sqrt(c.mu**2 + 1)
        slip = c.beta * N / d if c.beta > 0 else 0.0
        if c.active:
            worst = max(worst, c.alpha * abs(f_n - c.f_nom) + slip)
        elif c.beta > 0:  # passive: the slip term alone
            worst = max(worst, slip)
    return worst


def check_plan(plan, grasp, wrench):
    assert plan.equilibrium_residual() <= 1e-6
    assert plan.is_slip_safe()
    assert plan.within_force_limits(tol=1e-7)
    # world forces are consistent with the local figures
    for i, c in enumerate(grasp.contacts):
        assert np.isclose(plan.forces_world[i] @ c.normal, plan.normal_forces[i], atol=1e-9)
        assert np.allclose(plan.moments_world[i], plan.torsional_moments[i] * c.normal)


@pytest.mark.parametrize("seed", range(40))
def test_minmax_matches_independent_formulation(seed):
    rng = np.random.default_rng(seed)
    k = 2 + seed % 5
    model = [None, "soft", "point"][seed % 3]
    grasp = random_grasp(rng, k, model=model, passive=seed % 4 == 0)
    wrench = random_wrench(rng)
    reference = independent_minmax(grasp, wrench)
    if reference is None:
        with pytest.raises(InfeasibleGraspError):
            plan_forces(grasp, wrench)
        return
    plan = plan_forces(grasp, wrench)
    check_plan(plan, grasp, wrench)
    model_value, value_at_solution = reference
    # the reference's optimum, and its value evaluated at its own solution (an upper
    # bound on the optimum, looser when its inv_pos cones end up poorly conditioned)
    assert plan.objective == pytest.approx(model_value, rel=1e-6, abs=1e-8)
    assert plan.objective <= value_at_solution * (1 + 1e-6) + 1e-8
    assert plan.info["unique"]


def test_most_random_grasps_are_feasible():
    # guard for the test above: it must mostly exercise the feasible branch
    feasible = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        grasp = random_grasp(rng, 2 + seed % 5, model=[None, "soft", "point"][seed % 3], passive=seed % 4 == 0)
        feasible += independent_minmax(grasp, random_wrench(rng)) is not None
    assert feasible >= 28


def test_plan_is_unique_and_continuous_in_the_wrench():
    rng = np.random.default_rng(7)
    grasp = random_grasp(rng, 4, model="soft")
    w = random_wrench(rng, force=1.0)
    base = plan_forces(grasp, w)
    again = plan_forces(grasp, w.copy())
    assert np.allclose(base.contact_vector, again.contact_vector, atol=1e-6)
    steps = [1e-3, 1e-4]
    jumps = []
    for h in steps:
        near = plan_forces(grasp, w + h * np.array([1, -1, 0.5, 0.01, 0.0, -0.01]))
        jumps.append(np.abs(near.contact_vector - base.contact_vector).max())
    # Lipschitz-like: a 10x smaller perturbation gives a much smaller change
    assert jumps[1] < 0.3 * jumps[0] + 1e-6
    assert jumps[0] < 1.0


def test_passive_contacts_are_safe_but_not_in_objective():
    rng = np.random.default_rng(3)
    grasp = random_grasp(rng, 3, model="soft", passive=True)
    plan = plan_forces(grasp, random_wrench(rng, force=1.0))
    assert not grasp.contacts[-1].active
    assert plan.objective == pytest.approx(plan.epsilon[:2].max(), rel=1e-12)
    assert plan.margins[-1] >= 0


def test_alternative_objectives_are_worse_at_minmax_but_better_at_their_own():
    rng = np.random.default_rng(5)
    grasp = random_grasp(rng, 4, model="soft")
    w = random_wrench(rng, force=1.0)
    plans = {o: plan_forces(grasp, w, objective=o) for o in ("minmax", "sum", "min_normal")}
    for p in plans.values():
        check_plan(p, grasp, w)
    assert plans["minmax"].objective <= plans["sum"].objective * (1 + 1e-6)
    assert plans["minmax"].objective <= plans["min_normal"].objective * (1 + 1e-6)
    assert plans["sum"].epsilon.sum() <= plans["minmax"].epsilon.sum() * (1 + 1e-6)
    total = {o: p.normal_forces.sum() for o, p in plans.items()}
    assert total["min_normal"] <= min(total.values()) * (1 + 1e-6)


def test_single_finger_against_closed_form_random_cases():
    rng = np.random.default_rng(11)
    worst = 0.0
    regimes = set()
    for _ in range(220):
        c = random_contact(rng)
        c = c.replace(beta=float(rng.choice([0.0, 1e-3, 1e-2, 0.1, 1.0, 5.0])))
        load = float(rng.uniform(0.0, 0.8 * c.mu * c.f_crush))
        m = float(rng.uniform(-1, 1) * 0.3 * c.torsion * c.f_nom) if c.is_soft else 0.0
        if c.is_soft:
            want = analytic.optimal_normal_force_3d(load, m, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom,
                                                    f_crush=c.f_crush, alpha=c.alpha, beta=c.beta, f_min=c.f_min)
        else:
            want = analytic.optimal_normal_force_2d(load, mu=c.mu, f_nom=c.f_nom, f_crush=c.f_crush,
                                                    alpha=c.alpha, beta=c.beta, f_min=c.f_min)
        got = solve_single_finger(c, load, m)
        regimes.add(analytic.regime(mu=c.mu, f_nom=c.f_nom, alpha=c.alpha, beta=c.beta, torsion=c.torsion))
        err = abs(got.normal_force - want) / want
        worst = max(worst, err)
        assert err <= 1e-5, (c, load, m, got, want)
    assert regimes == {"a", "b", "c"}
    print(f"single finger vs closed form: max relative error {worst:.2e}")


def _closed_form(c, load, m=0.0):
    if c.is_soft:
        return float(analytic.optimal_normal_force_3d(load, m, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom,
                                                      f_crush=c.f_crush, alpha=c.alpha, beta=c.beta, f_min=c.f_min))
    return float(analytic.optimal_normal_force_2d(load, mu=c.mu, f_nom=c.f_nom, f_crush=c.f_crush, alpha=c.alpha,
                                                  beta=c.beta, f_min=c.f_min))


def test_single_finger_agrees_with_eq5_at_the_extremes_of_its_ranges():
    """solve_single_finger against eq. 5 / eq. 11 on a grid of the extremes Contact accepts (alpha, beta,
    F_crush, mu, K' at both ends of their physical ranges, _validate.RANGES; loads at rest, mid-cone, 1%
    inside, on and 1% beyond the slip limit at F_crush; combinations the slip-term rule refuses are left out):
    the same f_n to 1e-5 relative, crush_limited where the closed form is F_crush below its unclipped
    f_n^, slipping exactly where F_crush itself is not inside the limit; the plan's margin is the contact's."""
    base = dict(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, f_nom=1.0, f_crush=10.0, alpha=1.0, beta=0.1)
    from graspopt._validate import RANGES

    lo, hi = {k: r.low for k, r in RANGES.items()}, {k: r.high for k, r in RANGES.items()}
    changes = [{}, {"alpha": hi["alpha"]}, {"alpha": lo["alpha"]}, {"beta": hi["beta"]}, {"beta": lo["beta"]},
               {"beta": 0.0}, {"alpha": 0.0}, {"f_crush": hi["f_crush"]},
               {"f_crush": hi["f_crush"], "f_nom": hi["f_nom"]},
               {"f_crush": lo["f_crush"], "f_nom": 0.05}, {"mu": hi["mu"]}, {"mu": lo["mu"]},
               {"alpha": hi["alpha"], "beta": lo["beta"]}, {"alpha": lo["alpha"], "beta": hi["beta"]},
               {"f_crush": hi["f_crush"], "alpha": lo["alpha"]}, {"f_crush": hi["f_crush"], "beta": hi["beta"]},
               {"torsion": hi["torsion"]}, {"torsion": lo["torsion"]}]
    worst, seen = 0.0, {"crush": 0, "slip": 0, "inside": 0}
    refused = 0
    for model in ("point", "soft"):
        for change in changes:
            kw = {**base, "model": model, "torsion": 0.005 if model == "soft" else None, **change}
            if model == "point" and "torsion" in change:
                continue
            try:
                c = Contact(**kw)
            except ValueError as exc:  # only the slip-term rule may refuse a grid point
                assert "slip term" in str(exc), exc
                refused += 1
                continue
            for frac in (0.0, 0.5, 0.99, 1.0, 1.01):
                load = frac * c.mu * c.f_crush * (0.5 if c.is_soft else 1.0)
                m = 0.5 * frac * c.torsion * c.f_crush if c.is_soft else 0.0
                if max(load, m) > 1e12:
                    continue
                want = _closed_form(c, load, m)
                got = solve_single_finger(c, load, m)
                err = abs(got.normal_force - want) / want
                worst = max(worst, err)
                assert err <= 1e-5, (kw, load, m, got, want)
                slips = not float(c.slip_margin(c.f_crush, load, m)) > (0.0 if c.beta > 0 else -1e-300)
                assert got.slipping == slips, (kw, load, got)
                if not slips:
                    # the law without the crush limit (analytic takes an F_crush beyond Contact's range)
                    free = SimpleNamespace(is_soft=c.is_soft, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom, f_crush=1e12,
                                           alpha=c.alpha, beta=c.beta, f_min=c.f_min)
                    unclipped = _closed_form(free, load, m)
                    if abs(unclipped - c.f_crush) > 1e-9 * c.f_crush:  # (f_n^ = F_crush: both flags are right)
                        assert got.crush_limited == (unclipped > c.f_crush), (kw, load, got, unclipped)
                    assert got.margin == float(c.slip_margin(got.normal_force, load, m)) and got.margin >= 0
                seen["slip" if slips else "crush" if got.crush_limited else "inside"] += 1
    assert min(seen.values()) >= 5 and refused <= 6, (seen, refused)
    print(f"single finger vs eq. 5 at the extremes: max relative error {worst:.2e}, {seen}, {refused} refused")


def test_single_finger_crush_limited_and_slipping():
    c = Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, torsion=0.01, f_nom=1.0, f_crush=10.0, beta=0.1)
    limited = solve_single_finger(c, 4.8)  # f_n^ above F_crush but F_crush still holds
    assert limited.crush_limited and not limited.slipping
    assert limited.normal_force == pytest.approx(10.0)
    slipping = solve_single_finger(c, 6.0)  # even F_crush slips
    assert slipping.slipping and slipping.crush_limited and slipping.normal_force == 10.0
    assert slipping.margin < 0 and np.isinf(slipping.epsilon)
    relaxed = solve_single_finger(c, 0.5)
    assert not relaxed.crush_limited and relaxed.margin > 0


def test_single_finger_on_the_crush_slip_corner_does_not_raise():
    # f_t exactly mu F_crush: only F_crush itself is not slipping, and with beta > 0
    # even it has zero margin; found by a notebook grid (it used to raise SolverError)
    c = Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, model="point", f_nom=1.0, f_crush=10.0, beta=0.2)
    result = solve_single_finger(c, 5.0)
    assert result.normal_force == 10.0 and result.crush_limited and result.slipping


def test_single_finger_tangent_vector_and_bad_input():
    c = Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, model="point", f_nom=1.0, f_crush=10.0, beta=0.1)
    assert solve_single_finger(c, [0.6, 0.8]).normal_force == pytest.approx(solve_single_finger(c, 1.0).normal_force)
    with pytest.raises(ValueError, match="f_t"):
        solve_single_finger(c, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="m="):
        solve_single_finger(c, 1.0, np.nan)


def pinch(mu=0.5, f_crush=20.0, model="soft"):
    kw = dict(mu=mu, f_nom=1.0, f_crush=f_crush, model=model, torsion=0.01 if model == "soft" else None, beta=0.01)
    return Grasp([Contact(position=[0.05, 0, 0], normal=[-1, 0, 0], **kw),
                  Contact(position=[-0.05, 0, 0], normal=[1, 0, 0], **kw)])


def test_pinch_closed_form():
    # Two opposed soft fingers carrying weight W along z: by symmetry each carries W/2
    # by friction, with no moment.  Each finger is then the single-finger problem with a
    # shared f_n, and min-max equals the single-finger eps with f_t = W/2.
    g = pinch()
    W = 3.0
    plan = plan_forces(g, [0, 0, -W, 0, 0, 0])
    c = g.contacts[0]
    f_star = analytic.optimal_normal_force_3d(W / 2, 0.0, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom,
                                              f_crush=c.f_crush, alpha=c.alpha, beta=c.beta)
    eps_star = analytic.error_figure_3d(f_star, W / 2, 0.0, mu=c.mu, torsion=c.torsion, f_nom=c.f_nom,
                                        alpha=c.alpha, beta=c.beta)
    assert plan.objective == pytest.approx(eps_star, rel=1e-6)
    # eps is flat at its minimum (eps - eps* ~ (f_n - f_n*)^2), so the second stage's
    # 5e-7 slack on the level lets f_n move by ~sqrt(5e-7) relative, towards F_nom
    assert plan.normal_forces == pytest.approx([f_star, f_star], rel=2e-3)
    assert np.all(plan.normal_forces <= f_star * (1 + 1e-9))
    assert np.abs(plan.forces_world[:, 2]).tolist() == pytest.approx([W / 2, W / 2], rel=1e-6)


def test_infeasible_reasons():
    with pytest.raises(InfeasibleGraspError, match="no contacts") as e:
        plan_forces(Grasp([]), np.zeros(6))
    assert e.value.reason == "no_contacts"
    # crush: a heavy load with fragile contacts
    with pytest.raises(InfeasibleGraspError, match="F_crush") as e:
        plan_forces(pinch(f_crush=5.0), [0, 0, -8.0, 0, 0, 0])
    assert e.value.reason == "crush" and e.value.details["contacts"] == [0, 1]
    # degenerate: two point contacts cannot resist a moment about their common axis
    with pytest.raises(InfeasibleGraspError, match="degenerate geometry") as e:
        plan_forces(pinch(model="point"), [0, 0, 0, 0.1, 0, 0])
    assert e.value.reason == "degenerate_geometry" and e.value.details["rank"] == 5
    assert e.value.grasp is not None


def test_friction_reason_when_contacts_cannot_push():
    # one finger below the object cannot hold it against an upward pull
    g = Grasp([Contact(position=[0, 0, -0.05], normal=[0, 0, 1], mu=0.5, torsion=0.01, f_nom=1.0, f_crush=20.0)])
    with pytest.raises(InfeasibleGraspError, match="friction") as e:
        plan_forces(g, [0, 0, 2.0, 0, 0, 0])
    assert e.value.reason in ("friction", "degenerate_geometry")


@pytest.mark.parametrize("wrench", [[0, 0, 1], [0, 0, 0, 0, 0, np.nan], "abc", [0] * 7])
def test_bad_wrench(wrench):
    with pytest.raises(ValueError, match="wrench"):
        plan_forces(pinch(), wrench)


def test_bad_objective():
    with pytest.raises(ValueError, match="objective"):
        plan_forces(pinch(), np.zeros(6), objective="max")  # type: ignore[arg-type]


def test_near_slip_grasp_plan_meets_its_bound():
    """Benchmark grasp 353 (seed 0): stage one's plan had true max eps 2.9e6 for a bound of
    t* = 173 (a slip margin of ~1e-8 N magnified by beta N / d); plan_forces re-solves with
    balanced cones, and the plan then meets its bound and ForcePlanner's independent optimum."""
    from graspopt.bench.cases import quality_case
    from graspopt.force_planner import ForcePlanner

    seeds = np.random.default_rng(0).integers(0, 2**63, size=3)
    rng = np.random.default_rng(seeds[2])  # the benchmark's quality stream
    for i in range(354):
        grasp, wrench = quality_case(rng, i)
    plan = plan_forces(grasp, wrench)
    assert plan.info.get("rebalanced")
    assert plan.objective <= plan.info["stage_one"] * (1 + 1e-6) + 1e-9
    other = ForcePlanner(grasp).solve(wrench)
    assert plan.objective == pytest.approx(other.objective, rel=1e-6)
    assert plan.is_slip_safe() and plan.equilibrium_residual() < 1e-6


@pytest.mark.parametrize("planner", ["plan_forces", "native", "clarabel"])
def test_passive_contacts_keep_the_margin_the_model_promises(planner):
    """A passive contact with beta > 0 counts by its slip term beta N / d in the max, so no plan leaves
    it closer to slip than d >= beta N / t: it sat a rounding error from slipping before (most passive
    contacts of random grasps within 1e-6 of their scale)."""
    from graspopt.force_planner import ForcePlanner

    rng = np.random.default_rng(77)
    checked = 0
    for _ in range(20):
        grasp = random_grasp(rng, int(rng.integers(3, 6)), passive=True)
        passive = [i for i, c in enumerate(grasp.contacts) if not c.active and c.beta > 0]
        if not passive:
            continue
        w = random_wrench(rng, force=1.0, moment=0.01)
        try:
            plan = plan_forces(grasp, w) if planner == "plan_forces" else ForcePlanner(grasp, backend=planner).solve(w)
        except InfeasibleGraspError:
            continue
        if plan.status != "optimal":
            continue
        for i in passive:
            c = grasp.contacts[i]
            # the margin is eq. 10's / eq. 2's distance d, its slip term beta / d <= t
            assert plan.margins[i] >= c.beta / plan.objective * (1 - 1e-6), (i, plan.margins[i])
            assert plan.epsilon[i] <= plan.objective * (1 + 1e-6)
        checked += 1
    assert checked >= 5
