"""load_capacity (one SOCP) against independent formulations.

Two references, neither sharing code with graspopt's cone program:

- a bisection on feasibility, each step a phase-one problem in world-frame forces (its own cvxpy
  model: minimise the largest violation t of the limits; feasible iff t <= 0), with the joint
  torques from the hand's Jacobians (not Hand.torque_map);
- a bracket from linear programs (scipy's HiGHS): the tangential disks replaced by inscribed and
  circumscribed polygons give an inner and an outer capacity, s_inner <= s* <= s_outer.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

from graspopt import Contact, Grasp, Hand, InfeasibleGraspError, SolverError, Sphere, load_capacity
from graspopt.capacity import parse_direction
from graspopt.testing import random_grasp, random_unit

# ------------------------------------------------------------------ independent references


def _world_model(grasp: Grasp, jac: np.ndarray | None, limits: np.ndarray | None):
    """World-frame force variables and the violation t of every limit (phase one)."""
    k = len(grasp)
    f = cp.Variable((k, 3))
    m = cp.Variable(k)
    t = cp.Variable()
    cons = []
    for i, c in enumerate(grasp.contacts):
        n = c.normal
        f_n = f[i] @ n
        tangential = f[i] - f_n * n
        torsion = (c.mu / c.torsion) * cp.abs(m[i]) if c.is_soft else 0.0
        if not c.is_soft:
            cons.append(m[i] == 0)
        scale = c.f_crush
        cons += [cp.norm(tangential, 2) + torsion <= c.mu * f_n + c.mu * scale * t,
                 f_n <= c.f_crush + scale * t, f_n >= c.f_min - scale * t]
    tau = None
    if jac is not None and limits is not None:
        # tau = sum_i J_i^T [f_i; m_i n_i]  (the conventions' definition)
        tau = sum(jac[i].T @ cp.hstack([f[i], m[i] * grasp.contacts[i].normal]) for i in range(k))
        rows = np.isfinite(limits)
        cons.append(cp.abs(tau[rows]) <= limits[rows] * (1 + t))
    return f, m, t, cons


class _Violation:
    """Smallest relative violation t of the limits at which w can be balanced (<= 0: holdable).

    The wrench is a cvxpy Parameter, so a bisection compiles the problem once.
    """

    def __init__(self, grasp: Grasp, jac=None, limits=None) -> None:
        f, m, self.t, cons = _world_model(grasp, jac, limits)
        self.w = cp.Parameter(6)
        r = grasp.positions - grasp.origin
        moments = sum(cp.hstack([r[i, 1] * f[i, 2] - r[i, 2] * f[i, 1], r[i, 2] * f[i, 0] - r[i, 0] * f[i, 2],
                                 r[i, 0] * f[i, 1] - r[i, 1] * f[i, 0]]) + m[i] * c.normal
                      for i, c in enumerate(grasp.contacts))
        cons += [cp.sum(f, axis=0) + self.w[:3] == 0, moments + self.w[3:] == 0, self.t >= -1.0]
        self.problem = cp.Problem(cp.Minimize(self.t), cons)

    def __call__(self, w: np.ndarray) -> float:
        self.w.value = np.asarray(w, dtype=float)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # optimal_inaccurate is fine for a sign
            self.problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
        assert self.problem.status in ("optimal", "optimal_inaccurate"), self.problem.status
        return float(self.t.value)


def _violation(grasp: Grasp, w: np.ndarray, jac=None, limits=None) -> float:
    return _Violation(grasp, jac, limits)(w)


def bisection_capacity(grasp, direction, base=None, jac=None, limits=None, rtol=1e-8) -> float:
    """Largest s with base + s d holdable, by bisection on the phase-one violation."""
    base = np.zeros(6) if base is None else base
    violation = _Violation(grasp, jac, limits)
    assert violation(base) <= 1e-10
    lo, hi = 0.0, 1.0
    while violation(base + hi * direction) <= 0.0:
        lo, hi = hi, 2.0 * hi
        assert hi < 1e9
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if violation(base + mid * direction) <= 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def lp_capacity(grasp: Grasp, direction, base=None, *, inner: bool, sides: int = 64) -> float:
    """max s over a polygonal approximation of the limit surfaces (a linear program, HiGHS).

    Variables per contact: world force (3) and moment m (1); the tangential disk ||t|| <= r is
    replaced by u_k . t <= r cos(pi/sides) (inscribed polygon, inner) or u_k . t <= r (outer).
    """
    base = np.zeros(6) if base is None else base
    k = len(grasp)
    nv = 4 * k + 1  # [f_i (3), m_i] per contact, then s
    shrink = np.cos(np.pi / sides) if inner else 1.0
    a_ub, b_ub, a_eq = [], [], np.zeros((6, nv))
    bounds = [(None, None)] * (4 * k) + [(0, None)]
    for i, c in enumerate(grasp.contacts):
        n, t1, t2 = c.normal, c.frame[:, 0], c.frame[:, 1]
        col = slice(4 * i, 4 * i + 3)
        a_eq[:3, col] = np.eye(3)
        r = c.position - grasp.origin
        a_eq[3:, col] = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        a_eq[3:, 4 * i + 3] = n
        if not c.is_soft:
            bounds[4 * i + 3] = (0, 0)
        torsion = c.mu / c.torsion if c.is_soft else 0.0
        for ang in np.linspace(0, 2 * np.pi, sides, endpoint=False):
            u = np.cos(ang) * t1 + np.sin(ang) * t2
            for sign in (1.0, -1.0):
                row = np.zeros(nv)
                row[col] = u - shrink * c.mu * n  # u.f - shrink mu (n.f) + a |m| <= 0
                row[4 * i + 3] = sign * torsion
                a_ub.append(row)
                b_ub.append(0.0)
        row = np.zeros(nv)
        row[col] = n
        a_ub += [row, -row]
        b_ub += [c.f_crush, -c.f_min]
    a_eq[:, -1] = direction
    cost = np.zeros(nv)
    cost[-1] = -1.0
    res = linprog(cost, A_ub=np.array(a_ub), b_ub=b_ub, A_eq=a_eq, b_eq=-base, bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


# ------------------------------------------------------------------ random grasps, no hand

N_RANDOM = 30


def _feasible_case(rng: np.random.Generator):
    while True:
        k = int(rng.integers(2, 6))
        grasp = random_grasp(rng, k, passive=k > 2 and bool(rng.integers(2)))  # passive ones are limits too
        direction = np.concatenate([random_unit(rng), 0.03 * rng.normal(size=3)])
        base = np.concatenate([0.5 * rng.normal(size=3), 0.005 * rng.normal(size=3)])
        try:
            if _violation(grasp, base) <= -1e-6:
                return grasp, direction, base
        except AssertionError:
            continue


def test_capacity_matches_bisection_and_lp_bracket() -> None:
    rng = np.random.default_rng(1203)
    worst = 0.0
    for _ in range(N_RANDOM):
        grasp, d, base = _feasible_case(rng)
        result = load_capacity(grasp, d, base_wrench=base)
        ref = bisection_capacity(grasp, d, base)
        s_in = lp_capacity(grasp, d, base, inner=True)
        s_out = lp_capacity(grasp, d, base, inner=False)
        assert s_in * (1 - 1e-7) <= result.capacity <= s_out * (1 + 1e-7) + 1e-9
        assert result.capacity == pytest.approx(ref, rel=2e-6, abs=1e-8)
        worst = max(worst, abs(result.capacity - ref) / max(ref, 1e-9))
        plan = result.plan
        np.testing.assert_allclose(result.wrench, base + result.capacity * d)
        assert plan.equilibrium_residual() <= 1e-8 * (1 + np.abs(result.wrench).max())
        assert plan.is_slip_safe(tol=1e-7) and plan.within_force_limits(tol=1e-7)
        assert result.binding and result.binding[0].slack <= 1e-6
        assert result.status == "optimal" and result.certificate.check() and result.upper_bound_certificate.check()
        assert result.capacity * (1 - 1e-8) <= ref <= result.upper_bound * (1 + 1e-8)
    print(f"load_capacity vs bisection: worst relative difference {worst:.2e} on {N_RANDOM} grasps")
    assert worst < 2e-6


def test_binding_limit_is_the_one_that_matters() -> None:
    """Relaxing the reported limit by 5% raises the capacity (per the independent bisection)."""
    rng = np.random.default_rng(77)
    checked = 0
    while checked < 4:
        grasp, d, base = _feasible_case(rng)
        result = load_capacity(grasp, d, base_wrench=base)
        top = result.limit
        if top.kind == "f_min" and grasp.contacts[top.contact].f_min == 0.0:
            continue
        i = top.contact
        c = grasp.contacts[i]
        change = {"slip": {"mu": c.mu * 1.05}, "crush": {"f_crush": c.f_crush * 1.05},
                  "f_min": {"f_min": c.f_min * 0.95}}[top.kind]
        if "f_crush" not in change:
            change.setdefault("f_crush", c.f_crush)
        relaxed = Grasp([k.replace(**change) if j == i else k for j, k in enumerate(grasp.contacts)],
                        grasp.origin)
        assert bisection_capacity(relaxed, d, base, rtol=1e-7) > result.capacity * (1 + 1e-5)
        assert load_capacity(relaxed, d, base_wrench=base).capacity > result.capacity * (1 + 1e-5)
        checked += 1


def test_summary_and_json() -> None:
    rng = np.random.default_rng(8)
    grasp, d, base = _feasible_case(rng)
    result = load_capacity(grasp, d, base_wrench=base)
    data = json.loads(json.dumps(result.as_dict(), allow_nan=False))  # strict JSON: no Infinity
    assert data["capacity"] == pytest.approx(result.capacity)
    assert [b["kind"] for b in data["binding"]] == [b.kind for b in result.binding]
    assert len(data["normal_forces"]) == len(grasp)
    assert f"{result.capacity:.6g}" in result.summary() and result.limit.kind in result.summary()


def test_capacity_from_the_limit_load_is_zero() -> None:
    """Starting at the limit load, nothing more fits; starting halfway, the rest does."""
    rng = np.random.default_rng(21)
    grasp, d, base = _feasible_case(rng)
    full = load_capacity(grasp, d, base_wrench=base)
    at_limit = load_capacity(grasp, d, base_wrench=full.wrench)
    assert at_limit.capacity <= 1e-6 * full.capacity and at_limit.binding
    half = load_capacity(grasp, d, base_wrench=base + 0.5 * full.capacity * d)
    assert half.capacity == pytest.approx(0.5 * full.capacity, rel=1e-6)


def test_parse_direction() -> None:
    np.testing.assert_array_equal(parse_direction("+x"), [1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(parse_direction("-Z"), [0, 0, -1, 0, 0, 0])
    np.testing.assert_array_equal(parse_direction("mY"), [0, 0, 0, 0, 1, 0])
    np.testing.assert_array_equal(parse_direction(" 1, 2,3,0,0,-1e-3"), [1, 2, 3, 0, 0, -1e-3])
    for bad in ("+w", "--x", "1,2,3", "1,2,3,4,5,x", "nan,0,0,0,0,0", "1e400,0,0,0,0,0", "x" * 10000, None):
        with pytest.raises(ValueError, match="direction") as info:
            parse_direction(bad)  # type: ignore[arg-type]
        assert len(str(info.value)) < 300


def test_units_scale_with_the_direction() -> None:
    rng = np.random.default_rng(5)
    grasp, d, base = _feasible_case(rng)
    one = load_capacity(grasp, d, base_wrench=base).capacity
    assert load_capacity(grasp, 2.0 * d, base_wrench=base).capacity == pytest.approx(one / 2, rel=1e-6)


def test_rank_deficient_direction_has_zero_capacity() -> None:
    """Two opposed point contacts on the x axis cannot resist a moment about that axis."""
    kw = dict(mu=0.5, f_nom=1.0, f_crush=10.0, model="point")
    grasp = Grasp([Contact(position=(-0.05, 0, 0), normal=(1, 0, 0), **kw),
                   Contact(position=(0.05, 0, 0), normal=(-1, 0, 0), **kw)])
    twist = load_capacity(grasp, [0, 0, 0, 1.0, 0, 0])
    assert twist.capacity == pytest.approx(0.0, abs=1e-8)
    assert twist.limit.kind == "geometry"
    # along the axis one finger's crush limit binds: F_crush - f_min of the other = 10 N
    push = load_capacity(grasp, [1.0, 0, 0, 0, 0, 0])
    assert push.capacity == pytest.approx(10.0, rel=1e-7)
    assert {(b.kind, b.contact) for b in push.binding} >= {("crush", 1)}


def test_errors() -> None:
    rng = np.random.default_rng(9)
    grasp, d, base = _feasible_case(rng)
    with pytest.raises(ValueError, match="direction"):
        load_capacity(grasp, np.zeros(6))
    with pytest.raises(ValueError, match="direction"):
        load_capacity(grasp, [1.0, 2.0])
    with pytest.raises(ValueError, match="base_wrench"):
        load_capacity(grasp, d, base_wrench=[np.nan] * 6)
    with pytest.raises(ValueError, match="grasp"):
        load_capacity(None, d)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="hand"):
        load_capacity(grasp, d, hand="salisbury", q=[0.0])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="q"):
        load_capacity(grasp, d, q=[0.0])
    with pytest.raises(InfeasibleGraspError) as info:
        load_capacity(grasp, d, base_wrench=[1e4, 0, 0, 0, 0, 0])
    assert info.value.reason in ("crush", "friction", "degenerate_geometry")
    with pytest.raises(InfeasibleGraspError, match="no contacts"):
        load_capacity(Grasp([]), d)


# ------------------------------------------------------------------ with a hand's torque limits


@pytest.fixture(scope="module")
def salisbury_case():
    hand = Hand.salisbury()
    obj = Sphere([0.0, 0.0, 0.105], 0.03)
    q = hand.grasp_configuration(obj)
    grasp = hand.grasp(q, obj, mu=0.8, torsion=0.005, f_nom=1.0, f_crush=20.0, beta=0.01)
    return hand, q, grasp


def test_capacity_with_torque_limits_matches_bisection(salisbury_case) -> None:
    hand, q, grasp = salisbury_case
    jac = hand.contact_jacobians(q, grasp.positions)
    rng = np.random.default_rng(31)
    kinds = set()
    worst = 0.0
    for trial in range(8):
        d = np.concatenate([random_unit(rng), 0.02 * random_unit(rng)])
        free = load_capacity(grasp, d)
        # limits at 60% of the torques of the hand-free limit plan: the torque limits must bind
        tau = np.abs(hand.torque_map(q, grasp) @ free.plan.contact_vector)
        limits = np.where(tau > 1e-6, 0.6 * tau, 1.0) if trial % 2 == 0 else np.full(hand.nv, 100.0)
        tight = hand.with_torque_limits(limits)
        result = load_capacity(grasp, d, hand=tight, q=q)
        ref = bisection_capacity(grasp, d, jac=jac, limits=limits)
        assert result.capacity == pytest.approx(ref, rel=2e-6, abs=1e-8)
        worst = max(worst, abs(result.capacity - ref) / ref)
        assert result.capacity <= free.capacity * (1 + 1e-7)
        assert np.all(np.abs(result.plan.joint_torques) <= limits * (1 + 1e-7))
        assert result.status == "optimal" and result.certificate.check() and result.upper_bound_certificate.check()
        assert result.capacity * (1 - 1e-8) <= ref <= result.upper_bound * (1 + 1e-8)
        kinds |= {b.kind for b in result.binding}
        if result.limit.kind == "torque":
            assert result.limit.name == hand.dof_names[result.limit.joint]
            assert abs(result.plan.joint_torques[result.limit.joint]) == pytest.approx(
                limits[result.limit.joint], rel=1e-6)
    print(f"with torque limits: worst relative difference {worst:.2e} on 8 directions, binding kinds {kinds}")
    assert "torque" in kinds


@pytest.mark.parametrize("tiny", [-1e-320, 5e-324, 1e-300, 9e-13])
def test_a_direction_too_small_to_normalise_is_refused_by_name(tiny) -> None:
    """[0, 0, -1e-320, 0, 0, 0] returned status optimal, capacity inf and a NaN limit wrench."""
    grasp, _d, _base = _feasible_case(np.random.default_rng(9))
    with pytest.raises(ValueError, match=r"^direction=\[.*\]: must have a norm of at least 1e-12"):
        load_capacity(grasp, [0, 0, tiny, 0, 0, 0])
    at_least = load_capacity(grasp, [0, 0, -1e-12, 0, 0, 0])  # the smallest accepted: a finite capacity
    assert np.isfinite(at_least.capacity) and np.isfinite(at_least.wrench).all()


@pytest.mark.parametrize("bad", [np.array([0, 0, -1, 0, 0, 0], dtype=complex), np.array([0, 0, 1, 0, 0, 0], dtype=bool),
                                 np.array(["0", "0", "-1", "0", "0", "0"])])
def test_a_direction_of_other_than_real_numbers_is_refused_by_name(bad) -> None:
    grasp, _d, _base = _feasible_case(np.random.default_rng(9))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^direction=.*: must be real numbers, not "):
            load_capacity(grasp, bad)


def test_cli_capacity_along_a_subnormal_direction_is_an_input_error(tmp_path, capsys) -> None:
    from importlib.resources import files

    from graspopt.cli import main

    scene = tmp_path / "scene.toml"
    scene.write_text(files("graspopt").joinpath("data/demo.toml").read_text())
    assert main(["plan", str(scene), "--capacity=0,0,-1e-320,0,0,0"]) == 2
    out, err = capsys.readouterr()
    assert out == "" or "capacity: inf" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "must have a norm of at least" in lines[0], err


# ------------------------------------------------------------------ extreme parameters: closed forms

HALF_GAP = 0.05  # m: the opposed contacts sit at x = -HALF_GAP and x = +HALF_GAP


def _opposed(mu: float, f_crush: float, model: str = "point") -> Grasp:
    """Two opposed point contacts on the x axis, each pushing towards the other (origin between them).

    Contact may refuse a parameter as implausible (the accepted ranges may narrow): then the case is
    skipped, not failed."""
    kw = dict(mu=mu, f_nom=0.5 * f_crush, f_crush=f_crush, model=model)
    if model == "soft":
        kw["torsion"] = 0.005
    try:
        return Grasp([Contact(position=(-HALF_GAP, 0, 0), normal=(1, 0, 0), **kw),
                      Contact(position=(HALF_GAP, 0, 0), normal=(-1, 0, 0), **kw)])
    except ValueError as exc:
        pytest.skip(f"Contact refuses these parameters: {exc}")


def opposed_capacity(mu: float, f_crush: float, d) -> float:
    """s* of two opposed point contacts (f_min = 0) along d = [a, 0, c, 0, 0, b], by hand.

    f_n1 = f_n0 + s a (x balance); my balance splits the z load equally and the mz moment is a
    couple of tangential forces s b / (2 L) in y: both contacts carry |f_t| = s T, T =
    sqrt((b / 2L)^2 + (c / 2)^2).  The lighter contact slips first while the heavier one is at F_crush:
    s T = mu (F_crush - s |a|), so s* = mu F_crush / (T + mu |a|)."""
    a, _, c, _, _, b = d
    assert d[1] == d[3] == d[4] == 0
    t = math.hypot(b / (2 * HALF_GAP), c / 2)
    return mu * f_crush / (t + mu * abs(a))


EXTREMES = [  # (mu, F_crush, direction): the findings first, then extremes a hand can meet
    (1e12, 1e12, [0, 0, -1, 0, 0, 0]),        # Clarabel said "unbounded": SolverError
    (0.5, 1e12, [0, 0, 0, 0, 0, 1e-12]),      # 7.1e18 reported, 5e22 by hand
    (1e-12, 10.0, [0, 0, -1, 0, 0, 0]),       # 3.5e-13 "geometry" reported, 2e-11 by hand
    (1e-3, 10.0, [0, 0, -1, 0, 0, 0]),
    (10.0, 1e4, [0, 0, -1, 0, 0, 0]),
    (1e-3, 1e4, [1, 0, 0, 0, 0, 1e-6]),
    (0.5, 10.0, [1, 0, 0, 0, 0, 1e-6]),       # a force and a moment 1e6 times smaller
    (0.5, 10.0, [0, 0, 0, 0, 0, 1e-6]),       # a pure moment of 1e-6 N*m
    (10.0, 1e-2, [0, 0, -1e3, 0, 0, 1e-6]),
    (1e-3, 1e4, [-2, 0, -1e-3, 0, 0, 1e-4]),
]


@pytest.mark.parametrize(("mu", "f_crush", "d"), EXTREMES)
def test_extreme_parameters_match_the_closed_form_and_are_certified(mu, f_crush, d) -> None:
    grasp = _opposed(mu, f_crush)
    ref = opposed_capacity(mu, f_crush, d)
    result = load_capacity(grasp, d)
    assert result.capacity == pytest.approx(ref, rel=1e-6)
    kinds = {b.kind for b in result.binding}
    assert "slip" in kinds and "geometry" not in kinds, result.binding
    assert np.isfinite(result.wrench).all() and np.isfinite(result.plan.contact_vector).all()
    # the promise: capacity <= s* < upper_bound = capacity (1 + 1e-6) + 1e-9 load units
    assert result.status == "optimal" and result.reason is None and result.certified
    assert result.certificate.check() and result.upper_bound_certificate.check()
    assert result.capacity <= ref * (1 + 1e-9) and ref < result.upper_bound  # (1e-9: the plan's equilibrium)
    assert result.upper_bound <= result.capacity * (1 + 1e-6) + 1e-9 * result.load_unit * (1 + 1e-12)


def test_soft_contacts_twist_closed_form() -> None:
    """Two opposed soft contacts resist a moment about their axis by torsion alone: |m| <= K' f_n each, so
    with f_n at F_crush, s* = 2 K' F_crush (mu > 0 plays no part: the f_t vanish)."""
    for f_crush in (1e-2, 10.0, 1e4):
        result = load_capacity(_opposed(0.5, f_crush, "soft"), [0, 0, 0, 1.0, 0, 0])
        assert result.capacity == pytest.approx(2 * 0.005 * f_crush, rel=1e-6)
        assert result.certified and result.status == "optimal"
        assert {("crush", 0), ("crush", 1)} <= {(b.kind, b.contact) for b in result.binding}


