"""The closed forms (eq. 4-5, 11-12) against brute-force minimisation of eq. 3."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from graspopt import analytic as A
from graspopt.analytic import ContactState


def brute_force_2d(f_t, mu, f_nom, f_crush, alpha, beta, f_min=0.0):
    """Minimise eq. 3 over the admissible f_n by a dense grid, then Brent polishing."""
    lo = max(f_min, abs(f_t) / mu)
    if lo > f_crush:
        return f_crush
    def eps(f):
        return float(A.error_figure_2d(f, f_t, mu=mu, f_nom=f_nom, alpha=alpha, beta=beta))
    grid = np.linspace(lo, f_crush, 20001)[1:] if beta > 0 else np.linspace(lo, f_crush, 20001)
    values = A.error_figure_2d(grid, f_t, mu=mu, f_nom=f_nom, alpha=alpha, beta=beta)
    i = int(np.argmin(values))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(eps, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
    return min([grid[i], res.x], key=eps)


def brute_force_3d(f_t, m, mu, k, f_nom, f_crush, alpha, beta):
    lo = abs(f_t) / mu + abs(m) / k
    if lo > f_crush:
        return f_crush
    def eps(f):
        return float(A.error_figure_3d(f, f_t, m, mu=mu, torsion=k, f_nom=f_nom, alpha=alpha, beta=beta))
    grid = np.linspace(lo, f_crush, 20001)[1:] if beta > 0 else np.linspace(lo, f_crush, 20001)
    values = A.error_figure_3d(grid, f_t, m, mu=mu, torsion=k, f_nom=f_nom, alpha=alpha, beta=beta)
    i = int(np.argmin(values))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(eps, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
    return min([grid[i], res.x], key=eps)


@pytest.mark.parametrize(
    "f_t, mu, f_nom, f_crush, alpha, beta, expected_regime",
    [
        (0.4, 0.5, 2.0, 20.0, 1.0, 0.0, "a"),      # beta = 0: on the slip line or at F_nom
        (3.0, 0.5, 2.0, 20.0, 1.0, 0.0, "a"),
        (0.2, 0.5, 2.0, 20.0, 1.0, 0.05, "b"),     # at rest exactly F_nom
        (2.0, 0.5, 2.0, 20.0, 1.0, 0.05, "b"),
        (0.1, 0.5, 1.0, 20.0, 1.0, 2.0, "c"),      # even at rest above F_nom
        (6.0, 0.4, 2.0, 12.0, 1.0, 0.2, "b"),      # F_crush clips
        (1.0, 0.8, 0.5, 30.0, 0.0, 0.1, "c"),      # alpha = 0: all the way to F_crush
    ],
)
def test_closed_form_2d_matches_brute_force(f_t, mu, f_nom, f_crush, alpha, beta, expected_regime):
    got = A.optimal_normal_force_2d(f_t, mu=mu, f_nom=f_nom, f_crush=f_crush, alpha=alpha, beta=beta)
    want = brute_force_2d(f_t, mu, f_nom, f_crush, alpha, beta)
    assert got == pytest.approx(want, rel=1e-6, abs=1e-9)
    assert A.regime(mu=mu, f_nom=f_nom, alpha=alpha, beta=beta) == expected_regime


def test_regime_matches_trajectory_at_rest():
    # Fig. 4: regime b passes through F_nom at f_t = 0, regime c does not.
    for ratio in np.geomspace(0.05, 50.0, 40):
        mu, f_nom = 0.5, 1.0
        alpha, beta = 1.0, 1.0 / ratio
        at_rest = A.optimal_normal_force_2d(0.0, mu=mu, f_nom=f_nom, f_crush=100.0, alpha=alpha, beta=beta)
        r = A.regime(mu=mu, f_nom=f_nom, alpha=alpha, beta=beta)
        assert (r == "b") == bool(np.isclose(at_rest, f_nom)), (ratio, at_rest, r)


def test_optimum_distance_from_slip_line():
    # At f_n^ the state sits sqrt(beta/alpha) sqrt(sin phi) from the slip line (equations.md).
    mu, alpha, beta = 0.6, 2.0, 0.3
    f_n = A.optimal_normal_force_2d(5.0, mu=mu, f_nom=0.1, f_crush=1e3, alpha=alpha, beta=beta)
    sin_phi = mu / np.hypot(1.0, mu)
    assert A.slip_margin_2d(f_n, 5.0, mu) == pytest.approx(np.sqrt(beta / alpha) * np.sqrt(sin_phi), rel=1e-12)


@settings(max_examples=150, deadline=None)
@given(
    f_t=st.floats(0.0, 10.0), mu=st.floats(0.1, 1.5), f_nom=st.floats(0.1, 5.0),
    f_crush=st.floats(6.0, 40.0), alpha=st.floats(0.05, 5.0),
    beta=st.one_of(st.just(0.0), st.floats(1e-4, 2.0)),
)
def test_closed_form_2d_property(f_t, mu, f_nom, f_crush, alpha, beta):
    got = A.optimal_normal_force_2d(f_t, mu=mu, f_nom=f_nom, f_crush=f_crush, alpha=alpha, beta=beta)
    want = brute_force_2d(f_t, mu, f_nom, f_crush, alpha, beta)
    assert got == pytest.approx(want, rel=1e-6, abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(
    f_t=st.floats(0.0, 8.0), m=st.floats(-0.02, 0.02), mu=st.floats(0.1, 1.5),
    k=st.floats(1e-3, 2e-2), f_nom=st.floats(0.1, 5.0), f_crush=st.floats(6.0, 40.0),
    alpha=st.floats(0.05, 5.0), beta=st.one_of(st.just(0.0), st.floats(1e-4, 2.0)),
)
def test_closed_form_3d_property(f_t, m, mu, k, f_nom, f_crush, alpha, beta):
    got = A.optimal_normal_force_3d(f_t, m, mu=mu, torsion=k, f_nom=f_nom, f_crush=f_crush,
                                    alpha=alpha, beta=beta)
    want = brute_force_3d(f_t, m, mu, k, f_nom, f_crush, alpha, beta)
    assert got == pytest.approx(want, rel=1e-6, abs=1e-9)


def test_3d_reduces_to_2d_as_torsion_grows():
    # With m = 0 and K' -> inf, N/(K' mu) -> sqrt(1 + mu^2)/mu = 1/sin phi: eq. 12 -> eq. 4.
    kw = dict(mu=0.5, f_nom=1.0, f_crush=50.0, alpha=1.0, beta=0.2)
    f2 = A.optimal_normal_force_2d(2.0, **kw)
    f3 = A.optimal_normal_force_3d(2.0, 0.0, torsion=1e8, **kw)
    assert f3 == pytest.approx(f2, rel=1e-7)


def test_vectorised_broadcasting():
    f_t = np.linspace(0.0, 5.0, 7)[:, None]
    mu = np.array([0.3, 0.6, 0.9])[None, :]
    out = A.optimal_normal_force_2d(f_t, mu=mu, f_nom=1.0, f_crush=20.0, alpha=1.0, beta=0.1)
    assert out.shape == (7, 3)
    for i in range(7):
        for j in range(3):
            scalar = A.optimal_normal_force_2d(f_t[i, 0], mu=mu[0, j], f_nom=1.0, f_crush=20.0,
                                               alpha=1.0, beta=0.1)
            assert out[i, j] == scalar


def test_error_figures():
    # eq. 2: inverse distance; eq. 10 with the same geometry.
    assert A.slip_error_2d(2.0, 0.5, 0.5) == pytest.approx(np.sqrt(1.25) / 0.5)
    assert np.isinf(A.slip_error_2d(1.0, 0.6, 0.5))
    k, mu = 0.01, 0.5
    n = np.sqrt(k**2 + mu**2 + k**2 * mu**2)
    assert A.slip_error_3d(2.0, 0.5, 0.002, mu, k) == pytest.approx(n / (k * mu * 2.0 - mu * 0.002 - k * 0.5))
    assert A.force_error(3.0, 2.0) == 1.0
    e = A.error_figure_2d(2.0, 0.5, mu=0.5, f_nom=1.0, alpha=2.0, beta=0.1)
    assert e == pytest.approx(2.0 * 1.0 + 0.1 * np.sqrt(1.25) / 0.5)
    # beta = 0: the slip line itself is admissible, beyond it is not
    assert A.error_figure_2d(1.0, 0.5, mu=0.5, f_nom=1.0, alpha=1.0, beta=0.0) == 0.0
    assert np.isinf(A.error_figure_2d(1.0, 0.6, mu=0.5, f_nom=1.0, alpha=1.0, beta=0.0))
    # arrays: the all-inside fast path and the general rules agree; no contacts, no figures
    f_n = np.array([2.0, 1.0, 2.0])
    both = A.error_figure_2d(f_n, [0.5, 0.6, 0.1], mu=0.5, f_nom=1.0, alpha=1.0, beta=0.1)
    inside = A.error_figure_2d(f_n[[0, 2]], [0.5, 0.1], mu=0.5, f_nom=1.0, alpha=1.0, beta=0.1)
    assert np.isinf(both[1]) and np.array_equal(both[[0, 2]], inside)
    empty = np.zeros(0)
    assert A.error_figure_3d(empty, empty, empty, mu=0.5, torsion=0.01, f_nom=1.0, alpha=1.0, beta=0.1).shape == (0,)


def test_classifier_regions():
    states = A.classify_contact([2.0, 1.0, 25.0, 0.05, 0.05], [0.5, 0.8, 1.0, 0.001, 0.5],
                                mu=0.5, f_crush=20.0, f_min=0.1)
    assert states.tolist() == [ContactState.SAFE, ContactState.SLIPPING, ContactState.ABOVE_CRUSH,
                               ContactState.BELOW_NOISE, ContactState.SLIPPING]
    # soft: a moment alone can slip the contact
    assert A.classify_contact(1.0, 0.0, mu=0.5, f_crush=20.0, m=0.02, torsion=0.01) == ContactState.SLIPPING
    assert A.classify_contact(1.0, 0.0, mu=0.5, f_crush=20.0, m=0.005, torsion=0.01) == ContactState.SAFE


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mu=0.0), "mu"),
        (dict(mu=np.nan), "mu"),
        (dict(alpha=-1.0), "alpha"),
        (dict(beta=-0.1), "beta"),
        (dict(alpha=np.inf), "alpha"),
        (dict(alpha=0.0, beta=0.0), "alpha=0 and beta=0"),
        # no closeness weight and no crush limit: eps = beta / distance falls for ever (no finite optimum)
        (dict(alpha=0.0, f_crush=np.inf), r"alpha=0.0 with f_crush=inf: no finite normal force is optimal"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    base = dict(mu=0.5, f_nom=1.0, f_crush=10.0, alpha=1.0, beta=0.1)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        A.optimal_normal_force_2d(1.0, **base)


def test_no_crush_limit_is_fine_with_a_closeness_weight():
    """F_crush = +inf (no limit) with alpha > 0: the unclipped law of eq. 4, in 2-D and 3-D; alpha = 0 refused
    in both (a per-element rule: one alpha = 0 entry among several is enough)."""
    f = A.optimal_normal_force_2d(1.0, mu=0.5, f_nom=1.0, f_crush=np.inf, alpha=1.0, beta=0.1)
    assert f == pytest.approx(A.optimal_normal_force_2d(1.0, mu=0.5, f_nom=1.0, f_crush=1e9, alpha=1.0, beta=0.1))
    assert np.isfinite(A.optimal_normal_force_3d(1.0, 0.001, mu=0.5, torsion=0.01, f_nom=1.0, f_crush=np.inf,
                                                 alpha=1.0, beta=0.1))
    with pytest.raises(ValueError, match="no finite normal force"):
        A.optimal_normal_force_3d(1.0, 0.0, mu=0.5, torsion=0.01, f_nom=1.0, f_crush=np.inf, alpha=[1.0, 0.0],
                                  beta=0.1)


def test_bad_torsion_raises():
    with pytest.raises(ValueError, match="torsion"):
        A.optimal_normal_force_3d(1.0, 0.0, mu=0.5, torsion=0.0, f_nom=1.0, f_crush=10.0, alpha=1, beta=0)
