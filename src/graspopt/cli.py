"""The ``graspopt`` command line (also ``python -m graspopt``).

    graspopt demo [--hand salisbury|allegro] [--json]
    graspopt plan SCENE.toml [--objective minmax|sum|min_normal] [--capacity[=DIR]] [--json]
    graspopt bench [--quick] [--out DIR] [--seed N] [--json] [--physics]
    graspopt simulate SCENE.toml [--controller NAME] [--duration S] [--json] [--plot FILE]
    graspopt simulate --sweep SWEEP.toml [--out FILE] [--workers N] [--json] [--plot FILE]
    graspopt rank DATASET --out RESULTS [--scheduler ADDRESS] [--workers N] [--metrics] [--json]
    graspopt compile [--json] [--quiet]
    graspopt --version | --help

Exit status (:data:`EXIT_STATUS`):

- 0: success (every disturbance level HELD; every benchmark target met; the load
  capacity computed, a load factor >= 1 with ``--capacity`` alone);
- 1: the scene is NOT HELD: some level has no plan, or its plan breaks a limit
  (slip, F_min/F_crush, joint torques; :func:`graspopt.solution.verdict`); with
  ``--capacity``: the scene wrench cannot be held (a load factor below 1; or, with a
  direction, no capacity on top of it); ``simulate``:
  the object was dropped (``simulate --sweep``: 0 when every cell ran, held or not);
- 2: bad input: an unreadable or invalid scene file, bad arguments (``--sweep``: also a cell
  whose parameters could not be simulated);
- 3: a benchmark target missed, or an environment problem (an output folder that
  cannot be written, out of memory, ``simulate`` without MuJoCo);
- 4: an internal error (a bug in graspopt: please report it);
- 130: interrupted (Ctrl-C).  A closed standard output (``graspopt demo | head``) ends
  quietly with 3.

Every error is one line on stderr, ``graspopt: error: ...``; user-supplied text
(names, paths, values) is printed with control characters escaped, so a scene
cannot move the cursor or fake a verdict line.  ``GRASPOPT_DEBUG=1`` adds the
traceback of an internal error.  The first run after an install also prints one line on
stderr while numba compiles graspopt's kernels (``graspopt._jit.COMPILE_NOTICE``; stdout stays clean).

Adding a subcommand: write ``_x_args(parser)`` and ``_x(args) -> int`` and add one
entry to :data:`COMMANDS`.  The heavy modules (cvxpy, Pinocchio, matplotlib) are
imported inside the commands, so ``graspopt --help`` starts fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

from graspopt import __version__

if TYPE_CHECKING:
    from graspopt.scene import Scene
    from graspopt.solution import ForcePlan

__all__ = ["COMMANDS", "EXIT_STATUS", "main", "plan_to_dict", "run_capacity",
           "run_scene"]

EXIT_OK, EXIT_NOT_HELD, EXIT_BAD_INPUT, EXIT_ENVIRONMENT, EXIT_INTERNAL = 0, 1, 2, 3, 4
EXIT_STATUS = {
    EXIT_OK: "success",
    EXIT_NOT_HELD: "not held: no plan, or a plan that breaks a limit, at some disturbance level (--capacity: "
                   "the scene wrench cannot be held, a load factor below 1)",
    EXIT_BAD_INPUT: "bad input (scene file or arguments)",
    EXIT_ENVIRONMENT: "a benchmark target missed, or an environment problem (output folder, memory)",
    EXIT_INTERNAL: "internal error (a bug: please report it)",
}
#: Longest error line, characters (a hostile value is never echoed whole).
MAX_ERROR = 500


class CLIError(Exception):
    """An error that ends the command with ``status`` and one line of ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def clean(text: object, limit: int | None = None) -> str:
    """``text`` safe for a terminal: control characters (ANSI escapes, CR, newlines) escaped.

    Printable characters, including non-ASCII letters, are kept; ``limit`` cuts long text.
    """
    s = str(text)
    if not s.isprintable():
        s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    if limit is not None and len(s) > limit:
        s = s[: limit - 3] + "..."
    return s


def _error(message: object) -> None:
    print(f"graspopt: error: {clean(message, MAX_ERROR)}", file=sys.stderr)


def _warn(message: object) -> None:
    print(f"graspopt: warning: {clean(message, MAX_ERROR)}", file=sys.stderr)


# --------------------------------------------------------------------------- plan / demo


def _plan(scene: Scene, wrench: Any) -> ForcePlan:
    from graspopt.planner import plan_forces

    return plan_forces(scene.grasp, wrench, scene.objective, hand=scene.hand, q=scene.q)  # type: ignore[arg-type]


