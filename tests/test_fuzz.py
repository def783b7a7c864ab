"""Fuzzing the non-solver public API.

Every constructor and function here gets hostile input (NaN, inf, 10**400, strings, None,
nested lists, wrong shapes, huge and tiny magnitudes) and plausible input.  Two properties:

- only documented exceptions escape: ValueError (naming the field) or a GraspOptError; per-tick
  ``step`` methods raise nothing at all; no RuntimeWarning reaches the console (an overflow the
  code handles is silenced where it happens: a loop run with ``-W error`` must not die of it);
- every accepted input gives a result that passes an independent check (a unit normal parallel to
  the input, the closed form against a brute-force 1-D minimisation, G c against the wrench summed
  contact by contact, a sensor reading estimated back to its contact...).

The planners (plan_forces, ForcePlanner, solve_single_finger) are fuzzed with the solver work.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

import graspopt as go
from graspopt import analytic as A
from graspopt import sensing as S
from graspopt.control import AdaptiveGrip, NormalForceController
from graspopt.exceptions import GraspOptError
from graspopt.status import STATUSES

#: a long battery (`python -m pytest --full`, tests/conftest.py), run with every RuntimeWarning an error
pytestmark = [pytest.mark.long, pytest.mark.filterwarnings("error::RuntimeWarning")]

# Deterministic in the suite (the same examples every run, so a shared CI run never fails at
# random); GRASPOPT_FUZZ_EXAMPLES=1500 explores with fresh random examples (41,774 calls in 53 s,
# all passing, when this was written).
_EXPLORE = int(os.environ.get("GRASPOPT_FUZZ_EXAMPLES", "0"))
FUZZ = settings(max_examples=_EXPLORE or 80, deadline=None, derandomize=not _EXPLORE,
                suppress_health_check=[HealthCheck.too_slow])
LAW = settings(max_examples=2 * _EXPLORE or 300, deadline=None, derandomize=not _EXPLORE)
CALLS: Counter[str] = Counter()
ESCAPED: list[str] = []
#: the least number of hostile and plausible calls the whole module makes
MIN_CALLS = 5000


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    calls = sum(v for k, v in CALLS.items() if ":" not in k)
    refused = sum(v for k, v in CALLS.items() if k.endswith(":refused"))
    checks = {k: v for k, v in CALLS.items() if k.startswith("check:")}
    print(f"\nfuzz: {calls} calls of {len([k for k in CALLS if ':' not in k])} entry points, {refused} refused "
          f"with a documented exception; independent checks run: {checks}")
    # the battery's size is part of its promise (measured when the module runs whole, not with -k)
    if len([k for k in CALLS if ":" not in k]) >= 20:
        assert calls >= MIN_CALLS, f"the fuzz battery made {calls} calls, fewer than its {MIN_CALLS}"


def documented(label: str, fn):
    """Call fn; return its result, or None when it raised a documented exception."""
    CALLS[label] += 1
    try:
        return fn()
    except (ValueError, GraspOptError) as exc:
        CALLS[label + ":refused"] += 1
        assert str(exc), f"{label}: an exception without a message"
        return None


# --------------------------------------------------------------------------- strategies

huge_ints = st.integers(min_value=-(10**400), max_value=10**400)
any_float = st.floats(allow_nan=True, allow_infinity=True)
wide = st.floats(min_value=1e-300, max_value=1e300) | st.floats(min_value=-1e300, max_value=-1e-300)
junk_scalar = st.one_of(any_float, huge_ints, st.none(), st.booleans(), st.text(max_size=3),
                        st.complex_numbers(allow_nan=False, max_magnitude=10), st.just(object()))
vec3 = st.lists(st.one_of(wide, st.just(0.0)), min_size=3, max_size=3)
junk_vector = st.one_of(junk_scalar, vec3, st.lists(junk_scalar, max_size=4),
                        st.lists(st.lists(any_float, max_size=3), max_size=3))
log_uniform = st.floats(min_value=-3.0, max_value=3.0).map(lambda e: 10.0**e)


def maybe(valid, junk=junk_scalar):
    """Mostly valid values, some hostile ones."""
    return st.one_of(valid, valid, valid, junk)


def one_bad(valid: dict, junk: dict | None = None):
    """A dict of valid values with, half of the time, one field replaced by a hostile one: so
    both the refusals (one rule broken at a time) and the accepted results get exercised."""
    junk = junk or {}
    keys = sorted(valid)

    def spoil(args):
        values, key, bad = args
        if key is not None:
            values = {**values, key: bad[key]}
        return values

    return st.tuples(st.fixed_dictionaries(valid), st.none() | st.sampled_from(keys),
                     st.fixed_dictionaries({k: junk.get(k, junk_scalar) for k in keys})).map(spoil)


# --------------------------------------------------------------------------- Contact, Grasp

log_wide = st.floats(min_value=-13.0, max_value=13.0).map(lambda e: 10.0**e)  # straddles [1e-12, 1e12]
contact_kwargs = one_bad({
    "position": st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    "normal": st.tuples(st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(-300, 300)).map(
        lambda t: (np.array(t[0]) * 10.0 ** t[1]).tolist()),
    "mu": log_wide, "f_nom": st.floats(0.0, 1.0), "f_crush": st.floats(1.0, 1e3) | log_wide,
    "torsion": log_wide, "f_min": st.just(0.0) | st.floats(0.0, 1.0),
    "alpha": st.just(0.0) | log_wide, "beta": st.just(0.0) | log_wide,
    "model": st.sampled_from(["soft", "point"]), "active": st.booleans(),
}, {"position": junk_vector, "normal": junk_vector,
    "model": st.one_of(st.text(max_size=4), st.none(), st.integers()),
    "active": st.one_of(st.none(), st.integers(), st.text(max_size=2))})


def _check_contact(c: go.Contact, kw: dict) -> None:
    n_in = np.array(kw["normal"], dtype=float)
    n_in = n_in / np.abs(n_in).max()  # exact scaling: no overflow, direction unchanged
    assert abs(np.linalg.norm(c.normal) - 1.0) < 4e-16
    assert np.linalg.norm(np.cross(c.normal, n_in)) <= 1e-15 * np.linalg.norm(n_in) and c.normal @ n_in > 0
    frame = c.frame
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-15)
    assert np.linalg.det(frame) > 0 and np.allclose(frame[:, 2], c.normal, rtol=0, atol=3e-16)
    assert c.mu == float(kw["mu"]) and c.f_crush == float(kw["f_crush"]) and c.model == kw["model"]
    assert 0.0 <= c.f_min <= c.f_nom <= c.f_crush and c.mu > 0
    for value in (c.mu, c.f_crush):
        assert go.contact.MIN_MAGNITUDE <= value <= go.contact.MAX_MAGNITUDE
    k = c.torsion if c.is_soft else None
    expected = math.hypot(k, c.mu, k * c.mu) if k is not None else math.hypot(c.mu, 1.0)
    assert c.slip_norm == pytest.approx(expected, rel=1e-15)  # finite: the magnitudes were bounded


@FUZZ
@given(kw=contact_kwargs)
def test_contact(kw: dict) -> None:
    c = documented("Contact", lambda: go.Contact(**kw))
    if c is not None:
        CALLS["check:contact"] += 1
        _check_contact(c, kw)


@FUZZ
@given(scale=st.floats(min_value=-300, max_value=300), d=st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_contact_normal_of_any_length(scale: float, d: list[float]) -> None:
    """A non-unit normal of any finite length (1e-300..1e300) normalises to its direction."""
    v = np.array(d) * 10.0**scale
    kw = dict(position=(0, 0, 0), normal=v.tolist(), mu=0.5, f_nom=1.0, f_crush=5.0, torsion=0.01, model="soft")
    c = documented("Contact.normal", lambda: go.Contact(**kw))
    if np.linalg.norm(np.array(d)) * 10.0**scale >= 1e-12 and np.abs(d).max() > 0:
        assert c is not None, "a finite normal of length >= 1e-12 must be accepted"
    if c is not None:
        CALLS["check:contact"] += 1
        _check_contact(c, kw)


def _contacts(rng: np.random.Generator, k: int) -> list[go.Contact]:
    out = []
    for _ in range(k):
        soft = bool(rng.integers(2))
        out.append(go.Contact(position=rng.normal(size=3) * 0.05, normal=rng.normal(size=3), mu=0.5,
                              f_nom=1.0, f_crush=10.0, torsion=0.01 if soft else None,
                              model="soft" if soft else "point"))
    return out


@FUZZ
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 5), junk=junk_vector, which=st.integers(0, 3))
def test_grasp(seed: int, k: int, junk, which: int) -> None:
    rng = np.random.default_rng(seed)
    contacts = _contacts(rng, k)
    origin = rng.normal(size=3) * 0.01
    args = [(contacts, origin), (junk, origin), (contacts, junk), (contacts + [junk], origin)][which]
    g = documented("Grasp", lambda: go.Grasp(*args))
    if g is None:
        return
    # independent: G c is the sum of each contact's force and (p - o) x f + m n
    c = rng.normal(size=g.n_vars)
    total = np.zeros(6)
    for contact, piece in zip(g.contacts, g.split(c), strict=True):
        f = contact.frame @ piece[:3]
        total[:3] += f
        total[3:] += np.cross(contact.position - g.origin, f) + (piece[3] * contact.normal if contact.is_soft else 0)
    CALLS["check:grip_transform"] += 1
    np.testing.assert_allclose(g.G @ c, total, atol=1e-12)
    w = documented("Grasp.particular_solution", lambda: g.particular_solution(junk))
    if w is not None:
        assert w.shape == (g.n_vars,)


# --------------------------------------------------------------------------- analytic

def _brute_force_optimum(f_t, m, mu, k, f_nom, f_crush, f_min, alpha, beta) -> float:
    """min of eq. 3 over the admissible f_n (bounded Brent), eps written out here."""
    norm = math.hypot(k, mu, k * mu) if k else math.hypot(mu, 1.0)

    def margin(f):
        return (k * mu * f - mu * abs(m) - k * abs(f_t)) / norm if k else (mu * f - abs(f_t)) / norm

    def eps(f):
        d = float(margin(f))  # a Python float: beta / d is inf, not a NumPy overflow warning, for d ~ 1e-310
        if d < 0 or (d == 0 and beta > 0):
            return math.inf
        return alpha * abs(f - f_nom) + (beta / d if beta > 0 else 0.0)

    boundary = abs(f_t) / mu + (abs(m) / k if k else 0.0)
    lo = max(f_min, boundary)
    if lo >= f_crush:
        return f_crush, eps
    with np.errstate(over="ignore", invalid="ignore"):  # (the reference's own arithmetic, f_crush up to ~1e308)
        grid = np.linspace(lo, f_crush, 2001)
        values = [eps(f) for f in grid]
        i = int(np.argmin(values))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = minimize_scalar(eps, bounds=(a, b), method="bounded", options={"xatol": 1e-13 * max(1.0, b)})
    return min([grid[i], res.x, lo, f_crush], key=eps), eps


def assert_as_good(f: float, ref: float, eps) -> None:
    """The law's f_n is at least as good (eq. 3) as the brute-force minimiser, and admissible."""
    e_law, e_ref = eps(f), eps(ref)
    assert math.isfinite(e_law), (f, ref)
    assert e_law <= e_ref + 1e-9 * (1.0 + abs(e_ref)), (f, e_law, ref, e_ref)