def test_a_weak_contact_among_strong_ones_is_named_by_its_dual() -> None:
    """A contact 1e5 times weaker (mu F_crush) than the two others binds: reported by name, not "geometry".

    The strong pair lies on the x axis and cannot produce mx; the weak soft contact at (0, -L, 0) does, by
    its tangential f_z (mx = L |f_z|), so s* = L mu_w F_crush,w (the strong pair balances its forces)."""
    strong = dict(mu=1.0, f_nom=100.0, f_crush=1000.0, model="point")
    weak = dict(mu=0.1, f_nom=0.05, f_crush=0.1, torsion=0.005, model="soft")
    grasp = Grasp([Contact(position=(-HALF_GAP, 0, 0), normal=(1, 0, 0), **strong),
                   Contact(position=(HALF_GAP, 0, 0), normal=(-1, 0, 0), **strong),
                   Contact(position=(0, -HALF_GAP, 0), normal=(0, 1, 0), **weak)])
    result = load_capacity(grasp, [0, 0, 0, 1.0, 0, 0])
    assert result.capacity == pytest.approx(HALF_GAP * 0.1 * 0.1, rel=1e-6) and result.certified
    assert {("slip", 2), ("crush", 2)} <= {(b.kind, b.contact) for b in result.binding}


# ------------------------------------------------------------------ the two certificates


