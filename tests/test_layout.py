"""The one per-contact type (graspopt.layout.Layout) and the unified law functions it evaluates.

Every figure is checked against the paper's closed forms written out here, not against the
functions it is built from; max_eps against its documented tolerance rule.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspopt import Contact, Grasp, analytic
from graspopt.layout import LIMIT_TOL, ContactFigures, Layout
from graspopt.solution import contact_figures
from graspopt.testing import random_contact, random_grasp


def _soft_margin(f_n, f_t, m, mu, k):  # eq. 9 / eq. 10: a Euclidean distance in (f_n, f_t, m)
    return (k * mu * f_n - mu * abs(m) - k * abs(f_t)) / math.sqrt(k * k + mu * mu + k * k * mu * mu)


def _point_margin(f_n, f_t, mu):  # eq. 2: distance from the slip line f_t = mu f_n
    return (mu * f_n - abs(f_t)) / math.sqrt(mu * mu + 1.0)


def test_slip_margin_matches_both_closed_forms(rng):
    for _ in range(200):
        mu, k = rng.uniform(0.1, 2.0), rng.uniform(1e-3, 2e-2)
        f_n, f_t, m = rng.uniform(0.0, 10.0), rng.normal(scale=3.0), rng.normal(scale=0.02)
        soft = float(analytic.slip_margin(f_n, f_t, m, mu=mu, torsion=k))
        point = float(analytic.slip_margin(f_n, f_t, m, mu=mu))
        assert soft == pytest.approx(_soft_margin(f_n, f_t, m, mu, k), rel=1e-12, abs=1e-14)
        assert point == pytest.approx(_point_margin(f_n, f_t, mu), rel=1e-12, abs=1e-14)
        assert float(analytic.slip_margin(f_n, f_t, m, mu=mu, torsion=np.inf)) == point


def test_point_model_is_the_soft_model_at_infinite_torsion(rng):
    """eq. 10's distance tends to eq. 2's as K' grows (the convention torsion = inf relies on)."""
    f_n, f_t, m, mu = 3.0, 1.2, 0.05, 0.7
    point = _point_margin(f_n, f_t, mu)
    gaps = [abs(float(analytic.slip_margin(f_n, f_t, m, mu=mu, torsion=k)) - point) for k in (1e2, 1e4, 1e6)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-6


def test_slip_margin_of_a_mixed_array_equals_each_contacts_model(rng):
    k = np.array([0.005, np.inf, 0.01, np.inf])
    mu = rng.uniform(0.2, 1.5, size=4)
    f_n, f_t, m = rng.uniform(0, 5, size=(3, 4)), rng.normal(size=(3, 4)), rng.normal(scale=0.01, size=(3, 4))
    got = analytic.slip_margin(f_n, f_t, m, mu=mu, torsion=k)
    assert got.shape == (3, 4)
    for b in range(3):
        for i in range(4):
            want = (_point_margin(f_n[b, i], f_t[b, i], mu[i]) if np.isinf(k[i])
                    else _soft_margin(f_n[b, i], f_t[b, i], m[b, i], mu[i], k[i]))
            assert got[b, i] == pytest.approx(want, rel=1e-12, abs=1e-14)
    assert np.isnan(analytic.slip_margin(np.nan, 1.0, 0.0, mu=0.5, torsion=k[:1]))  # a kernel: NaN passes


def test_contact_methods_follow_its_model(rng):
    for model in ("soft", "point"):
        c = random_contact(rng, model=model)
        f_n, f_t, m = 4.0, 0.8, 0.003
        want = (_soft_margin(f_n, f_t, m, c.mu, c.torsion) if model == "soft" else _point_margin(f_n, f_t, c.mu))
        assert float(c.slip_margin(f_n, f_t, m)) == pytest.approx(want, rel=1e-12)
        eps = c.alpha * abs(f_n - c.f_nom) + (c.beta / want if c.beta else 0.0)
        assert float(c.error_figure(f_n, f_t, m)) == pytest.approx(eps, rel=1e-12)
    point = Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, f_nom=1.0, f_crush=10.0, torsion=0.01,
                    model="point")  # a torsion given to a point contact is ignored
    assert float(point.slip_margin(2.0, 0.5, 1.0)) == pytest.approx(_point_margin(2.0, 0.5, 0.5))


