"""The physics section: every controller of :mod:`graspopt.physics` on scenes A and B in MuJoCo."""

from __future__ import annotations

from typing import Any

__all__ = ["PHYSICS_DURATION", "physics_section"]

#: Simulated seconds of the physics section (10 s per scene; quick: 1 s).
PHYSICS_DURATION = {"full": 10.0, "quick": 1.0}


def physics_section(*, quick: bool = False, progress: bool = False, duration: float | None = None) -> dict[str, Any]:
    """The physics section: every controller on scenes A and B in MuJoCo.

    Scene A: the Salisbury demo (100 g sphere) under gravity and a 3 N vertical sinusoid at
    4 Hz; scene B: the Allegro demo (100 g sphere) under a band-limited random wrench (2 N,
    0.02 N*m rms force and moment vectors, 5 Hz).  500 Hz control, one tick delay, 2 kHz
    physics; ``duration`` (s) overrides :data:`PHYSICS_DURATION`.  Returns
    ``{"scenes": {"A": {"controllers": {name: summary}}, "B": ...}}`` plus the settings;
    needs ``graspopt[sim]``.
    """
    from graspopt import physics
    from graspopt.scene import demo_scene_path

    if duration is None:
        duration = PHYSICS_DURATION["quick" if quick else "full"]
    out: dict[str, Any] = {"duration_s": duration, "control_rate_hz": 500.0, "delay_ticks": 1, "scenes": {}}
    for key, hand, dist in (("A", "salisbury", physics.vertical_sinusoid()),
                            ("B", "allegro", physics.band_limited_wrench(duration=duration))):
        scene = physics.load_physics_scene(demo_scene_path(hand))
        runs = physics.compare(scene, duration=duration, control_rate=500.0, delay=1, disturbance=dist,
                               progress=progress)
        out["scenes"][key] = {"hand": hand, "disturbance": dist.label,
                              "controllers": {n: r.summary() for n, r in runs.items()}}
    return out