def _full_rank_case(rng: np.random.Generator, scales):
    """A holdable random case whose grip transform has full rank (bisection's reference needs every
    direction to be producible), with a direction of the given (force, moment) scales."""
    while True:
        grasp, _d, base = _feasible_case(rng)
        sv = np.linalg.svd(grasp.G, compute_uv=False)
        if sv[-1] > 1e-6 * sv[0]:
            force, moment = scales
            return grasp, np.concatenate([force * random_unit(rng), moment * random_unit(rng)]), base


DIRECTION_SCALES = [(1.0, 0.0), (1.0, 1e-6), (0.0, 1e-6), (1e3, 1e-2), (1.0, 0.03), (1e-3, 1.0)]


@pytest.mark.long
def test_certificates_on_random_grasps_match_bisection() -> None:
    """On 120 random grasps (graspopt.testing) and directions whose force and moment parts differ by up
    to 1e6: both certificates proven and re-checked, and the independent bisection lands in the proven
    bracket [capacity, upper_bound)."""
    rng = np.random.default_rng(4242)
    worst = 0.0
    for trial in range(120):
        grasp, d, base = _full_rank_case(rng, DIRECTION_SCALES[trial % len(DIRECTION_SCALES)])
        result = load_capacity(grasp, d, base_wrench=base)
        assert result.status == "optimal", result.reason
        assert result.certificate.check() and result.upper_bound_certificate.check()
        ref = bisection_capacity(grasp, d, base, rtol=1e-10)
        # the bisection's own accuracy: its phase-one solves (1e-11) and its rtol
        assert result.capacity * (1 - 1e-8) <= ref <= result.upper_bound * (1 + 1e-8), (trial, result.capacity, ref)
        worst = max(worst, abs(result.capacity - ref) / ref)
    print(f"certified capacity vs bisection: worst relative difference {worst:.2e} on 120 grasps")


