"""graspopt's closed loop in MuJoCo with imperfect readings and model mismatch: held, drop time, drift, slip.

Every case is a 2 s run of :func:`graspopt.physics.simulate` (2 kHz physics) with each of three
:class:`graspopt.physics.PlannerController` set-ups, over disturbance / noise seeds 0, 1, 2:

- ``before``: the readings as they come, a single 0.05 N contact threshold, no tare
  (``contact_band=None, tare_time=0``: the controller before the conditioning existed);
- ``default``: the controller's defaults (the contact test with hysteresis, on 0.15 N / off 0.08 N);
- ``+tare``: the defaults and a 50 ms tare at the start of the acquisition;
- ``+tare+lp+inertia``: that and a 60 Hz first-order low-pass and the fingertip inertia compensated.

Scene A: the Salisbury demo under a 3 N vertical sinusoid at 4 Hz (the same every seed: the seed
draws the noise); scene B: the Allegro demo under the band-limited random wrench (2 N / 0.02 N*m
rms, seeded).  Noise: ``ft_noise=(0.05 N, 0.5 mN*m)``, ``ft_bias=(0.02 N, 0.2 mN*m)``.  "planner mu
+30%": MuJoCo's friction is the scene's mu / 1.3, the planner's the scene's.

    python benchmarks/robust_loop.py                 # the table: 132 runs, 16 min on a shared 2-core machine
    python benchmarks/robust_loop.py --cases A-noise --seeds 0
    python benchmarks/robust_loop.py --inertia        # the force reading's error, inertia compensated or not
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np

from graspopt import physics
from graspopt.grasp import Grasp
from graspopt.scene import demo_scene_path

NOISE = {"ft_noise": (0.05, 5e-4), "ft_bias": (0.02, 2e-4)}

#: name -> (scene, scene changes, simulate keywords)
CASES: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "A-nominal": ("A", {}, {}),
    "A-bias": ("A", {}, {"ft_bias": NOISE["ft_bias"]}),
    "A-noise": ("A", {}, NOISE),
    "A-mu+30%": ("A", {"planner_mu_scale": 1.3}, {}),
    "B-nominal": ("B", {}, {}),
    "B-noise": ("B", {}, NOISE),
    "B-mu+30%": ("B", {"planner_mu_scale": 1.3}, {}),
    "B-300g": ("B", {"mass": 0.3}, {}),
    "B-mu0.4": ("B", {"mu": 0.4}, {}),
    "B-200Hz/2": ("B", {}, {"control_rate": 200.0, "delay": 2}),
    "B-dist x2": ("B", {}, {"scale": 2.0}),
}

SETUPS: dict[str, dict[str, Any]] = {
    "before": {"contact_band": None},
    "default": {},
    "+tare": {"tare_time": 0.05},
    "+tare+lp+inertia": {"tare_time": 0.05, "ft_cutoff": 60.0, "inertia_compensation": True},
}


def _with_mu(grasp: Grasp, scale: float | None = None, mu: float | None = None) -> Grasp:
    return Grasp([c.replace(mu=float(mu if mu is not None else c.mu * (scale or 1.0))) for c in grasp.contacts],
                 grasp.origin)


def scene_for(key: str, changes: dict[str, Any]) -> Any:
    """Scene A or B with a mass, a mu (MuJoCo's and the planner's) or a planner mu above MuJoCo's."""
    base = physics.load_physics_scene(demo_scene_path("salisbury" if key == "A" else "allegro"))
    if not changes:
        return base
    grasp = base.grasp if "mu" not in changes else _with_mu(base.grasp, mu=changes["mu"])
    scale = changes.get("planner_mu_scale", 1.0)
    scene = physics.build_scene(base.hand, base.obj, mass=changes.get("mass", base.mass),
                                grasp=_with_mu(grasp, 1.0 / scale), q=base.q0, gravity=base.gravity)
    return dataclasses.replace(scene, grasp=grasp)  # the planner's mu: scale x MuJoCo's


