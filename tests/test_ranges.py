"""The physical ranges (graspopt._validate.RANGES): refused outside by name, planned exactly inside.

Inside the ranges every backend's plan is compared with the independent world-frame model of
tests/test_planner.py.  Where that model's own absolute tolerances are too coarse (slip
distances of 1e-5 N and below), the grasp is compared with the reference of its scaled copy:
multiplying every force (F_crush, F_nom, F_min, the wrench) by s, alpha by 1/s and beta by s
leaves eq. 3's every eps unchanged, so the optimum must be the same number.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import plan_defects
from test_planner import independent_minmax

from graspopt import (
    Box,
    Contact,
    Cylinder,
    ForcePlanner,
    Grasp,
    Hand,
    InfeasibleGraspError,
    Sphere,
    plan_batch,
    plan_forces,
)
from graspopt._validate import MAX_SLIP_TERM, RANGES, ranges_table

DOCS = Path(__file__).resolve().parents[1] / "docs" / "ranges.md"
GRAVITY = np.array([0.0, 0.0, -0.1 * 9.81, 0.0, 0.0, 0.0])
ANGLES = (0.0, 2 * np.pi / 3, 4 * np.pi / 3)


def triangle(**params: Any) -> Grasp:
    """The README's grasp: three fingers 120 degrees apart on a 3 cm circle, pushing inwards."""
    base: dict[str, Any] = {"mu": 0.5, "torsion": 0.004, "f_nom": 1.5, "f_crush": 15.0, "alpha": 1.0, "beta": 0.05}
    base.update(params)
    if base.get("model") == "point":
        base["torsion"] = None
    return Grasp([Contact(position=[0.03 * np.cos(a), 0.03 * np.sin(a), 0.0], normal=[-np.cos(a), -np.sin(a), 0.0],
                          **base) for a in ANGLES])


@dataclass
class _Params:
    """A contact's parameters for the reference alone (a scaled copy may leave the ranges)."""

    position: np.ndarray
    normal: np.ndarray
    mu: float
    torsion: float | None
    f_nom: float
    f_crush: float
    f_min: float
    alpha: float
    beta: float
    model: str
    active: bool


class _Scaled:
    """A grasp with every force multiplied by s (alpha by 1 / s): the same eps everywhere."""

    def __init__(self, grasp: Grasp, s: float) -> None:
        self.origin = grasp.origin
        self.contacts = [_Params(c.position, c.normal, c.mu, c.torsion, s * c.f_nom, s * c.f_crush, s * c.f_min,
                                 c.alpha / s, s * c.beta, c.model, c.active) for c in grasp.contacts]

    def __len__(self) -> int:
        return len(self.contacts)


def plans(grasp: Grasp, wrench: np.ndarray) -> dict[str, tuple[str, float]]:
    """(status, max eps) of every backend's plan."""
    out = {}
    p = plan_forces(grasp, wrench)
    out["plan_forces"] = (p.status, p.objective, p)
    for backend in ("native", "clarabel"):
        t = ForcePlanner(grasp, backend=backend).solve(wrench, grasp.positions, grasp.normals)
        out[backend] = (t.status, t.objective, t)
    b = plan_batch(grasp.positions[None], grasp.normals[None], wrench[None], grasp)
    out["plan_batch"] = (str(b.status[0]), float(b.objective[0]), None)
    return out


