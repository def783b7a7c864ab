"""Write the example grasp dataset shipped in examples/datasets/three_fingers (what README's rank example reads).

    python examples/make_example_dataset.py [--rows 1000] [--out examples/datasets/three_fingers]

Two contact layouts, each a ring of soft fingertips on a 3 cm cylinder (the demo scene's contacts:
three fingers, and four), every candidate a random placement of the ring (angles jittered by up to
0.3 rad, heights by up to 5 mm) holding a 100 g object against gravity and a random 0.5 N push.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import graspopt as go
from graspopt.dataset import write_dataset

RADIUS = 0.03  # m
PARAMS = dict(mu=0.5, torsion=0.004, f_nom=1.5, f_crush=15.0, alpha=1.0, beta=0.05)


def ring(angles: np.ndarray, heights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contact points on the cylinder and inward normals (k, 3) for the given angles (rad) and heights (m)."""
    positions = np.stack([RADIUS * np.cos(angles), RADIUS * np.sin(angles), heights], axis=1)
    normals = np.stack([-np.cos(angles), -np.sin(angles), np.zeros_like(angles)], axis=1)
    return positions, normals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=1000, help="candidate grasps (default 1000)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "datasets" / "three_fingers"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    layouts = {}
    for k in (3, 4):
        p, n = ring(2 * np.pi * np.arange(k) / k, np.zeros(k))
        layouts[k] = go.Grasp([go.Contact(position=pi, normal=ni, name=f"finger {i}", **PARAMS)
                               for i, (pi, ni) in enumerate(zip(p, n, strict=True))])
    ids = rng.choice([3, 4], size=args.rows)
    positions, normals = [], []
    for k in ids:
        p, n = ring(2 * np.pi * np.arange(k) / k + rng.uniform(-0.3, 0.3, k), rng.uniform(-0.005, 0.005, k))
        positions.append(p)
        normals.append(n)
    wrenches = np.zeros((args.rows, 6))
    wrenches[:, 2] = -0.1 * 9.81
    push = rng.normal(size=(args.rows, 3))
    wrenches[:, :3] += 0.5 * push / np.linalg.norm(push, axis=1, keepdims=True)
    ds = write_dataset(args.out, layouts, layout_ids=ids, positions=positions, normals=normals, wrenches=wrenches,
                       rows_per_group=500, overwrite=True)
    print(f"{ds.path}: {ds.n_rows} grasps, {len(ds.partitions())} partitions, layouts {sorted(ds.layouts)}")


if __name__ == "__main__":
    main()