law_params = one_bad({
    "f_t": st.floats(-30, 30), "m": st.floats(-0.2, 0.2), "mu": st.floats(0.05, 3.0),
    "torsion": st.floats(0.001, 0.05), "f_nom": st.floats(0.0, 10.0),
    "f_crush": st.floats(1.0, 50.0), "f_min": st.floats(0.0, 1.0),
    "alpha": st.floats(0.0, 5.0), "beta": st.sampled_from([0.0, 1e-4, 0.01, 0.3]) | st.floats(0, 1),
    "soft": st.booleans(),
}, {"soft": st.booleans()})


@LAW
@given(p=law_params)
def test_closed_form_vs_brute_force(p: dict) -> None:
    kw = {key: p[key] for key in ("mu", "f_nom", "f_crush", "f_min", "alpha", "beta")}
    if p["soft"]:
        f = documented("optimal_normal_force_3d",
                       lambda: A.optimal_normal_force_3d(p["f_t"], p["m"], torsion=p["torsion"], **kw))
    else:
        f = documented("optimal_normal_force_2d", lambda: A.optimal_normal_force_2d(p["f_t"], **kw))
    if f is None:
        return
    f = float(f)
    k = float(p["torsion"]) if p["soft"] else 0.0
    m = float(p["m"]) if p["soft"] else 0.0
    args = (float(p["f_t"]), m, float(p["mu"]), k, float(p["f_nom"]), float(p["f_crush"]), float(p["f_min"]),
            float(p["alpha"]), float(p["beta"]))
    if not math.isfinite(args[5]):  # no crush limit: the brute force needs a finite interval holding the optimum
        assert args[7] > 0.0, "alpha = 0 without a crush limit has no finite optimum: the law must refuse it"
        # beyond f_nom + eps(f1) / alpha every f_n is worse than f1, a point inside the limit surface
        boundary = abs(args[0]) / args[2] + (abs(m) / k if k else 0.0)
        f1 = max(args[6], boundary) + 1.0
        _, eps = _brute_force_optimum(*args[:5], f1, *args[6:])
        args = (*args[:5], max(f1, args[4]) + eps(f1) / args[7], *args[6:])
    ref, eps = _brute_force_optimum(*args)
    assert float(p["f_min"]) <= f <= float(p["f_crush"])
    boundary = abs(args[0]) / args[2] + (abs(m) / k if k else 0.0)
    state = documented("classify_contact", lambda: A.classify_contact(
        f, args[0], mu=args[2], f_crush=args[5], f_min=args[6], m=m, torsion=k if k else None))
    if ref < args[5] and boundary < args[5]:
        # reachable optimum: the law is there (the flat minimum: 1e-6 relative in f_n), never slipping
        CALLS["check:closed_form_vs_brute_force"] += 1
        assert_as_good(f, ref, eps)
        assert state != A.ContactState.SLIPPING


