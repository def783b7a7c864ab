"""How finely double precision resolves a plan's value (graspopt.certificate.value_resolution), relative to it:
on random 4-contact grasps under random wrenches, and at 1 - 1e-4 of their load capacity.

    python benchmarks/certificate_resolution.py
"""

from __future__ import annotations

import numpy as np

import graspopt
from graspopt.testing import near_limit_wrench, random_grasp, random_wrench


def main() -> None:
    rng = np.random.default_rng(0)
    ordinary: list[float] = []
    near: list[float] = []
    for _ in range(60):
        grasp = random_grasp(rng, 4)
        plan = graspopt.ForcePlanner(grasp).solve(random_wrench(rng))
        if plan.certificate is not None and plan.status.startswith("optimal"):
            ordinary.append(plan.certificate.resolution / plan.certificate.value)
        capacity = graspopt.load_capacity(grasp, direction=random_wrench(rng))
        edge = graspopt.ForcePlanner(grasp).solve(near_limit_wrench(capacity, 1e-4))
        if edge.certificate is not None and edge.status.startswith("optimal"):
            near.append(edge.certificate.resolution / edge.certificate.value)
    print(f"resolution / value: ordinary median {np.median(ordinary):.1e} max {max(ordinary):.1e}; "
          f"at 1 - 1e-4 of capacity median {np.median(near):.1e} max {max(near):.1e}")


if __name__ == "__main__":
    main()