def test_the_checked_plan_holds_the_capacity_strictly() -> None:
    """The plan of the certificate: equilibrium at base + capacity d, every limit met with no tolerance, and
    re-checking it from its numbers gives the same; a plan moved outside a limit is not proven."""
    grasp, d, base = _feasible_case(np.random.default_rng(3))
    result = load_capacity(grasp, d, base_wrench=base)
    cert = result.certificate
    assert cert.proven and cert.check() and cert.slack >= 0.0
    np.testing.assert_array_equal(result.plan.contact_vector, cert.contact_vector)
    plan = result.plan
    f_min = np.array([c.f_min for c in grasp.contacts])
    f_crush = np.array([c.f_crush for c in grasp.contacts])
    assert np.all(plan.margins >= 0) and np.all(plan.normal_forces >= f_min) and np.all(plan.normal_forces <= f_crush)
    assert plan.equilibrium_residual() <= 1e-9 * (1 + np.abs(result.wrench).max())
    # the binding contact pushed 1e-6 of F_crush harder along its normal: beyond a limit, or unbalanced
    top = result.limit
    moved = cert.contact_vector.copy()
    moved[grasp.offsets[top.contact] + 2] += 1e-6 * grasp.contacts[top.contact].f_crush
    broken = dataclasses.replace(cert, contact_vector=moved)
    assert not broken.check()