@FUZZ
@given(f_n=maybe(st.floats(0, 20)), f_t=maybe(st.floats(-10, 10)), mu=maybe(st.floats(0.05, 3)),
       f_nom=maybe(st.floats(0, 10)), alpha=maybe(st.floats(0, 5)), beta=maybe(st.floats(0, 1)))
def test_error_figure_2d(f_n, f_t, mu, f_nom, alpha, beta) -> None:
    eps = documented("error_figure_2d",
                     lambda: A.error_figure_2d(f_n, f_t, mu=mu, f_nom=f_nom, alpha=alpha, beta=beta))
    if eps is None:
        return
    d = mu * f_n - abs(f_t)
    if d > 0:
        expected = alpha * abs(f_n - f_nom) + beta * math.sqrt(mu * mu + 1) / d
        assert float(eps) == pytest.approx(expected, rel=1e-9)
    elif d < 0:
        assert float(eps) == math.inf


@FUZZ
@given(mu=maybe(st.floats(0.05, 3)), f_nom=maybe(st.floats(0, 10)), alpha=maybe(st.floats(0, 5)),
       beta=maybe(st.floats(0, 1)), torsion=maybe(st.none() | st.floats(0.001, 0.05)))
def test_regime(mu, f_nom, alpha, beta, torsion) -> None:
    r = documented("regime", lambda: A.regime(mu=mu, f_nom=f_nom, alpha=alpha, beta=beta, torsion=torsion))
    if r is None:
        return
    # independent: the at-rest optimum of the closed form reaches F_nom exactly in regime b
    if r == "a":
        assert beta == 0
        return
    at_rest = (A.optimal_normal_force_3d(0.0, 0.0, mu=mu, torsion=torsion, f_nom=f_nom, f_crush=np.inf,
                                         alpha=alpha, beta=beta) if torsion is not None else
               A.optimal_normal_force_2d(0.0, mu=mu, f_nom=f_nom, f_crush=np.inf, alpha=alpha, beta=beta))
    # exact: both evaluate the same offset sqrt(beta/alpha / sin phi); b iff it is <= F_nom
    assert (float(at_rest) == float(f_nom)) == (r == "b"), (float(at_rest), r)


