"""Soak: ForcePlanner and GraspController under faulty geometry and sensor data.

    python benchmarks/soak.py [--ticks N] [--seed S] [--backend NAME] [--deadline S|auto|none]
                              [--loops both|planner|controller] [--json]   (default 100,000 ticks, ~2 min)

Two loops share the tick budget (70% / 30%; ``--loops planner``: all of it to the first):

- **planner**: ``ForcePlanner`` (default backend) on random grasps of 2-5 contacts
  (:func:`graspopt.testing.random_grasp`), re-planned every tick with new positions, normals and
  wrench; most ticks are a small random walk around a nominal state, the others carry a fault:
  NaN / inf entries, position and wrench jumps, flipped normals, zero or subnormal normals,
  huge (1e200) non-unit normals, huge (1e300) wrenches and positions, saturated wrenches;
- **controller**: ``GraspController`` on the Salisbury hand holding a ball, fed the fingertip
  F/T readings of a plan (tests/test_grasp_controller.py ``readings_for``) with noise and the same
  kinds of faults on the readings and on q (NaN, jumps, sign flips, per-axis saturation, zero
  readings, huge values).

Per tick: no exception may escape; every plan flagged ``optimal`` is checked independently
(tests/helpers.py ``plan_defects``: equilibrium to 1e-9 relative, margins and [f_min, F_crush]
to 1e-9 N) against the geometry and wrench that were *given* (a planner that silently kept an
old or zeroed geometry fails), and a controller's torques must be finite and within the hand's
limits; the tick time is recorded, and against the planner's deadline (``ForcePlanner(deadline=...)``,
``--deadline``, default "auto": :func:`graspopt.force_planner.default_deadline`): the ticks longer than
deadline + 1 ms are counted.  Reported
first: ticks that raised (must be 0), bad plans held (a plan whose verdict says held but which fails the
independent check, or whose status says it is no solution: must be 0), the longest tick against its
deadline.  :func:`run_soak` returns the counts; tests/test_soak.py runs it for ~3 s.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "tests") not in sys.path:  # the test helpers: one plan check, the controller readings
    sys.path.insert(0, str(ROOT / "tests"))

from helpers import plan_defects  # noqa: E402
from test_grasp_controller import PARAMS, readings_for  # noqa: E402

import graspopt as go  # noqa: E402
from graspopt.control import GraspController  # noqa: E402
from graspopt.status import NO_SOLUTION  # noqa: E402
from graspopt.testing import random_grasp, random_wrench  # noqa: E402

PLANNER_FAULTS = ("nan_wrench", "inf_position", "nan_normal", "zero_normal", "tiny_normal", "huge_normal",
                  "flipped_normal", "position_jump", "wrench_jump", "huge_wrench", "huge_position",
                  "saturated_wrench")
SENSOR_FAULTS = ("nan_force", "nan_moment", "nan_q", "q_jump", "flipped_force", "saturated", "zero_reading",
                 "huge_force", "reading_jump", "tangent_only", "huge_wrench_given")
FAULT_RATE = 0.3  # fraction of ticks with a fault
#: a tick longer than its planner's deadline by more than this is counted as over it, s
DEADLINE_SLACK = 1e-3


class GarbageCollectorClock:
    """The time Python's cyclic garbage collector ran, s (``gc.callbacks``): a collection that
    starts inside a tick is paid by that tick, whatever code the tick runs."""

    def __init__(self) -> None:
        self.total = 0.0
        self._started = 0.0

    def __call__(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._started = time.thread_time()
        else:
            self.total += time.thread_time() - self._started

    def __enter__(self) -> GarbageCollectorClock:
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self)


GC_CLOCK = GarbageCollectorClock()


def _unit_rows(n: np.ndarray) -> np.ndarray:
    big = np.abs(n).max(axis=1, keepdims=True)
    m = n / np.where(big > 0, big, 1.0)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def _planner_fault(kind: str, P: np.ndarray, N: np.ndarray, w: np.ndarray, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    P, N, w = P.copy(), N.copy(), w.copy()
    i = int(rng.integers(len(P)))
    if kind == "nan_wrench":
        w[int(rng.integers(6))] = np.nan
    elif kind == "inf_position":
        P[i, int(rng.integers(3))] = np.inf * rng.choice([-1, 1])
    elif kind == "nan_normal":
        N[i, int(rng.integers(3))] = np.nan
    elif kind == "zero_normal":
        N[i] = 0.0
    elif kind == "tiny_normal":
        N[i] *= 5e-324 / np.abs(N[i]).max()
    elif kind == "huge_normal":
        N[i] *= 1e200
    elif kind == "flipped_normal":
        N[i] = -N[i]
    elif kind == "position_jump":
        P[i] += rng.normal(scale=0.05, size=3)
    elif kind == "wrench_jump":
        w *= 10.0 ** rng.uniform(0.5, 2.0)
    elif kind == "huge_wrench":
        w[int(rng.integers(6))] = 1e300 * rng.choice([-1, 1])
    elif kind == "huge_position":
        P[i] = 1e300 * rng.choice([-1, 1])
    elif kind == "saturated_wrench":
        w = np.clip(w * 20.0, -5.0, 5.0)
    return P, N, w


def _geometry_matches(plan: Any, P: np.ndarray, N: np.ndarray) -> bool:
    """The plan was made for the geometry given this tick (unit normals along the given ones)."""
    return bool(np.allclose(plan.grasp.positions, P, rtol=0, atol=1e-12)
                and np.allclose(plan.grasp.normals, _unit_rows(N), rtol=0, atol=1e-12))


def _keep(stats: dict[str, Any], case: dict[str, Any], limit: int = 20) -> None:
    """Keep the inputs of a failing tick (the first ``limit``), JSON-ready, to reproduce it."""
    if len(stats["repro"]) < limit:
        stats["repro"].append({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in case.items()})


def _record_tick(stats: dict[str, Any], loop: str, kind: str, dt: float, caught: list[warnings.WarningMessage],
                 deadline: float | None = None, cpu: float = 0.0, gc_s: float = 0.0) -> None:
    stats["ticks"][loop] += 1
    if dt > stats["max_tick_s"][loop]:
        stats["max_tick_s"][loop] = dt
        stats["slowest"][loop] = kind
    if deadline is not None:
        excess = dt - deadline
        if excess > stats["max_over_deadline_s"].get(loop, -np.inf):
            stats["max_over_deadline_s"][loop] = excess
        # the tick's CPU time (time.thread_time): what the budgets bound, without the machine's pauses
        if cpu - deadline > stats["max_cpu_over_deadline_s"].get(loop, -np.inf):
            stats["max_cpu_over_deadline_s"][loop] = cpu - deadline
        if cpu - deadline > DEADLINE_SLACK:
            stats["cpu_over_deadline"][loop] += 1
            stats["gc_over_deadline"][loop] += cpu - gc_s - deadline <= DEADLINE_SLACK
            if len(stats["cpu_late"]) < 50:
                stats["cpu_late"].append(f"{loop} {kind}: CPU {cpu * 1e3:.2f} ms (garbage collector "
                                         f"{gc_s * 1e3:.2f} ms), deadline {deadline * 1e3:.2f} ms")
        if excess > DEADLINE_SLACK:
            stats["over_deadline"][loop] += 1
            if len(stats["late"]) < 20:
                stats["late"].append(f"{loop} {kind}: {dt * 1e3:.2f} ms, deadline {deadline * 1e3:.2f} ms")
    for w in caught:  # what a tick would print on the console (numpy's overflow warnings...)
        stats["warnings"][f"{Path(w.filename).name}:{w.lineno} {w.category.__name__}: {w.message}"[:160]] += 1


def _held_but_bad(plan: Any, defects: list[str]) -> bool:
    """The plan's verdict says it holds, yet it is no solution or fails the independent check."""
    return bool(plan.is_held() and (plan.status in NO_SOLUTION or defects))