def test_the_farkas_certificate_is_of_the_upper_bound() -> None:
    """The upper certificate is about the load base + upper_bound d (its b), proven and re-checked, and the
    upper bound lies at most 1e-6 (+ 1e-9 load units) above the capacity."""
    grasp, d, base = _feasible_case(np.random.default_rng(11))
    result = load_capacity(grasp, d, base_wrench=base)
    farkas = result.upper_bound_certificate
    assert farkas.proven and farkas.check() and farkas.reasons
    np.testing.assert_array_equal(-farkas.conic.b[:6], base + result.upper_bound * d)
    assert result.capacity < result.upper_bound <= result.capacity * (1 + 1e-6) + 1e-9 * result.load_unit * (1 + 1e-12)
    # the bisection's reference agrees that the upper bound is beyond the grasp and the capacity is not
    violation = _Violation(grasp)
    assert violation(base + result.upper_bound * d) > 0 >= violation(base + result.capacity * (1 - 1e-7) * d)


# ------------------------------------------------------------------ refusals


def _solver_returning(monkeypatch, change):
    """load_capacity's Clarabel call with its answer changed by ``change(status, z, y)``."""
    import graspopt.capacity as capacity

    real = capacity._clarabel_solve

    def solve(a, b, cones):
        return change(*real(a, b, cones))

    monkeypatch.setattr(capacity, "_clarabel_solve", solve)


