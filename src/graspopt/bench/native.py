"""The benchmark's sections for graspopt's own solver: linear growth, bulk planning, the 1 kHz tick, first use.

Run by :func:`graspopt.bench.run_benchmark` (``graspopt bench``); the native solver's
pass criteria (:data:`TARGETS`) are the ones judged here, each timing interleaved with its
reference or with the other size in the same run (this machine is shared).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

__all__ = ["TARGETS", "native_section"]

#: The native solver's targets, set when it was written (30x the cvxpy DPP reference and the rest).
TARGETS: dict[str, float] = {
    "native_speedup": 30.0,  # vs the cvxpy DPP reference, single calls interleaved call by call
    "native_p99_us": 250.0,
    "growth_16_over_4": 4.0,  # 16 contacts cost <= 4x the 4-contact time
    "batch_plans_per_s": 20_000.0,  # plan_batch, 4 soft contacts, this 2-core machine
    "tick_p99_us": 1000.0,  # GraspController tick on the Salisbury hand (1 kHz)
    "first_solve_s": 1.0,  # the first solve in a second process (numba's cache)
}

_FIRST_USE = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import graspopt as go
from graspopt.bench.cases import SPEED_TEMPLATE
from graspopt.testing import opposed_geometry
rng = np.random.default_rng(0)
grasp = go.Grasp.from_arrays(*opposed_geometry(rng, 4), SPEED_TEMPLATE)
t1 = time.perf_counter()
plan = go.ForcePlanner(grasp, backend="native").solve([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_solve_s": t2 - t1, "status": plan.status}))
"""


def _first_use() -> dict[str, Any]:
    """numba's compile time (a fresh cache) and the first solve of a second process (the cache filled)."""
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for run in ("compile", "cached"):
            done = subprocess.run([sys.executable, "-c", _FIRST_USE], env=env, capture_output=True, text=True,
                                  timeout=600, check=False)
            if done.returncode != 0:
                out[run] = {"error": done.stderr.strip().splitlines()[-1:] or ["failed"]}
                continue
            out[run] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def _growth(rng: np.random.Generator, reps: int, progress: Any) -> dict[str, Any]:
    """Native single calls at 4 and 16 soft contacts, interleaved call by call, new geometry every call."""
    from graspopt.bench.cases import speed_pool
    from graspopt.bench.timing import planner_tick, stats_us, time_round_robin
    from graspopt.force_planner import ForcePlanner

    methods = {}
    fallbacks: dict[str, int] = {}
    planners = {}
    for k in (4, 16):
        pool = speed_pool(rng, k, 20)
        planners[k] = ForcePlanner(pool[0]["grasp"], backend="native")
        methods[f"native_k{k}"] = (planner_tick(planners[k], pool), reps)
    times = time_round_robin(methods, 5, progress)
    stats = {name: stats_us(t) for name, t in times.items()}
    for k, planner in planners.items():
        fallbacks[str(k)] = int(planner.backend.fallbacks)
    ratio = stats["native_k16"]["median_us"] / stats["native_k4"]["median_us"]
    return {"stats": stats, "ratio_16_over_4": ratio, "target": TARGETS["growth_16_over_4"],
            "pass": bool(ratio <= TARGETS["growth_16_over_4"]), "clarabel_fallbacks": fallbacks,
            "timing": "single calls, the two sizes interleaved call by call"}


