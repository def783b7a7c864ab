"""Conditioned F/T readings in the closed loop: the filter, the bias, the contact test, the inertia.

The conditioning pieces (graspopt.sensing.conditioning) against closed forms and counted
transitions (quick); simulate's F/T noise and bias against their definition, the tare and the
fingertip-inertia compensation against MuJoCo's own contact forces, and scene A under noise at its
contact threshold (long: MuJoCo runs).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspopt.sensing.conditioning import (
    BiasEstimate,
    ContactHysteresis,
    LowPassFilter,
    first_order_gain,
    inertial_wrench,
)


# ---------------------------------------------------------------------------- the pieces (quick)
@pytest.mark.parametrize("cutoff, rate", [(20.0, 500.0), (60.0, 200.0), (5.0, 1000.0)])
def test_low_pass_step_response_is_the_first_order_closed_form(cutoff, rate):
    """A unit step from rest: y after n samples is 1 - exp(-n T / tau), tau = 1 / (2 pi f_c)."""
    lp = LowPassFilter(cutoff, rate)
    lp.reset(np.zeros(6))
    tau, T = 1.0 / (2.0 * math.pi * cutoff), 1.0 / rate
    for n in range(1, 200):
        y = lp(np.ones(6))
        np.testing.assert_allclose(y, 1.0 - math.exp(-n * T / tau), rtol=0, atol=1e-12)


def test_low_pass_noise_variance_is_the_closed_form(rng):
    """White noise of variance s^2 leaves variance s^2 a / (2 - a) (the filter's stationary variance)."""
    a = first_order_gain(30.0, 500.0)
    lp = LowPassFilter(30.0, 500.0)
    lp.reset(np.zeros(64))
    x = rng.standard_normal((4000, 64))
    y = np.array([lp(row) for row in x])[500:]  # past the start-up (500 samples: (1 - a)^1000 ~ 0)
    var = y.var()
    expected = a / (2.0 - a)
    # 3500 x 64 samples, correlated over ~1/a samples: the relative sd of var is about sqrt(2 / (N a))
    rel = math.sqrt(2.0 / (y.size * a))
    assert abs(var / expected - 1.0) < 6 * rel


def test_low_pass_none_passes_through_and_bad_cutoffs_are_refused():
    lp = LowPassFilter(None, 500.0)
    x = np.array([0.1, 0.7, -0.3, 1e-9, 3.3, 2.0])
    assert np.array_equal(lp(x), x) and np.array_equal(lp(3 * x), 3 * x)  # to the bit
    with pytest.raises(ValueError, match=r"cutoff=250.*Nyquist"):
        LowPassFilter(250.0, 500.0)
    with pytest.raises(ValueError, match=r"cutoff=-1"):
        LowPassFilter(-1.0, 500.0)


def _toggles(states: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(states.astype(int), axis=0)).sum(axis=0)


def test_hysteresis_toggles_once_per_pass_through_the_band(rng):
    """A force ramping up through [off, on] and back down, with noise of swing below on - off: one
    switch on and one off per sensor, while the single threshold at ``on`` chatters."""
    on, off = 0.15, 0.08
    k = 50
    ramp = np.concatenate([np.linspace(0.0, 0.3, 600), np.linspace(0.3, 0.0, 600)])
    noise = rng.uniform(-0.5, 0.5, (ramp.size, k)) * 0.95 * (on - off)  # peak-to-peak below the band
    signal = np.abs(ramp[:, None] + noise)
    test = ContactHysteresis(on, off)
    states = np.array([test(row) for row in signal])
    assert np.all(_toggles(states) == 2)
    assert np.all(states[ramp.argmax()]) and not np.any(states[-1])
    single = signal >= on  # the contact test without hysteresis
    assert np.all(_toggles(single) > 2)


def test_hysteresis_dwell_ignores_short_excursions():
    """With dwell 3 a change needs three ticks in a row: two-tick spikes above on change nothing."""
    test = ContactHysteresis(0.15, 0.08, dwell=3)
    seq = [0.2, 0.2, 0.0, 0.2, 0.2, 0.0, 0.2, 0.2, 0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0]
    got = [bool(test(np.array([x]))[0]) for x in seq]
    assert got == [False] * 8 + [True] * 6 + [False]


def test_hysteresis_refuses_a_band_that_is_not_one():
    with pytest.raises(ValueError, match=r"off=0\.2: must be below on=0\.1"):
        ContactHysteresis(0.1, 0.2)
    with pytest.raises(ValueError, match=r"dwell=0: must be a whole number of ticks >= 1"):
        ContactHysteresis(0.2, 0.1, dwell=0)


def test_bias_estimate_removes_a_constant_offset(rng):
    """The mean of n noisy contact-free readings: the offset to within 5 sd / sqrt(n) per channel."""
    k, n, sd = 4, 400, 0.05
    offset = rng.normal(0.0, 0.02, (k, 6))
    est = BiasEstimate()
    for _ in range(n):
        est.add(offset + sd * rng.standard_normal((k, 6)))
    est.add(np.full((k, 6), np.nan))  # not counted
    assert est.count == n
    assert np.max(np.abs(est.bias - offset)) < 5 * sd / math.sqrt(n)
    reading = offset + 1.0
    assert np.max(np.abs(est.remove(reading) - 1.0)) < 5 * sd / math.sqrt(n)


def test_inertial_wrench_is_the_rigid_body_closed_form(rng):
    """Against the Newton-Euler equations written about the centre of mass, then moved to the origin."""
    k = 5
    m = rng.uniform(0.005, 0.05, k)
    r = rng.normal(0.0, 0.01, (k, 3))
    A = rng.normal(size=(k, 3, 3))
    inertia = np.einsum("kij,klj->kil", A, A) * 1e-6
    a, alpha, omega = (rng.normal(0.0, s, (k, 3)) for s in (10.0, 100.0, 10.0))
    w = inertial_wrench(m, r, inertia, a, alpha, omega)
    for i in range(k):
        a_c = a[i] + np.cross(alpha[i], r[i]) + np.cross(omega[i], np.cross(omega[i], r[i]))
        f = m[i] * a_c
        tau_c = inertia[i] @ alpha[i] + np.cross(omega[i], inertia[i] @ omega[i])
        np.testing.assert_allclose(w[i, :3], f, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(w[i, 3:], tau_c + np.cross(r[i], f), rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------- in MuJoCo (long)
mujoco = pytest.importorskip("mujoco")

from graspopt.physics import (  # noqa: E402
    PlannerController,
    band_limited_wrench,
    load_physics_scene,
    simulate,
    vertical_sinusoid,
)
from graspopt.scene import demo_scene_path  # noqa: E402

NOISE = (0.05, 5e-4)


@pytest.fixture(scope="module")
def salisbury():
    return load_physics_scene(demo_scene_path("salisbury"))


@pytest.fixture(scope="module")
def allegro():
    return load_physics_scene(demo_scene_path("allegro"))


class _Recorder:
    """Runs a controller and keeps, per tick, what it was given, the exact readings and MuJoCo's contacts."""

    def __init__(self, inner, scene, observer=None):
        self.inner, self.scene, self.observer = inner, scene, observer
        self.name = inner.name
        self.log: list[tuple] = []

    def start(self, scene):
        self.inner.start(scene)
        if self.observer is not None:
            self.observer.start(scene)

    def tick(self, q, v, F, M, acquiring):
        exact = self.scene.sensor_readings()
        seen = None
        if self.observer is not None:
            self.observer.tick(q, v, F, M, acquiring)
            seen = self.observer.readings
        self.log.append((acquiring, q.copy(), F.copy(), M.copy(), exact, self.scene.contacts(), seen))
        return self.inner.tick(q, v, F, M, acquiring)


@pytest.mark.long
def test_simulate_noise_and_bias_are_what_they_say(salisbury):
    """reading - exact reading: a fixed offset of the given norm per sensor plus white noise of the given sd;
    the same seed gives the same readings, another seed others."""
    def offsets(seed):
        rec = _Recorder(PlannerController(), salisbury)
        simulate(salisbury, rec, duration=0.1, ft_noise=NOISE, ft_bias=(0.02, 2e-4), noise_seed=seed,
                 sensing_error_every=0)
        dF = np.array([F - ex[0] for _, _, F, _, ex, _, _ in rec.log])
        dM = np.array([M - ex[1] for _, _, _, M, ex, _, _ in rec.log])
        return dF, dM

    dF, dM = offsets(3)
    n = dF.shape[0]
    for d, sd, norm in ((dF, NOISE[0], 0.02), (dM, NOISE[1], 2e-4)):
        bias = d.mean(axis=0)  # (k, 3): the offset, to within 5 sd / sqrt(n)
        np.testing.assert_allclose(np.linalg.norm(bias, axis=1), norm, atol=5 * math.sqrt(3) * sd / math.sqrt(n))
        resid = d - bias
        rel = math.sqrt(2.0 / resid.size)  # relative sd of a variance estimate
        assert abs(resid.var() / sd**2 - 1.0) < 6 * rel
    again = offsets(3)
    assert np.array_equal(again[0], dF) and np.array_equal(again[1], dM)
    assert not np.array_equal(offsets(4)[0], dF)


@pytest.mark.long
def test_simulate_refuses_bad_noise_parameters(salisbury):
    for kw, match in (({"ft_noise": (-0.1, 0.0)}, r"ft_noise\[0\]=-0\.1: must be >= 0 \(N\)"),
                      ({"ft_bias": (0.0, math.nan)}, r"ft_bias\[1\]"),
                      ({"ft_noise": 0.05}, r"ft_noise=0\.05: must be a pair"),
                      ({"noise_seed": -1}, r"noise_seed=-1: must be a whole number >= 0")):
        with pytest.raises(ValueError, match=match):
            simulate(salisbury, PlannerController(), duration=0.01, **kw)


@pytest.mark.long
def test_tare_estimates_the_sensor_bias(salisbury):
    """With a bias and no noise, the tared bias is the offset simulate added, to within the largest
    exact (contact-free) reading seen while taring."""
    ctrl = PlannerController(tare_time=0.02)
    rec = _Recorder(ctrl, salisbury)
    simulate(salisbury, rec, duration=0.02, ft_bias=(0.02, 2e-4), noise_seed=1, sensing_error_every=0)
    n = round(0.02 * 500)
    offset = np.concatenate([rec.log[0][2] - rec.log[0][4][0], rec.log[0][3] - rec.log[0][4][1]], axis=1)
    exact = np.array([np.concatenate(ex, axis=1) for *_, ex, _, _ in rec.log[:n]])
    assert np.abs(ctrl._bias.bias - offset).max() <= np.abs(exact).max() + 1e-12
    assert np.abs(offset).max() > 10 * (np.abs(exact).max() + 1e-12)  # the check has something to find


@pytest.mark.long
def test_inertia_compensation_reduces_the_force_error_against_mujoco(allegro):
    """The fingertip's inertia compensated: the reading's force error against MuJoCo's contact force
    (sensor frame) after release, median and 95th percentile, less than half the uncompensated error
    (measured on this run: about 0.3 and 0.15 of it)."""
    observer = PlannerController("observer", contact_band=None, inertia_compensation=True)
    rec = _Recorder(PlannerController(), allegro, observer=observer)
    simulate(allegro, rec, duration=0.4, disturbance=band_limited_wrench(duration=0.4), sensing_error_every=0)
    raw, comp = [], []
    for acquiring, q, F, _, _, truth, seen in rec.log:
        if acquiring or seen is None:
            continue
        R = allegro.hand.fingertip_rotations(q)
        for i in np.flatnonzero(truth.in_contact):
            on_tip = R[i].T @ -truth.force[i]  # the object's force on fingertip i, sensor frame
            raw.append(np.linalg.norm(F[i] - on_tip))
            comp.append(np.linalg.norm(seen[0][i] - on_tip))
    raw, comp = np.array(raw), np.array(comp)
    assert raw.size > 500
    assert np.median(comp) < 0.5 * np.median(raw)
    assert np.percentile(comp, 95) < 0.5 * np.percentile(raw, 95)


@pytest.mark.long
def test_scene_a_holds_with_noise_at_its_contact_threshold(salisbury):
    """0.05 N / 0.5 mN*m of noise with a 0.02 N bias: the controller's contact test with hysteresis (its
    default) holds scene A for 0.8 s; the single 0.05 N threshold (the controller before) drops it during
    the first tenth of a second (the contact test flickers at the noise level)."""
    kw = dict(duration=0.8, disturbance=vertical_sinusoid(), ft_noise=NOISE, ft_bias=(0.02, 2e-4), noise_seed=0,
              sensing_error_every=0)
    before = simulate(salisbury, PlannerController(contact_band=None), **kw)
    assert before.dropped and before.drop_time < 0.1
    after = simulate(salisbury, PlannerController(), **kw)
    assert after.held, after.verdict()


@pytest.mark.long
def test_planner_controller_refuses_bad_conditioning_parameters():
    for kw, match in (({"contact_band": (0.05, 0.1)}, r"contact_band=\(0\.05, 0\.1\): must be a pair .*0 < off < on"),
                      ({"contact_band": 0.1}, r"contact_band=0\.1: must be a pair"),
                      ({"ft_cutoff": 300.0}, r"cutoff=300.*Nyquist"),
                      ({"tare_time": -1.0}, r"tare_time=-1\.0: must be >= 0 \(s\)"),
                      ({"contact_dwell": 0}, r"contact_dwell=0: must be a whole number of ticks >= 1"),
                      ({"control_rate": 0.0}, r"control_rate=0\.0: must be > 0 \(Hz\)"),
                      ({"inertia_compensation": 1}, r"inertia_compensation=1: must be True or False")):
        with pytest.raises(ValueError, match=match):
            PlannerController(**kw)