def test_a_capacity_that_is_not_finite_is_refused_without_an_optimal_status(monkeypatch) -> None:
    """A solver answer whose load scale is inf is refused: SolverError with status "solver_error" (the
    refusal used to carry the solver's "optimal"), and a message that says what to try."""
    def infinite(status, z, y):
        z = z.copy()
        z[-1] = np.inf
        return status, z, y

    _solver_returning(monkeypatch, infinite)
    grasp, d, base = _feasible_case(np.random.default_rng(9))
    with pytest.raises(SolverError) as info:
        load_capacity(grasp, d, base_wrench=base)
    assert info.value.status == "solver_error"
    assert "bring them closer" in str(info.value) and "report it" in str(info.value)


def test_unbounded_is_a_solver_failure_that_says_so(monkeypatch) -> None:
    """No grasp has an unbounded capacity (every F_crush is finite); a solver that says so has failed."""
    _solver_returning(monkeypatch, lambda status, z, y: ("unbounded", z, y))
    grasp, d, base = _feasible_case(np.random.default_rng(9))
    with pytest.raises(SolverError, match="unbounded, which no grasp is") as info:
        load_capacity(grasp, d, base_wrench=base)
    assert info.value.status == "unbounded"


def test_an_uncertified_answer_is_optimal_inaccurate_with_its_reason(monkeypatch) -> None:
    """An exact answer 1e-5 beyond the optimum, and no inner program (its solve fails): no plan holds that
    load, so the lower certificate fails and the status says so instead of "optimal"."""
    calls = []

    def second_fails(status, z, y):
        calls.append(status)
        if len(calls) == 1:
            z = z.copy()
            z[-1] *= 1 + 1e-5
            return status, z, y
        return "solver_error", z, y

    _solver_returning(monkeypatch, second_fails)
    grasp, d, base = _feasible_case(np.random.default_rng(9))
    result = load_capacity(grasp, d, base_wrench=base)
    assert result.status == "optimal_inaccurate" and not result.certified
    assert result.reason.startswith("the plan at the capacity is not strictly inside every limit")
    assert result.upper_bound_certificate.proven  # the other proof still holds
    assert np.isfinite(result.capacity) and np.isfinite(result.wrench).all()