@FUZZ
@given(f_n=junk_vector, f_t=junk_vector, mu=junk_vector)
def test_kernels_refuse_non_numbers(f_n, f_t, mu) -> None:
    """The evaluation kernels do not check finiteness (NaN propagates, documented) but only ValueError
    escapes for input that is not numbers."""
    out = documented("slip_margin_2d", lambda: A.slip_margin_2d(f_n, f_t, mu))
    if out is not None:
        assert isinstance(out, np.ndarray | np.floating)
        # where every input is finite, the distance in x87 extended precision (range 1e4932: no overflow of
        # mu f_n) wherever it is a float
        fn, ft, m = np.broadcast_arrays(*(np.asarray(v, dtype=float).astype(np.longdouble) for v in (f_n, f_t, mu)))
        with np.errstate(over="ignore", invalid="ignore"):
            ref = (m * fn - abs(ft)) / np.sqrt(m * m + 1)
        check = np.isfinite(fn) & np.isfinite(ft) & np.isfinite(m) & (abs(ref) < np.finfo(float).max)
        got = np.broadcast_to(np.asarray(out, dtype=float), ref.shape)
        assert np.allclose(got[check], ref[check].astype(float), rtol=1e-12, atol=1e-300), (f_n, f_t, mu, out)


# --------------------------------------------------------------------------- control

@FUZZ
@given(gain=maybe(st.floats(0, 5)), lo=maybe(st.floats(-5, 5)), hi=maybe(st.floats(0, 30)),
       ff_gain=maybe(st.floats(0, 2)), ff_bias=maybe(st.floats(-1, 1)),
       ticks=st.lists(st.tuples(junk_scalar | st.floats(-50, 50), junk_scalar | st.floats(-50, 50)), max_size=6))
def test_normal_force_controller(gain, lo, hi, ff_gain, ff_bias, ticks) -> None:
    ctrl = documented("NormalForceController", lambda: NormalForceController(
        gain, f_a_min=lo, f_a_max=hi, ff_gain=ff_gain, ff_bias=ff_bias))
    if ctrl is None:
        return
    for f_set, f_meas in ticks:
        CALLS["NormalForceController.step"] += 1
        out = ctrl.command(f_set, f_meas)  # must not raise
        assert ctrl.f_a_min <= out.force <= ctrl.f_a_max and math.isfinite(out.force)
        if not out.bad_set_point and not out.open_loop:
            expected = ff_gain * float(f_set) + ff_bias + gain * (float(f_set) - float(f_meas))
            assert out.force == pytest.approx(min(hi, max(lo, expected)), rel=1e-12, abs=1e-12)


tick = st.tuples(st.floats(0, 30), st.floats(-30, 30) | st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
                 st.floats(-0.1, 0.1), st.none() | st.booleans())
bad_tick = st.tuples(junk_scalar, junk_vector, junk_scalar, junk_scalar)


@FUZZ
@given(kw=contact_kwargs, ticks=st.lists(st.tuples(tick, bad_tick, st.none() | st.integers(0, 3)).map(
    lambda t: tuple(t[1][i] if i == t[2] else t[0][i] for i in range(4))), max_size=6))
