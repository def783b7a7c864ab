"""Compile graspopt's numba kernels up front (``graspopt compile``): :func:`compile_kernels`.

numba compiles each kernel on its first call after an install and caches it next to the sources;
later processes load it from that cache in well under a second.  :func:`compile_kernels` pays the
first-compile cost once, at install time (a Docker build, a CI job), instead of inside the first
control tick or the first ``plan_batch``: it runs each compiled entry point once on the array
types a tick or a batch uses, through the public API (:data:`STEPS`), so that every
specialisation used in practice is compiled, or loaded when the cache has it already.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numba.core import event

from graspopt._jit import _is_graspopt, watch_compilation

__all__ = ["STEPS", "compile_kernels"]

_WEIGHT = np.array([0.0, 0.0, -0.981, 0.0, 0.0, 0.0])


class _CompileCount(event.Listener):
    """Counts numba's compile events of graspopt's functions (a cache load fires none)."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def on_start(self, ev: Any) -> None:
        name = _is_graspopt(ev)
        if name:
            self.names.append(name)

    def on_end(self, ev: Any) -> None:
        pass


def _cylinder_grasp(models: tuple[str, ...] = ("soft", "soft", "soft")) -> Any:
    """Three fingers at 120 degrees around a 30 mm cylinder (the demo's layout)."""
    from graspopt.contact import Contact
    from graspopt.grasp import Grasp

    contacts = []
    for i, model in enumerate(models):
        a = 2 * np.pi * i / len(models)
        contacts.append(Contact(position=[0.03 * np.cos(a), 0.03 * np.sin(a), 0.0],
                                normal=[-np.cos(a), -np.sin(a), 0.0], mu=0.5, torsion=0.004, f_nom=1.5,
                                f_crush=15.0, alpha=1.0, beta=0.05, model=model))
    return Grasp(contacts, origin=[0.0, 0.0, 0.0])


def _native_solver() -> None:
    """ForcePlanner (native, with and without a deadline): a few ticks that move the contacts, on soft and
    point contacts; each solve's polish, verdict and certificate."""
    from graspopt.force_planner import ForcePlanner

    for models in (("soft", "soft", "soft"), ("point", "soft", "point")):
        grasp = _cylinder_grasp(models)
        for deadline in ("auto", None):
            planner = ForcePlanner(grasp, deadline=deadline)
            for t in range(3):
                shift = 1e-3 * t * np.array([1.0, -0.5, 0.2])
                planner.solve(_WEIGHT + [0.1 * t, 0.0, 0.0, 0.0, 0.002 * t, 0.0],
                              grasp.positions + shift, grasp.normals)


def _infeasible() -> None:
    """An unholdable wrench: the native solver's infeasibility and its Farkas certificate."""
    from graspopt.force_planner import ForcePlanner

    planner = ForcePlanner(_cylinder_grasp(), deadline="auto")
    planner.solve(200.0 * _WEIGHT)
    planner.solve(_WEIGHT)


def _hand() -> None:
    """The Salisbury hand: a ForcePlanner with its torque map and limits, and GraspController ticks
    (sensing's contact estimation, the world frame, the plan, the torques)."""
    from graspopt.control.loop import GraspController
    from graspopt.force_planner import ForcePlanner
    from graspopt.robot.hand import Hand
    from graspopt.robot.shapes import Sphere

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    planner = ForcePlanner(grasp, hand=hand, q=q, deadline="auto")
    controller = GraspController(hand, planner)
    plan = planner.solve(_WEIGHT, q=q)
    forces, moments = [], []
    for i, placement in enumerate(hand.fingertip_placements(q)):  # the readings that plan would give
        R, p = placement.rotation, placement.translation
        forces.append(-R.T @ plan.forces_world[i])
        moments.append(-R.T @ (np.cross(grasp.contacts[i].position - p, plan.forces_world[i])
                               + plan.moments_world[i]))
    for t in range(3):
        controller.tick(q + 1e-5 * t, np.array(forces) * (1.0 + 0.05 * t), np.array(moments))


def _plan_batch() -> None:
    """plan_batch on a few grasps of soft and of point contacts: the batch solve, its rank tests, polish,
    completions and certificates (parallel kernels)."""
    from graspopt.batch import plan_batch

    rng = np.random.default_rng(0)
    for models in (("soft", "soft", "soft"), ("point", "point", "point")):
        grasp = _cylinder_grasp(models)
        B = 4
        positions = np.array(grasp.positions)[None] + 1e-3 * rng.standard_normal((B, len(models), 3))
        normals = np.broadcast_to(grasp.normals, positions.shape).copy()
        wrenches = np.tile(_WEIGHT, (B, 1)) + 0.1 * rng.standard_normal((B, 6))
        plan_batch(positions, normals, wrenches, grasp)