def plan_to_dict(plan: ForcePlan, names: Sequence[str] | None = None) -> dict[str, Any]:
    """JSON-ready summary of a plan (SI units; non-finite numbers are left to the caller).

    ``names`` label the contacts; default: their own names (``plan.contact_labels()``: the
    Contact's name, else ``"contact i"``).
    """
    import numpy as np

    labels = plan.contact_labels()
    boundary = plan.on_slip_boundary
    contacts = []
    for i, c in enumerate(plan.grasp.contacts):
        contacts.append({
            "name": names[i] if names is not None and i < len(names) else labels[i],
            "active": c.active, "model": c.model,
            "position": c.position.tolist(), "normal": c.normal.tolist(),
            "force_world": plan.forces_world[i].tolist(), "moment_world": plan.moments_world[i].tolist(),
            "normal_force": float(plan.normal_forces[i]),
            "tangential_force": float(np.hypot(*plan.tangential_forces[i])),
            "torsional_moment": float(plan.torsional_moments[i]),
            "epsilon": float(plan.epsilon[i]), "margin": float(plan.margins[i]),
            "on_slip_boundary": bool(boundary[i]),
        })
    out: dict[str, Any] = {
        "objective_name": plan.objective_name, "objective": plan.objective, "status": plan.status,
        "solve_time_s": plan.solve_time, "equilibrium_residual": plan.equilibrium_residual(),
        "wrench": plan.wrench.tolist(), "contacts": contacts,
    }
    if plan.joint_torques is not None:
        out["joint_torques"] = plan.joint_torques.tolist()
    return out


_LEGEND = ("eps = alpha |f_n - F_nom| + beta / margin (eq. 3; dimensionless for alpha in 1/N, beta in N;\n"
           "  smaller is better); margin = distance from the slip limit (eq. 2 / eq. 10), N (soft contacts:\n"
           "  in the mixed (f_n, f_t, m) space of eq. 10), >= 0 means no slip.  'boundary': |margin| <= 1e-9 N\n"
           "  (LIMIT_TOL), on the slip limit: no slip, no reserve; its eps uses margin 1e-9 N; inf beyond it.")


def _table(plan: ForcePlan, names: Sequence[str]) -> str:
    import numpy as np

    shown = [clean(n) for n in names]
    width = max(7, *(len(n) for n in shown)) if shown else 8
    head = (f"{'contact':<{width}}  {'f_n [N]':>8} {'|f_t| [N]':>9} {'m [N*m]':>10} "
            f"{'eps [-]':>9} {'margin [N]':>10}")
    lines = [head, "-" * len(head)]
    boundary = plan.on_slip_boundary
    for i, name in enumerate(shown):
        # a passive contact is not in the objective: its eps means nothing to the plan
        eps = f"{plan.epsilon[i]:9.4g}" if plan.grasp.contacts[i].active else f"{'passive':>9}"
        lines.append(
            f"{name:<{width}}  {plan.normal_forces[i]:8.3f} {np.hypot(*plan.tangential_forces[i]):9.3f} "
            f"{plan.torsional_moments[i]:10.2e} {eps} {plan.margins[i]:10.3e}" + ("  boundary" if boundary[i] else ""))
    return "\n".join(lines)


#: Longest joint name a torque table prints whole (a URDF's names are not bounded), characters.
MAX_JOINT_NAME = 64


def _torque_table(plan: ForcePlan, hand: Any) -> str:
    tau = plan.joint_torques
    names = [clean(n, MAX_JOINT_NAME) for n in hand.dof_names]
    width = max(len("joint"), *(len(n) for n in names)) if names else len("joint")  # as wide as the longest name
    lines = [f"{'joint':<{width}} {'tau [N*m]':>10} {'limit [N*m]':>11} {'use':>6}"]
    for name, t, lim in zip(names, tau, hand.torque_limits, strict=True):  # type: ignore[arg-type]
        lines.append(f"{name:<{width}} {t:10.4f} {lim:11.3f} {abs(t) / lim:6.1%}")
    return "\n".join(lines)