def _batch(rng: np.random.Generator, size: int) -> dict[str, Any]:
    """plan_batch throughput on 4 soft contacts, and its agreement with single calls."""
    from graspopt.batch import plan_batch
    from graspopt.bench.cases import SPEED_TEMPLATE
    from graspopt.force_planner import ForcePlanner
    from graspopt.grasp import Grasp
    from graspopt.testing import opposed_geometry, random_wrench

    grasp = Grasp.from_arrays(*opposed_geometry(rng, 4), SPEED_TEMPLATE)
    P = grasp.positions + rng.normal(scale=2e-3, size=(size, 4, 3))
    N = grasp.normals + rng.normal(scale=0.05, size=(size, 4, 3))
    W = np.stack([random_wrench(rng, force=1.0, moment=0.01) for _ in range(size)])
    t0 = time.perf_counter()
    plan_batch(P[:8], N[:8], W[:8], grasp)  # compile (or load from numba's cache)
    warm_s = time.perf_counter() - t0
    import numba

    runs, one_thread = [], []
    result = None
    threads = numba.get_num_threads()
    for _ in range(3):  # all threads, then one thread, alternated: how far the threads scale in this run
        t0 = time.perf_counter()
        result = plan_batch(P, N, W, grasp)
        runs.append(time.perf_counter() - t0)
        numba.set_num_threads(1)
        try:
            t0 = time.perf_counter()
            plan_batch(P, N, W, grasp)
            one_thread.append(time.perf_counter() - t0)
        finally:
            numba.set_num_threads(threads)
    assert result is not None
    diffs = []
    for i in range(min(size, 50)):
        single = ForcePlanner(grasp, backend="native").solve(W[i], P[i], N[i])
        if single.is_optimal() and result.status[i] == "optimal":
            diffs.append(abs(single.objective - result.objective[i]) / max(single.objective, 1e-12))
    rate = size / float(np.median(runs))
    rate_one = size / float(np.median(one_thread))
    return {"grasps": size, "contacts": 4, "median_s": float(np.median(runs)), "plans_per_s": rate,
            "plans_per_s_one_thread": rate_one, "thread_scaling": rate / rate_one,
            "first_call_s": warm_s, "optimal": int(result.is_optimal().sum()), "replanned": int(result.replanned),
            "threads": _threads(), "single_call_max_rel_diff": max(diffs) if diffs else None,
            "target": TARGETS["batch_plans_per_s"], "pass": bool(rate >= TARGETS["batch_plans_per_s"])}


def _threads() -> int:
    try:
        import numba

        return int(numba.get_num_threads())
    except Exception:  # noqa: BLE001 - reported only
        return 0


def _controller_tick(rng: np.random.Generator, ticks: int) -> dict[str, Any]:
    """GraspController ticks on the Salisbury hand: sensing, world frame, plan (native), torques."""
    from graspopt.control import GraspController
    from graspopt.force_planner import ForcePlanner
    from graspopt.robot import Hand, Sphere

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q0 = hand.grasp_configuration(ball)
    grasp = hand.grasp(q0, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    planner = ForcePlanner(grasp, backend="native", hand=hand, q=q0)
    controller = GraspController(hand, planner)
    weight = np.array([0.0, 0.0, -0.981, 0.0, 0.0, 0.0])
    plan = planner.solve(weight, q=q0)
    F, M = [], []
    for i, placement in enumerate(hand.fingertip_placements(q0)):  # what the sensors read for that plan
        R, p = placement.rotation, placement.translation
        f, m = plan.forces_world[i], plan.moments_world[i]
        F.append(-R.T @ f)
        M.append(-R.T @ (np.cross(grasp.contacts[i].position - p, f) + m))
    F0, M0 = np.array(F), np.array(M)
    times, flagged = [], 0
    for t in range(ticks):
        q = q0 + rng.normal(scale=1e-5, size=q0.shape)  # a new configuration every tick: FK every tick
        Fi = F0 * (1.0 + 0.2 * np.sin(2 * np.pi * t / 250.0)) + rng.normal(scale=0.005, size=F0.shape)
        command = controller.tick(q, Fi, M0)
        flagged += not command.ok
        times.append(command.tick_time)
    us = np.asarray(times) * 1e6
    return {"ticks": ticks, "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "flagged": flagged, "clarabel_fallbacks": int(planner.backend.fallbacks),
            "target_p99_us": TARGETS["tick_p99_us"], "pass": bool(np.percentile(us, 99) < TARGETS["tick_p99_us"])}


def native_section(rng: np.random.Generator, sizes: dict[str, Any], progress: Any) -> dict[str, Any]:
    """Every native-solver measurement of the benchmark (see the module notes)."""
    quick = sizes["reps_fast"] < 100
    growth = _growth(rng, max(int(sizes["reps_fast"]) // 2, 10), progress)
    batch = _batch(rng, 400 if quick else 4000)
    tick = _controller_tick(rng, 200 if quick else 3000)
    first = _first_use()
    cached = first.get("cached", {}).get("first_solve_s")
    return {"growth": growth, "batch": batch, "controller_tick": tick, "first_use": first,
            "first_solve_pass": bool(cached is not None and cached < TARGETS["first_solve_s"]),
            "targets": TARGETS}