@pytest.mark.parametrize("model", ["soft", "point"])
def test_optimum_offset_is_where_eps_is_least(rng, model):
    """f_n^ = load term + offset minimises eps = alpha (f_n - F_nom) + beta / margin above F_nom
    (eq. 4 / eq. 12): eps grows on both sides, and the margin there is mu * offset / c."""
    for _ in range(20):
        mu, k = rng.uniform(0.2, 1.5), (rng.uniform(2e-3, 2e-2) if model == "soft" else None)
        alpha, beta = rng.uniform(0.1, 3.0), rng.uniform(1e-3, 0.5)
        f_t, m = rng.uniform(0.0, 3.0), (rng.uniform(-0.01, 0.01) if model == "soft" else 0.0)
        offset = float(analytic.optimum_offset(alpha, beta, mu, k))
        f_hat = abs(f_t) / mu + (abs(m) / k if k else 0.0) + offset

        def eps(f, mu=mu, k=k, f_t=f_t, m=m, alpha=alpha, beta=beta):
            d = _soft_margin(f, f_t, m, mu, k) if k else _point_margin(f, f_t, mu)
            return alpha * f + beta / d

        h = 1e-4 * f_hat
        assert eps(f_hat) < eps(f_hat - h) and eps(f_hat) < eps(f_hat + h)
        c = math.sqrt(k * k + mu * mu + k * k * mu * mu) / k if k else math.sqrt(mu * mu + 1.0)
        margin = _soft_margin(f_hat, f_t, m, mu, k) if k else _point_margin(f_hat, f_t, mu)
        assert margin == pytest.approx(mu * offset / c, rel=1e-9)
    assert float(analytic.optimum_offset(0.0, 1.0, 0.5)) == math.inf  # alpha = 0: no preference for F_nom
    assert float(analytic.optimum_offset(1.0, 0.0, 0.5, 0.01)) == 0.0  # beta = 0: on the boundary


