"""plan_batch's throughput against another checkout of graspopt, the two timed alternately in one run.

    python benchmarks/batch_speed.py --against PATH/TO/OTHER/src [--grasps 4000] [--rounds 5] [--json]

Two worker processes, one importing graspopt from this checkout's ``src`` and one from ``--against``,
draw the same batch (the benchmark's plan_batch case, graspopt.bench.native: 4 soft contacts of the
speed template, seed 0), plan it once to load or compile their kernels, and then plan it in turns:
each round runs every (checkout, thread count) pair once, all of numba's threads and one thread, the
checkouts' order alternating from round to round, so that the machine's load hits both alike.
Printed: the median plans/s of each, the median of the per-round ratios this / other, interior-point
iterations per plan and whether the two checkouts' plans are the same to the bit.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent


def _draw(size: int) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
    """graspopt.bench.native's plan_batch case (its _batch), seed 0."""
    from graspopt.bench.cases import SPEED_TEMPLATE
    from graspopt.grasp import Grasp
    from graspopt.testing import opposed_geometry, random_wrench

    rng = np.random.default_rng(0)
    grasp = Grasp.from_arrays(*opposed_geometry(rng, 4), SPEED_TEMPLATE)
    P = grasp.positions + rng.normal(scale=2e-3, size=(size, 4, 3))
    N = grasp.normals + rng.normal(scale=0.05, size=(size, 4, 3))
    W = np.stack([random_wrench(rng, force=1.0, moment=0.01) for _ in range(size)])
    return grasp, P, N, W


def worker(size: int) -> None:
    """Plan the batch on each ``run THREADS`` line of stdin; one JSON line back per run."""
    import hashlib

    import numba

    from graspopt.batch import plan_batch

    grasp, P, N, W = _draw(size)
    plan_batch(P[:8], N[:8], W[:8], grasp)
    threads = numba.get_num_threads()
    print(json.dumps({"ready": True, "threads": threads}), flush=True)
    for line in sys.stdin:
        n = int(line.split()[1])
        numba.set_num_threads(threads if n <= 0 else n)
        t0 = time.perf_counter()
        result = plan_batch(P, N, W, grasp)
        seconds = time.perf_counter() - t0
        numba.set_num_threads(threads)
        digest = hashlib.sha256(np.ascontiguousarray(result.contact_vector).tobytes()
                                + np.ascontiguousarray(result.lower_bound).tobytes()).hexdigest()
        print(json.dumps({"seconds": seconds, "iterations": float(result.iterations.mean()),
                          "optimal": int(result.is_optimal().sum()), "digest": digest}), flush=True)


def _start(src: Path, size: int) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(src), GRASPOPT_COMPILE_NOTICE="0")
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", "--grasps", str(size)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None
    json.loads(proc.stdout.readline())
    return proc


def _ask(proc: subprocess.Popen[str], threads: int) -> dict[str, Any]:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(f"run {threads}\n")
    proc.stdin.flush()
    out: dict[str, Any] = json.loads(proc.stdout.readline())
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, help="the other checkout's src directory")
    parser.add_argument("--grasps", type=int, default=4000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.grasps)
        return 0
    if args.against is None:
        parser.error("--against: the other checkout's src directory is required")
    trees = {"this": HERE.parent / "src", "other": args.against.resolve()}
    procs = {name: _start(src, args.grasps) for name, src in trees.items()}
    runs: dict[tuple[str, int], list[dict[str, Any]]] = {(name, t): [] for name in trees for t in (0, 1)}
    try:
        for r in range(args.rounds):
            order = list(trees) if r % 2 == 0 else list(trees)[::-1]
            for threads in (0, 1):
                for name in order:
                    runs[(name, threads)].append(_ask(procs[name], threads))
    finally:
        for proc in procs.values():
            assert proc.stdin is not None
            proc.stdin.close()
            proc.wait()
    summary: dict[str, Any] = {"grasps": args.grasps, "rounds": args.rounds, "cpus": os.cpu_count(),
                               "trees": {k: str(v) for k, v in trees.items()}}
    for threads, label in ((0, "all_threads"), (1, "one_thread")):
        rates = {name: [args.grasps / x["seconds"] for x in runs[(name, threads)]] for name in trees}
        ratios = [a / b for a, b in zip(rates["this"], rates["other"], strict=True)]
        summary[label] = {
            "plans_per_s": {name: float(np.median(v)) for name, v in rates.items()},
            "ratio_this_over_other": float(np.median(ratios)),
            "iterations_per_plan": {name: runs[(name, threads)][0]["iterations"] for name in trees},
            "same_plans": len({x["digest"] for name in trees for x in runs[(name, threads)]}) == 1,
        }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for label in ("all_threads", "one_thread"):
            s = summary[label]
            print(f"{label}: this {s['plans_per_s']['this']:,.0f} plans/s, other {s['plans_per_s']['other']:,.0f} "
                  f"plans/s, ratio {s['ratio_this_over_other']:.2f}x (median of {args.rounds} rounds); "
                  f"iterations/plan {s['iterations_per_plan']['this']:.2f} vs {s['iterations_per_plan']['other']:.2f};"
                  f" same plans: {s['same_plans']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