def _certificates() -> None:
    """graspopt's certificates on their other entry points: from a given dual point (projected onto K*,
    its bound) and many plans at once (Certifier.lower_bounds, plan_batch's rows its own bound misses)."""
    from graspopt.certificate import Certifier
    from graspopt.force_planner import ForcePlanner
    from graspopt.layout import Layout
    from graspopt.problem import build_program

    grasp = _cylinder_grasp()
    plan = ForcePlanner(grasp).solve(_WEIGHT)
    layout = Layout.from_grasp(grasp)
    Gs = grasp.G * layout.scale
    certifier = Certifier(build_program(layout, "minmax"))
    certifier.fill(Gs, _WEIGHT)
    c = plan.contact_vector
    certifier.optimal(c, certifier.optimal(c).y)
    certifier.lower_bounds(Gs[None], _WEIGHT[None], c[None])


def _reference() -> None:
    """plan_forces (cvxpy + Clarabel, what ``graspopt plan`` runs) and load_capacity: their certificates."""
    from graspopt.capacity import load_capacity
    from graspopt.planner import plan_forces

    grasp = _cylinder_grasp()
    plan_forces(grasp, _WEIGHT)
    load_capacity(grasp, _WEIGHT)


def _physics() -> None:
    """A few milliseconds of the MuJoCo closed loop on the Salisbury hand: its compiled contacts and slip."""
    from graspopt.physics import load_physics_scene, make_controller, simulate
    from graspopt.scene import demo_scene_path

    scene = load_physics_scene(demo_scene_path("salisbury"))
    simulate(scene, make_controller("graspopt"), duration=0.01, settle=0.01)


#: (name, what it runs, the optional package it needs or None): the steps of :func:`compile_kernels`, in order.
STEPS: tuple[tuple[str, Callable[[], None], str | None], ...] = (
    ("native solver", _native_solver, None),
    ("infeasible wrench", _infeasible, None),
    ("hand and control tick", _hand, None),
    ("plan_batch", _plan_batch, None),
    ("certificates", _certificates, None),
    ("plan_forces and load_capacity", _reference, None),
    ("physics (MuJoCo)", _physics, "mujoco"),
)


def compile_kernels(progress: bool = True) -> dict[str, Any]:
    """Compile (or load from numba's cache) every compiled kernel graspopt's planners use.

    Runs each of :data:`STEPS` once; a step whose optional package is not installed (MuJoCo) is
    skipped.  ``progress``: one line per step on stderr.  Returns ``{"steps": [...],
    "seconds": total s, "compiled": whether numba compiled anything}``; each step is
    ``{"name", "seconds", "compiled": numba compiled (False: everything came from the cache),
    "functions": how many of graspopt's functions numba compiled, "skipped": None or why}``.
    An exception of a step propagates (a bug: nothing a user's input can cause).
    """
    watch = watch_compilation()
    announced, watch.announced = watch.announced, True  # the progress lines say it; no compile notice
    steps: list[dict[str, Any]] = []
    start = time.perf_counter()
    try:
        for name, run, requires in STEPS:
            if requires is not None and importlib.util.find_spec(requires) is None:
                why = f"{requires} is not installed"
                steps.append({"name": name, "seconds": 0.0, "compiled": False, "functions": 0, "skipped": why})
                if progress:
                    print(f"graspopt compile: {name} ... skipped ({why})", file=sys.stderr, flush=True)
                continue
            if progress:
                print(f"graspopt compile: {name} ...", end="", file=sys.stderr, flush=True)
            count = _CompileCount()
            t0 = time.perf_counter()
            try:
                with event.install_listener("numba:compile", count):
                    run()
            except BaseException:
                if progress:
                    print(" failed", file=sys.stderr, flush=True)  # (the error's own line follows)
                raise
            seconds = time.perf_counter() - t0
            n = len(set(count.names))
            steps.append({"name": name, "seconds": seconds, "compiled": n > 0, "functions": n, "skipped": None})
            if progress:
                how = f"compiled {n} function{'s' if n != 1 else ''}" if n else "nothing compiled"
                print(f" {seconds:.1f} s ({how})", file=sys.stderr, flush=True)
    finally:
        watch.announced = announced
    return {"steps": steps, "seconds": time.perf_counter() - start,
            "compiled": any(s["compiled"] for s in steps)}