def _vec(v: Any) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def run_scene(scene: Scene, *, as_json: bool, title: str) -> int:
    """Plan a scene at each sweep level; print a report and the verdict; return the exit status.

    The verdict is :func:`graspopt.solution.verdict` at every level: HELD only when every
    level has a plan and every plan holds.
    """
    import numpy as np

    from graspopt.exceptions import InfeasibleGraspError, SolverError
    from graspopt.solution import verdict

    for w in scene.warnings:
        _warn(f"{scene.source}: {w}")
    amplitudes = scene.sweep_amplitudes if scene.sweep_amplitudes is not None else np.array([0.0])
    direction = scene.sweep_wrench if scene.sweep_wrench is not None else np.zeros(6)
    limits = scene.hand.torque_limits if scene.hand is not None else None
    joints = scene.hand.dof_names if scene.hand is not None else None
    results: list[dict[str, Any]] = []
    first: ForcePlan | None = None
    worst: ForcePlan | None = None
    failure: tuple[float, str] | None = None
    for a in amplitudes:
        w = scene.wrench + a * direction
        try:
            plan = _plan(scene, w)
        except (InfeasibleGraspError, SolverError) as exc:
            reason = exc.reason if isinstance(exc, InfeasibleGraspError) else "solver_error"
            failure = failure or (float(a), f"no plan ({reason}): {exc}")
            results.append({"amplitude": float(a), "feasible": False, "held": False, "reason": reason,
                            "message": str(exc)})
            continue
        v = verdict(plan, torque_limits=limits, names=scene.names, joint_names=joints)
        if not v.held:
            failure = failure or (float(a), "the plan breaks a limit: " + "; ".join(v.reasons))
        first = first or plan
        worst = plan if worst is None or plan.objective > worst.objective else worst
        results.append({"amplitude": float(a), "feasible": True, "held": v.held, "reasons": list(v.reasons),
                        "on_slip_boundary": list(v.on_slip_boundary), **plan_to_dict(plan, scene.names)})
    held = sum(r["held"] for r in results)
    on_edge = sum(bool(r.get("on_slip_boundary")) for r in results)
    if failure is None:
        verdict_line = (f"HELD: all {held} disturbance levels planned within every limit (slip, F_min/F_crush"
                        + (", joint torques" if scene.hand is not None else "") + ")"
                        + (f"; worst max eps = {worst.objective:.4g}" if worst else "")
                        + (f"; {on_edge} level(s) with contacts on their slip boundary (no reserve)" if on_edge
                           else ""))
    else:
        verdict_line = (f"NOT HELD from amplitude {failure[0]:g}: {held}/{len(results)} levels hold; "
                        f"first failure: {failure[1]}")
    status = EXIT_OK if failure is None else EXIT_NOT_HELD
    if as_json:
        import json

        from graspopt.bench.report import json_safe  # the project's one JSON-safe converter (inf, NaN -> null)

        payload = {"scene": scene.source, "title": title, "verdict": verdict_line, "held": failure is None,
                   "warnings": scene.warnings, "wrench": scene.wrench.tolist(),
                   "sweep_wrench": None if scene.sweep_wrench is None else scene.sweep_wrench.tolist(),
                   "results": results}
        print(json.dumps(json_safe(payload), indent=2, allow_nan=False))
        return status
    print(clean(title))
    print(f"scene: {clean(scene.source)}")
    print(f"objective: {scene.objective}")
    print(f"wrench on the object (weight included): force {_vec(scene.wrench[:3])} N, "
          f"moment {_vec(scene.wrench[3:])} N*m about the origin")
    if len(results) > 1:
        print(f"sweep: level a adds a * {_vec(direction)} (force N, moment N*m) to that wrench, "
              f"a in {_vec(amplitudes)}")
    if first is not None:
        level = next(r["amplitude"] for r in results if r["feasible"])
        print(f"\nplan at the first planned level (amplitude {level:g}):")
        print(_table(first, scene.names))
        if scene.hand is not None:
            print("\njoint torques (what the actuators apply):")
            print(_torque_table(first, scene.hand))
        print(_LEGEND)
    if len(results) > 1:
        print("\ndisturbance sweep:")
        print(f"{'amplitude':>9} {'max eps':>9} {'min margin [N]':>14} {'max f_n [N]':>11}  status")
        for r in results:
            if r["feasible"]:
                f_n = max(c["normal_force"] for c in r["contacts"])
                margin = min(c["margin"] for c in r["contacts"])
                tag = (r["status"] + ("; on slip boundary" if r["on_slip_boundary"] else "")
                       + ("" if r["held"] else "; NOT HELD"))
                print(f"{r['amplitude']:9.3g} {r['objective']:9.4g} {margin:14.3e} {f_n:11.3f}  {tag}")
            else:
                print(f"{r['amplitude']:9.3g} {'-':>9} {'-':>14} {'-':>11}  no plan ({r['reason']})")
    if any(r["feasible"] and r["status"] != "optimal" for r in results):
        print("\nnote: optimal_inaccurate = the solver stopped at its looser tolerance; such a plan is still "
              "checked\n  against every limit, like any other, before it counts as held.")
    print(f"\nverdict: {clean(verdict_line, 2000)}")
    return status


