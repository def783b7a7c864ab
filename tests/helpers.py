"""Test helpers that are not fixtures: an independent plan check, case builders, pinned data.

The random generators are graspopt.testing's; pytest fixtures live in conftest.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from graspopt import Contact, ForcePlan, Grasp, plan_forces

#: The project's benchmark scripts (benchmarks/*.py), loaded by tests as modules.
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name: str):
    """benchmarks/<name>.py as a module (the scripts are not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: Grasps of pinned regression tests (see its "note").
REGRESSION_GRASPS = Path(__file__).parent / "data" / "regression_grasps.json"


def regression_case(name: str) -> tuple[Grasp, dict[str, np.ndarray]]:
    """The grasp ``name`` of REGRESSION_GRASPS and the wrenches stored with it (by name:
    ``"direction"``, ``"w0"``, ... ; N, N*m)."""
    case = dict(json.loads(REGRESSION_GRASPS.read_text())["cases"][name])
    grasp = Grasp([Contact(**c) for c in case.pop("contacts")], origin=case.pop("origin"))
    return grasp, {key: np.asarray(value, dtype=float) for key, value in case.items()}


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


#: The checks every plan returned as a solution must pass: equilibrium to this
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
    for i, (contact, j, d) in enumerate(zip(grasp.contacts, grasp.offsets, slip_distances(grasp, c), strict=True)):
        f_n = float(c[j + 2])
        if d < -tol:
            out.append(f"contact {i} slips: margin {d:.3g} N")
        if not contact.f_min - tol <= f_n <= contact.f_crush + tol:
            out.append(f"contact {i}: f_n = {f_n!r} outside [{contact.f_min}, {contact.f_crush}]")
    return out


def slip_distances(grasp: Grasp, c) -> np.ndarray:
    """Per contact, the distance from slip of the local contact vector ``c`` (eq. 10 soft, eq. 2
    point; N), written out in the contacts' local coordinates (the planners' delta)."""
    c = np.asarray(c, dtype=float)
    out = np.empty(len(grasp))
    for i, (contact, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
        f_t, f_n = float(np.hypot(c[j], c[j + 1])), float(c[j + 2])
        mu = contact.mu
        if contact.is_soft:
            k = contact.torsion
            out[i] = (k * mu * f_n - mu * abs(c[j + 3]) - k * f_t) / float(np.sqrt(k * k + mu * mu + (k * mu) ** 2))
        else:
            out[i] = (mu * f_n - f_t) / float(np.hypot(mu, 1.0))
    return out


def below_floor(grasp: Grasp, plan: ForcePlan, rtol: float) -> list[int]:
    """The contacts whose slip distance is below (1 - rtol) of the program's floor
    (graspopt.layout.distance_floor: the program requires delta >= it, a plan below it is
    slip-safe but outside the program, and can beat the program's optimum)."""
    from graspopt.layout import distance_floor

    d = slip_distances(grasp, plan.contact_vector)
    return [i for i, (contact, di) in enumerate(zip(grasp.contacts, d, strict=True))
            if di < (1.0 - rtol) * distance_floor(contact)]


def max_eps(grasp: Grasp, plan: ForcePlan) -> float:
    """max eps_i (eq. 3) over the contacts the objective counts (its reported figures): the
    active ones, and the passive ones with beta > 0 by their slip term."""
    counted = np.array([c.active or c.beta > 0 for c in grasp.contacts])
    return float(np.max(plan.epsilon[counted])) if counted.any() else 0.0