# (name, the grasp's parameters, the wrench, the scale of the reference's copy)
CORNERS = [
    ("mu top, point", {"mu": 10.0, "model": "point"}, GRAVITY, 1.0),
    ("mu top, soft, K' top", {"mu": 10.0, "torsion": 0.1}, GRAVITY, 1.0),
    ("mu bottom, point", {"mu": 1e-3, "model": "point", "f_crush": 1e3, "f_nom": 900.0}, GRAVITY * 1e-3, 1.0),
    ("mu bottom, soft", {"mu": 1e-3, "f_crush": 1e3, "f_nom": 900.0}, GRAVITY * 1e-3, 1.0),
    ("F_crush top, F_nom near it, F_min 0", {"f_crush": 1e3, "f_nom": 990.0, "f_min": 0.0}, GRAVITY * 100, 1.0),
    ("F_crush bottom", {"f_crush": 0.1, "f_nom": 0.09, "f_min": 0.0}, GRAVITY / 150, 10.0),
    ("K' bottom", {"torsion": 1e-4}, GRAVITY, 1.0),
    ("alpha bottom, beta top", {"alpha": 1e-2, "beta": 1.0}, GRAVITY, 1.0),
    ("alpha 0, beta top, K' bottom", {"alpha": 0.0, "beta": 1.0, "torsion": 1e-4, "f_crush": 1e3, "f_nom": 900.0},
     GRAVITY * 10, 1.0),
    ("beta top, K' and F_crush bottom, mu top",
     {"alpha": 1e-2, "beta": 0.99, "torsion": 1e-4, "f_crush": 0.1, "f_nom": 0.09, "mu": 10.0}, GRAVITY / 150, 1e4),
    ("beta top, K' and F_crush bottom",
     {"alpha": 1e-2, "beta": 0.99, "torsion": 1e-4, "f_crush": 0.1, "f_nom": 0.09}, GRAVITY / 150, 1e4),
    ("beta top", {"alpha": 1e-2, "beta": 1e3, "f_crush": 1e3, "f_nom": 900.0}, GRAVITY * 100, 1.0),
    ("beta top, point, mu bottom", {"alpha": 1e-2, "beta": 1e3, "f_crush": 1e3, "f_nom": 900.0, "mu": 1e-3,
                                    "model": "point"}, GRAVITY * 1e-3, 1.0),
    ("alpha top, beta bottom", {"alpha": 1e2, "beta": 1e-12, "f_crush": 1e3, "f_nom": 900.0}, GRAVITY * 100, 1.0),
]


@pytest.mark.long
@pytest.mark.parametrize(("name", "params", "wrench", "s"), CORNERS, ids=[c[0] for c in CORNERS])
def test_corners_of_the_ranges_are_planned_exactly(name, params, wrench, s):
    grasp = triangle(**params)
    reference = independent_minmax(grasp if s == 1.0 else _Scaled(grasp, s), s * wrench)
    # eps to 1e-8, and to what f_n known to 1e-12 of F_crush (double precision's last digits of a
    # 1 kN force) gives in alpha |f_n - F_nom|
    atol = 1e-8 + 1e-12 * max(c.alpha * c.f_crush for c in grasp.contacts)
    for backend, (status, value, plan) in plans(grasp, wrench).items():
        if reference is None:
            assert status == "infeasible", (backend, status)
            continue
        assert status == "optimal", (backend, status)
        assert value == pytest.approx(reference[0], rel=1e-6, abs=atol), backend
        if plan is not None:
            assert plan_defects(plan, grasp, wrench) == [], backend


def test_the_corners_are_feasible():
    # guard for the test above: the corners must exercise the feasible branch (mu = 1e-3 too)
    for _name, params, wrench, s in CORNERS:
        grasp = triangle(**params)
        assert independent_minmax(grasp if s == 1.0 else _Scaled(grasp, s), s * wrench) is not None


def test_mu_far_above_the_range_is_refused_by_name():
    # three point contacts with mu = 1e12 were planned at max eps 1.517 (0.0333 is optimal)
    for model in ("point", "soft"):
        with pytest.raises(ValueError, match=r"mu=1000000000000\.0: must be within \[0\.001, 10\] "
                                             r"\(the physical range, docs/ranges\.md\)"):
            triangle(mu=1e12, model=model)
    with pytest.raises(ValueError, match="mu=1000000000.0: must be within"):
        triangle(mu=1e9, model="point")


@pytest.mark.parametrize(("params", "field"), [
    ({"f_crush": 1e12, "f_nom": 1e11}, "f_crush"),
    ({"f_crush": 1e12}, "f_crush"),
    ({"torsion": 1e-12}, "torsion"),
    ({"alpha": 1e-12}, "alpha"),
    ({"beta": 1e12}, "beta"),
    ({"beta": 1e4}, "beta"),
    ({"f_crush": 0.01, "f_nom": 0.005}, "f_crush"),
    ({"f_min": 2e3, "f_nom": 2e3, "f_crush": 2e3 + 1}, "f_min"),
])
def test_parameters_outside_their_range_are_refused_by_name(params, field):
    with pytest.raises(ValueError, match=rf"^{field}=\S+: must be (0 or )?within \[.*docs/ranges\.md\)$"):
        triangle(**params)