def run_capacity(scene: Scene, direction: str, *, as_json: bool, title: str) -> int:
    """The scene's load capacity (:func:`graspopt.load_capacity`): print it, what limits it and the
    plan at the limit load; return the exit status.

    ``direction`` ``""``: the load grows along the scene wrench from zero (the capacity is a load
    factor: 1 means the scene wrench is exactly at the limit); else a direction for
    :func:`graspopt.capacity.parse_direction` (``"+x"``, ``"-mz"``, ``"fx,fy,fz,mx,my,mz"``) added
    on top of the scene wrench.  0: computed (a load factor >= 1: the scene wrench is held); 1: the
    scene wrench cannot be held (a load factor below 1, or no capacity along a direction because
    the base wrench cannot be held), or the solver failed; a bad direction raises ValueError (2 in
    :func:`main`).  The ``proof:`` line gives the result's status: "optimal" with both
    certificates (capacity <= s* < upper bound), else "optimal_inaccurate" and why (the numbers are
    printed all the same, exit status as above).  The plan at the limit load has contacts on their
    limits (on the slip boundary, eps = beta / LIMIT_TOL there): it is never reported as HELD.
    """
    import numpy as np

    from graspopt.capacity import load_capacity, parse_direction
    from graspopt.exceptions import InfeasibleGraspError, SolverError

    for w in scene.warnings:
        _warn(f"{scene.source}: {w}")
    if direction == "":
        if not np.any(scene.wrench):
            raise ValueError("--capacity without a direction grows the scene wrench, which is zero here; "
                             "give a direction (--capacity=+x, -mz or fx,fy,fz,mx,my,mz)")
        d, base = np.array(scene.wrench, dtype=float), np.zeros(6)
    else:
        d, base = parse_direction(direction), np.array(scene.wrench, dtype=float)
    try:
        result = load_capacity(scene.grasp, d, base_wrench=base, hand=scene.hand, q=scene.q)
    except (InfeasibleGraspError, SolverError) as exc:
        reason = exc.reason if isinstance(exc, InfeasibleGraspError) else "solver_error"
        _error(f"no load capacity ({reason}): {exc}")
        return EXIT_NOT_HELD

    # alone, the capacity is a load factor: below 1 the scene wrench itself is beyond the grasp
    held = direction != "" or result.capacity >= 1.0
    status = EXIT_OK if held else EXIT_NOT_HELD
    if direction != "":
        meaning = (f"the scene wrench is held, and {result.capacity:.6g} more along the direction "
                   "(N per unit force, N*m per unit moment) on top of it")
    elif held:
        meaning = (f"a load factor >= 1: the scene wrench (weight included) is held, and up to "
                   f"{result.capacity:.6g} times it")
    else:
        meaning = (f"NOT HELD: a load factor below 1: the scene wrench (weight included) cannot be held; "
                   f"only {result.capacity:.4g} times it can ({100 * result.capacity:.3g} %; plan the scene to see "
                   "which limits it breaks)")

    if result.status == "optimal":
        proof = (f"optimal, certified: a checked plan holds {result.capacity:.9g}, a Farkas certificate shows "
                 f"{result.upper_bound:.9g} cannot be held")
    else:
        proof = f"{result.status}, NOT certified: {clean(result.reason, 400)}"

    def who(b: Any) -> str:
        if b.contact is not None:
            return scene.names[b.contact] if b.contact < len(scene.names) else f"contact {b.contact}"
        return str(b.name)

    if as_json:
        import json

        from graspopt.bench.report import json_safe  # the project's one JSON-safe converter (inf, NaN -> null)

        payload = {"scene": scene.source, "title": title, "mode": "load_factor" if direction == "" else "direction",
                   "names": list(scene.names),
                   "joint_names": None if scene.hand is None else list(scene.hand.dof_names),
                   "held": held, "meaning": meaning, "proof": proof, **result.as_dict()}
        for entry, b in zip(payload["binding"], result.binding, strict=True):
            entry["name"] = who(b)
        print(json.dumps(json_safe(payload), indent=2, allow_nan=False))
        return status
    print(clean(title))
    print(f"scene: {clean(scene.source)}")
    on_top = "on top of the scene wrench" if direction else "on top of no base wrench"
    unit = "load factor of the scene wrench" if direction == "" else "per unit of the direction (N, N*m)"
    print(f"capacity: {result.capacity:.6g} ({unit}) along {_vec(result.direction)} {on_top} "
          f"{_vec(result.base_wrench)}")
    print(f"meaning: {meaning}")
    print(f"proof: {proof}")
    print("limited by:")
    for b in result.binding:
        print(f"  {b.kind:<8} {clean(who(b), 40):<24} sensitivity {b.sensitivity:.4g}")
    print(f"\nplan at the limit load {_vec(result.wrench)} (force N, moment N*m; contacts on a limit have "
          "eps = beta / 1e-9 or huge: this is the edge, not a plan to run):")
    print(_table(result.plan, scene.names))
    if scene.hand is not None and result.plan.joint_torques is not None:
        print("\njoint torques at the limit load:")
        print(_torque_table(result.plan, scene.hand))
    print(_LEGEND)
    return status


