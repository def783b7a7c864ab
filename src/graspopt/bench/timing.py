"""How the benchmark times: methods interleaved round-robin, statistics in microseconds.

The machine is shared, so load changes must hit every method alike: each method runs in
turns, one turn of each per round, and only ratios within one run are compared.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from graspopt.solution import ForcePlan

__all__ = ["planner_tick", "progress_bar", "stats_us", "time_round_robin", "turns"]


def stats_us(times: Sequence[float]) -> dict[str, Any]:
    """Median and p99 in microseconds of ``times`` (s), and their count."""
    t = np.asarray(times, dtype=float) * 1e6
    if t.size == 0:
        return {"median_us": None, "p99_us": None, "n": 0}
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)), "n": int(t.size)}


def time_round_robin(methods: dict[str, tuple[Callable[[int], Any], int]], warmup: int,
                     tick: Callable[[], None] | None = None, block: int = 1) -> dict[str, list[float]]:
    """Time each method (called with the repetition index), interleaved round-robin after a warm-up.

    ``block`` > 1: each turn of a method is ``block`` consecutive calls whose first is
    not recorded (steady state: a control loop calls its planner every tick, so its code
    and data stay in cache; single calls interleaved with cvxpy's measure the planner
    with cold caches instead).  Interleaving the turns makes load changes of the shared
    machine hit every method alike.
    """
    for fn, _ in methods.values():
        for r in range(warmup):
            fn(r)
    times: dict[str, list[float]] = {name: [] for name in methods}
    calls = dict.fromkeys(methods, 0)  # each method sees the same sequence of ticks
    per_turn = max(block - 1, 1)
    for _ in range(max(turns(reps, block) for _, reps in methods.values())):
        for name, (fn, reps) in methods.items():
            left = reps - len(times[name])
            for j in range(min(per_turn, left) + (block > 1) if left > 0 else 0):
                t0 = time.perf_counter()
                fn(calls[name])
                dt = time.perf_counter() - t0
                calls[name] += 1
                if block == 1 or j > 0:
                    times[name].append(dt)
        if tick is not None:
            tick()
    return times


def turns(reps: int, block: int) -> int:
    """Turns of time_round_robin that record ``reps`` calls in turns of ``block``."""
    return -(-reps // max(block - 1, 1))


def planner_tick(planner: Any, pool: list[dict[str, Any]]) -> Callable[[int], ForcePlan]:
    """Call r of a ForcePlanner on the pool's tick r (cycled): new geometry every call."""
    def tick(r: int) -> ForcePlan:
        t = pool[r % len(pool)]
        return planner.solve(t["w"], t["p"], t["n"])  # type: ignore[no-any-return]

    return tick


def progress_bar(total: int, desc: str, enabled: bool) -> Any:
    """A tqdm bar on stderr (disabled unless ``enabled``)."""
    # plain tqdm: tqdm.auto warns in Jupyter without ipywidgets, even when disabled
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, file=sys.stderr)