def test_adaptive_grip(kw: dict, ticks) -> None:
    contact = documented("Contact", lambda: go.Contact(**kw))
    if contact is None:
        contact = go.Contact(position=(0, 0, 0), normal=(0, 0, 1), mu=0.6, f_nom=1.0, f_crush=12.0, torsion=0.005)
    grip = documented("AdaptiveGrip", lambda: AdaptiveGrip(contact))
    assert grip is not None
    for tick in ticks:
        CALLS["AdaptiveGrip.step"] += 1
        cmd = grip.step(*tick)  # must not raise
        assert contact.f_min <= cmd.set_point <= contact.f_crush
        assert grip.controller.f_a_min <= cmd.command <= grip.controller.f_a_max
        if cmd.ok:
            # independent: the set-point minimises eq. 3 at the sensed load (within the crush limit)
            ft = float(np.hypot(*tick[1])) if np.size(tick[1]) == 2 else abs(float(np.reshape(tick[1], ())))
            k = contact.torsion if contact.is_soft else 0.0
            m = float(tick[2]) if contact.is_soft else 0.0
            ref, eps = _brute_force_optimum(ft, m, contact.mu, k or 0.0, contact.f_nom, contact.f_crush,
                                            contact.f_min, contact.alpha, contact.beta)
            if ref < contact.f_crush:
                CALLS["check:adaptive_grip_vs_brute_force"] += 1
                assert_as_good(cmd.set_point, ref, eps)


# --------------------------------------------------------------------------- sensing, hand, capacity

@FUZZ
@given(tip_kw=one_bad({"radius": st.floats(0.005, 0.03), "center": st.lists(st.floats(-0.05, 0.05), min_size=3,
                                                                             max_size=3)}, {"center": junk_vector}),
       point=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
       push=st.floats(0.1, 10), shear=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
       force=junk_vector, moment=junk_vector)
def test_sphere_tip_roundtrip(tip_kw, point, push, shear, force, moment) -> None:
    tip = documented("SphereTip", lambda: S.SphereTip(**tip_kw))
    if tip is None:
        return
    est = documented("estimate_contacts", lambda: S.estimate_contacts(tip, force, moment))
    if est is not None:
        # each row is either a contact on the surface, no contact, or refused (NaN), never a wrong point
        for valid, touch, pt in zip(np.atleast_1d(est.valid), np.atleast_1d(est.in_contact),
                                    np.atleast_2d(est.point), strict=True):
            if valid and touch:
                CALLS["check:estimate_on_surface"] += 1
                assert abs(float(tip.implicit(pt))) <= 1e-9 * (tip.radius + np.linalg.norm(tip.center))
            elif not valid:
                assert np.all(np.isnan(pt))
    u = np.array(point)
    if np.linalg.norm(u) < 1e-3:
        return
    n = u / np.linalg.norm(u)
    p = tip.center + tip.radius * n
    t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    # n: the tip's outward normal = the object's inward one, along which the finger pushes
    f = push * n + shear[0] * push * t1 + shear[1] * push * t2
    reading = documented("sensor_reading", lambda: S.sensor_reading(p, n, f))
    assert reading is not None
    est = documented("estimate_contact", lambda: S.estimate_contact(tip, *reading))
    if est is not None and est.in_contact:
        CALLS["check:sensing_roundtrip"] += 1
        # the moment c x f of a sensor far from its tip carries |c| / r times the rounding error
        cond = 1.0 + np.linalg.norm(tip.center) / tip.radius
        np.testing.assert_allclose(est.point, p, atol=1e-13 * cond * (1 + np.abs(p).max()))
        np.testing.assert_allclose(est.normal_force, push, rtol=1e-12 * cond)


@FUZZ
@given(radius=maybe(st.floats(0.005, 0.03)), length=maybe(st.floats(0.005, 0.05)), axis=maybe(vec3, junk_vector),
       fn=junk_vector | st.lists(st.floats(0, 10), min_size=3, max_size=8), ft=junk_vector, drop=maybe(st.floats(0, 1)))
def test_capsule_tip_and_friction_estimate(radius, length, axis, fn, ft, drop) -> None:
    tip = documented("CapsuleTip", lambda: S.CapsuleTip(radius, length, axis=axis))
    if tip is not None:
        assert abs(np.linalg.norm(tip.axis) - 1.0) < 1e-15
    mu = documented("friction_coefficient_from_slip", lambda: S.friction_coefficient_from_slip(fn, ft, drop=drop))
    if mu is not None:
        rows = np.atleast_2d(np.asarray(ft, dtype=float)).reshape(len(fn), -1)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # (the check's own ratios)
            ratio = np.array([math.hypot(*row) for row in rows]) / np.asarray(fn, dtype=float)
        assert mu > 0 and np.any(np.isclose(ratio, mu, rtol=1e-12))


@pytest.fixture(scope="module")
def salisbury() -> go.Hand:
    return go.Hand.salisbury()


