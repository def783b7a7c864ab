"""How long the first plans take after an install: numba compiling graspopt's kernels.

    python benchmarks/compile_time.py --clean    # delete graspopt's numba cache first (a fresh install)
    python benchmarks/compile_time.py            # a second process: loads the cache

Prints the seconds of the first ForcePlanner (build and one solve: the native solver's kernels) and of
the first plan_batch after it (its batch kernel).  --clean deletes the ``*.nbi`` / ``*.nbc`` files under
the imported graspopt package (the source tree for an editable install), so the next process compiles.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clean", action="store_true", help="delete graspopt's numba cache files first")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    args = parser.parse_args()

    import importlib.util

    spec = importlib.util.find_spec("graspopt")
    assert spec is not None and spec.origin is not None
    package = Path(spec.origin).parent
    if args.clean:
        for path in [*package.rglob("*.nbi"), *package.rglob("*.nbc")]:
            path.unlink()

    t0 = time.perf_counter()
    import numpy as np

    import graspopt as go

    angles = (0.0, 2 * np.pi / 3, 4 * np.pi / 3)
    contacts = [go.Contact(position=[0.03 * np.cos(a), 0.03 * np.sin(a), 0.0], normal=[-np.cos(a), -np.sin(a), 0.0],
                           mu=0.5, torsion=0.004, f_nom=1.5, f_crush=15.0, alpha=1.0, beta=0.05) for a in angles]
    grasp = go.Grasp(contacts, origin=[0, 0, 0])
    weight = [0.0, 0.0, -0.981, 0.0, 0.0, 0.0]
    t1 = time.perf_counter()
    plan = go.ForcePlanner(grasp).solve(weight)
    t2 = time.perf_counter()
    positions = np.broadcast_to(grasp.positions, (4, 3, 3)).copy()
    batch = go.plan_batch(positions, np.broadcast_to(grasp.normals, positions.shape), np.tile(weight, (4, 1)), grasp)
    t3 = time.perf_counter()
    if not (plan.is_optimal() and batch.is_optimal().all()):
        raise SystemExit("compile_time: the probe grasp was not planned optimal")
    result = {"import_s": t1 - t0, "first_force_planner_s": t2 - t1, "first_plan_batch_s": t3 - t2,
              "cleaned": args.clean}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"import {result['import_s']:.1f} s; first ForcePlanner (build + solve) "
              f"{result['first_force_planner_s']:.1f} s; first plan_batch {result['first_plan_batch_s']:.1f} s")


if __name__ == "__main__":
    main()
