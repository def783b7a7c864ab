"""Tune the compared controllers' main gains once, on a small grid, on the nominal scenes.

    python benchmarks/tune_baselines.py [--duration S] [--only NAME ...] [--json FILE]
        (default: 1 s runs, every baseline; 36 runs, a few minutes)

For each baseline of :mod:`graspopt.physics.controllers` and each value of its grid
(:data:`~graspopt.physics.controllers.TUNING_GRID`), one closed-loop run on each nominal scene
(500 Hz control, one tick of delay, 2 kHz physics, 0.1 s acquisition):

- scene A: the Salisbury demo (100 g sphere) under gravity and a 3 N vertical sinusoid at 4 Hz;
- scene B: the Allegro demo (100 g sphere, 0.7 N*m motors) under the band-limited random
  wrench (2 N and 0.02 N*m rms force and moment vectors, 5 Hz).

The best value over both scenes: most scenes held, then the longest time held (summed), then
the least drift and slip against the targets (max drift / 2 mm of a held run + max slip /
(0.1 mm per simulated second), summed).  ``open_loop`` is tuned first; ``squeeze`` then runs with its Kp.  The values
chosen are kept in :data:`~graspopt.physics.controllers.TUNED`; this script prints both and says
where they differ.  graspopt's own controller is not tuned.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

BASELINES = ("open_loop", "squeeze", "least_squares", "analytic", "beta0")


def score(runs: dict[str, Any], duration: float) -> tuple[float, float, float]:
    """Sort key of one grid value's runs (smaller is better): -(scenes held), -(time held), badness."""
    held = sum(r.held for r in runs.values())
    time_held = sum(duration if r.drop_time is None else r.drop_time for r in runs.values())
    bad = sum((r.max_drift / 2e-3 if r.held else 0.0) + r.max_slip / (1e-4 * duration) for r in runs.values())
    return (-held, -time_held, bad)


def row(r: Any) -> dict[str, Any]:
    return {"held": r.held, "drop_time_s": r.drop_time, "max_drift_mm": None if not r.held else r.max_drift * 1e3,
            "max_slip_mm": r.max_slip * 1e3, "max_torque_use": r.max_torque_use}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run (default 1)")
    p.add_argument("--only", nargs="+", choices=BASELINES, help="tune only these baselines")
    p.add_argument("--json", metavar="FILE", help="write every run's figures as JSON")
    args = p.parse_args(argv)

    from tqdm.auto import tqdm

    from graspopt import physics
    from graspopt.physics import controllers as ctl
    from graspopt.scene import demo_scene_path

    scenes = {"A": (physics.load_physics_scene(demo_scene_path("salisbury")), physics.vertical_sinusoid()),
              "B": (physics.load_physics_scene(demo_scene_path("allegro")),
                    physics.band_limited_wrench(duration=args.duration))}
    names = [n for n in BASELINES if not args.only or n in args.only]
    total = sum(len(ctl.TUNING_GRID[n][1]) for n in names) * len(scenes)
    chosen: dict[str, float] = {}
    report: dict[str, Any] = {"duration_s": args.duration, "baselines": {}}
    with tqdm(total=total, desc="tune baselines", unit="run") as bar:
        for name in names:
            what, grid = ctl.TUNING_GRID[name]
            results: dict[float, dict[str, Any]] = {}
            for value in grid:
                runs = {}
                for key, (scene, dist) in scenes.items():
                    if name == "squeeze":  # the joint impedance open_loop was tuned to
                        c = ctl.constant_squeeze(value, kp=chosen.get("open_loop", ctl.TUNED["open_loop"]))
                    else:
                        c = physics.make_controller(name, value=value)
                    bar.set_postfix_str(f"{name}={value:g} on {key}")
                    runs[key] = physics.simulate(scene, c, duration=args.duration, control_rate=500.0, delay=1,
                                                 disturbance=dist, sensing_error_every=0)
                    bar.update(1)
                results[value] = runs
            best = min(grid, key=lambda v: score(results[v], args.duration))
            chosen[name] = best
            report["baselines"][name] = {"gain": what, "grid": list(grid), "chosen": best,
                                         "runs": {f"{v:g}": {k: row(r) for k, r in results[v].items()}
                                                  for v in grid}}
            tqdm.write(f"\n{name}: {what}")
            for v in grid:
                cells = []
                for key, r in results[v].items():
                    state = (f"held, drift {r.max_drift * 1e3:.2f} mm" if r.held
                             else f"dropped at {r.drop_time:.3f} s")
                    cells.append(f"{key}: {state}, slip {r.max_slip * 1e3:.2f} mm, torque {r.max_torque_use:.0%}")
                tqdm.write(f"  {'*' if v == best else ' '} {v:>5g}  " + "; ".join(cells))
    print("\nchosen (TUNED in graspopt/physics/controllers.py):")
    differ = False
    for name, value in chosen.items():
        same = value == ctl.TUNED[name]
        differ |= not same
        print(f"  {name:14s} {value:g}" + ("" if same else f"   (TUNED has {ctl.TUNED[name]:g})"))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2, allow_nan=False, default=lambda x: None)
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
