"""With beta = 0 the closed forms land exactly on (never a rounding step
outside) the slip boundary, and the classifier calls that state slip-safe, on many random inputs."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import analytic as A
from graspopt.analytic import ContactState

N_CASES = 20000


def _random_loads(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Log-uniform loads and parameters over many decades, F_crush high enough to reach the line."""
    mu = 10.0 ** rng.uniform(-3, 2, n)
    k = 10.0 ** rng.uniform(-4, 0, n)
    f_t = 10.0 ** rng.uniform(-6, 4, n) * rng.choice([-1.0, 1.0], n)
    m = 10.0 ** rng.uniform(-8, 2, n) * rng.choice([-1.0, 1.0], n)
    return {"mu": mu, "k": k, "f_t": f_t, "m": m}


def test_beta_zero_2d_lands_on_the_slip_line() -> None:
    rng = np.random.default_rng(12)
    d = _random_loads(rng, N_CASES)
    f_n = A.optimal_normal_force_2d(d["f_t"], mu=d["mu"], f_nom=0.0, f_crush=1e300, alpha=1.0, beta=0.0)
    margin = A.slip_margin_2d(f_n, d["f_t"], d["mu"])
    state = A.classify_contact(f_n, d["f_t"], mu=d["mu"], f_crush=1e300)
    outside = int(np.sum(margin < 0.0))
    slipping = int(np.sum(state == ContactState.SLIPPING))
    assert outside == 0 and slipping == 0, f"{outside} outside the cone, {slipping} SLIPPING of {N_CASES}"
    # on the line, not pushed inside: a few ulps above the exact f_t / mu at most
    assert np.all(f_n <= np.abs(d["f_t"]) / d["mu"] * (1.0 + 4 * np.finfo(float).eps))


def test_beta_zero_3d_lands_on_the_limit_surface() -> None:
    rng = np.random.default_rng(13)
    d = _random_loads(rng, N_CASES)
    f_n = A.optimal_normal_force_3d(d["f_t"], d["m"], mu=d["mu"], torsion=d["k"], f_nom=0.0, f_crush=1e300,
                                    alpha=1.0, beta=0.0)
    margin = A.slip_margin_3d(f_n, d["f_t"], d["m"], d["mu"], d["k"])
    state = A.classify_contact(f_n, d["f_t"], mu=d["mu"], f_crush=1e300, m=d["m"], torsion=d["k"])
    outside = int(np.sum(margin < 0.0))
    slipping = int(np.sum(state == ContactState.SLIPPING))
    assert outside == 0 and slipping == 0, f"{outside} outside the surface, {slipping} SLIPPING of {N_CASES}"
    exact = np.abs(d["f_t"]) / d["mu"] + np.abs(d["m"]) / d["k"]
    assert np.all(np.abs(f_n - exact) <= 8 * np.finfo(float).eps * exact)


@pytest.mark.parametrize("soft", [False, True])
def test_beta_zero_scalar_calls_agree_with_arrays(soft: bool) -> None:
    """The per-tick scalar path (AdaptiveGrip) is classified the same way."""
    rng = np.random.default_rng(14)
    d = _random_loads(rng, 500)
    bad = 0
    for i in range(500):
        if soft:
            f = A.optimal_normal_force_3d(d["f_t"][i], d["m"][i], mu=d["mu"][i], torsion=d["k"][i], f_nom=0.0,
                                          f_crush=1e300, alpha=2.0, beta=0.0)
            s = A.classify_contact(f, d["f_t"][i], mu=d["mu"][i], f_crush=1e300, m=d["m"][i], torsion=d["k"][i])
        else:
            f = A.optimal_normal_force_2d(d["f_t"][i], mu=d["mu"][i], f_nom=0.0, f_crush=1e300, alpha=2.0,
                                          beta=0.0)
            s = A.classify_contact(f, d["f_t"][i], mu=d["mu"][i], f_crush=1e300)
        bad += int(s == ContactState.SLIPPING)
    assert bad == 0