def soak_planner(ticks: int, rng: np.random.Generator, stats: dict[str, Any], progress: Any = None,
                 backend: dict[str, Any] | None = None) -> None:
    """``ticks`` ForcePlanner ticks over a few random grasps (one planner each); ``backend``:
    ForcePlanner keyword arguments (``{}``: its default backend)."""
    per_grasp = max(ticks // 8, 1)
    done = 0
    seed = 0
    while done < ticks:
        seed += 1
        grasp = random_grasp(np.random.default_rng(10_000 + seed), int(rng.integers(2, 6)))
        planner = go.ForcePlanner(grasp, **(backend or {}))
        P0, N0 = grasp.positions.copy(), grasp.normals.copy()
        w0 = 0.3 * random_wrench(rng)
        for _ in range(min(per_grasp, ticks - done)):
            # a small random walk around the nominal state (sensor noise, a moving object)
            P = P0 + rng.normal(scale=1e-3, size=P0.shape)
            N = _unit_rows(N0 + rng.normal(scale=0.02, size=N0.shape))
            w = w0 + rng.normal(scale=0.05, size=6)
            kind = "good"
            if rng.random() < FAULT_RATE:
                kind = str(rng.choice(PLANNER_FAULTS))
                P, N, w = _planner_fault(kind, P, N, w, rng)
            start, cpu, collected = time.perf_counter(), time.thread_time(), GC_CLOCK.total
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    plan = planner.solve(w, P, N)
            except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
                stats["exceptions"].append(f"planner {kind}: {type(exc).__name__}: {exc}"[:300])
                continue
            finally:
                _record_tick(stats, "planner", f"seed {seed} {kind}", time.perf_counter() - start, caught,
                             planner.deadline, time.thread_time() - cpu, GC_CLOCK.total - collected)
                done += 1
                if progress is not None:
                    progress.update(1)
            stats["status"][f"planner:{kind}:{plan.status}"] += 1
            if stats["cpu_late"] and stats["cpu_late"][-1].startswith(f"planner seed {seed} {kind}:") \
                    and "path" not in stats["cpu_late"][-1]:
                # which of the solver's paths the late tick took
                stats["cpu_late"][-1] += f"; tick {done - 1}, {plan.status}, path " + ", ".join(
                    f"{key}={plan.info[key]}" for key in ("iterations", "fallback_solver", "active_set", "restored",
                                                          "refined", "warm_start_failed", "native_status",
                                                          "kernel_status", "reason") if key in plan.info)
            defects = []
            if plan.status not in NO_SOLUTION:
                defects = plan_defects(plan, plan.grasp, w)
                if not _geometry_matches(plan, P, N):
                    defects.append("the plan is not for the geometry given this tick")
            if _held_but_bad(plan, defects):
                stats["bad_held"].append(f"planner seed {seed} {kind} {plan.status}: " + "; ".join(defects)[:300])
            if plan.status == "optimal":
                stats["optimal"]["planner"] += 1
                if defects:
                    stats["unsafe_optimal"].append(f"planner seed {seed} {kind}: " + "; ".join(defects)[:300])
                    _keep(stats, {"loop": "planner", "grasp_seed": 10_000 + seed, "tick": done - 1, "kind": kind,
                                  "positions": P, "normals": N, "wrench": w, "defects": defects})


def _sensor_fault(kind: str, q: np.ndarray, F: np.ndarray, M: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
    q, F, M = q.copy(), F.copy(), M.copy()
    i = int(rng.integers(len(F)))
    wrench = None
    if kind == "nan_force":
        F[i, int(rng.integers(3))] = np.nan
    elif kind == "nan_moment":
        M[i, int(rng.integers(3))] = np.nan
    elif kind == "nan_q":
        q[int(rng.integers(len(q)))] = np.nan
    elif kind == "q_jump":
        q += rng.normal(scale=0.3, size=q.shape)
    elif kind == "flipped_force":
        F[i], M[i] = -F[i], -M[i]
    elif kind == "saturated":
        F, M = np.clip(F * 5.0, -2.0, 2.0), np.clip(M * 5.0, -0.02, 0.02)
    elif kind == "zero_reading":
        F[i], M[i] = 0.0, 0.0
    elif kind == "huge_force":
        F[i] *= 1e300
    elif kind == "reading_jump":
        F[i] *= rng.uniform(3.0, 30.0)
        M[i] *= rng.uniform(3.0, 30.0)
    elif kind == "tangent_only":
        F[i] = np.cross(F[i], rng.normal(size=3))
    elif kind == "huge_wrench_given":
        wrench = np.array([0.0, 0.0, -1e300, 0.0, 0.0, 0.0])
    return q, F, M, wrench


def soak_controller(ticks: int, rng: np.random.Generator, stats: dict[str, Any], progress: Any = None,
                    backend: dict[str, Any] | None = None) -> None:
    """``ticks`` GraspController ticks (Salisbury hand, a ball) on noisy and faulty readings."""
    hand = go.Hand.salisbury()
    ball = go.Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q0 = hand.grasp_configuration(ball)
    grasp = hand.grasp(q0, ball, **PARAMS)
    planner = go.ForcePlanner(grasp, hand=hand, q=q0, **(backend or {}))
    controller = GraspController(hand, planner)
    limits = np.asarray(hand.torque_limits, dtype=float)
    base = planner.solve([0.0, 0.0, -0.981, 0.0, 0.0, 0.0], q=q0)
    F0, M0 = readings_for(hand, q0, grasp, base)
    for tick in range(ticks):
        q = q0 + rng.normal(scale=1e-3, size=q0.shape)
        F = F0 * (1.0 + rng.normal(scale=0.05)) + rng.normal(scale=0.02, size=F0.shape)
        M = M0 + rng.normal(scale=2e-4, size=M0.shape)
        kind, wrench = "good", None
        if rng.random() < FAULT_RATE:
            kind = str(rng.choice(SENSOR_FAULTS))
            q, F, M, wrench = _sensor_fault(kind, q, F, M, rng)
        start, cpu, collected = time.perf_counter(), time.thread_time(), GC_CLOCK.total
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                cmd = controller.tick(q, F, M, wrench=wrench)
        except Exception as exc:  # noqa: BLE001
            stats["exceptions"].append(f"controller {kind}: {type(exc).__name__}: {exc}"[:300])
            continue
        finally:
            _record_tick(stats, "controller", kind, time.perf_counter() - start, caught, planner.deadline,
                         time.thread_time() - cpu, GC_CLOCK.total - collected)
            if progress is not None:
                progress.update(1)
        stats["status"][f"controller:{kind}:{cmd.reason if cmd.held else 'ok'}"] += 1
        tau = np.asarray(cmd.joint_torques, dtype=float)
        if tau.shape != (hand.nv,) or not np.all(np.isfinite(tau)) or np.any(np.abs(tau) > limits + 1e-9):
            stats["unsafe_optimal"].append(f"controller {kind}: torques {tau.tolist()} outside the limits")
            _keep(stats, {"loop": "controller", "tick": tick, "kind": kind, "q": q, "forces": F, "moments": M,
                          "wrench": wrench, "held": cmd.held, "reason": cmd.reason,
                          "excess": float(np.max(np.abs(tau) - limits))})
        plan = cmd.plan
        if plan is not None and plan.is_held(limits) and (cmd.held or plan.status in NO_SOLUTION):
            stats["bad_held"].append(f"controller {kind} {plan.status}: a plan that is no solution says held")
        if plan is not None and plan.status == "optimal" and not cmd.held:
            stats["optimal"]["controller"] += 1
            defects = plan_defects(plan, plan.grasp, plan.wrench)
            if not np.allclose(plan.wrench, cmd.wrench, rtol=0, atol=0):
                defects.append("the plan's wrench is not the tick's")
            if defects:
                stats["unsafe_optimal"].append(f"controller {kind}: " + "; ".join(defects)[:300])


LOOPS = {"both": 0.7, "planner": 1.0, "controller": 0.0}  # the planner loop's share of the ticks


def run_soak(ticks: int = 100_000, seed: int = 0, progress: bool = False, backend: str | None = None,
             deadline: float | str | None = "auto", loops: str = "both") -> dict[str, Any]:
    """Run the loops (``loops``: "both", "planner" or "controller") for ``ticks`` ticks in total
    (ForcePlanner ``backend``, default its own; ``deadline`` as ForcePlanner's); the counts (JSON-ready)."""
    from tqdm import tqdm

    if loops not in LOOPS:
        raise ValueError(f"loops={loops!r}: must be one of {sorted(LOOPS)}")
    rng = np.random.default_rng(seed)
    stats: dict[str, Any] = {"ticks": Counter(), "max_tick_s": {"planner": 0.0, "controller": 0.0},
                             "optimal": Counter(), "status": Counter(), "exceptions": [], "unsafe_optimal": [],
                             "warnings": Counter(), "slowest": {}, "repro": [], "bad_held": [],
                             "over_deadline": Counter(), "max_over_deadline_s": {}, "late": [],
                             "cpu_over_deadline": Counter(), "max_cpu_over_deadline_s": {},
                             "gc_over_deadline": Counter(), "cpu_late": []}
    n_planner = int(round(LOOPS[loops] * ticks))
    start = time.perf_counter()
    with tqdm(total=ticks, desc="soak", disable=not progress, leave=False, file=sys.stderr, mininterval=1.0,
              unit="tick") as bar:
        kw: dict[str, Any] = {"deadline": deadline}
        if backend is not None:
            kw["backend"] = backend
        with GC_CLOCK:
            soak_planner(n_planner, rng, stats, bar, kw)
            soak_controller(ticks - n_planner, rng, stats, bar, kw)
    wall = time.perf_counter() - start
    return {
        "backend": backend or "default", "deadline": deadline, "loops": loops, "seed": seed,
        "ticks": dict(stats["ticks"]), "total_ticks": sum(stats["ticks"].values()),
        "wall_s": wall, "ticks_raised": len(stats["exceptions"]), "bad_plans_held": len(stats["bad_held"]),
        "over_deadline": dict(stats["over_deadline"]), "max_over_deadline_s": stats["max_over_deadline_s"],
        "cpu_over_deadline": dict(stats["cpu_over_deadline"]),
        "max_cpu_over_deadline_s": stats["max_cpu_over_deadline_s"],
        "gc_over_deadline": dict(stats["gc_over_deadline"]), "cpu_late_ticks": stats["cpu_late"],
        "gc_s": GC_CLOCK.total,
        "late_ticks": stats["late"], "bad_held": stats["bad_held"][:20],
        "ticks_per_s": sum(stats["ticks"].values()) / wall, "max_tick_s": stats["max_tick_s"],
        "slowest_tick": stats["slowest"],
        "optimal": dict(stats["optimal"]), "exceptions": stats["exceptions"],
        "unsafe_optimal": stats["unsafe_optimal"], "repro": stats["repro"], "warnings": dict(stats["warnings"]),
        "status": dict(sorted(stats["status"].items())),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=100_000, help="ticks in total (default 100,000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--backend", help="ForcePlanner backend (default: ForcePlanner's default)")
    parser.add_argument("--deadline", default="auto",
                        help="ForcePlanner's deadline: seconds, 'auto' (default: its own) or 'none'")
    parser.add_argument("--loops", default="both", choices=sorted(LOOPS),
                        help="which loops run (default both: 70%% planner, 30%% controller)")
    parser.add_argument("--json", action="store_true", help="print the full result as JSON")
    args = parser.parse_args(argv)
    deadline: float | str | None = args.deadline
    if args.deadline == "none":
        deadline = None
    elif args.deadline != "auto":
        deadline = float(args.deadline)
    result = run_soak(args.ticks, args.seed, progress=not args.json, backend=args.backend, deadline=deadline,
                      loops=args.loops)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        excess = {k: f"{v * 1e3:+.2f} ms" for k, v in result["max_over_deadline_s"].items()}
        print(f"soak: ticks raised {result['ticks_raised']}; bad plans held {result['bad_plans_held']}; "
              f"longest tick minus its deadline {excess}, ticks over deadline + {DEADLINE_SLACK * 1e3:g} ms "
              f"{result['over_deadline']} (deadline {result['deadline']}); in CPU time (the machine's pauses "
              f"left out): longest minus deadline "
              f"{ {k: f'{v * 1e3:+.2f} ms' for k, v in result['max_cpu_over_deadline_s'].items()} }, "
              f"over deadline + {DEADLINE_SLACK * 1e3:g} ms {result['cpu_over_deadline']}")
        for line in result["late_ticks"][:10]:
            print("  late: " + line)
        print(f"soak: garbage collector {result['gc_s']:.2f} s in all; ticks over deadline + "
              f"{DEADLINE_SLACK * 1e3:g} ms in CPU time only because of it {result['gc_over_deadline']}")
        for line in result["cpu_late_ticks"][:10]:
            print("  late in CPU time: " + line)
        print(f"soak: {result['total_ticks']} ticks ({result['ticks']}) in {result['wall_s']:.1f} s, "
              f"{result['ticks_per_s']:.0f} ticks/s; max tick {result['max_tick_s']} ({result['slowest_tick']}); "
              f"optimal plans checked {result['optimal']}; exceptions {len(result['exceptions'])}; unsafe optimal "
              f"{len(result['unsafe_optimal'])}; ticks that warned {sum(result['warnings'].values())}")
        for line in (result["exceptions"] + result["unsafe_optimal"] + result["bad_held"])[:20]:
            print("  " + line)
    return 0 if not result["exceptions"] and not result["unsafe_optimal"] and not result["bad_plans_held"] else 1


if __name__ == "__main__":
    sys.exit(main())