def test_figures_equal_the_scalar_law_per_contact(rng):
    grasp = random_grasp(rng, 6, passive=True)
    layout = Layout.from_grasp(grasp)
    c = grasp.particular_solution([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    c[layout.fn_index] += 3.0
    c[grasp.offsets[0]] += 50.0  # contact 0 slips: its eps is inf
    fig = layout.figures(c)
    assert isinstance(fig, ContactFigures) and fig._asdict().keys() == contact_figures(grasp, c).keys()
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        f_t = math.hypot(c[j], c[j + 1])
        m = c[j + 3] if contact.is_soft else 0.0
        assert fig.normal_forces[i] == c[j + 2] and fig.torsional_moments[i] == m
        assert fig.margins[i] == pytest.approx(float(contact.slip_margin(c[j + 2], f_t, m)), rel=1e-13)
        slip_term = contact.beta / fig.margins[i] if contact.beta else 0.0
        if fig.margins[i] < 0:
            slip_term = math.inf
        want = contact.alpha * abs(c[j + 2] - contact.f_nom) + slip_term if contact.active else slip_term
        assert fig.epsilon[i] == pytest.approx(want, rel=1e-12)
    assert fig.margins[0] < 0 and fig.epsilon[0] == math.inf
    batch = layout.figures(np.stack([c, 2.0 * c]))
    assert np.array_equal(batch.margins[0], fig.margins) and batch.epsilon.shape == (2, len(grasp))


def test_one_plans_figures_are_the_batch_figures_to_the_bit(rng):
    """One contact vector's figures (compiled: kernels.contact_figures_compiled, every tick) equal the
    numpy figures of the same vector as a batch of one, to the bit, on random grasps of every contact
    mix and force scale, with contacts on their slip line (beta = 0 and > 0) and NaN forces."""
    compared = 0
    for i in range(60):
        grasp = random_grasp(rng, int(rng.integers(1, 8)), passive=i % 3 == 0)
        layout = Layout.from_grasp(grasp)
        for scale in (1e-6, 1.0, 30.0, 1e6):
            c = scale * rng.normal(size=layout.n_vars)
            c[layout.fn_index] = np.abs(c[layout.fn_index]) * 3.0
            if i % 5 == 0:  # contact 0 on its slip line: f_t = mu f_n, no moment
                j = grasp.offsets[0]
                c[j], c[j + 1], c[j + 2] = grasp.contacts[0].mu * 2.0, 0.0, 2.0
                if grasp.contacts[0].is_soft:
                    c[j + 3] = 0.0
            if i % 7 == 0:
                c[layout.fn_index[-1]] = np.nan
            one, batch = layout.figures(c), layout.figures(c[None])
            for a, b in zip(one, batch, strict=True):
                assert np.array_equal(a, b[0], equal_nan=True), (i, scale, a, b)
                compared += 1
    assert compared == 60 * 4 * 5


def _point(active: bool, beta: float) -> Contact:
    return Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, f_nom=1.0, f_crush=10.0, alpha=1.0, beta=beta,
                   model="point", active=active)


def _at_margins(grasp: Grasp, margins: list[float], f_n: float = 2.0) -> np.ndarray:
    """A contact vector whose point contacts sit at the given slip margins (N)."""
    c = np.zeros(grasp.n_vars)
    for contact, j, d in zip(grasp.contacts, grasp.offsets, margins, strict=True):
        c[j + 2] = f_n
        c[j] = contact.mu * f_n - d * math.sqrt(contact.mu**2 + 1.0)
    return c


def test_max_eps_tolerance_edges():
    """A passive beta = 0 contact (not counted) just outside its cone: inside LIMIT_TOL it does
    not make max eps inf, beyond it it does; tolerance 0 is strict, inf checks nothing."""
    grasp = Grasp([_point(True, 0.1), _point(False, 0.0)])
    layout = Layout.from_grasp(grasp)
    active_eps = 1.0 + 0.1 / 0.5  # alpha |2 - 1| + beta / d at d = 0.5 N
    for outside, default, strict in ((0.0, False, False), (0.5 * LIMIT_TOL, False, True),
                                      (2.0 * LIMIT_TOL, True, True)):
        fig = layout.figures(_at_margins(grasp, [0.5, -outside]))
        assert fig.margins[1] == pytest.approx(-outside, abs=1e-15)
        assert (layout.max_eps(fig) == math.inf) is default, outside
        assert (layout.max_eps(fig, tolerance=0.0) == math.inf) is strict, outside
        assert layout.max_eps(fig, tolerance=math.inf) == pytest.approx(active_eps, rel=1e-12)
    # a counted contact more than LIMIT_TOL outside its surface has eps = inf whatever the tolerance
    fig = layout.figures(_at_margins(grasp, [-2.0 * LIMIT_TOL, 0.1]))
    assert layout.max_eps(fig) == layout.max_eps(fig, tolerance=math.inf) == math.inf
    # within LIMIT_TOL of it, on either side, it is on its slip boundary: slip term beta / LIMIT_TOL
    for d in (-0.5 * LIMIT_TOL, 0.0, 0.5 * LIMIT_TOL):
        fig = layout.figures(_at_margins(grasp, [d, 0.1]))
        assert layout.max_eps(fig, tolerance=math.inf) == pytest.approx(1.0 + 0.1 / LIMIT_TOL, rel=1e-12)


def test_eps_on_the_slip_boundary_does_not_depend_on_the_side_of_the_rounding():
    """A contact's eps across its slip boundary, margins from -2 LIMIT_TOL to 3 LIMIT_TOL (both the
    compiled one-plan figures and the numpy batch): within the band |margin| <= LIMIT_TOL it is the
    closed value alpha |f_n - F_nom| + beta / LIMIT_TOL whatever the sign (-2e-13 N and +2e-13 N
    alike), continuous at the band's edge, beta / margin above it, inf below -LIMIT_TOL; beta = 0
    contacts are alpha |f_n - F_nom| on the whole band."""
    from graspopt.layout import on_slip_boundary

    for beta in (0.1, 0.0):
        grasp = Grasp([_point(True, beta)])
        layout = Layout.from_grasp(grasp)
        margins = np.concatenate([np.linspace(-2.0, 3.0, 101) * LIMIT_TOL, [-2e-13, 2e-13, 0.0]])
        cs = np.stack([_at_margins(grasp, [d]) for d in margins])
        for fig in (layout.figures(cs), *(layout.figures(c) for c in cs[-3:])):
            d = np.atleast_1d(fig.margins[..., 0])
            eps = np.atleast_1d(fig.epsilon[..., 0])
            band = np.abs(d) <= LIMIT_TOL
            assert np.array_equal(band, on_slip_boundary(d))
            want = np.where(d < -LIMIT_TOL, np.inf, 1.0 * abs(2.0 - 1.0) + beta / np.maximum(d, LIMIT_TOL))
            np.testing.assert_allclose(eps, want, rtol=1e-12)
            assert np.all(np.isfinite(eps[d >= -LIMIT_TOL]))
        both = layout.figures(cs[-3:])
        assert both.epsilon[0, 0] == both.epsilon[1, 0] == both.epsilon[2, 0]  # -2e-13, +2e-13, 0


def test_max_eps_counts_passive_contacts_with_beta_by_their_slip_term():
    grasp = Grasp([_point(True, 0.0), _point(False, 0.2), _point(False, 0.0)])
    layout = Layout.from_grasp(grasp)
    fig = layout.figures(_at_margins(grasp, [0.3, 0.01, 0.02]))
    assert layout.max_eps(fig) == pytest.approx(0.2 / 0.01, rel=1e-9)  # the passive slip term wins
    assert layout.max_eps(fig) == layout.objective(fig.epsilon) == layout.objectives(fig.epsilon[None])[0]
    none_counted = Layout.from_grasp(Grasp([_point(False, 0.0)]))
    assert none_counted.max_eps(none_counted.figures(np.array([0.0, 0.0, 1.0]))) == 0.0
