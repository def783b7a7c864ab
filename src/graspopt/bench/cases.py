"""The benchmark's problems, drawn from :mod:`graspopt.testing`'s generators.

Each section draws from its own seeded stream; the order of the draws here fixes the
problems, so the published numbers are reproducible for a seed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt import analytic
from graspopt.bench.reference import DPPMinMax
from graspopt.contact import Contact
from graspopt.grasp import Grasp
from graspopt.testing import opposed_geometry, random_grasp, random_wrench

__all__ = ["SPEED_TEMPLATE", "accuracy_case", "quality_case", "speed_pool"]

FloatArray = NDArray[np.float64]

#: The contact template of the speed section (soft, paper-like numbers).
SPEED_TEMPLATE = Contact(position=[0.05, 0.0, 0.0], normal=[-1.0, 0.0, 0.0], mu=0.6, torsion=0.005,
                         f_nom=2.0, f_crush=30.0, f_min=0.1, alpha=1.0, beta=0.03, model="soft")


def accuracy_case(rng: np.random.Generator, i: int) -> tuple[Contact, float, float, str]:
    """A random single-finger case; regimes a, b, c and crush-limited in turn, soft and point."""
    model = "soft" if i % 2 == 0 else "point"
    kind = ("a", "b", "c", "crush")[(i // 2) % 4]
    mu = float(rng.uniform(0.3, 1.0))
    torsion = float(rng.uniform(0.002, 0.01))
    f_nom, f_crush = float(rng.uniform(0.5, 3.0)), float(rng.uniform(10.0, 40.0))
    alpha = float(rng.uniform(0.2, 2.0))
    inv_sin = (float(analytic.limit_surface_norm(mu, torsion)) / (torsion * mu) if model == "soft"
               else math.sqrt(1.0 + mu * mu) / mu)
    # the offset sqrt(beta/alpha * inv_sin) of eq. 4 / eq. 12 at f_t = 0
    offset = {"a": 0.0, "b": rng.uniform(0.1, 0.9) * f_nom, "c": rng.uniform(1.1, 3.0) * f_nom,
              "crush": rng.uniform(0.0, 2.0)}[kind]
    beta = alpha * float(offset) ** 2 / inv_sin
    contact = Contact(position=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], mu=mu,
                      torsion=torsion if model == "soft" else None, f_nom=f_nom, f_crush=f_crush,
                      f_min=float(rng.uniform(0.0, 0.3)), alpha=alpha, beta=beta, model=model)
    m = float(rng.uniform(-0.3, 0.3) * torsion * f_nom) if model == "soft" else 0.0
    if kind == "crush":  # the law asks for more than F_crush (and may slip at F_crush)
        load = float(mu * f_crush * rng.uniform(0.95, 1.3))
    else:
        load = float(mu * rng.uniform(0.0, 0.6) * f_crush)
    return contact, load, m, kind


def speed_pool(rng: np.random.Generator, k: int, size: int) -> list[dict[str, Any]]:
    """Feasible (geometry, wrench) ticks for k soft contacts with the speed template."""
    template = Grasp.from_arrays(*opposed_geometry(rng, k), SPEED_TEMPLATE)
    probe = DPPMinMax(template)
    pool: list[dict[str, Any]] = []
    tries = 0
    while len(pool) < size and tries < 50 * size:
        tries += 1
        p, n = opposed_geometry(rng, k)
        w = random_wrench(rng, force=1.5, moment=0.015)
        status, _ = probe.solve(w, p, n)
        if status == "optimal":
            grasp = Grasp.from_arrays(p, n, SPEED_TEMPLATE)
            pool.append({"p": p, "n": n, "w": w, "grasp": grasp})
    if not pool:  # pragma: no cover - the generator makes mostly feasible grasps
        raise RuntimeError(f"no feasible {k}-contact grasp found for the speed benchmark")
    return pool


def quality_case(rng: np.random.Generator, i: int) -> tuple[Grasp, FloatArray]:
    """Grasp ``i`` of the quality section and its wrench: 2 to 8 contacts, soft and point mixed,
    every 4th grasp with a passive contact; :func:`graspopt.testing.random_wrench`'s spread."""
    k = int(rng.integers(2, 9))
    grasp = random_grasp(rng, k, passive=bool(i % 4 == 0))
    return grasp, random_wrench(rng)