def _plan_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="path to a scene TOML file")
    p.add_argument("--objective", choices=("minmax", "sum", "min_normal"),
                   help="override the scene's [planner] objective")
    p.add_argument("--capacity", nargs="?", const="", default=None, metavar="DIR",
                   help="instead of planning, the load capacity (graspopt.load_capacity): alone, how many "
                        "times the scene wrench can be held (a load factor); --capacity=DIR (+x, -mz, or "
                        "fx,fy,fz,mx,my,mz) how much load along DIR on top of the scene wrench; the sweep "
                        "is not used")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")


def _plan_cmd(args: argparse.Namespace) -> int:
    from graspopt.scene import load_scene

    scene = load_scene(args.scene)
    if args.objective:
        scene.objective = args.objective
    if args.capacity is not None:
        return run_capacity(scene, args.capacity, as_json=args.json, title="graspopt plan --capacity")
    return run_scene(scene, as_json=args.json, title="graspopt plan")


def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--hand", choices=("salisbury", "allegro"),
                   help="plan on a hand model instead, with joint torque limits")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")


def _demo_cmd(args: argparse.Namespace) -> int:
    from graspopt.scene import demo_scene_path, load_scene

    scene = load_scene(demo_scene_path(args.hand))
    title = ("graspopt demo: " + (f"{args.hand} hand holding a sphere" if args.hand
             else "three fingers on a cylinder (paper, section 4)"))
    return run_scene(scene, as_json=args.json, title=title)


# --------------------------------------------------------------------------- bench


def _bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="small sizes (CI)")
    p.add_argument("--out", default="bench-out", help="output folder (default: bench-out)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the JSON results")
    p.add_argument("--physics", action="store_true",
                   help="also the physics section (MuJoCo closed loop, both hands, every controller)")


def _missed(entry: dict[str, Any]) -> list[str]:
    """Which criteria of one benchmark target failed (empty: met)."""
    if "measured" in entry:  # a target with one number (bench.native: growth, plans/s, tick p99, first use)
        unit = entry.get("unit", "")
        return [] if entry.get("pass") else [f"{_number(entry['measured'], '.4g')} {unit} vs "
                                             f"{_number(entry.get('target'), 'g')} {unit}".strip()]
    cold = str(entry.get("criterion", "")).startswith("cold")  # judged on single interleaved calls
    out = _speed_missed(entry, "cold_" if cold else "")
    if not cold and "slip_safe" in entry and not entry["slip_safe"]:
        out.append("a plan was not slip-safe")
    if not out and not entry.get("pass"):
        out.append("failed")
    return out


def _number(value: Any, spec: str) -> str:
    """A benchmark number for a message: formatted by ``spec``, or "n/a" when it was not measured."""
    return format(value, spec) if isinstance(value, (int, float)) else "n/a"


def _speed_missed(entry: dict[str, Any], prefix: str) -> list[str]:
    """The speed-up and p99 criteria of a target, on its ``prefix`` ("" steady state, "cold_") numbers."""
    label = prefix.replace("_", " ")
    out = []
    speedup, p99 = entry.get(f"{prefix}speedup"), entry.get(f"{prefix}p99_us")
    if speedup is None:
        out.append(f"{label}speed-up not measured")
    elif speedup < entry["speedup_target"]:
        out.append(f"{label}speed-up {speedup:.2f}x < {entry['speedup_target']:g}x")
    if entry.get("p99_target_us") is not None and not (p99 is not None and p99 < entry["p99_target_us"]):
        out.append(f"{label}p99 {_number(p99, '.0f')} us >= {entry['p99_target_us']:g} us")
    return out


def _bench_cmd(args: argparse.Namespace) -> int:
    import json
    import tempfile
    from pathlib import Path

    out = Path(args.out)
    try:  # fail before a long run, not after it
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise CLIError(EXIT_ENVIRONMENT, f"--out {clean(args.out, 200)}: cannot write there "
                                         f"({exc.strerror or exc})") from None
    from graspopt.bench import run_benchmark

    try:
        result = run_benchmark(out, quick=args.quick, seed=args.seed, progress=not args.json,
                               physics=args.physics)
    except OSError as exc:
        raise CLIError(EXIT_ENVIRONMENT, f"--out {clean(args.out, 200)}: {exc.strerror or exc}") from None
    targets = {k: e for k, e in result["targets"].items()
               if isinstance(e, dict) and ("speedup" in e or "measured" in e)}
    missed = {k: _missed(e) for k, e in targets.items()}
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print(f"benchmark written to {clean(args.out)}/ (bench.json, bench.md, *.png) "
              f"in {result['meta']['wall_s']:.0f} s")
        for key, entry in targets.items():
            mark = "PASS" if not missed[key] else "FAIL (" + "; ".join(missed[key]) + ")"
            if "measured" in entry:
                print(f"  {key:16s} {_number(entry['measured'], '.4g')} {entry.get('unit', '')} "
                      f"(target {entry.get('relation', '')} {entry['target']:g}): {mark}")
                continue
            cold = str(entry.get("criterion", "")).startswith("cold")
            value = entry["cold_speedup"] if cold else entry["speedup"]
            speedup = f"{value:.2f}x" if value is not None else "n/a"
            label = "cold speed-up" if cold else "speed-up"
            print(f"  {key:16s} {label} {speedup:>8s} (target {entry['speedup_target']:g}x): {mark}")
    failed = [k for k, m in missed.items() if m]
    if failed:
        _error(f"benchmark target(s) missed: {', '.join(failed)}")
        return EXIT_ENVIRONMENT
    return EXIT_OK