def test_a_slip_term_above_its_limit_is_refused():
    # beta = 10 N with K' = 1e-4 m and F_crush = 0.1 N: a least slip term of 1e6, where the native
    # solver and Clarabel failed; each number alone is inside its range
    with pytest.raises(ValueError, match=r"^beta=10\.0: with mu=0\.5, torsion=0\.0001 and f_crush=0\.1, its least slip "
                                         r"term beta N / \(K' mu F_crush\) is 1e\+06, above 100000"):
        triangle(beta=10.0, torsion=1e-4, f_crush=0.1, f_nom=0.09)
    c = triangle(beta=0.99, torsion=1e-4, f_crush=0.1, f_nom=0.09, mu=0.5).contacts[0]
    assert c.beta * c.slip_norm / (c.torsion * c.mu * c.f_crush) <= MAX_SLIP_TERM
    with pytest.raises(ValueError, match=r"beta N / \(mu F_crush\) is 1e\+06"):
        triangle(beta=1e3, mu=1e-3, f_crush=1.0, f_nom=0.5, model="point")


def test_the_range_ends_and_zero_are_accepted():
    for name in ("mu", "f_crush"):
        for end in (RANGES[name].low, RANGES[name].high):
            c = triangle(**{name: end, "f_nom": min(end, 1.5) if name == "f_crush" else 1.5}).contacts[0]
            assert getattr(c, name) == end
    for name in ("f_min", "alpha", "beta"):
        triangle(**{name: 0.0})
    triangle(f_nom=0.0)


def test_torque_limits_outside_the_range_are_refused():
    hand = Hand.salisbury()
    for limit in (1e-320, 1e-9, 1e5):
        with pytest.raises(ValueError, match=r"torque_limits\[0\]=\S+: must be within \[0\.0001, 10000\]"):
            hand.with_torque_limits(limit)


def test_torque_limits_at_the_bottom_of_the_range_are_reported_infeasible():
    # limits of 1e-9 N*m gave a SolverError from plan_forces; the lowest accepted one cannot hold
    # the ball either (each joint's torque from 1 N at a fingertip is ~0.05 N*m): infeasible everywhere
    hand = Hand.salisbury()
    ball = Sphere(center=[0, 0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    weak = hand.with_torque_limits(RANGES["torque_limit"].low)
    with pytest.raises(InfeasibleGraspError, match="torque limit"):
        plan_forces(grasp, GRAVITY, hand=weak, q=q)
    for backend in ("native", "clarabel"):
        tick = ForcePlanner(grasp, hand=weak, q=q, backend=backend).solve(GRAVITY, grasp.positions, grasp.normals, q=q)
        assert tick.status == "infeasible", backend


def test_shapes_and_fingertips_outside_their_range_are_refused():
    with pytest.raises(ValueError, match=r"radius=1e-06: must be within \[0\.0001, 10\] m"):
        Sphere(center=[0, 0, 0], radius=1e-6)
    with pytest.raises(ValueError, match=r"height=100\.0: must be within"):
        Cylinder(center=[0, 0, 0], axis=[0, 0, 1], radius=0.03, height=100.0)
    with pytest.raises(ValueError, match=r"size\[2\]=50\.0: must be within"):
        Box(center=[0, 0, 0], size=[0.1, 0.1, 50.0], rotation=np.eye(3))
    hand = Hand.salisbury()
    with pytest.raises(ValueError, match=r"fingertip_radii\[0\]=1\.0: must be within \[0\.0001, 0\.1\] m"):
        Hand(hand.model, hand.fingertip_frames, 1.0)


def test_docs_table_is_the_ranges():
    text = DOCS.read_text()
    table = re.search(r"<!-- ranges table -->\n(.*?)\n<!-- end of ranges table -->", text, re.S)
    assert table is not None
    assert table.group(1) == ranges_table()
    assert "ranges.md" in (DOCS.parents[1] / "mkdocs.yml").read_text()
