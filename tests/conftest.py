"""Shared test helpers: random contacts and grasps built from a seeded generator, torque limits, a scene."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import Contact, ForcePlan, Grasp, plan_forces


def random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_contact(rng: np.random.Generator, *, model: str | None = None, active: bool = True,
                   position=None, normal=None) -> Contact:
    """A contact with plausible random parameters; position on a 5 cm sphere, inward normal."""
    n = random_unit(rng) if normal is None else np.asarray(normal, dtype=float)
    p = -0.05 * n if position is None else position
    model = model or str(rng.choice(["soft", "point"]))
    f_crush = float(rng.uniform(10.0, 40.0))
    return Contact(
        position=p, normal=n, mu=float(rng.uniform(0.3, 1.0)),
        torsion=float(rng.uniform(0.002, 0.01)) if model == "soft" else None,
        f_nom=float(rng.uniform(0.5, 3.0)), f_crush=f_crush, f_min=float(rng.uniform(0.0, 0.3)),
        alpha=float(rng.uniform(0.2, 2.0)), beta=float(rng.choice([0.0, 0.003, 0.03, 0.3])),
        model=model, active=active,
    )


def random_grasp(rng: np.random.Generator, k: int, *, model: str | None = None,
                 passive: bool = False) -> Grasp:
    """k contacts spread around a sphere (roughly opposed, so most grasps are feasible)."""
    contacts = []
    base = random_unit(rng)
    for i in range(k):
        # alternate sides of the object so that the contacts can squeeze it
        n = (base if i % 2 == 0 else -base) + 0.7 * random_unit(rng)
        n /= np.linalg.norm(n)
        contacts.append(random_contact(rng, model=model, normal=n,
                                       active=not (passive and i == k - 1)))
    return Grasp(contacts, origin=rng.normal(scale=0.01, size=3))


def random_wrench(rng: np.random.Generator, force: float = 3.0, moment: float = 0.03) -> np.ndarray:
    return np.concatenate([rng.normal(scale=force, size=3), rng.normal(scale=moment, size=3)])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def tightened_torque_limits(hand, q: np.ndarray, grasp: Grasp, wrench: np.ndarray
                            ) -> tuple[ForcePlan, int, np.ndarray]:
    """(free plan, joint j, limits): 100 N*m everywhere except 0.7 x the torque of the most
    loaded joint j in the least-torque plan at the optimal level, so the limit must cost eps."""
    loose = hand.with_torque_limits(np.full(hand.nv, 100.0))
    free = plan_forces(grasp, wrench, hand=loose, q=q, minimize_torques=True)
    j = int(np.argmax(np.abs(free.joint_torques)))
    limits = np.full(hand.nv, 100.0)
    limits[j] = 0.7 * abs(free.joint_torques[j])
    return free, j, limits


# A scene file: three contacts around a 0.2 kg object, a push and a twist, a two-level sweep.
TWO_SIDED_SCENE = """
[object]
mass = 0.2
origin = [0.0, 0.0, 0.0]

[defaults]
mu = 0.6
torsion = 0.004
f_nom = 1.0
f_crush = 20.0
beta = 0.02

[[contacts]]
name = "left"
position = [0.04, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]

[[contacts]]
name = "right"
position = [-0.04, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
model = "point"

[[contacts]]
name = "below"
position = [0.0, 0.0, -0.04]
normal = [0.0, 0.0, 1.0]

[wrench]
force = [0.5, 0.0, 0.0]
moment = [0.0, 0.01, 0.0]

[sweep]
wrench = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
amplitudes = [0.0, 0.5]
"""


#: The checks of issue 12, item 1, on a plan returned as a solution: equilibrium to this
#: relative to max(1, |w|, |c|), every contact within this (N) of its slip limit and of
#: [f_min, F_crush].
PLAN_TOL = 1e-9


def plan_defects(plan: ForcePlan, grasp: Grasp, wrench, tol: float = PLAN_TOL) -> list[str]:
    """What is wrong with ``plan`` as a plan for ``grasp`` against ``wrench`` (empty: nothing).

    Independent of the planners' own figures: the contact vector is mapped to world forces
    and moments contact by contact (frame, position, origin) and summed with the wrench, and
    the slip distances are recomputed from eq. 7 / eq. 9 in the contacts' local coordinates.
    """
    w = np.asarray(wrench, dtype=float)
    c = np.asarray(plan.contact_vector, dtype=float)
    out = []
    if c.shape != (grasp.n_vars,) or not np.all(np.isfinite(c)):
        return [f"contact vector not {grasp.n_vars} finite numbers: {c}"]
    total = w.copy()
    for contact, j in zip(grasp.contacts, grasp.offsets, strict=True):
        f = contact.frame @ c[j : j + 3]
        total[:3] += f
        total[3:] += np.cross(contact.position - grasp.origin, f)
        if contact.is_soft:
            total[3:] += c[j + 3] * contact.normal
    scale = max(1.0, float(np.abs(w).max()), float(np.abs(c).max()))
    if np.abs(total).max() > tol * scale:
        out.append(f"equilibrium residual {np.abs(total).max():.3g} > {tol:g} * {scale:.3g}")
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        f_t, f_n = float(np.hypot(c[j], c[j + 1])), float(c[j + 2])
        mu = contact.mu
        if contact.is_soft:
            k = contact.torsion
            d = (k * mu * f_n - mu * abs(c[j + 3]) - k * f_t) / float(np.sqrt(k * k + mu * mu + (k * mu) ** 2))
        else:
            d = (mu * f_n - f_t) / float(np.hypot(mu, 1.0))
        if d < -tol:
            out.append(f"contact {i} slips: margin {d:.3g} N")
        if not contact.f_min - tol <= f_n <= contact.f_crush + tol:
            out.append(f"contact {i}: f_n = {f_n!r} outside [{contact.f_min}, {contact.f_crush}]")
    return out


def max_eps(grasp: Grasp, plan: ForcePlan) -> float:
    """max eps_i (eq. 3) over the contacts the objective counts (its reported figures): the
    active ones, and the passive ones with beta > 0 by their slip term (issue 12, item 4)."""
    counted = np.array([c.active or c.beta > 0 for c in grasp.contacts])
    return float(np.max(plan.epsilon[counted])) if counted.any() else 0.0
