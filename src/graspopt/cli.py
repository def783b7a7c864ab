"""The ``graspopt`` command line.

    graspopt demo [--hand salisbury|allegro] [--json]
    graspopt plan SCENE.toml [--objective minmax|sum|min_normal] [--json]
    graspopt bench [--quick] [--out DIR] [--json] [--physics]
    graspopt simulate SCENE.toml [--controller NAME] [--duration S] [--json] [--plot FILE]

Exit status: 0 on success, 1 when a scene has no feasible plan (simulate: the
object was dropped), 2 on bad input (unreadable or invalid scene, bad arguments).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SceneError
from graspopt.planner import plan_forces
from graspopt.scene import Scene, demo_scene_path, load_scene
from graspopt.solution import ForcePlan

__all__ = ["main"]


def _plan(scene: Scene, wrench: np.ndarray) -> ForcePlan:
    return plan_forces(scene.grasp, wrench, scene.objective, hand=scene.hand, q=scene.q)  # type: ignore[arg-type]


def plan_to_dict(plan: ForcePlan, names: Sequence[str]) -> dict[str, Any]:
    """JSON-ready summary of a plan (SI units)."""
    contacts = []
    for i, c in enumerate(plan.grasp.contacts):
        contacts.append({
            "name": names[i] if i < len(names) else f"contact {i}",
            "active": c.active, "model": c.model,
            "position": c.position.tolist(), "normal": c.normal.tolist(),
            "force_world": plan.forces_world[i].tolist(), "moment_world": plan.moments_world[i].tolist(),
            "normal_force": float(plan.normal_forces[i]),
            "tangential_force": float(np.hypot(*plan.tangential_forces[i])),
            "torsional_moment": float(plan.torsional_moments[i]),
            "epsilon": float(plan.epsilon[i]), "margin": float(plan.margins[i]),
        })
    out: dict[str, Any] = {
        "objective_name": plan.objective_name, "objective": plan.objective, "status": plan.status,
        "solve_time_s": plan.solve_time, "equilibrium_residual": plan.equilibrium_residual(),
        "wrench": plan.wrench.tolist(), "contacts": contacts,
    }
    if plan.joint_torques is not None:
        out["joint_torques"] = plan.joint_torques.tolist()
    return out


def _table(plan: ForcePlan, names: Sequence[str]) -> str:
    width = max(len(n) for n in names) if names else 8
    head = (f"{'contact':<{width}}  {'f_n [N]':>8} {'|f_t| [N]':>9} {'m [N*m]':>10} "
            f"{'eps':>9} {'margin':>9}")
    lines = [head, "-" * len(head)]
    for i, name in enumerate(names):
        # a passive contact is not in the objective: its eps means nothing to the plan
        eps = f"{plan.epsilon[i]:9.4g}" if plan.grasp.contacts[i].active else f"{'passive':>9}"
        lines.append(
            f"{name:<{width}}  {plan.normal_forces[i]:8.3f} {np.hypot(*plan.tangential_forces[i]):9.3f} "
            f"{plan.torsional_moments[i]:10.2e} {eps} {plan.margins[i]:9.3e}")
    return "\n".join(lines)


def _torque_table(plan: ForcePlan, hand: Any) -> str:
    tau = plan.joint_torques
    lines = [f"{'joint':<16} {'tau [N*m]':>10} {'limit':>8} {'use':>6}"]
    for name, t, lim in zip(hand.dof_names, tau, hand.torque_limits, strict=True):  # type: ignore[arg-type]
        lines.append(f"{name:<16} {t:10.4f} {lim:8.3f} {abs(t) / lim:6.1%}")
    return "\n".join(lines)


def run_scene(scene: Scene, *, as_json: bool, title: str) -> int:
    """Plan a scene (and its sweep); print a report; return the exit status."""
    amplitudes = scene.sweep_amplitudes if scene.sweep_amplitudes is not None else np.array([0.0])
    direction = scene.sweep_wrench if scene.sweep_wrench is not None else np.zeros(6)
    results: list[dict[str, Any]] = []
    first: ForcePlan | None = None
    worst: ForcePlan | None = None
    failure: tuple[float, str] | None = None
    for a in amplitudes:
        w = scene.wrench + a * direction
        try:
            plan = _plan(scene, w)
        except InfeasibleGraspError as exc:
            failure = failure or (float(a), str(exc))
            results.append({"amplitude": float(a), "feasible": False, "reason": exc.reason, "message": str(exc)})
            continue
        first = first or plan
        worst = plan if worst is None or plan.objective > worst.objective else worst
        results.append({"amplitude": float(a), "feasible": True, **plan_to_dict(plan, scene.names)})
    held = sum(r["feasible"] for r in results)
    verdict = (f"HELD: all {held} disturbance levels planned slip-safe within F_crush"
               + (" and the torque limits" if scene.hand is not None else "")
               + (f"; worst max eps = {worst.objective:.4g}" if worst else ""))
    if failure is not None:
        verdict = (f"NOT HELD from amplitude {failure[0]:g}: {held}/{len(results)} levels planned; "
                   f"first failure: {failure[1]}")
    if as_json:
        print(json.dumps({"scene": scene.source, "title": title, "verdict": verdict,
                          "held": failure is None, "results": results}, indent=2))
        return 0 if failure is None else 1
    print(title)
    print(f"scene: {scene.source}")
    print(f"objective: {scene.objective}; wrench (N, N*m about origin): {np.round(scene.wrench, 4).tolist()}")
    if first is not None:
        print("\nplan at the first disturbance level:")
        print(_table(first, scene.names))
        if scene.hand is not None:
            print("\njoint torques (what the actuators apply):")
            print(_torque_table(first, scene.hand))
    if len(results) > 1:
        print("\ndisturbance sweep:")
        print(f"{'amplitude':>9} {'max eps':>9} {'min margin':>11} {'max f_n [N]':>11}  status")
        for r in results:
            if r["feasible"]:
                f_n = max(c["normal_force"] for c in r["contacts"])
                margin = min(c["margin"] for c in r["contacts"])
                print(f"{r['amplitude']:9.3g} {r['objective']:9.4g} {margin:11.3e} {f_n:11.3f}  {r['status']}")
            else:
                print(f"{r['amplitude']:9.3g} {'-':>9} {'-':>11} {'-':>11}  infeasible ({r['reason']})")
    print(f"\nverdict: {verdict}")
    return 0 if failure is None else 1


def simulate_command(args: argparse.Namespace) -> int:
    """``graspopt simulate``: one controller in closed loop in MuJoCo; exit 0 held, 1 dropped."""
    from graspopt import physics

    if not physics.mujoco_available():
        print("graspopt: error: simulate needs MuJoCo: pip install 'graspopt[sim]'", file=sys.stderr)
        return 2
    scene = physics.load_physics_scene(args.scene)
    if args.disturbance == "sinusoid":
        dist: physics.ObjectWrench | None = physics.vertical_sinusoid(args.amplitude, args.frequency)
    elif args.disturbance in ("impulse", "ramp"):
        from graspopt.sim import Impulse, Ramp

        shape = (Impulse(args.amplitude, t0=0.1, width=0.02) if args.disturbance == "impulse"
                 else Ramp(args.amplitude, t0=0.1, limit=abs(args.amplitude)))
        dist = physics.ObjectWrench({2: shape}, label=f"vertical {args.disturbance}, {args.amplitude:g} N")
    elif args.disturbance == "random":
        dist = physics.band_limited_wrench(args.force_rms, args.moment_rms, duration=args.duration, seed=args.seed)
    else:
        dist = None
    kwargs = {"duration": args.duration, "control_rate": args.rate, "delay": args.delay, "disturbance": dist,
              "progress": not args.json and args.duration >= 2.0}
    names = [args.controller] if args.controller != "all" else list(physics.CONTROLLERS)
    results = physics.compare(scene, controllers=names, **kwargs)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        for r in results.values():
            r.plot(axes)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
    main_result = results[names[0]]
    if args.json:
        runs = {n: json.loads(r.to_json()) for n, r in results.items()}
        print(json.dumps({"scene": str(args.scene), "results": runs}, indent=2))
    else:
        print(f"graspopt simulate: {scene!r}")
        print(f"disturbance: {main_result.params['disturbance'] or 'none'}; control {args.rate:g} Hz, "
              f"delay {args.delay} tick(s), physics {main_result.params['physics_rate_hz']:g} Hz")
        for name, r in results.items():
            print(f"\n[{name}]")
            print(r.table())
            print(f"verdict: {r.verdict()}")
    return 0 if main_result.held else 1


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspopt",
        description="Grasp-force planning for sensorised robot hands "
                    "(Bicchi, Salisbury & Dario, ICRA 1989, generalised).",
        epilog="Exit status: 0 success, 1 no feasible plan, 2 bad input.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser("demo", help="plan the embedded demo scene (three fingers on a cylinder)")
    demo.add_argument("--hand", choices=("salisbury", "allegro"),
                      help="plan on a hand model instead, with joint torque limits")
    demo.add_argument("--json", action="store_true", help="print JSON instead of tables")
    plan = sub.add_parser("plan", help="plan a scene file (TOML; format in README)")
    plan.add_argument("scene", help="path to a scene TOML file")
    plan.add_argument("--objective", choices=("minmax", "sum", "min_normal"),
                      help="override the scene's [planner] objective")
    plan.add_argument("--json", action="store_true", help="print JSON instead of tables")
    bench = sub.add_parser("bench", help="run the benchmark (accuracy, speed, quality)")
    bench.add_argument("--quick", action="store_true", help="small sizes (CI)")
    bench.add_argument("--out", default="bench-out", help="output folder (default: bench-out)")
    bench.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    bench.add_argument("--json", action="store_true", help="print the JSON results")
    bench.add_argument("--physics", action="store_true",
                       help="also the physics section (MuJoCo closed loop, both hands, every controller)")
    sim = sub.add_parser("simulate", help="closed-loop physics of a hand scene in MuJoCo (graspopt[sim])")
    sim.add_argument("scene", help="path to a scene TOML file with [hand] and an [object] shape and mass")
    sim.add_argument("--controller", default="graspopt", choices=("graspopt", "analytic", "beta0", "squeeze",
                                                                   "open_loop", "all"),
                     help="controller (default graspopt; squeeze also runs graspopt for its mean force)")
    sim.add_argument("--duration", type=float, default=2.0, help="simulated seconds (default 2)")
    sim.add_argument("--rate", type=float, default=500.0, help="control rate, Hz (default 500)")
    sim.add_argument("--delay", type=int, default=1, help="control delay, ticks (default 1)")
    sim.add_argument("--disturbance", choices=("sinusoid", "random", "impulse", "ramp", "none"),
                     default="sinusoid",
                     help="vertical sinusoid (scene A, default), band-limited random wrench (scene B), a vertical "
                          "20 ms impulse or a ramp (AMPLITUDE N/s up to AMPLITUDE N) from t = 0.1 s")
    sim.add_argument("--amplitude", type=float, default=3.0,
                     help="sinusoid / impulse / ramp amplitude, N (default 3)")
    sim.add_argument("--frequency", type=float, default=4.0, help="sinusoid frequency, Hz (default 4)")
    sim.add_argument("--force-rms", type=float, default=2.0, help="random force rms per axis, N (default 2)")
    sim.add_argument("--moment-rms", type=float, default=0.02, help="random moment rms per axis, N*m")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sim.add_argument("--json", action="store_true", help="print JSON instead of tables")
    sim.add_argument("--plot", metavar="FILE", help="write drift / slip / torque plots (PNG)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graspopt`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "demo":
            scene = load_scene(demo_scene_path(args.hand))
            title = ("graspopt demo: " + (f"{args.hand} hand holding a sphere" if args.hand
                     else "three fingers on a cylinder (paper, section 4)"))
            return run_scene(scene, as_json=args.json, title=title)
        if args.command == "plan":
            scene = load_scene(args.scene)
            if args.objective:
                scene.objective = args.objective
            return run_scene(scene, as_json=args.json, title="graspopt plan")
        if args.command == "simulate":
            return simulate_command(args)
        if args.command == "bench":
            from graspopt.bench import run_benchmark

            result = run_benchmark(args.out, quick=args.quick, seed=args.seed, progress=not args.json,
                                   physics=args.physics)
            if args.json:
                print(json.dumps(result, indent=2, default=str))
                return 0
            print(f"benchmark written to {args.out}/ (bench.json, bench.md, *.png) "
                  f"in {result['meta']['wall_s']:.0f} s")
            for key, entry in result["targets"].items():
                if isinstance(entry, dict) and "speedup" in entry:
                    speedup = f"{entry['speedup']:.2f}x" if entry["speedup"] is not None else "n/a"
                    verdict = "PASS" if entry.get("pass") else "FAIL"
                    print(f"  {key:16s} speed-up {speedup:>8s} (target {entry['speedup_target']:g}x): {verdict}")
            return 0
    except SceneError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        return 2
    except (GraspOptError, ValueError) as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        return 2
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
