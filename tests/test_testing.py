"""graspopt.testing: the generators do what their docstrings promise.

Checked against independent computations: the geometry by a separating-axis linear program
(scipy), holdability by test_capacity's world-frame phase-one model, plans by
``plan_defects``; the near-limit wrench by test_capacity's bisection.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import plan_defects
from scipy.optimize import linprog
from test_capacity import _Violation, bisection_capacity

from graspopt import Grasp, GraspOptError, InfeasibleGraspError, load_capacity, plan_forces, testing
from graspopt.testing import (
    SPHERE_RADIUS,
    near_limit_wrench,
    opposed_geometry,
    random_contact,
    random_grasp,
    random_mixed_grasp,
    random_unit,
    random_wrench,
)


def _fields(grasp: Grasp) -> list:
    return [(c.position.tolist(), c.normal.tolist(), c.mu, c.torsion, c.f_nom, c.f_crush, c.f_min, c.alpha,
             c.beta, c.model, c.active) for c in grasp.contacts] + [grasp.origin.tolist()]


def test_a_seed_reproduces_every_draw():
    def draw(seed: int):
        rng = np.random.default_rng(seed)
        return _fields(random_grasp(rng, 5, passive=True)), random_wrench(rng).tolist(), random_unit(rng).tolist()

    assert draw(3) == draw(3)
    assert draw(3) != draw(4)


def _separating_axis(normals: np.ndarray) -> bool:
    """Whether some axis a has (-1)^i n_i . a >= 1 for all i (even and odd normals in opposite
    open hemispheres), as a linear feasibility problem."""
    signs = np.where(np.arange(len(normals)) % 2 == 0, 1.0, -1.0)
    res = linprog(np.zeros(3), A_ub=-(signs[:, None] * normals), b_ub=-np.ones(len(normals)),
                  bounds=[(None, None)] * 3, method="highs")
    return bool(res.status == 0)


@pytest.mark.parametrize("model", [None, "soft", "point"])
def test_random_grasps_are_as_documented(model):
    rng = np.random.default_rng(5)
    models = set()
    origins = []
    for trial in range(60):
        k = 1 + trial % 8
        passive = trial % 3 == 0
        grasp = random_grasp(rng, k, model=model, passive=passive)
        assert len(grasp) == k
        for i, c in enumerate(grasp.contacts):
            assert np.linalg.norm(c.normal) == pytest.approx(1.0, abs=1e-15)
            np.testing.assert_allclose(c.position, -SPHERE_RADIUS * c.normal, atol=1e-17)
            assert 0.3 <= c.mu <= 1.0 and 0.5 <= c.f_nom <= 3.0 and 10.0 <= c.f_crush <= 40.0
            assert 0.0 <= c.f_min <= 0.3 and 0.2 <= c.alpha <= 2.0 and c.beta in (0.0, 0.003, 0.03, 0.3)
            assert c.model == (model or c.model)
            assert (c.torsion is not None and 0.002 <= c.torsion <= 0.01) if c.is_soft else c.torsion is None
            assert c.active == (not (passive and i == k - 1))
            models.add(c.model)
        assert _separating_axis(grasp.normals)
        origins.append(grasp.origin)
    assert models == ({"soft", "point"} if model is None else {model})
    assert 0.005 < np.std(origins) < 0.02  # N(0, 0.01 m) per axis


def test_a_contact_without_geometry_lies_on_the_sphere():
    c = random_contact(np.random.default_rng(0), model="soft")
    np.testing.assert_allclose(c.position, -SPHERE_RADIUS * c.normal, atol=1e-17)
    p, n = opposed_geometry(np.random.default_rng(0), 4, radius=0.2)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.2, rtol=1e-15)
    np.testing.assert_allclose(p, -0.2 * n, atol=1e-16)


def test_grasps_of_three_or_more_contacts_mostly_hold_a_random_wrench():
    """The docstring's promise, judged by the independent world-frame model (t <= 0: holdable),
    and every plan plan_forces returns for them right by plan_defects."""
    rng = np.random.default_rng(8)
    held = 0
    for _ in range(20):
        grasp = random_grasp(rng, int(rng.integers(3, 9)))
        w = random_wrench(rng)
        holdable = _Violation(grasp)(w) <= -1e-6
        held += holdable
        try:
            plan = plan_forces(grasp, w)
        except GraspOptError:
            assert not holdable
            continue
        assert plan_defects(plan, grasp, w) == []
    assert held >= 15


def test_random_wrench_has_the_stated_spread():
    rng = np.random.default_rng(9)
    w = np.stack([random_wrench(rng, force=2.0, moment=0.05) for _ in range(4000)])
    np.testing.assert_allclose(w.std(axis=0), [2.0] * 3 + [0.05] * 3, rtol=0.05)
    assert np.all(np.abs(w.mean(axis=0)) < 4 * np.array([2.0] * 3 + [0.05] * 3) / np.sqrt(4000))
    assert np.all(random_wrench(rng, force=0.0, moment=0.0) == 0.0)


def test_near_limit_wrench_is_the_stated_fraction_of_the_capacity():
    """s* of the wrench's direction by bisection on the independent model, a base wrench acting:
    the wrench is w0 + (1 - gap) s* d, holdable just below the limit and not just above it."""
    rng = np.random.default_rng(12)
    checked = 0
    while checked < 2:
        grasp = random_grasp(rng, int(rng.integers(3, 6)))
        d = random_wrench(rng)
        w0 = 0.1 * random_wrench(rng)
        violation = _Violation(grasp)
        if violation(w0) > -1e-6:
            continue
        cap = load_capacity(grasp, d, base_wrench=w0)
        ref = bisection_capacity(grasp, d, base=w0, rtol=1e-9)
        for gap in (0.5, 1e-3, 0.0, -1e-3):
            w = near_limit_wrench(cap, gap)
            np.testing.assert_allclose(w, w0 + (1 - gap) * ref * d, rtol=0, atol=2e-6 * ref * np.abs(d).max())
        assert violation(near_limit_wrench(cap, 1e-3)) <= 0.0 < violation(near_limit_wrench(cap, -1e-3))
        below = near_limit_wrench(cap, 1e-3)
        assert plan_defects(plan_forces(grasp, below), grasp, below) == []
        with pytest.raises(InfeasibleGraspError):
            plan_forces(grasp, near_limit_wrench(cap, -1e-3))
        checked += 1


@pytest.mark.parametrize(("call", "field"), [
    (lambda: random_grasp(np.random.RandomState(0), 3), "rng="),
    (lambda: random_grasp(np.random.default_rng(0), 0), "k="),
    (lambda: random_grasp(np.random.default_rng(0), 2.5), "k="),
    (lambda: random_grasp(np.random.default_rng(0), 3, model="hard"), "model="),
    (lambda: opposed_geometry(np.random.default_rng(0), 3, radius=-1.0), "radius="),
    (lambda: random_wrench(np.random.default_rng(0), force=-1.0), "force="),
    (lambda: random_wrench(np.random.default_rng(0), moment=float("nan")), "moment="),
    (lambda: near_limit_wrench(1.0, 1e-3), "capacity="),
    (lambda: random_mixed_grasp(np.random.default_rng(0), k_min=0), "^k_min=0: must be an integer >= 1"),
    (lambda: random_mixed_grasp(np.random.default_rng(0), k_max=2.5), "^k_max=2.5: must be an integer >= 1"),
    (lambda: random_mixed_grasp(np.random.default_rng(0), 5, 3), "^k_min=5, k_max=3: k_min must be <= k_max"),
    (lambda: random_mixed_grasp(np.random.RandomState(0)), "rng="),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def test_mixed_grasps_cover_the_sizes_and_models_they_say():
    """random_mixed_grasp: every size in [k_min, k_max], both models, a passive last contact about one time in
    three (binomial: 300 draws, 100 expected, sd 8.2), and the same grasp from the same seed."""
    rng = np.random.default_rng(5)
    grasps = [random_mixed_grasp(rng) for _ in range(300)]
    assert {len(g) for g in grasps} == set(range(2, 9))
    assert {c.model for g in grasps for c in g.contacts} == {"point", "soft"}
    passive = sum(not g.contacts[-1].active for g in grasps)
    assert abs(passive - 100) <= 4 * 8.2, passive
    assert all(c.active for g in grasps for c in g.contacts[:-1])
    assert _fields(random_mixed_grasp(np.random.default_rng(9), 3, 3)) == \
        _fields(random_mixed_grasp(np.random.default_rng(9), 3, 3))


def test_a_gap_above_one_is_refused():
    grasp = random_grasp(np.random.default_rng(1), 4, model="soft")
    cap = load_capacity(grasp, [0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="gap="):
        near_limit_wrench(cap, 1.5)
    np.testing.assert_allclose(near_limit_wrench(cap, 1.0), np.zeros(6), atol=0)


def test_the_module_example_runs_as_written():
    (code,) = re.findall(r"```python\n(.*?)```", testing.__doc__, flags=re.S)
    namespace: dict = {}
    exec(code, namespace)  # noqa: S102 - the documented example, as a user would paste it
    cap, hard, plan = namespace["cap"], namespace["hard"], namespace["plan"]
    assert cap.capacity > 1.0  # the random wrench itself is held
    assert plan.is_held() and plan_defects(plan, namespace["grasp"], hard) == []