@FUZZ
@given(fingertips=junk_vector | st.lists(st.text(max_size=3), max_size=3), radii=junk_vector,
       limits=junk_vector, q=junk_vector, obj=junk_scalar)
def test_hand_wrong_types(salisbury, fingertips, radii, limits, q, obj) -> None:
    documented("Hand", lambda: go.Hand(salisbury.model, fingertips, 0.01))
    h = documented("Hand", lambda: go.Hand(salisbury.model, list(salisbury.fingertip_frames), radii))
    if h is not None:
        assert h.fingertip_radii.shape == (3,) and np.all(h.fingertip_radii > 0)
    documented("Hand.with_torque_limits", lambda: salisbury.with_torque_limits(limits))
    documented("Hand.fingertip_positions", lambda: salisbury.fingertip_positions(q))
    documented("Hand.grasp_configuration", lambda: salisbury.grasp_configuration(obj))
    documented("Sphere", lambda: go.Sphere(q, obj))
    documented("Box", lambda: go.Box(q, limits, radii))
    documented("Cylinder", lambda: go.Cylinder(q, limits, obj, 0.1))
    q0 = salisbury.q_home
    documented("Hand.from_urdf", lambda: go.Hand.from_urdf(obj, fingertips))
    documented("Hand.contact_jacobian", lambda: salisbury.contact_jacobian(q0, obj, q))
    documented("Hand.contact_jacobians", lambda: salisbury.contact_jacobians(q0, q))
    documented("Hand.wrench_torques", lambda: salisbury.wrench_torques(q0, np.zeros((3, 3)), q, radii))
    documented("Hand.joint_torques", lambda: salisbury.joint_torques(q0, obj))
    documented("Hand.torque_map", lambda: salisbury.torque_map(q0, obj))
    documented("Hand.gravity_torques", lambda: salisbury.gravity_torques(q0, q))
    documented("Hand.clip", lambda: salisbury.clip(q))
    documented("Hand.finger_index", lambda: salisbury.finger_index(obj))


@FUZZ
@given(seed=st.integers(0, 2**16), junk=junk_vector, scalar=junk_scalar)
def test_grasp_and_tip_methods(seed: int, junk, scalar) -> None:
    rng = np.random.default_rng(seed)
    g = go.Grasp(_contacts(rng, 3))
    documented("Grasp.split", lambda: g.split(junk))
    documented("Grasp.world_wrenches", lambda: g.world_wrenches(junk))
    documented("Grasp.local_vector", lambda: g.local_vector(junk, junk))
    documented("Grasp.internal_forces", lambda: g.internal_forces(scalar))
    documented("Grasp.from_arrays", lambda: go.Grasp.from_arrays(junk, junk, g.contacts[0]))
    documented("Grasp.from_arrays", lambda: go.Grasp.from_arrays(g.positions, g.normals, scalar))
    documented("Contact.replace", lambda: g.contacts[0].replace(mu=scalar))
    tip = S.SphereTip(0.01)
    normal = documented("SphereTip.normal", lambda: tip.normal(junk))
    if normal is not None and np.isfinite(normal).all():  # a direction, whatever the magnitude of the point
        assert np.allclose(np.linalg.norm(np.reshape(normal, (-1, 3)), axis=1), 1.0, rtol=1e-12)
    documented("SphereTip.implicit", lambda: tip.implicit(junk))
    documented("SphereTip.sample_surface", lambda: tip.sample_surface(scalar))
    documented("CapsuleTip.sample_surface", lambda: S.CapsuleTip(0.01, 0.02).sample_surface(scalar, rng=scalar))
    documented("EllipsoidTip", lambda: S.EllipsoidTip([0.01, 0.01, 0.02], rotation=junk))
    documented("estimate_contacts", lambda: S.estimate_contacts(tip, [0, 0, -1.0], [0, 0, 0], moment_threshold=scalar))
    ok = documented("Grasp.split", lambda: g.split(rng.normal(size=g.n_vars)))
    assert ok is not None and [len(x) for x in ok] == [c.dim for c in g.contacts]


@FUZZ
@given(direction=junk_vector | st.lists(st.floats(-10, 10), min_size=6, max_size=6), base=st.none() | junk_vector)
def test_load_capacity_input(direction, base) -> None:
    kw = dict(mu=0.5, f_nom=1.0, f_crush=10.0, model="point")
    grasp = go.Grasp([go.Contact(position=(-0.05, 0, 0), normal=(1, 0, 0), **kw),
                      go.Contact(position=(0.05, 0, 0), normal=(-1, 0, 0), **kw)])
    r = documented("load_capacity", lambda: go.load_capacity(grasp, direction, base_wrench=base))
    if r is not None:
        assert r.capacity >= 0 and math.isfinite(r.capacity)
        assert r.plan.equilibrium_residual() <= 1e-7 * (1 + np.abs(r.wrench).max())


# --------------------------------------------------------------------------- the planners' inputs

from helpers import plan_defects  # noqa: E402