def _demo_scene(tmp_path):
    from importlib.resources import files

    scene = tmp_path / "scene.toml"
    scene.write_text(files("graspopt").joinpath("data/demo.toml").read_text())
    return scene


def test_cli_capacity_prints_its_proof(tmp_path, capsys) -> None:
    from graspopt.cli import main

    scene = _demo_scene(tmp_path)
    assert main(["plan", str(scene), "--capacity=-z"]) == 0
    out = capsys.readouterr().out
    proof = next(line for line in out.splitlines() if line.startswith("proof:"))
    assert proof.startswith("proof: optimal, certified: a checked plan holds ")
    assert main(["plan", str(scene), "--capacity=-z", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "optimal" and data["certified"] is True and data["reason"] is None
    assert data["capacity"] < data["upper_bound"] <= data["capacity"] * (1 + 1e-6) + 1e-9 * data["load_unit"] * 1.01
    assert data["certificate"]["proven"] and data["upper_bound_certificate"]["proven"]
    assert data["proof"] == proof.removeprefix("proof: ")


def test_cli_capacity_refusal_exits_non_zero(tmp_path, capsys, monkeypatch) -> None:
    from graspopt.cli import main

    _solver_returning(monkeypatch, lambda status, z, y: ("user_limit", z, y))
    assert main(["plan", str(_demo_scene(tmp_path)), "--capacity=-z"]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert "no load capacity (solver_error)" in captured.err and "'user_limit'" in captured.err