def run_case(name: str, seeds: list[int], setups: list[str]) -> list[dict[str, Any]]:
    key, changes, sim = CASES[name]
    scene = scene_for(key, changes)
    sim = dict(sim)
    scale = sim.pop("scale", 1.0)
    rate = sim.get("control_rate", 500.0)
    rows = []
    for setup in setups:
        runs = []
        for seed in seeds:
            dist = (physics.vertical_sinusoid(3.0 * scale) if key == "A"
                    else physics.band_limited_wrench(2.0 * scale, 0.02 * scale, duration=2.0, seed=seed))
            ctrl = physics.PlannerController(control_rate=rate, latency=sim.get("delay", 1), **SETUPS[setup])
            runs.append(physics.simulate(scene, ctrl, duration=2.0, disturbance=dist, noise_seed=seed, **sim))
        rows.append({"case": name, "setup": setup, "held": sum(r.held for r in runs), "n": len(runs),
                     "drop": [(r.drop_time, seed) for r, seed in zip(runs, seeds, strict=True) if r.dropped],
                     "drift": [r.max_drift for r in runs if r.held],
                     "slip": [r.max_slip for r in runs],
                     "force_err": [r.estimate_errors()["force_N_median"] for r in runs]})
    return rows


class _Observer:
    """Runs ``inner`` and, on the same readings, a second controller whose conditioned readings are compared
    with MuJoCo's contact forces after release."""

    def __init__(self, inner: Any, observer: Any, scene: Any) -> None:
        self.inner, self.observer, self.scene, self.name = inner, observer, scene, inner.name
        self.raw: list[float] = []
        self.compensated: list[float] = []

    def start(self, scene: Any) -> None:
        self.inner.start(scene)
        self.observer.start(scene)

    def tick(self, q: Any, v: Any, F: Any, M: Any, acquiring: bool) -> Any:
        self.observer.tick(q, v, F, M, acquiring)
        if not acquiring and self.observer.readings is not None:
            truth = self.scene.contacts()
            R = self.scene.hand.fingertip_rotations(q)
            for i in np.flatnonzero(truth.in_contact):
                on_tip = R[i].T @ -truth.force[i]  # the object's force on fingertip i, sensor frame
                self.raw.append(float(np.linalg.norm(F[i] - on_tip)))
                self.compensated.append(float(np.linalg.norm(self.observer.readings[0][i] - on_tip)))
        return self.inner.tick(q, v, F, M, acquiring)


def inertia_errors(key: str, seed: int = 0) -> str:
    """The force reading's error against MuJoCo's contact force, every tick after release of a nominal 2 s
    run (the default controller driving), without and with the fingertip inertia compensated."""
    scene = scene_for(key, {})
    dist = (physics.vertical_sinusoid() if key == "A"
            else physics.band_limited_wrench(duration=2.0, seed=seed))
    obs = _Observer(physics.PlannerController(),
                    physics.PlannerController("observer", contact_band=None, inertia_compensation=True), scene)
    physics.simulate(scene, obs, duration=2.0, disturbance=dist, sensing_error_every=0)
    cells = []
    for name, err in (("uncompensated", obs.raw), ("compensated", obs.compensated)):
        e = np.array(err) * 1e3
        cells.append(f"{name} median {np.median(e):.2f} / p99 {np.percentile(e, 99):.2f} / max {e.max():.1f} mN")
    return f"scene {key}, seed {seed}, {len(obs.raw)} contact readings: " + "; ".join(cells)


def _fmt(row: dict[str, Any]) -> str:
    drop = ", ".join(f"{t:.3f} ({seed})" for t, seed in row["drop"]) or "-"
    drift = f"{max(row['drift']) * 1e3:.2f}" if row["drift"] else "-"
    slip = f"{max(row['slip']) * 1e3:.2f}"
    return f"| {row['case']} | {row['setup']} | {row['held']}/{row['n']} | {drop} | {drift} | {slip} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--setups", nargs="*", default=list(SETUPS), choices=list(SETUPS))
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    ap.add_argument("--inertia", action="store_true",
                    help="only the force reading's error against MuJoCo's, without and with the inertia compensated")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.inertia:
        for key in ("A", "B"):
            print(inertia_errors(key, seeds[0]), flush=True)
        return
    start = time.perf_counter()
    print("| case | controller | held | dropped at [s] (seed) | max drift (held) [mm] | max slip [mm] |")
    print("|---|---|---|---|---|---|")
    for name in args.cases:
        for row in run_case(name, seeds, args.setups):
            print(_fmt(row), flush=True)
    print(f"\n{len(args.cases) * len(args.setups) * len(seeds)} runs of 2 s, seeds {args.seeds}, "
          f"{time.perf_counter() - start:.0f} s wall; numpy {np.__version__}")


if __name__ == "__main__":
    main()