# --------------------------------------------------------------------------- simulate


def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", help="path to a scene TOML file with [hand] and an [object] shape and mass")
    p.add_argument("--controller", default="graspopt",
                   choices=("graspopt", "analytic", "beta0", "squeeze", "least_squares", "open_loop", "all"),
                   help="controller (default graspopt; the baselines at their tuned gains: docs/physics.md)")
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds (default 2)")
    p.add_argument("--rate", type=float, default=500.0, help="control rate, Hz (default 500)")
    p.add_argument("--delay", type=int, default=1, help="control delay, ticks (default 1)")
    p.add_argument("--disturbance", choices=("sinusoid", "random", "impulse", "ramp", "none"),
                   default="sinusoid",
                   help="vertical sinusoid (scene A, default), band-limited random wrench (scene B), a vertical "
                        "20 ms impulse or a ramp (AMPLITUDE N/s up to AMPLITUDE N) from t = 0.1 s")
    p.add_argument("--amplitude", type=float, default=3.0, help="sinusoid / impulse / ramp amplitude, N (default 3)")
    p.add_argument("--frequency", type=float, default=4.0, help="sinusoid frequency, Hz (default 4)")
    p.add_argument("--force-rms", type=float, default=2.0, help="random force vector rms, N (default 2)")
    p.add_argument("--moment-rms", type=float, default=0.02, help="random moment vector rms, N*m (default 0.02)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--plot", metavar="FILE", help="write drift / slip / torque plots (PNG); with --sweep the "
                                                  "heat map of the success rates")
    p.add_argument("--sweep", metavar="SWEEP.toml",
                   help="run a validation matrix instead of one scene (docs/physics.md, 'The validation matrix'): "
                        "the cells not yet in --out, then the table of success rates; the other options above "
                        "are the sweep file's")
    p.add_argument("--out", metavar="FILE",
                   help="with --sweep: the results, JSON lines, resumed when it exists (default: SWEEP.jsonl "
                        "in the current folder)")
    p.add_argument("--workers", type=int, default=1, help="with --sweep: worker processes (default 1)")


def _sweep_cmd(args: argparse.Namespace) -> int:
    """A validation matrix: exit 0 when every cell ran, 2 when a cell's parameters failed, 4 on a bug."""
    import json
    from pathlib import Path

    from graspopt import physics

    if args.scene is not None:
        raise CLIError(EXIT_BAD_INPUT, f"simulate: a scene ({clean(args.scene, 200)}) and --sweep: give one of them")
    if args.workers < 1:
        raise CLIError(EXIT_BAD_INPUT, f"simulate: --workers {args.workers}: must be >= 1")
    spec = physics.load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path(Path(args.sweep).stem + ".jsonl")
    try:
        outcome = physics.sweep(spec, out, workers=args.workers, progress=not args.json)
    except OSError as exc:
        raise CLIError(EXIT_ENVIRONMENT, f"--out {clean(out, 200)}: {exc.strerror or exc}") from None
    summary = physics.summarize(outcome.records)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rows = len({(r["scene"], r["axis"], r["label"]) for r in summary["rates"]
                    if r["design"] == "one_at_a_time"}) or 1
        fig, ax = plt.subplots(figsize=(7, 1.5 + 0.25 * rows))
        physics.plot_success_rates(ax, summary)
        fig.tight_layout()
        try:
            fig.savefig(args.plot, dpi=110)
        except OSError as exc:
            raise CLIError(EXIT_ENVIRONMENT, f"--plot {clean(args.plot, 200)}: {exc.strerror or exc}") from None
    run = {"sweep": str(args.sweep), "out": str(outcome.out), "cells": outcome.cells, "skipped": outcome.skipped,
           "ran": outcome.ran, "failed": outcome.failed, "seconds": outcome.seconds}
    if args.json:
        print(json.dumps({**run, "summary": summary}, indent=2, allow_nan=False))
    else:
        print(f"graspopt simulate --sweep {clean(args.sweep, 200)}: {outcome.cells} cells, {outcome.skipped} in "
              f"{clean(outcome.out, 200)} already, {outcome.ran} run now ({outcome.seconds:.1f} s), "
              f"{outcome.failed} failed")
        for line in physics.summary_table(summary).splitlines():
            print(clean(line))
    failed = [r for r in outcome.records if r.get("error") is not None]
    if failed:
        _error(f"{len(failed)} cell(s) failed (their records in {out} say why), the first: {failed[0]['error']}")
        return EXIT_INTERNAL if any(r["error_kind"] == "internal" for r in failed) else EXIT_BAD_INPUT
    return EXIT_OK


