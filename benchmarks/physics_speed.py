"""How fast the MuJoCo closed loop runs: simulated seconds per wall second of graspopt.physics.simulate.

    python benchmarks/physics_speed.py [--duration 2] [--repeats 3] [--controllers graspopt,open_loop,...]
                                       [--src DIR] [--against DIR]

Scene A (the Salisbury hand, the 3 N vertical sinusoid at 4 Hz) and scene B (the Allegro hand, the
band-limited random wrench, 2 N / 0.02 N*m rms), 2 kHz physics, 500 Hz control, one tick of delay,
``--duration`` s after 0.1 s of acquisition, for each controller (``graspopt``, ``open_loop``,
``least_squares``, ``squeeze`` by default).  One run is one ``simulate`` call (the controller's
``start`` included); its simulated time is the acquisition plus the time simulated after release
(less than ``--duration`` where the object drops: the baselines drop scene B's sphere early).  After
one warm-up run of each case, ``--repeats`` runs of each; printed: the median of sim s / wall s.

The code measured runs in a process of its own with ``DIR`` first on its path (``--src``, default
this repository's ``src``).  ``--against DIR`` runs a second process on another checkout's package
(e.g. ``/work/main/src``, or a ``git worktree`` of an older commit) and alternates the two run by run
(the order swapped every repeat), so that the machine's load hits both alike.  The numbers depend
on the machine and its load: compare two versions only within one run of this script.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SCENES = {"A": "salisbury", "B": "allegro"}
CONTROLLERS = ("graspopt", "open_loop", "least_squares", "squeeze")


def _worker() -> None:
    """Read one case a line (JSON) on stdin, answer with its run's figures (JSON) on stdout."""
    import graspopt
    from graspopt import physics
    from graspopt.scene import demo_scene_path

    scenes: dict[str, Any] = {}
    print(json.dumps({"graspopt": str(Path(graspopt.__file__).parent)}), flush=True)
    for line in sys.stdin:
        case = json.loads(line)
        key, duration = case["scene"], float(case["duration"])
        if key not in scenes:
            scenes[key] = physics.load_physics_scene(demo_scene_path(SCENES[key]))
        dist = physics.vertical_sinusoid() if key == "A" else physics.band_limited_wrench(duration=duration)
        controller = physics.make_controller(case["controller"])
        start = time.perf_counter()
        res = physics.simulate(scenes[key], controller, duration=duration, disturbance=dist,
                               sensing_error_every=5)
        wall = time.perf_counter() - start
        simulated = res.params["settle_s"] + (float(res.t[-1]) if len(res.t) else 0.0)
        print(json.dumps({"sim_s": simulated, "wall_s": wall, "held": res.held}), flush=True)


class _Process:
    """A worker process on one source tree."""

    def __init__(self, src: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(src), GRASPOPT_COMPILE_NOTICE="0")
        self.proc = subprocess.Popen([sys.executable, __file__, "--worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)
        self.package = self._answer()["graspopt"]

    def _answer(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker on {self.proc.args} ended without an answer")
        return dict(json.loads(line))

    def run(self, scene: str, controller: str, duration: float) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"scene": scene, "controller": controller, "duration": duration}) + "\n")
        self.proc.stdin.flush()
        return self._answer()

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated s after release per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each case (after one warm-up)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--scenes", default="A,B")
    parser.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[1] / "src",
                        help="the graspopt package's parent directory to measure")
    parser.add_argument("--against", type=Path, default=None, help="a second package's parent directory")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker()
        return 0
    controllers = [c for c in args.controllers.split(",") if c]
    scenes = [s for s in args.scenes.split(",") if s]
    for s in scenes:
        if s not in SCENES:
            parser.error(f"--scenes: {s!r} must be one of {', '.join(SCENES)}")
    if args.repeats < 1 or not args.duration > 0:
        parser.error("--repeats must be >= 1 and --duration > 0")
    versions = {"new": _Process(args.src)}
    if args.against is not None:
        versions["old"] = _Process(args.against)
    for name, proc in versions.items():
        print(f"{name}: {proc.package}")
    cases = [(s, c) for s in scenes for c in controllers]
    ratios: dict[tuple[str, str, str], list[float]] = {}
    held: dict[tuple[str, str, str], bool] = {}
    try:
        for rep in range(args.repeats + 1):  # the first round warms up (numba's cache, the planners)
            order = list(versions) if rep % 2 == 0 else list(reversed(versions))
            for scene, controller in cases:
                for name in order:
                    out = versions[name].run(scene, controller, args.duration)
                    if rep:
                        ratios.setdefault((scene, controller, name), []).append(out["sim_s"] / out["wall_s"])
                        held[(scene, controller, name)] = out["held"]
    finally:
        for proc in versions.values():
            proc.close()
    print(f"\nsim s / wall s, median of {args.repeats} runs of {args.duration:g} s (+ 0.1 s acquisition); "
          "500 Hz control, 2 kHz physics")
    header = f"{'scene':>5} {'controller':>14} " + " ".join(f"{n:>8}" for n in versions)
    if "old" in versions:
        header += f" {'new/old':>8}"
    print(header + "  held")
    for scene, controller in cases:
        med = {n: statistics.median(ratios[(scene, controller, n)]) for n in versions}
        line = f"{scene:>5} {controller:>14} " + " ".join(f"{med[n]:8.2f}" for n in versions)
        if "old" in versions:
            line += f" {med['new'] / med['old']:8.2f}"
        print(line + f"  {'yes' if held[(scene, controller, 'new')] else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