from graspopt.testing import random_grasp, random_wrench  # noqa: E402


def _brute_eps(contact: go.Contact, load: float, moment: float) -> float:
    """The least eq. 3 figure over the admissible f_n of one contact (Brent, written out here)."""
    k = contact.torsion if contact.is_soft else 0.0
    ref, eps = _brute_force_optimum(load, moment if k else 0.0, contact.mu, k, contact.f_nom, contact.f_crush,
                                    contact.f_min, contact.alpha, contact.beta)
    return eps(ref)


single_contact = one_bad({
    "position": st.just([0.0, 0.0, -0.05]), "normal": st.just([0.0, 0.0, 1.0]),
    # rounded: sub-1e-12 parameters are refused by Contact (fuzzed in test_contact), not wanted here
    "mu": st.floats(0.1, 2.0), "torsion": st.floats(0.001, 0.05), "f_nom": st.floats(1.0, 5.0),
    "f_crush": st.floats(5.0, 50.0), "f_min": st.floats(0.0, 1.0).map(lambda x: round(x, 3)),
    "alpha": st.floats(0.1, 3.0),
    "beta": st.sampled_from([0.0, 0.003, 0.3]), "model": st.sampled_from(["soft", "point"]),
})


@settings(FUZZ, max_examples=_EXPLORE or 200)
@given(kw=single_contact, contact_junk=st.one_of(st.none(), st.none(), st.none(), junk_scalar),
       f_t=maybe(st.floats(-20, 20) | st.lists(st.floats(-15, 15), min_size=2, max_size=2), junk_vector),
       m=maybe(st.floats(-0.1, 0.1)))
def test_solve_single_finger(kw, contact_junk, f_t, m) -> None:
    contact = documented("Contact", lambda: go.Contact(**kw))
    if contact is None or contact_junk is not None:
        documented("solve_single_finger", lambda: go.solve_single_finger(contact_junk, f_t, m))
        return
    plan = documented("solve_single_finger", lambda: go.solve_single_finger(contact, f_t, m))
    if plan is None:
        return
    load = float(np.linalg.norm(np.atleast_1d(np.asarray(f_t, dtype=float))))
    moment = float(m) if contact.is_soft else 0.0
    assert contact.f_min - 1e-9 <= plan.normal_force <= contact.f_crush + 1e-9
    best = _brute_eps(contact, load, moment)
    if plan.slipping:  # even F_crush cannot hold the load: no admissible f_n has a finite eps
        assert not math.isfinite(best) or best > 1e6, (plan, best)
        return
    CALLS["check:single_finger_vs_brute_force"] += 1
    assert plan.epsilon <= best * (1 + 1e-5) + 1e-7, (plan, best)


@pytest.fixture(scope="module")
def _planner_grasps() -> list[go.Grasp]:
    return [random_grasp(np.random.default_rng(s), k) for s, k in ((1, 2), (2, 3), (3, 4))]


