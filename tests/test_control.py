"""Tests of graspopt.control: the normal-force law and the adaptive grip."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt import Contact
from graspopt.analytic import optimal_normal_force_2d, optimal_normal_force_3d
from graspopt.control import DEFAULT_GAIN, ActuatorCommand, AdaptiveGrip, GripCommand, NormalForceController
from graspopt.sim import Constant, Plant, simulate


def point_contact(**kw: float) -> Contact:
    params = {"mu": 0.4, "f_nom": 1.5, "f_crush": 15.0, "f_min": 0.05, "alpha": 1.0, "beta": 0.25}
    params.update(kw)
    return Contact(position=(0, 0, 0), normal=(0, 0, 1), model="point", **params)


def soft_contact(**kw: float) -> Contact:
    params = {
        "mu": 0.5, "torsion": 0.01, "f_nom": 1.0, "f_crush": 12.0, "f_min": 0.1,
        "alpha": 1.0, "beta": 0.1,
    }
    params.update(kw)
    return Contact(position=(0, 0, 0), normal=(0, 0, 1), model="soft", **params)


# ----------------------------------------------------------------- NormalForceController


class TestNormalForceController:
    def test_law(self) -> None:
        c = NormalForceController(0.5, f_a_min=-1.0, f_a_max=10.0, ff_gain=1.0, ff_bias=0.2)
        # F_A = 1 * 3 + 0.2 + 0.5 * (3 - 2) = 3.7
        assert c.step(3.0, 2.0) == pytest.approx(3.7)
        assert c.step(3.0, 3.0) == pytest.approx(3.2)  # zero error: feedforward only

    def test_saturation(self) -> None:
        c = NormalForceController(2.0, f_a_min=0.5, f_a_max=8.0)
        assert c.step(5.0, 0.0) == 8.0  # 5 + 2*5 = 15 -> 8
        assert c.step(1.0, 10.0) == 0.5  # 1 - 18 -> 0.5
        assert 0.5 < c.step(3.0, 2.9) < 8.0

    def test_missing_measurement_is_feedforward(self) -> None:
        c = NormalForceController(1.0, f_a_max=4.0)
        assert c.step(3.0, None) == 3.0
        assert c.step(3.0, math.nan) == 3.0
        assert c.step(6.0, math.inf) == 4.0  # still saturated

    def test_bad_set_point_holds_the_last_command_flagged(self) -> None:
        c = NormalForceController(1.0, f_a_max=10.0, ff_bias=0.5)
        assert c.command(math.nan, 1.0) == ActuatorCommand(0.5, open_loop=True, bad_set_point=True)  # F_bias
        good = c.step(3.0, 2.0)
        assert good == pytest.approx(4.5)
        for bad in (math.nan, "x", None, [1.0, 2.0], 10**400, object()):
            out = c.command(bad, 1.0)
            assert out.force == good and out.bad_set_point and out.open_loop

    @pytest.mark.parametrize("bad", ["x", b"1", [1.0, 2.0], 10**400, object(), True, complex(1, 1)])
    def test_unusable_measurement_is_open_loop(self, bad) -> None:
        c = NormalForceController(1.0, f_a_max=4.0)
        out = c.command(3.0, bad)
        assert out == ActuatorCommand(3.0, open_loop=True)
        assert c.step(3.0, bad) == 3.0

    @pytest.mark.parametrize(
        ("kwargs", "field"),
        [
            ({"gain": -0.1}, "gain"),
            ({"gain": math.nan}, "gain"),
            ({"gain": True}, "gain"),
            ({"gain": "1"}, "gain"),
            ({"f_a_min": 5.0, "f_a_max": 5.0}, "f_a_max"),
            ({"f_a_max": math.inf}, "f_a_max"),
            ({"ff_gain": -1.0}, "ff_gain"),
            ({"ff_bias": math.nan}, "ff_bias"),
        ],
    )
    def test_validation(self, kwargs: dict, field: str) -> None:
        with pytest.raises(ValueError, match=field):
            NormalForceController(**kwargs)


def _step_response(gain: float, load: float = 2.0, duration: float = 3.0):
    grip = AdaptiveGrip(point_contact(beta=0.0), NormalForceController(gain, f_a_max=20.0))
    res = simulate(grip, Constant(load, t0=0.1), duration=duration, plant=Plant())
    return res, load / 0.4


@pytest.mark.parametrize("gain", [0.2, DEFAULT_GAIN, 0.6])
def test_converges_without_limit_cycle(gain: float) -> None:
    res, target = _step_response(gain)
    err = np.abs(res.f_n - target)
    early = err[(res.t > 0.15) & (res.t < 0.4)].max()
    late = err[res.t > 2.0]
    assert early > 0.1  # there is a transient to decay
    assert late.max() < 1e-6 * early + 1e-9
    assert np.ptp(res.f_n[res.t > 2.0]) < 1e-6
    assert np.ptp(res.f_a[res.t > 2.0]) < 1e-6
    # no saturation in steady state: the command equals the static load
    assert res.f_a[-1] == pytest.approx(target, abs=1e-6)


def test_high_gain_limit_cycles() -> None:
    """The convergence test discriminates: with the loop delay a large gain oscillates."""
    res, _ = _step_response(1.5)
    assert np.ptp(res.f_n[res.t > 2.0]) > 1.0
    assert np.ptp(res.f_a[res.t > 2.0]) > 1.0


# ----------------------------------------------------------------- AdaptiveGrip


class TestSetPoint:
    @settings(max_examples=200, deadline=None)
    @given(
        f_t=st.floats(-30.0, 30.0),
        beta=st.sampled_from([0.0, 0.05, 0.25, 2.0]),
    )
    def test_point_equals_eq5(self, f_t: float, beta: float) -> None:
        contact = point_contact(beta=beta)
        grip = AdaptiveGrip(contact)
        cmd = grip.step(20.0, f_t)
        expected = optimal_normal_force_2d(
            f_t, mu=0.4, f_nom=1.5, f_crush=15.0, alpha=1.0, beta=beta, f_min=0.05
        )
        assert cmd.set_point == pytest.approx(float(expected), rel=1e-12)
        unclipped = optimal_normal_force_2d(
            f_t, mu=0.4, f_nom=1.5, f_crush=math.inf, alpha=1.0, beta=beta
        )
        assert cmd.required == pytest.approx(float(unclipped), rel=1e-12)
        assert cmd.crush_limited == (float(unclipped) > 15.0)

    @settings(max_examples=200, deadline=None)
    @given(f_t=st.floats(0.0, 10.0), m=st.floats(-0.1, 0.1))
    def test_soft_equals_eq11(self, f_t: float, m: float) -> None:
        grip = AdaptiveGrip(soft_contact())
        cmd = grip.step(11.0, f_t, m)
        expected = optimal_normal_force_3d(
            f_t, m, mu=0.5, torsion=0.01, f_nom=1.0, f_crush=12.0, alpha=1.0, beta=0.1,
            f_min=0.1,
        )
        assert cmd.set_point == pytest.approx(float(expected), rel=1e-12)

    def test_moment_matters_only_for_soft(self) -> None:
        soft = AdaptiveGrip(soft_contact(beta=0.0)).step(5.0, 0.5, 0.02)
        point = AdaptiveGrip(point_contact(mu=0.5, beta=0.0, f_nom=1.0)).step(5.0, 0.5, 0.02)
        assert soft.set_point == pytest.approx(0.5 / 0.5 + 0.02 / 0.01)
        assert point.set_point == pytest.approx(1.0)

    def test_tangential_vector(self) -> None:
        grip = AdaptiveGrip(point_contact())
        assert grip.step(3.0, (0.3, -0.4)).set_point == grip.step(3.0, 0.5).set_point

    def test_command_uses_controller(self) -> None:
        ctrl = NormalForceController(0.5, f_a_max=30.0)
        grip = AdaptiveGrip(point_contact(beta=0.0), ctrl)
        cmd = grip.step(2.0, 2.0)  # f_n* = 5
        assert cmd.set_point == pytest.approx(5.0)
        assert cmd.command == pytest.approx(5.0 + 0.5 * 3.0)

    def test_trajectory_vectorised(self) -> None:
        grip = AdaptiveGrip(point_contact())
        f_t = np.linspace(-8.0, 8.0, 33)
        traj = grip.trajectory(f_t)
        assert traj.shape == f_t.shape
        np.testing.assert_allclose(traj, [grip.optimal(x)[0] for x in f_t], rtol=1e-14)


class TestFlags:
    def test_slip(self) -> None:
        grip = AdaptiveGrip(point_contact())
        cmd = grip.step(1.0, 0.5)  # mu f_n = 0.4 < 0.5
        assert cmd.slip and cmd.margin < 0.0
        assert not (cmd.crush_limited or cmd.no_contact or cmd.bad_reading)
        ok = grip.step(2.0, 0.5)
        assert not ok.slip and ok.margin > 0.0 and ok.ok

    def test_slip_on_limit_surface(self) -> None:
        grip = AdaptiveGrip(soft_contact())
        # f_t alone is inside the cone (0.3 < 0.5 * 2) but the moment takes it out:
        # mu|m| + K' f_t = 0.5 * 0.015 + 0.01 * 0.3 = 0.0105 > K' mu f_n = 0.01
        cmd = grip.step(2.0, 0.3, 0.015)
        assert cmd.slip
        assert not grip.step(2.0, 0.3, 0.0).slip

    def test_crush(self) -> None:
        grip = AdaptiveGrip(point_contact())
        cmd = grip.step(10.0, 7.0)  # f_t/mu = 17.5 > 15
        assert cmd.crush_limited
        assert cmd.set_point == 15.0
        assert cmd.required > 15.0
        assert not AdaptiveGrip(point_contact()).step(10.0, 5.0).crush_limited

    def test_no_contact_holds_set_point(self) -> None:
        grip = AdaptiveGrip(point_contact())
        loaded = grip.step(5.0, 1.0)
        below = grip.step(0.01, 3.0)  # below F_min = 0.05: the f_t reading is noise
        assert below.no_contact and not below.bad_reading
        assert below.set_point == loaded.set_point
        assert math.isnan(below.margin)
        # closed loop on the (small) measured force: pushes harder than the feedforward
        assert below.command > loaded.set_point
        off = grip.step(5.0, 1.0, in_contact=False)
        assert off.no_contact and off.set_point == loaded.set_point

    def test_bad_reading_holds_last_valid(self) -> None:
        grip = AdaptiveGrip(point_contact(), NormalForceController(0.5, f_a_max=30.0))
        assert grip.held_set_point == pytest.approx(
            float(optimal_normal_force_2d(0.0, mu=0.4, f_nom=1.5, f_crush=15.0, alpha=1, beta=0.25))
        )
        good = grip.step(3.0, 2.0)
        bad = grip.step(math.nan, 2.0)
        assert bad.bad_reading and not bad.slip
        assert bad.set_point == good.set_point
        assert bad.command == pytest.approx(good.set_point)  # feedforward only
        grip.reset()
        assert grip.step(1.0, None).set_point == pytest.approx(grip.held_set_point)

    @pytest.mark.parametrize(
        "reading",
        [
            (math.nan, 0.1, 0.0, None),
            (1.0, math.inf, 0.0, None),
            (1.0, 0.1, -math.inf, None),
            ("1.0", 0.1, 0.0, None),
            (1.0, [0.1, 0.2, 0.3], 0.0, None),
            (1.0, 0.1, 0.0, "yes"),
            (True, 0.1, 0.0, None),
            (1.0, 1j, 0.0, None),
            (np.array([1.0, 2.0]), 0.1, 0.0, None),
            (object(), 0.1, 0.0, None),
        ],
    )
    def test_garbage_is_flagged(self, reading: tuple) -> None:
        cmd = AdaptiveGrip(point_contact()).step(*reading)
        assert cmd.bad_reading

    def test_frozen(self) -> None:
        cmd = AdaptiveGrip(point_contact()).step(1.0, 0.1)
        assert isinstance(cmd, GripCommand)
        with pytest.raises(dataclasses.FrozenInstanceError):
            cmd.set_point = 3.0  # type: ignore[misc]

    def test_construction_errors(self) -> None:
        with pytest.raises(ValueError, match="contact"):
            AdaptiveGrip("finger")  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="controller"):
            AdaptiveGrip(point_contact(), controller=0.4)  # type: ignore[arg-type]


_garbage = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.text(max_size=5),
    st.none(),
    st.booleans(),
    st.complex_numbers(),
    st.binary(max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.tuples(st.floats(), st.floats()),
    st.builds(np.array, st.lists(st.floats(allow_nan=True), max_size=3)),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)


def test_a_tangential_vector_beyond_the_float_range_is_a_bad_reading_without_a_warning() -> None:
    """(1.7e308, 1.7e308) as f_t: its norm overflows, so the reading is refused and the set-point held,
    with no NumPy warning on the console (found by test_never_raises_on_garbage in a clean CI run)."""
    import warnings

    grip = AdaptiveGrip(point_contact(), NormalForceController(DEFAULT_GAIN, f_a_min=0.0, f_a_max=20.0))
    grip.step(3.0, 0.5, 0.0)
    held = grip.held_set_point
    with warnings.catch_warnings(record=True) as caught:  # (an error filter would be caught by the grip itself)
        warnings.simplefilter("always")
        cmd = grip.step(3.0, [1.7e308, 1.7e308], 0.0)
    assert [str(w.message) for w in caught] == []
    assert cmd.bad_reading and cmd.set_point == held


@settings(max_examples=500, deadline=None)
@given(f_n=_garbage, f_t=_garbage, m=_garbage, in_contact=_garbage, soft=st.booleans())
def test_never_raises_on_garbage(f_n, f_t, m, in_contact, soft: bool) -> None:
    contact = soft_contact() if soft else point_contact()
    ctrl = NormalForceController(DEFAULT_GAIN, f_a_min=0.0, f_a_max=20.0)
    grip = AdaptiveGrip(contact, ctrl)
    grip.step(3.0, 0.5, 0.0)
    held = grip.held_set_point
    cmd = grip.step(f_n, f_t, m, in_contact)
    assert isinstance(cmd, GripCommand)
    assert math.isfinite(cmd.set_point) and math.isfinite(cmd.command)
    assert contact.f_min <= cmd.set_point <= contact.f_crush
    assert 0.0 <= cmd.command <= 20.0
    if cmd.bad_reading or cmd.no_contact:
        assert cmd.set_point == held
    # and the grip keeps working afterwards
    after = grip.step(3.0, 0.5, 0.0)
    assert after.ok
