"""The cost of ranking a dataset on Dask against plan_batch on the same rows (docs/scale.md).

    python benchmarks/rank_scale.py [--rows 1000000] [--workers 1,2] [--rows-per-partition 20000] [--json]

Writes a dataset of ROWS four-contact soft grasps (one layout, jittered geometry), then, in one run:
plan_batch on all rows in this process (its own throughput: numba's threads over the cores), and
graspopt.rank through a local cluster of each worker count (one process a worker, one thread each).
Prints plans/s, the ratios rank / plan_batch and n workers / one, the overhead a partition (rank's
wall time minus the rows' plan_batch time, over the partitions a worker ran) and the bytes a row
(on disk and in a worker's arrays).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--workers", default="1,2", help="worker counts to measure, comma-separated")
    parser.add_argument("--rows-per-partition", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from graspopt import plan_batch
    from graspopt.dataset import write_dataset
    from graspopt.ranking import rank
    from graspopt.testing import random_grasp

    rng = np.random.default_rng(args.seed)
    grasp = random_grasp(rng, 4, model="soft")
    b = args.rows
    positions = grasp.positions + 1e-3 * rng.normal(size=(b, 4, 3))
    normals = np.ascontiguousarray(np.broadcast_to(grasp.normals, positions.shape))
    wrenches = np.tile([0.0, 0.0, -0.5, 0.0, 0.0, 0.0], (b, 1)) + 0.05 * rng.normal(size=(b, 6))
    out: dict[str, object] = {"rows": b, "contacts": 4, "rows_per_partition": args.rows_per_partition}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ds = write_dataset(Path(tmp) / "ds", {0: grasp}, layout_ids=np.zeros(b, dtype=np.int64),
                           positions=positions, normals=normals, wrenches=wrenches,
                           rows_per_group=args.rows_per_partition)
        out["write_s"] = time.perf_counter() - t0
        out["bytes_per_row_on_disk"] = (Path(tmp) / "ds" / "grasps.parquet").stat().st_size / b
        # a worker's arrays for one row: positions, normals (k x 3 each), wrench, origin, grasp id
        out["bytes_per_row_in_memory"] = (2 * 4 * 3 + 6 + 3 + 1) * 8
        plan_batch(positions[:10], normals[:10], wrenches[:10], grasp)  # compiled (or loaded) first
        t0 = time.perf_counter()
        reference = plan_batch(positions, normals, wrenches, grasp, origins=np.tile(grasp.origin, (b, 1)))
        plan_batch_s = time.perf_counter() - t0
        out["plan_batch_plans_per_s"] = b / plan_batch_s
        import numba  # one thread, as in a worker: the rate a worker plans at (on up to 100k rows)

        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        m = min(b, 100_000)
        t0 = time.perf_counter()
        plan_batch(positions[:m], normals[:m], wrenches[:m], grasp)
        one_thread_s_per_row = (time.perf_counter() - t0) / m
        numba.set_num_threads(threads)
        out["plan_batch_one_thread_plans_per_s"] = 1.0 / one_thread_s_per_row
        out["optimal_fraction"] = float(np.mean(reference.status == "optimal"))
        runs = {}
        for n in [int(x) for x in args.workers.split(",")]:
            result = rank(ds, Path(tmp) / f"out-{n}", workers=n, progress=not args.json)
            objective = result.table().column("objective").to_numpy()
            # worker time beyond planning the rows at one thread's rate, shared out over the partitions
            overhead = (result.seconds * n - b * one_thread_s_per_row) / len(ds.partitions())
            runs[n] = {"plans_per_s": result.plans_per_second, "seconds": result.seconds,
                       "identical_to_plan_batch": bool(np.array_equal(objective, reference.objective)),
                       "overhead_per_partition_s": overhead}
        out["rank"] = runs
        first = runs[min(runs)]["plans_per_s"]
        for r in runs.values():
            r["ratio_to_plan_batch"] = r["plans_per_s"] / out["plan_batch_plans_per_s"]  # type: ignore[operator]
            r["ratio_to_fewest_workers"] = r["plans_per_s"] / first
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{b} four-contact grasps, {len(runs)} cluster sizes; dataset written in {out['write_s']:.1f} s, "
          f"{out['bytes_per_row_on_disk']:.0f} bytes a row on disk")
    print(f"plan_batch in this process: {out['plan_batch_plans_per_s']:.0f} plans/s "
          f"({100 * out['optimal_fraction']:.1f}% optimal); one thread: "
          f"{out['plan_batch_one_thread_plans_per_s']:.0f} plans/s")  # type: ignore[operator]
    for n, r in runs.items():
        print(f"rank, {n} worker(s): {r['plans_per_s']:.0f} plans/s = {r['ratio_to_plan_batch']:.2f}x plan_batch, "
              f"{r['ratio_to_fewest_workers']:.2f}x the fewest workers; {r['overhead_per_partition_s']:.2f} s "
              f"overhead a partition; identical: {r['identical_to_plan_batch']}")


if __name__ == "__main__":
    main()