@settings(max_examples=_EXPLORE or 40, deadline=None, derandomize=not _EXPLORE,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(which=st.integers(0, 2), seed=st.integers(0, 2**16), junk=junk_vector, scale=st.floats(0.0, 3.0),
       objective=st.sampled_from(["minmax", "sum", "min_normal"]), junk_objective=st.text(max_size=3) | junk_scalar,
       hand=st.none() | junk_scalar, q=st.none() | junk_vector, bad=st.integers(0, 5))
def test_plan_forces_input(salisbury, _planner_grasps, which, seed, junk, scale, objective, junk_objective, hand, q,
                           bad) -> None:
    grasp = _planner_grasps[which]
    w = random_wrench(np.random.default_rng(seed)) * scale
    if bad == 0:
        documented("plan_forces", lambda: go.plan_forces(grasp, junk, objective))
        return
    if bad == 1:
        documented("plan_forces", lambda: go.plan_forces(grasp, w, junk_objective, hand=hand, q=q))
        documented("plan_forces", lambda: go.plan_forces(grasp, w, objective, hand=hand, q=q))
        return
    if bad == 2:  # a hand with a grasp of the wrong size, or junk q
        documented("plan_forces", lambda: go.plan_forces(_planner_grasps[1], w, hand=salisbury, q=q))
        return
    plan = documented("plan_forces", lambda: go.plan_forces(grasp, w, objective))
    if plan is not None and plan.status == "optimal":
        CALLS["check:plan_forces_independent"] += 1
        assert plan_defects(plan, grasp, w) == []
        assert plan.certificate is not None and plan.certificate.proven and plan.certificate.check()


tick_vector = st.one_of(junk_vector, st.lists(st.floats(-1e13, 1e13), min_size=6, max_size=6))


@settings(max_examples=_EXPLORE or 400, deadline=None, derandomize=not _EXPLORE,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(which=st.integers(0, 2), seed=st.integers(0, 2**16), scale=st.floats(0.0, 4.0), bad=st.integers(0, 7),
       junk=tick_vector, move=st.floats(-0.02, 0.02), objective=st.sampled_from(["minmax", "sum", "min_normal"]),
       backend=st.sampled_from(["native", "native", "clarabel"]))
def test_force_planner_ticks(_planner_grasps, which, seed, scale, bad, junk, move, objective, backend) -> None:
    """One tick of hostile or plausible numbers: never raises, a known status, and a plan that says
    "optimal" carries a certificate that checks (graspopt.certificate) and passes the independent checks."""
    grasp = _planner_grasps[which]
    planner = _TICK_PLANNERS.setdefault((which, objective, backend), go.ForcePlanner(grasp, objective, backend))
    rng = np.random.default_rng(seed)
    w = random_wrench(rng) * scale
    P, N = grasp.positions + move * rng.normal(size=grasp.positions.shape), grasp.normals
    args = {0: (junk, None, None), 1: (w, junk, None), 2: (w, None, junk), 3: (w, P * 1e11, N)}.get(bad, (w, P, N))
    plan = documented("ForcePlanner.solve", lambda: planner.solve(*args))  # (a wrong shape is a ValueError)
    if plan is None:
        assert bad in (0, 1, 2), "a right-shaped tick raised"
        return
    assert plan.status in STATUSES
    if plan.status == "optimal":
        CALLS["check:optimal_certified"] += 1
        cert = plan.certificate
        assert cert is not None and cert.proven and cert.check(), "an optimal plan without a verified certificate"
        assert plan_defects(plan, plan.grasp, plan.wrench) == []
    if plan.status.startswith("infeasible") and plan.certificate is not None:
        assert plan.certificate.check() == (plan.status == "infeasible")


_TICK_PLANNERS: dict = {}


def test_planner_exceptions_that_used_to_escape() -> None:
    """The exceptions that used to escape are ValueErrors naming the field now."""
    c = go.Contact(position=[0, 0, -0.05], normal=[0, 0, 1], mu=0.5, torsion=0.005, f_nom=1.0, f_crush=20.0)
    for args, field in (((None, 0.5), "contact="), ((c, object()), "f_t="), ((c, [10**400]), "f_t="),
                        ((c, 0.5, "x"), "m="), ((c, 1e300), "magnitude")):
        with pytest.raises(ValueError, match=field):
            go.solve_single_finger(*args)
    grasp = random_grasp(np.random.default_rng(2), 3)
    with pytest.raises(ValueError, match="hand="):
        go.plan_forces(grasp, np.zeros(6), hand="x", q=[0])
    with pytest.raises(ValueError, match="q: given without a hand"):
        go.plan_forces(grasp, np.zeros(6), q=[0])
    # was Clarabel's failure (a SolverError); the magnitude cannot be planned
    with pytest.raises(ValueError, match="wrench=.*magnitude"):
        go.plan_forces(grasp, [1e300, 0, 0, 0, 0, 0])


# --------------------------------------------------------------------------- scene files (the CLI's input)

_DEMO_LINES = (Path(go.__file__).parent / "data" / "demo.toml").read_text().splitlines()
#: the demo scene's `key = value` lines: each example replaces one value
_VALUE_LINES = [i for i, line in enumerate(_DEMO_LINES) if re.match(r"^\s*[a-z_]+\s*=", line)]
toml_junk = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "0.0", "-0.0", "1e-320", "5e-324", "1e300", "1e400",
                     "99999999999999999999", '"x"', '""', "[]", "[0.0, 0.0]", "[1, 2, 3]", "[[1.0]]", "[nan, 0, 0]",
                     "[1e300, 0, 0]", "true", "{}", '"1.0"']),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).map(lambda v: "[" + ", ".join(map(repr, v)) + "]"),
)


@settings(max_examples=_EXPLORE or 30, deadline=None, derandomize=not _EXPLORE,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(line=st.sampled_from(_VALUE_LINES), value=toml_junk)
def test_hostile_scene_values_give_a_verdict_or_one_error_line(tmp_path, capsys, line: int, value: str) -> None:
    """The demo scene with one value replaced by junk: `graspopt plan --json` exits 0 or 1 with strict JSON
    (a verdict), or 2 with one `graspopt: error:` line naming the problem; never 4 (an internal error)."""
    from graspopt.cli import main

    lines = list(_DEMO_LINES)
    key = lines[line].split("=")[0]
    lines[line] = f"{key}= {value}"
    path = tmp_path / "scene.toml"
    path.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    CALLS["graspopt plan"] += 1
    rc = main(["plan", str(path), "--json"])
    out, err = capsys.readouterr()
    assert rc in (0, 1, 2), (lines[line], rc, err)
    if rc == 2:
        CALLS["graspopt plan:refused"] += 1
        assert err.startswith("graspopt: error: ") and err.count("\n") == 1, err
    else:
        CALLS["check:scene_verdict_json"] += 1
        assert json.loads(out, parse_constant=lambda name: pytest.fail(f"non-JSON {name} in the output"))