def _simulate_cmd(args: argparse.Namespace) -> int:
    """One controller (or all) in closed loop in MuJoCo; exit 0 held, 1 dropped."""
    import json

    from graspopt import physics

    if not physics.mujoco_available():
        raise CLIError(EXIT_ENVIRONMENT, "simulate needs MuJoCo: pip install 'graspopt[sim]'")
    if args.sweep is not None:
        return _sweep_cmd(args)
    if args.scene is None:
        raise CLIError(EXIT_BAD_INPUT, "simulate: a scene file or --sweep SWEEP.toml is required "
                                       "(see graspopt simulate --help)")
    scene = physics.load_physics_scene(args.scene)
    dist: physics.ObjectWrench | None = None
    if args.disturbance == "sinusoid":
        dist = physics.vertical_sinusoid(args.amplitude, args.frequency)
    elif args.disturbance in ("impulse", "ramp"):
        from graspopt.sim import Impulse, Ramp

        shape = (Impulse(args.amplitude, t0=0.1, width=0.02) if args.disturbance == "impulse"
                 else Ramp(args.amplitude, t0=0.1, limit=abs(args.amplitude)))
        dist = physics.ObjectWrench({2: shape}, label=f"vertical {args.disturbance}, {args.amplitude:g} N")
    elif args.disturbance == "random":
        dist = physics.band_limited_wrench(args.force_rms, args.moment_rms, duration=args.duration, seed=args.seed)
    names = [args.controller] if args.controller != "all" else list(physics.CONTROLLERS)
    results = physics.compare(scene, controllers=names, duration=args.duration, control_rate=args.rate,
                              delay=args.delay, disturbance=dist, progress=not args.json and args.duration >= 2.0)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        for r in results.values():
            r.plot(axes)
        fig.tight_layout()
        try:
            fig.savefig(args.plot, dpi=110)
        except OSError as exc:
            raise CLIError(EXIT_ENVIRONMENT, f"--plot {clean(args.plot, 200)}: {exc.strerror or exc}") from None
    main_result = results[names[0]]
    if args.json:
        runs = {n: json.loads(r.to_json()) for n, r in results.items()}
        print(json.dumps({"scene": str(args.scene), "results": runs}, indent=2, allow_nan=False))
    else:
        print(f"graspopt simulate: {clean(repr(scene))}")
        print(f"disturbance: {main_result.params['disturbance'] or 'none'}; control {args.rate:g} Hz, "
              f"delay {args.delay} tick(s), physics {main_result.params['physics_rate_hz']:g} Hz")
        for name, r in results.items():
            print(f"\n[{name}]")
            print(r.table())
            print(f"verdict: {r.verdict()}")
    return EXIT_OK if main_result.held else EXIT_NOT_HELD


def _rank_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", help="a grasp dataset directory (layouts.parquet, grasps.parquet; docs/dataset.md)")
    p.add_argument("--out", required=True, help="results directory (one part-NNNNN.parquet a partition; "
                                                "a re-run skips the partitions already there)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask cluster: tcp://host:port or a scheduler file (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local cluster: worker processes (default: one a core)")
    p.add_argument("--objective", default="minmax", choices=("minmax", "sum", "min_normal"))
    p.add_argument("--metrics", action="store_true",
                   help="also the grasp-quality metrics (force closure, Ferrari-Canny, singular values of G)")
    p.add_argument("--capacity", action="store_true", help="also each grasp's load capacity along gravity (slow)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")


def _rank_cmd(args: argparse.Namespace) -> int:
    """Plan every grasp of a dataset on Dask; exit 0 when every partition's results are written."""
    import json

    try:
        from graspopt.ranking import rank
    except ImportError as exc:
        raise CLIError(EXIT_ENVIRONMENT, f"rank needs pyarrow and Dask: pip install 'graspopt[rank]' ({exc})") from None
    try:
        result = rank(args.dataset, args.out, scheduler=args.scheduler, workers=args.workers,
                      objective=args.objective, metrics=args.metrics, capacity=args.capacity,
                      progress=not args.json)
    except OSError as exc:  # a results directory that cannot be written, a scheduler that cannot be reached
        raise CLIError(EXIT_ENVIRONMENT, f"{type(exc).__name__}: {clean(str(exc), 300)}") from None
    summary = {"dataset": str(args.dataset), "out": str(result.out), "rows": result.rows,
               "partitions": result.partitions, "skipped": result.skipped, "planned": result.planned,
               "seconds": result.seconds, "workers": result.workers, "plans_per_second": result.plans_per_second}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"graspopt rank: {result.rows} grasps in {result.partitions} partitions; {result.skipped} "
              f"partitions had results already; planned {result.planned} grasps in {result.seconds:.1f} s on "
              f"{result.workers} workers ({result.plans_per_second:.0f} plans/s); results: {result.out}")
    return EXIT_OK


# --------------------------------------------------------------------------- compile


def _compile_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the per-step seconds and cache use as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line per step on stderr")


def _compile_cmd(args: argparse.Namespace) -> int:
    """Compile (or load from numba's cache) every kernel the planners use; exit 0 when each step ran."""
    import json

    from graspopt.compile import compile_kernels

    result = compile_kernels(progress=not args.quiet)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        ran = [s for s in result["steps"] if s["skipped"] is None]
        how = ("numba compiled " + str(sum(s["functions"] for s in ran)) + " functions" if result["compiled"]
               else "every kernel loaded from numba's cache")
        print(f"graspopt compile: {len(ran)} steps in {result['seconds']:.1f} s ({how})")
    return EXIT_OK


# --------------------------------------------------------------------------- parser, main

#: name -> (help, add its arguments, run it); one entry per subcommand
COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]] = {
    "demo": ("plan the embedded demo scene (three fingers on a cylinder)", _demo_args, _demo_cmd),
    "plan": ("plan a scene file (TOML; format in docs/scenes.md)", _plan_args, _plan_cmd),
    "bench": ("run the benchmark (accuracy, speed, quality)", _bench_args, _bench_cmd),
    "simulate": ("closed-loop physics of a hand scene in MuJoCo (graspopt[sim])", _simulate_args, _simulate_cmd),
    "rank": ("plan every grasp of a dataset on Dask (graspopt[rank])", _rank_args, _rank_cmd),
    "compile": ("compile graspopt's numba kernels now (once per install; later runs load numba's cache)",
                _compile_args, _compile_cmd),
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2) instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        # "graspopt: error: " is the prefix of every error line: a subcommand adds its own name only
        command = self.prog.removeprefix("graspopt").strip()
        raise CLIError(EXIT_BAD_INPUT, f"{command + ': ' if command else ''}{message} (see {self.prog} --help)")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="graspopt",
        description="Grasp-force planning for sensorised robot hands "
                    "(Bicchi, Salisbury & Dario, ICRA 1989, generalised).",
        epilog="Exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_STATUS.items()) + ".")
    parser.add_argument("--version", action="version", version=f"graspopt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")  # none given: main says which there are
    for name, (text, add_args, _) in COMMANDS.items():
        add_args(sub.add_parser(name, help=text, description=text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graspopt`` console script; returns the exit status (:data:`EXIT_STATUS`)."""
    try:
        args = _parser().parse_args(argv)
        if args.command is None:
            raise CLIError(EXIT_BAD_INPUT, f"a command is required ({', '.join(COMMANDS)}); see graspopt --help")
        return COMMANDS[args.command][2](args)
    except CLIError as exc:
        _error(exc)
        return exc.status
    except ValueError as exc:  # SceneError is one; bad values reaching the library from a scene are others
        _error(exc)
        return EXIT_BAD_INPUT
    except (RecursionError, OverflowError) as exc:  # input too deep or too large for the library
        _error(f"input too large or too deeply nested ({type(exc).__name__})")
        return EXIT_BAD_INPUT
    except MemoryError:
        _error("out of memory")
        return EXIT_ENVIRONMENT
    except KeyboardInterrupt:
        print(file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away: nothing to report to it
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the exit-time flush does not fail again
        return EXIT_ENVIRONMENT
    except Exception as exc:  # no traceback reaches the user; GRASPOPT_DEBUG=1 shows it
        from graspopt.exceptions import GraspOptError

        if os.environ.get("GRASPOPT_DEBUG"):
            import traceback

            traceback.print_exc()
        if isinstance(exc, GraspOptError):
            _error(exc)
            return EXIT_BAD_INPUT
        _error(f"internal error: {type(exc).__name__}: {exc} (please report this; GRASPOPT_DEBUG=1 shows "
               "the traceback)")
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
