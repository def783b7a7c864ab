"""The physics validation matrix: closed-loop runs over scenes, controllers, settings and seeds.

- :class:`Sweep` (:func:`load_sweep` reads one from a TOML file): scenes, controllers, axes (the
  settings varied, :data:`AXES`; each scene's nominal value of each), seeds, the run's duration,
  and the design: ``one_at_a_time`` (the nominal cell, then each axis value alone) and/or
  ``random = N`` (N distinct random combinations of every axis's values, seeded);
- :func:`expand`: the cells (scene x axis values x controller x seed), each a JSON-ready dict
  with a stable ``id`` (a hash of its parameters);
- :func:`sweep`: the cells not yet in a JSON lines file, run in worker processes (``spawn``:
  each builds its own scenes; MuJoCo and numba are per process), one line per finished cell
  written and flushed (a killed sweep resumes where it stopped);
- :func:`read_results`, :func:`summarize`, :func:`summary_table`, :func:`plot_success_rates`:
  success rates per controller and axis value with Wilson 95% intervals
  (:func:`wilson_interval`), the drift and slip quantiles, a heat map;
- does the paper's figure predict holding?  Each record carries its grasp's static figures
  (:data:`FIGURES`, :func:`grasp_figures`: the static plan's max eps, the load-capacity ratio along
  the disturbance, force closure, the Ferrari-Canny epsilon); :func:`figure_auc` is the ROC AUC of
  each separating held from dropped runs (:func:`roc_auc`, the Mann-Whitney statistic with DeLong's
  interval), :func:`plot_roc` its curves.

Units: SI (kg, m, s, N, N*m).
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from graspopt._validate import RANGES, shown
from graspopt.exceptions import SceneError
from graspopt.physics.loop import _jsonable
from graspopt.physics.scene import (
    CONDIMS,
    CONES,
    DEFAULT_IMPRATIO,
    DEFAULT_SOLREF,
    DEFAULT_TIMESTEP,
    MASS_RANGE,
    MODEL_ERROR_RANGES,
    TIMESTEP_RANGE,
)

__all__ = [
    "AXES",
    "DRIFT_TARGET",
    "SLIP_TARGET",
    "FIGURES",
    "NOMINAL",
    "Figure",
    "Sweep",
    "SweepOutcome",
    "SweepScene",
    "WORST_WHEN_UNHOLDABLE",
    "expand",
    "figure_auc",
    "grasp_figures",
    "load_sweep",
    "met_targets",
    "plot_roc",
    "plot_success_rates",
    "read_results",
    "roc_auc",
    "roc_curve",
    "run_cell",
    "summarize",
    "summary_table",
    "sweep",
    "wilson_interval",
]

#: The axes a sweep can vary, with what each value is (SI units).
AXES: dict[str, str] = {
    "object": "the object: 'sphere' (the scene file's), 'cylinder' (radius r, height 2r, its axis the direction "
              "the sphere grasp's contact normals spread least along) or 'box' (a cube of edge 2r, one edge along "
              "that axis); r the file's sphere radius",
    "mass": "the object's mass, kg",
    "mu": "MuJoCo's friction coefficient of every fingertip pair (the planner's: times planner_mu_scale)",
    "planner_mu_scale": "the planner's mu over MuJoCo's",
    "disturbance_scale": "the scene's own disturbance times this (>= 0)",
    "control": "[control rate Hz, delay ticks]",
    "ft_noise": "[force N, moment N*m]: white Gaussian noise sd per axis of each F/T reading",
    "ft_bias": "[force N, moment N*m]: norms of each sensor's constant offset (a direction drawn per sensor)",
    "link_length_error": "m added to every finger link of the controllers' model",
    "tip_mass_error": "MuJoCo's fingertip mass over the controllers' model's, less 1",
    "contact_timeconst": "MuJoCo's solref time constant of the fingertip pairs, s (damping ratio 1)",
    "impratio": "MuJoCo's impratio (>= 1)",
    "cone": "MuJoCo's friction cone: 'elliptic' or 'pyramidal'",
    "condim": "contact dimension of the soft fingertip pairs: 4 or 6",
    "timestep": "MuJoCo's physics step, s",
}

#: Every axis's nominal value unless a scene's ``nominal`` table or its file says otherwise
#: (``mass`` and ``mu``: the scene file's ``object.mass`` and ``defaults.mu``; ``object``: its shape).
NOMINAL: dict[str, Any] = {
    "object": "sphere", "mass": None, "mu": None, "planner_mu_scale": 1.0, "disturbance_scale": 1.0,
    "control": [500.0, 1], "ft_noise": [0.0, 0.0], "ft_bias": [0.0, 0.0], "link_length_error": 0.0,
    "tip_mass_error": 0.0, "contact_timeconst": DEFAULT_SOLREF[0], "impratio": DEFAULT_IMPRATIO,
    "cone": "elliptic", "condim": 4, "timestep": DEFAULT_TIMESTEP,
}

_TOP_KEYS = ("scenes", "controllers", "axes", "seeds", "duration", "settle", "one_at_a_time", "random",
             "random_seed")
_SCENE_KEYS = ("file", "disturbance", "nominal")
_DISTURBANCES = {"none": (), "sinusoid": ("amplitude", "frequency"), "random": ("force_rms", "moment_rms", "cutoff")}
#: The sinusoid's phase for seed s: 2 pi frac(s * golden ratio) (seed 0: the scene's own, phase 0).
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: Largest ``random`` and the most cells a sweep may expand into (a typo's 1e9 is refused).
MAX_CELLS = 1_000_000


def _fail(source: str, key: str, value: Any, rule: str) -> SceneError:
    return SceneError(f"{source}: {key} = {shown(value)}: must be {rule}")


def _real(source: str, key: str, value: Any, lo: float, hi: float, unit: str) -> float:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and lo <= value <= hi):
        span = f">= {lo:g}" if math.isinf(hi) else f"within [{lo:g}, {hi:g}]"
        raise _fail(source, key, value, f"a finite number {span}{' ' + unit if unit else ''}")
    return float(value)


def _pair(source: str, key: str, value: Any, units: tuple[str, str]) -> list[float]:
    if not (isinstance(value, list) and len(value) == 2):
        raise _fail(source, key, value, f"[{units[0]}, {units[1]}]: two finite numbers >= 0")
    return [_real(source, f"{key}[{i}]", value[i], 0.0, math.inf, units[i]) for i in range(2)]


def _choice(source: str, key: str, value: Any, options: Sequence[Any]) -> Any:
    if isinstance(value, bool) or value not in options or type(value) not in {type(o) for o in options}:
        raise _fail(source, key, value, f"one of {', '.join(repr(o) for o in options)}")
    return value


def check_axis_value(source: str, key: str, axis: str, value: Any) -> Any:
    """One value of ``axis`` (:data:`AXES`) as a JSON value; SceneError naming ``key`` otherwise."""
    if axis == "object":
        return _choice(source, key, value, ("sphere", "cylinder", "box"))
    if axis == "mass":
        return _real(source, key, value, *MASS_RANGE, "kg")
    if axis == "mu":
        return _real(source, key, value, RANGES["mu"].low, RANGES["mu"].high, "")
    if axis in MODEL_ERROR_RANGES:
        return _real(source, key, value, *MODEL_ERROR_RANGES[axis], "m" if axis == "link_length_error" else "")
    if axis == "disturbance_scale":
        return _real(source, key, value, 0.0, 100.0, "")
    if axis == "control":
        ok = (isinstance(value, list) and len(value) == 2 and not isinstance(value[1], bool)
              and isinstance(value[1], int) and value[1] >= 0)
        if not ok:
            raise _fail(source, key, value, "[rate Hz, delay ticks]: a rate > 0 and a whole number of ticks >= 0")
        return [_real(source, f"{key}[0]", value[0], 1.0, 1e5, "Hz"), int(value[1])]
    if axis in ("ft_noise", "ft_bias"):
        return _pair(source, key, value, ("N", "N*m"))
    if axis == "contact_timeconst":
        return _real(source, key, value, 2.0 * TIMESTEP_RANGE[0], 1.0, "s")
    if axis == "impratio":
        return _real(source, key, value, 1.0, 1e6, "")
    if axis == "cone":
        return _choice(source, key, value, CONES)
    if axis == "condim":
        return _choice(source, key, value, CONDIMS)
    if axis == "timestep":
        return _real(source, key, value, *TIMESTEP_RANGE, "s")
    raise SceneError(f"{source}: {key}: not an axis (the axes: {', '.join(AXES)})")


@dataclass(frozen=True)
class SweepScene:
    """One scene of a sweep: its file (as written, and resolved), its own disturbance, its nominal values."""

    name: str
    file: str
    path: Path
    disturbance: dict[str, Any]
    nominal: dict[str, Any]


@dataclass(frozen=True)
class Sweep:
    """A validation matrix (module docstring); :func:`load_sweep` reads one from TOML."""

    scenes: tuple[SweepScene, ...]
    controllers: tuple[str, ...]
    axes: dict[str, tuple[Any, ...]]
    seeds: tuple[int, ...] = (0,)
    duration: float = 1.0
    settle: float = 0.1
    one_at_a_time: bool = True
    random: int = 0
    random_seed: int = 0
    source: str = "<sweep>"

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<sweep>", root: str | Path = ".") -> Sweep:
        """A sweep from a parsed TOML document; scene files relative to ``root``; errors name ``source`` and the key."""
        from graspopt.physics.controllers import CONTROLLERS

        if not isinstance(data, dict):
            raise SceneError(f"{source}: not a sweep: a TOML table is needed")
        for key in data:
            if key not in _TOP_KEYS:
                raise SceneError(f"{source}: {key}: not a sweep key (the keys: {', '.join(_TOP_KEYS)})")
        duration = _real(source, "duration", data.get("duration", 1.0), 1e-3, 3600.0, "s")
        settle = _real(source, "settle", data.get("settle", 0.1), 0.0, 60.0, "s")
        controllers = data.get("controllers", ["graspopt"])
        if not (isinstance(controllers, list) and controllers):
            raise _fail(source, "controllers", controllers, f"a non-empty list of {', '.join(CONTROLLERS)}")
        for i, c in enumerate(controllers):
            _choice(source, f"controllers[{i}]", c, CONTROLLERS)
        seeds = data.get("seeds", 1)
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if not 1 <= seeds <= 10_000:
                raise _fail(source, "seeds", seeds, "a count within [1, 10000] (seeds 0 .. n-1) or a list of seeds")
            seed_list = list(range(seeds))
        elif isinstance(seeds, list) and seeds and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                       for s in seeds):
            seed_list = list(dict.fromkeys(seeds))
        else:
            raise _fail(source, "seeds", seeds, "a count within [1, 10000] or a non-empty list of integers >= 0")
        oat = data.get("one_at_a_time", True)
        if not isinstance(oat, bool):
            raise _fail(source, "one_at_a_time", oat, "true or false")
        n_random = data.get("random", 0)
        if isinstance(n_random, bool) or not isinstance(n_random, int) or not 0 <= n_random <= MAX_CELLS:
            raise _fail(source, "random", n_random, f"a whole number of combinations within [0, {MAX_CELLS}]")
        random_seed = data.get("random_seed", 0)
        if isinstance(random_seed, bool) or not isinstance(random_seed, int) or random_seed < 0:
            raise _fail(source, "random_seed", random_seed, "an integer >= 0")
        if not oat and n_random == 0:
            raise SceneError(f"{source}: one_at_a_time = false and random = 0: the sweep has no cells")
        axes_table = data.get("axes", {})
        if not isinstance(axes_table, dict):
            raise _fail(source, "axes", axes_table, "a table of axis = [values]")
        axes: dict[str, tuple[Any, ...]] = {}
        for axis, values in axes_table.items():
            if axis not in AXES:
                raise SceneError(f"{source}: axes.{axis}: not an axis (the axes: {', '.join(AXES)})")
            if not (isinstance(values, list) and values):
                raise _fail(source, f"axes.{axis}", values, "a non-empty list of values")
            checked = [check_axis_value(source, f"axes.{axis}[{i}]", axis, v) for i, v in enumerate(values)]
            unique = {json.dumps(v): v for v in checked}
            axes[axis] = tuple(unique.values())
        scenes_table = data.get("scenes")
        if not (isinstance(scenes_table, dict) and scenes_table):
            raise _fail(source, "scenes", scenes_table, "a table of [scenes.NAME] tables, each with a file")
        scenes = tuple(_scene(source, name, table, Path(root)) for name, table in scenes_table.items())
        for scene in scenes:
            _check_timing(source, scene, axes)
        return cls(scenes=scenes, controllers=tuple(controllers), axes=axes, seeds=tuple(seed_list),
                   duration=duration, settle=settle, one_at_a_time=oat, random=n_random,
                   random_seed=random_seed, source=source)


def _scene(source: str, name: str, table: Any, root: Path) -> SweepScene:
    from graspopt.scene import _read_toml, demo_scene_path

    where = f"scenes.{name}"
    if not isinstance(table, dict):
        raise _fail(source, where, table, "a table with file = PATH (or 'demo:salisbury', 'demo:allegro')")
    for key in table:
        if key not in _SCENE_KEYS:
            raise SceneError(f"{source}: {where}.{key}: not a scene key (the keys: {', '.join(_SCENE_KEYS)})")
    file = table.get("file")
    if not isinstance(file, str) or not file:
        raise _fail(source, f"{where}.file", file, "a scene file's path (or 'demo:salisbury', 'demo:allegro')")
    if file.startswith("demo:"):
        try:
            path = demo_scene_path(file.removeprefix("demo:"))
        except ValueError:
            raise _fail(source, f"{where}.file", file, "'demo:salisbury' or 'demo:allegro' for a demo scene") from None
    else:
        path = Path(file) if Path(file).is_absolute() else root / file
    if not path.is_file():
        raise _fail(source, f"{where}.file", file, "an existing scene file (relative to the sweep file)")
    scene_data = _read_toml(path, str(path))
    dist = table.get("disturbance", {"kind": "none"})
    if not (isinstance(dist, dict) and dist.get("kind") in _DISTURBANCES):
        raise _fail(source, f"{where}.disturbance", dist, f"a table with kind = one of {', '.join(_DISTURBANCES)}")
    kind = dist["kind"]
    defaults = {"amplitude": 3.0, "frequency": 4.0, "force_rms": 2.0, "moment_rms": 0.02, "cutoff": 5.0}
    disturbance: dict[str, Any] = {"kind": kind}
    for key in dist:
        if key != "kind" and key not in _DISTURBANCES[kind]:
            raise SceneError(f"{source}: {where}.disturbance.{key}: not a parameter of kind = {kind!r} "
                             f"({', '.join(_DISTURBANCES[kind]) or 'none'})")
    units = {"amplitude": "N", "frequency": "Hz", "force_rms": "N", "moment_rms": "N*m", "cutoff": "Hz"}
    for key in _DISTURBANCES[kind]:
        lo = 1e-6 if key in ("frequency", "cutoff") else 0.0
        disturbance[key] = _real(source, f"{where}.disturbance.{key}", dist.get(key, defaults[key]), lo, 1e4,
                                 units[key])
    obj = scene_data.get("object", {}) if isinstance(scene_data.get("object"), dict) else {}
    file_defaults = scene_data.get("defaults", {}) if isinstance(scene_data.get("defaults"), dict) else {}
    nominal = dict(NOMINAL)
    nominal["object"] = obj.get("shape", "sphere")
    nominal["mass"] = obj.get("mass")
    nominal["mu"] = file_defaults.get("mu")
    given = table.get("nominal", {})
    if not isinstance(given, dict):
        raise _fail(source, f"{where}.nominal", given, "a table of axis = value")
    for axis, value in given.items():
        nominal[axis] = check_axis_value(source, f"{where}.nominal.{axis}", axis, value)
    for axis in ("mass", "mu"):
        if nominal[axis] is None:
            raise SceneError(f"{source}: {where}.nominal.{axis}: required (the scene file {file} has no "
                             f"{'object.mass' if axis == 'mass' else 'defaults.mu'})")
        nominal[axis] = check_axis_value(source, f"{where}.nominal.{axis} (from {file})", axis, nominal[axis])
    return SweepScene(name=name, file=file, path=path, disturbance=disturbance, nominal=nominal)


def _check_timing(source: str, scene: SweepScene, axes: dict[str, tuple[Any, ...]]) -> None:
    """Every contact time constant >= 2 physics steps, every control rate a whole number of steps."""
    steps = set(axes.get("timestep", ())) | {scene.nominal["timestep"]}
    consts = set(axes.get("contact_timeconst", ())) | {scene.nominal["contact_timeconst"]}
    for dt in steps:
        for tc in consts:
            if tc < 2.0 * dt:
                raise SceneError(f"{source}: contact_timeconst = {tc:g} s with timestep = {dt:g} s (scene "
                                 f"{scene.name}): the time constant must be >= 2 physics steps")
        for rate, _ in [*axes.get("control", ()), scene.nominal["control"]]:
            sub = round(1.0 / (rate * dt))
            if sub < 1 or abs(sub * dt * rate - 1.0) > 1e-6:
                raise SceneError(f"{source}: control = {rate:g} Hz with timestep = {dt:g} s (scene {scene.name}): "
                                 "the control period must be a whole number of physics steps")


def load_sweep(path: str | Path) -> Sweep:
    """A :class:`Sweep` from a TOML file (format: docs/physics.md, "The validation matrix").

    Raises
    ------
    SceneError (a ValueError)
        ``file: key = value: must be rule`` for an unknown key or axis, a value out of its range,
        a scene file that does not exist.
    """
    from graspopt.scene import _read_toml

    path = Path(path)
    return Sweep.from_dict(_read_toml(path, str(path)), source=str(path), root=path.parent)


# --------------------------------------------------------------------------- cells


def cell_id(cell: dict[str, Any]) -> str:
    """A cell's stable id: the first 16 hex digits of SHA-256 of its parameters as sorted JSON."""
    body = {k: v for k, v in cell.items() if k != "id"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def _cells(spec: Sweep, scene: SweepScene, params: dict[str, Any], design: str, varied: str | None
           ) -> list[dict[str, Any]]:
    out = []
    for controller in spec.controllers:
        for seed in spec.seeds:
            cell = {"scene": scene.name, "file": scene.file, "disturbance": scene.disturbance,
                    "controller": controller, "seed": seed, "duration": spec.duration, "settle": spec.settle,
                    "design": design, "varied": varied, "params": dict(params)}
            cell["id"] = cell_id(cell)
            out.append(cell)
    return out


def expand(spec: Sweep) -> list[dict[str, Any]]:
    """The sweep's cells, each a dict with ``id``, ``scene``, ``controller``, ``seed``, ``design``
    (``"nominal"``, ``"one_at_a_time"``, ``"random"``), ``varied`` (the one-at-a-time axis) and
    ``params`` (every axis's value).

    One at a time: per scene the nominal cell and one cell per axis value that differs from the
    nominal.  Random: per scene ``random`` distinct combinations, each axis's value drawn uniformly
    from its list (``numpy.random.default_rng([random_seed, scene index])``); fewer when the axes
    have fewer combinations.  Each times every controller and seed.
    """
    cells: list[dict[str, Any]] = []
    for index, scene in enumerate(spec.scenes):
        nominal = scene.nominal
        if spec.one_at_a_time:
            cells += _cells(spec, scene, nominal, "nominal", None)
            for axis, values in spec.axes.items():
                for value in values:
                    if value != nominal[axis]:
                        cells += _cells(spec, scene, {**nominal, axis: value}, "one_at_a_time", axis)
        if spec.random:
            names = list(spec.axes)
            total = math.prod(len(spec.axes[a]) for a in names)
            rng = np.random.default_rng([spec.random_seed, index])
            seen: set[str] = set()
            while len(seen) < min(spec.random, total):
                combo = {a: spec.axes[a][int(rng.integers(len(spec.axes[a])))] for a in names}
                key = json.dumps(combo, sort_keys=True)
                if key not in seen:
                    seen.add(key)
                    cells += _cells(spec, scene, {**nominal, **combo}, "random", None)
        if len(cells) > MAX_CELLS:
            raise SceneError(f"{spec.source}: more than {MAX_CELLS} cells: too large a sweep")
    unique = {c["id"]: c for c in cells}
    return list(unique.values())


# --------------------------------------------------------------------------- one cell

_SCENE_CACHE: dict[str, dict[str, Any]] = {}


def _object_variant(kind: str, inputs: dict[str, Any]) -> tuple[Any, Any, Any]:
    """(obj, q, grasp) of the ``object`` axis's ``kind`` in place of the scene file's sphere."""
    from graspopt.contact import tangent_basis
    from graspopt.robot import Box, Cylinder, Sphere

    sphere, hand, grasp = inputs["obj"], inputs["hand"], inputs["grasp"]
    if kind == type(sphere).__name__.lower():
        return sphere, inputs["q"], grasp
    if not isinstance(sphere, Sphere):
        raise SceneError(f"object = {kind!r}: the object axis needs a scene file with a sphere "
                         f"(this one has a {type(sphere).__name__.lower()})")
    normals = np.asarray(grasp.normals, dtype=float)
    axis = np.linalg.eigh(normals.T @ normals)[1][:, 0]  # the direction the normals spread least along
    r = float(sphere.radius)
    obj = (Cylinder(sphere.center, axis, r, 2.0 * r) if kind == "cylinder"
           else Box(sphere.center, tangent_basis(axis), [2.0 * r] * 3))
    q = hand.grasp_configuration(obj, q0=inputs["q"])
    fields = ("mu", "f_nom", "f_crush", "torsion", "f_min", "alpha", "beta", "model", "name")
    params = {f: [getattr(c, f) for c in grasp.contacts] for f in fields}
    return obj, q, hand.grasp(q, obj, origin=grasp.origin, **params)


def _disturbance(cell: dict[str, Any], scale: float) -> Any:
    from graspopt.physics.loop import ObjectWrench, band_limited_wrench
    from graspopt.sim import Sinusoid

    d, seed = cell["disturbance"], int(cell["seed"])
    if d["kind"] == "none" or scale == 0.0:
        return None
    if d["kind"] == "sinusoid":
        phase = 2.0 * math.pi * ((seed * _GOLDEN) % 1.0)
        return ObjectWrench({2: Sinusoid(amplitude=d["amplitude"] * scale, frequency=d["frequency"], phase=phase)},
                            label=f"{d['amplitude'] * scale:g} N vertical sinusoid at {d['frequency']:g} Hz")
    return band_limited_wrench(d["force_rms"] * scale, d["moment_rms"] * scale, duration=cell["duration"],
                               cutoff=d["cutoff"], seed=seed)


def _plannable(scene: Any) -> bool:
    """Whether the cell's grasp has a static plan (the object's weight) within 0.8 x the planning limits."""
    from graspopt.force_planner import ForcePlanner
    from graspopt.physics.controllers import planning_limits, static_wrench

    limits = 0.8 * planning_limits(scene)
    hand = scene.hand.with_torque_limits(limits) if np.all(np.isfinite(limits)) else scene.hand
    plan = ForcePlanner(scene.grasp, hand=hand, q=scene.q0).solve(static_wrench(scene))
    return bool(plan.is_held(torque_limits=limits))


# --------------------------------------------------------------------------- the grasp's static figures


class Figure(NamedTuple):
    """One static figure of a cell's grasp: whether a higher value predicts holding, and what it is."""

    higher_holds: bool
    what: str


#: The static figures each record carries (``record["figures"]``), computed by :func:`grasp_figures`
#: from the cell's scene, and the sign convention of :func:`figure_auc` (``higher_holds``).
FIGURES: dict[str, Figure] = {
    "max_eps": Figure(False, "max eps (eq. 3) of the static plan: ForcePlanner on the planner's grasp, the object's "
                             "weight, the planning torque limits (the hand's less the fingers' gravity torques); "
                             "lower predicts holding (no plan: the worst)"),
    "capacity_ratio": Figure(True, "the load capacity on top of the weight (load_capacity with the planning hand) "
                                   "along each force axis the disturbance acts on, both signs, over the disturbance's "
                                   "rms force along that axis: the smallest of these ratios; higher predicts holding "
                                   "(the weight not holdable: the worst)"),
    "ferrari_canny": Figure(True, "the Ferrari-Canny L1 epsilon of the planner's grasp (metrics.ferrari_canny, 8 "
                                  "edges, torque scale its largest contact distance); higher predicts holding"),
    "force_closure": Figure(True, "whether the planner's grasp is force closure (metrics.force_closure's rule: that "
                                  "epsilon > 0); true predicts holding"),
}

_FORCE_AXES = ("x", "y", "z")
#: The axes a cell's figures depend on (the rest change only MuJoCo or the loop): their cache key.
_FIGURE_AXES = ("object", "mass", "mu", "planner_mu_scale", "link_length_error", "tip_mass_error",
                "disturbance_scale")
_FIGURE_CACHE: dict[str, tuple[dict[str, Any], dict[str, str]]] = {}


def _rms(channel: Any) -> float:
    """The rms of one disturbance channel over time (N or N*m): a sinusoid's sqrt(offset^2 + amplitude^2 / 2),
    band-limited noise's sqrt(mean^2 + std^2)."""
    from graspopt.sim import BandLimitedNoise, Sinusoid

    if isinstance(channel, Sinusoid):
        return math.hypot(channel.offset, channel.amplitude / math.sqrt(2.0))
    if isinstance(channel, BandLimitedNoise):
        return math.hypot(channel.mean, channel.std)
    raise ValueError(f"a disturbance channel of type {type(channel).__name__}: its rms is not known "
                     "(Sinusoid and BandLimitedNoise are)")


def grasp_figures(scene: Any, disturbance: Any = None) -> tuple[dict[str, Any], dict[str, str]]:
    """The static figures (:data:`FIGURES`) of a scene's grasp under its weight and a disturbance.

    Everything is the controllers' view: the scene's ``grasp`` (the planner's mu, the believed
    hand's contacts), its ``hand`` with :func:`~graspopt.physics.controllers.planning_limits`,
    ``q0``, the static wrench (the object's weight, :func:`~graspopt.physics.controllers.static_wrench`).

    - ``max_eps``: ``ForcePlanner(grasp, hand=planning hand, q=q0).solve(weight).objective``, the
      min-max plan's max eps (eq. 3, dimensionless); None when that plan does not hold, and then
      ``weight_held`` is False (True when it holds);
    - ``capacity_ratio``: for each force axis a (x, y, z) on which ``disturbance`` (an
      :class:`~graspopt.physics.ObjectWrench`) has a channel of rms r_a > 0 (N, over time) and each
      sign, ``load_capacity(grasp, +-e_a, base_wrench=weight, hand=planning hand, q=q0).capacity`` / r_a;
      the smallest (dimensionless: how many rms of the disturbance the worst direction takes on top of
      the weight).  Also ``capacity_n`` (that capacity, N), ``capacity_direction`` (e.g. ``"-z"``) and
      ``disturbance_rms_n`` (r_a).  The moment axes are left out.  Null without a disturbance force;
    - ``ferrari_canny``: :func:`graspopt.metrics.ferrari_canny` (L1, 8 edges, the default torque
      scale); ``force_closure``: that epsilon > 0 (:func:`graspopt.metrics.force_closure`'s rule).

    Returns ``(figures, errors)``: every figure's value (None when it could not be computed) and, for
    each None, why.  Never raises.
    """
    from graspopt.capacity import load_capacity
    from graspopt.force_planner import ForcePlanner
    from graspopt.metrics import ferrari_canny
    from graspopt.physics.controllers import _planning_hand, static_wrench

    values: dict[str, Any] = {name: None for name in FIGURES}
    values.update(weight_held=None, capacity_n=None, capacity_direction=None, disturbance_rms_n=None)
    errors: dict[str, str] = {}

    def attempt(names: tuple[str, ...], compute: Any) -> None:
        try:
            values.update(compute())
        except Exception as exc:  # noqa: BLE001 - a figure that fails is null with its reason
            for name in names:
                errors[name] = f"{type(exc).__name__}: {exc}"[:500]

    def hand_and_weight() -> tuple[Any, NDArray[np.float64]]:
        return _planning_hand(scene), static_wrench(scene)

    def max_eps() -> dict[str, Any]:
        hand, weight = hand_and_weight()
        plan = ForcePlanner(scene.grasp, hand=hand, q=scene.q0).solve(weight)
        held = plan.verdict(torque_limits=hand.torque_limits)
        values["weight_held"] = held.held
        if not held.held:
            raise ValueError(f"the static plan (status {plan.status}) does not hold: {held}")
        return {"max_eps": float(plan.objective)}

    def capacity() -> dict[str, Any]:
        channels = {} if disturbance is None else disturbance.channels
        forces = [(a, _rms(ch)) for a, ch in sorted(channels.items()) if a < 3]
        forces = [(a, r) for a, r in forces if r > 0.0]
        if not forces:
            raise ValueError("no disturbance force (kind 'none', a scale of 0 or moments only): "
                             "the ratio needs an rms force > 0")
        hand, weight = hand_and_weight()
        worst: dict[str, Any] = {}
        for a, r in forces:
            for sign in (1.0, -1.0):
                direction = np.zeros(6)
                direction[a] = sign
                cap = load_capacity(scene.grasp, direction, base_wrench=weight, hand=hand, q=scene.q0).capacity
                if not worst or cap / r < worst["capacity_ratio"]:
                    worst = {"capacity_ratio": cap / r, "capacity_n": cap, "disturbance_rms_n": r,
                             "capacity_direction": f"{'+' if sign > 0 else '-'}{_FORCE_AXES[a]}"}
        return worst

    def epsilon() -> dict[str, Any]:
        g = scene.grasp
        eps = float(ferrari_canny(g, g.positions[None], g.normals[None], np.asarray(g.origin)[None])[0])
        return {"ferrari_canny": eps, "force_closure": eps > 0.0}

    attempt(("max_eps",), max_eps)
    attempt(("capacity_ratio",), capacity)
    attempt(("ferrari_canny", "force_closure"), epsilon)
    return values, errors


def _cell_figures(cell: dict[str, Any], path: str | Path, scene: Any) -> tuple[dict[str, Any], dict[str, str]]:
    """:func:`grasp_figures` of a cell, once per process for the cells that share its grasp and disturbance."""
    key = json.dumps([str(path), cell["disturbance"], [cell["params"][a] for a in _FIGURE_AXES]])
    if key not in _FIGURE_CACHE:
        if len(_FIGURE_CACHE) >= 10_000:
            _FIGURE_CACHE.clear()
        try:
            disturbance = _disturbance(cell, cell["params"]["disturbance_scale"])
        except Exception as exc:  # noqa: BLE001 - never let a figure crash a cell
            figures, errors = grasp_figures(scene, None)
            errors["capacity_ratio"] = f"{type(exc).__name__}: {exc}"[:500]
        else:
            figures, errors = grasp_figures(scene, disturbance)
        _FIGURE_CACHE[key] = (figures, errors)
    figures, errors = _FIGURE_CACHE[key]
    return dict(figures), dict(errors)


def run_cell(cell: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """Run one cell (its scene file at ``path``); its record: the cell, then ``held``, ``dropped``,
    ``drop_time_s``, ``max_drift_m`` (None when dropped), ``max_slip_m``, ``max_torque_use``,
    ``plannable``, ``flags``, ``simulated_s``, ``wall_s``, ``error`` (None, or the exception's
    type and message; ``error_kind`` ``"input"`` for a ValueError, else ``"internal"``); and the
    grasp's static figures, computed before the run (:func:`grasp_figures`; once per process for
    the cells that differ only in controller, seed or what MuJoCo and the loop do): ``hand`` (its
    name), ``figures``, ``figure_errors`` (why a figure is None), ``figures_s`` (their wall time in
    this cell, s; about 0 when reused).  Never raises.
    """
    from graspopt.physics import make_controller, physics_scene_inputs, simulate
    from graspopt.physics.scene import build_scene

    start = time.perf_counter()
    record: dict[str, Any] = {**cell, "held": None, "dropped": None, "drop_time_s": None, "max_drift_m": None,
                              "max_slip_m": None, "max_torque_use": None, "plannable": None, "flags": [],
                              "simulated_s": None, "wall_s": None, "error": None, "error_kind": None,
                              "hand": None, "figures": {name: None for name in FIGURES}, "figure_errors": {},
                              "figures_s": None}
    try:
        key = str(path)
        if key not in _SCENE_CACHE:
            _SCENE_CACHE[key] = physics_scene_inputs(path)
        inputs = dict(_SCENE_CACHE[key])
        p = cell["params"]
        inputs["obj"], inputs["q"], grasp = _object_variant(p["object"], inputs)
        inputs["grasp"] = type(grasp)([c.replace(mu=p["mu"]) for c in grasp.contacts], grasp.origin)
        inputs["mass"] = p["mass"]
        scene = build_scene(**inputs, timestep=p["timestep"], solref=(p["contact_timeconst"], DEFAULT_SOLREF[1]),
                            impratio=p["impratio"], cone=p["cone"], condim=p["condim"],
                            planner_mu_scale=p["planner_mu_scale"], link_length_error=p["link_length_error"],
                            tip_mass_error=p["tip_mass_error"])
        started = time.perf_counter()
        figures, figure_errors = _cell_figures(cell, path, scene)
        record.update(hand=scene.hand.name, figures=figures, figure_errors=figure_errors,
                      figures_s=time.perf_counter() - started)
        kwargs: dict[str, Any] = {}
        if any(p["ft_noise"]) or any(p["ft_bias"]):
            kwargs = {"ft_noise": tuple(p["ft_noise"]), "ft_bias": tuple(p["ft_bias"]), "noise_seed": cell["seed"]}
        rate, delay = p["control"]
        result = simulate(scene, make_controller(cell["controller"]), duration=cell["duration"],
                          control_rate=rate, delay=delay, settle=cell["settle"],
                          disturbance=_disturbance(cell, p["disturbance_scale"]), sensing_error_every=0, **kwargs)
        drift = result.max_drift
        record.update(held=result.held, dropped=result.dropped, drop_time_s=result.drop_time,
                      max_drift_m=None if math.isinf(drift) else drift, max_slip_m=result.max_slip,
                      max_torque_use=result.max_torque_use, flags=list(result.flags),
                      simulated_s=float(result.t[-1]) if len(result.t) else 0.0, plannable=_plannable(scene))
    except Exception as exc:  # noqa: BLE001 - a failed cell is a record, the sweep goes on
        record.update(error=f"{type(exc).__name__}: {exc}"[:2000],
                      error_kind="input" if isinstance(exc, ValueError) else "internal")
    record["wall_s"] = time.perf_counter() - start
    return record


# --------------------------------------------------------------------------- the sweep


@dataclass
class SweepOutcome:
    """What :func:`sweep` did: the cells, how many were already in the file, ran now, failed (``error``)."""

    out: Path
    cells: int
    skipped: int
    ran: int
    failed: int
    seconds: float
    records: list[dict[str, Any]] = field(default_factory=list)


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The records of a sweep's JSON lines file (none if it does not exist).

    A truncated last line (a sweep killed while writing it) is left out; any other line that is
    not a JSON object raises SceneError naming the file and the line.
    """
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").split("\n")
    records = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines) - 1:  # no newline after it: the line being written when the sweep stopped
                break
            raise SceneError(f"{path}: line {i + 1}: not a JSON record (a sweep's results file has one a line)"
                             ) from None
        if not (isinstance(record, dict) and isinstance(record.get("id"), str)):
            raise SceneError(f"{path}: line {i + 1}: not a sweep record (a JSON object with an id)")
        records.append(record)
    return records


def _drop_partial_line(path: Path) -> None:
    """Cut a last line without its newline (a killed write) so that the next record starts a line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def _needs_noise(cells: Iterable[dict[str, Any]], source: str) -> None:
    from graspopt.physics.loop import simulate

    params = inspect.signature(simulate).parameters
    for cell in cells:
        for axis in ("ft_noise", "ft_bias"):
            if any(cell["params"][axis]) and axis not in params:
                raise SceneError(f"{source}: {axis} = {cell['params'][axis]}: needs simulate({axis}=...), which "
                                 "this version of graspopt.physics does not have (NotImplemented here)")


def sweep(spec: Sweep | str | Path, out: str | Path = "results.jsonl", *, workers: int = 1, resume: bool = True,
          progress: bool = False) -> SweepOutcome:
    """Run every cell of ``spec`` (:func:`expand`) not yet in ``out``; one JSON line per finished cell.

    Parameters
    ----------
    spec : Sweep or path of a sweep file
    out : path
        The JSON lines file (:func:`run_cell`'s records), appended to and flushed line by line.
    workers : int
        Worker processes (``spawn``: a script that calls this with ``workers > 1`` needs the
        ``if __name__ == "__main__":`` guard; 1: in this process).
    resume : bool
        Skip the cells whose record (without ``error``) is in ``out`` already; False: start ``out`` anew.
    progress : bool
        A tqdm bar on stderr.

    Raises
    ------
    SceneError
        A bad sweep file; a noise axis this version's :func:`simulate` cannot run.  A cell that fails
        is a record with ``error``, retried by the next resumed sweep.
    """
    from tqdm.auto import tqdm

    if not isinstance(spec, Sweep):
        spec = load_sweep(spec)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={shown(workers)}: must be a whole number of processes >= 1")
    out = Path(out)
    cells = expand(spec)
    _needs_noise(cells, spec.source)
    if not resume and out.exists():
        out.unlink()
    _drop_partial_line(out)
    previous = [r for r in read_results(out) if r.get("error") is None]
    done = {r["id"] for r in previous}
    todo = [c for c in cells if c["id"] not in done]
    paths = {s.name: s.path for s in spec.scenes}
    start = time.perf_counter()
    new: list[dict[str, Any]] = []
    bar = tqdm(total=len(todo), desc="sweep", unit="run", disable=not progress, file=sys.stderr)
    with out.open("a", encoding="utf-8") as fh:
        def keep(record: dict[str, Any]) -> None:
            fh.write(json.dumps(_jsonable(record), allow_nan=False) + "\n")
            fh.flush()
            new.append(record)
            bar.update(1)

        if workers == 1 or len(todo) <= 1:
            for cell in todo:
                keep(run_cell(cell, paths[cell["scene"]]))
        else:
            pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                       mp_context=multiprocessing.get_context("spawn"))
            try:
                pending: set[Future[dict[str, Any]]] = {pool.submit(run_cell, c, paths[c["scene"]]) for c in todo}
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in finished:
                        try:
                            keep(f.result())
                        except BrokenProcessPool:
                            raise RuntimeError(
                                f"sweep: a worker process died (killed, out of memory, or a script that calls "
                                f"sweep(workers > 1) without the `if __name__ == '__main__':` guard that "
                                f"'spawn' needs); the {len(new)} finished cells are in {out}: run it again to "
                                "resume") from None
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    bar.close()
    current = {c["id"] for c in cells}
    records = [r for r in previous if r["id"] in current] + new
    return SweepOutcome(out=out, cells=len(cells), skipped=len(cells) - len(todo), ran=len(new),
                        failed=sum(r["error"] is not None for r in new), seconds=time.perf_counter() - start,
                        records=records)


# --------------------------------------------------------------------------- the summary

#: z of a two-sided 95% interval (the standard normal's 97.5% quantile).
Z95 = 1.959963984540054
#: The quantiles of the drift and slip distributions in :func:`summarize`.
QUANTILES = (0.5, 0.9, 0.99, 1.0)


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval of a success probability from k successes in n trials:
    (p + z^2/2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n), p = k / n."""
    if isinstance(k, bool) or isinstance(n, bool) or not (isinstance(k, int) and isinstance(n, int) and 0 <= k <= n
                                                          and n >= 1):
        raise ValueError(f"k={shown(k)}, n={shown(n)}: must be whole numbers with 0 <= k <= n and n >= 1")
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _value_label(value: Any) -> str:
    if isinstance(value, list) and len(value) == 2 and isinstance(value[1], int) and not isinstance(value[0], int):
        return f"{value[0]:g} Hz / {value[1]}"
    if isinstance(value, list):
        return "/".join(f"{v:g}" for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


#: the validation's targets for a run (docs/physics.md): held, max drift below this (m) ...
DRIFT_TARGET = 2e-3
#: ... and every contact's slip below this (m)
SLIP_TARGET = 1e-3


def met_targets(record: dict[str, Any]) -> bool:
    """A run that held with its max drift below DRIFT_TARGET and every contact's slip below SLIP_TARGET."""
    drift, slip = record.get("max_drift_m"), record.get("max_slip_m")
    return bool(record.get("held")) and drift is not None and drift < DRIFT_TARGET and \
        slip is not None and slip < SLIP_TARGET


def summarize(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Success rates and distributions of a sweep's records (:func:`read_results`).

    Returns a JSON-ready dict:

    - ``rates``: one row per design (``"one_at_a_time"``: the nominal cell and the cells varying
      that axis; ``"random"``: every random cell with that value), scene, axis, value and
      controller: ``n``, ``held``, ``rate`` and Wilson's 95% interval ``low``, ``high``, ``met`` (runs
      that met the targets: :func:`met_targets`) and ``plannable`` (the share of the row's cells with a
      static plan within 0.8 x the limits);
    - ``totals``: per scene and controller, ``n``, ``held``, ``met`` and ``met`` among the plannable
      cells (``plannable_n``, ``plannable_met``), with Wilson's interval of the met rate;
    - ``distributions``: per scene and controller, the quantiles :data:`QUANTILES` of the held
      runs' max drift (m) and of every run's max slip (m; a dropped run's until the drop);
    - ``auc``: :func:`figure_auc`'s rows of every figure of :data:`FIGURES` (all runs, each hand,
      each controller overall and on each hand);
    - ``runs``, ``failed``: records counted, records with an ``error`` (left out of the rest).
    """
    records = list(records)
    ok = [r for r in records if r.get("error") is None]
    groups: dict[tuple[str, str, str, str, str], list[dict[str, Any]]] = {}
    oat_axes = sorted({r["varied"] for r in ok if r["design"] == "one_at_a_time"})
    random_axes = sorted({a for r in ok if r["design"] == "random" for a in r["params"]})
    for r in ok:
        if r["design"] in ("nominal", "one_at_a_time"):
            axes = oat_axes if r["design"] == "nominal" else [r["varied"]]
            design = "one_at_a_time"
        else:
            axes, design = random_axes, "random"
        for axis in axes:
            key = (design, r["scene"], axis, json.dumps(r["params"][axis]), r["controller"])
            groups.setdefault(key, []).append(r)
    random_values: dict[tuple[str, str], set[str]] = {}
    for (design, scene, axis, value, _), _rs in groups.items():
        if design == "random":
            random_values.setdefault((scene, axis), set()).add(value)
    rates = []
    for (design, scene, axis, value, controller), rs in sorted(groups.items()):
        if design == "random" and len(random_values[scene, axis]) < 2:
            continue  # an axis the random cells do not vary
        n, k = len(rs), sum(bool(r["held"]) for r in rs)
        low, high = wilson_interval(k, n)
        plannable = [bool(r["plannable"]) for r in rs if r.get("plannable") is not None]
        rates.append({"design": design, "scene": scene, "axis": axis, "value": json.loads(value),
                      "label": _value_label(json.loads(value)), "controller": controller, "n": n, "held": k,
                      "rate": k / n, "low": low, "high": high, "met": sum(map(met_targets, rs)),
                      "plannable": sum(plannable) / len(plannable) if plannable else None})
    distributions = []
    by_sc: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in ok:
        by_sc.setdefault((r["scene"], r["controller"]), []).append(r)
    for (scene, controller), rs in sorted(by_sc.items()):
        drift = [r["max_drift_m"] for r in rs if r["held"] and r["max_drift_m"] is not None]
        slip = [r["max_slip_m"] for r in rs if r["max_slip_m"] is not None]

        def q(values: list[float]) -> dict[str, float | None]:
            return {f"q{int(round(p * 100))}": (float(np.quantile(values, p)) if values else None) for p in QUANTILES}

        distributions.append({"scene": scene, "controller": controller, "runs": len(rs),
                              "held": sum(bool(r["held"]) for r in rs), "drift_m": q(drift), "slip_m": q(slip)})
    totals = []
    for (scene, controller), rs in sorted(by_sc.items()):
        met = sum(map(met_targets, rs))
        planned = [r for r in rs if r.get("plannable")]
        low, high = wilson_interval(met, len(rs))
        totals.append({"scene": scene, "controller": controller, "n": len(rs), "held": sum(bool(r["held"]) for r in rs),
                       "met": met, "low": low, "high": high, "plannable_n": len(planned),
                       "plannable_met": sum(map(met_targets, planned))})
    auc = [row for figure in FIGURES for row in figure_auc(ok, figure)]
    return {"runs": len(records), "failed": len(records) - len(ok), "rates": rates, "totals": totals,
            "distributions": distributions, "auc": auc}


def summary_table(summary: dict[str, Any]) -> str:
    """:func:`summarize`'s rates and distributions as text tables (drift and slip in mm)."""
    lines = [f"{summary['runs']} runs, {summary['failed']} failed"]
    for design in ("one_at_a_time", "random"):
        rows = [r for r in summary["rates"] if r["design"] == design]
        if not rows:
            continue
        lines += ["", f"success rate ({design.replace('_', ' ')}), Wilson 95% interval",
                  f"{'scene':<10} {'axis':<18} {'value':<14} {'controller':<14} {'held/n':>8} {'rate':>6} "
                  f"{'95% interval':>15} {'plannable':>9}"]
        for r in rows:
            pl = "-" if r["plannable"] is None else f"{r['plannable']:.0%}"
            lines.append(f"{r['scene']:<10} {r['axis']:<18} {r['label']:<14} {r['controller']:<14} "
                         f"{r['held']:>3}/{r['n']:<4} {r['rate']:>6.0%} [{r['low']:5.1%}, {r['high']:5.1%}] {pl:>9}")
    if summary.get("totals"):
        lines += ["", f"runs that met the targets (held, drift < {DRIFT_TARGET * 1e3:g} mm, slip < "
                      f"{SLIP_TARGET * 1e3:g} mm), Wilson 95% interval",
                  f"{'scene':<10} {'controller':<14} {'met/n':>8} {'95% interval':>15} {'held':>5} "
                  f"{'plannable met/n':>16}"]
        for r in summary["totals"]:
            lines.append(f"{r['scene']:<10} {r['controller']:<14} {r['met']:>3}/{r['n']:<4} "
                         f"[{r['low']:5.1%}, {r['high']:5.1%}] {r['held']:>5} "
                         f"{r['plannable_met']:>7}/{r['plannable_n']:<8}")
    if summary["distributions"]:
        lines += ["", "max drift of held runs / max slip of all runs, mm: median, 90%, 99%, max",
                  f"{'scene':<10} {'controller':<14} {'held/runs':>10}  {'drift':<31} {'slip':<31}"]

        def mm(d: dict[str, float | None]) -> str:
            return " ".join("      -" if v is None else f"{v * 1e3:7.3f}" for v in d.values())

        for d in summary["distributions"]:
            lines.append(f"{d['scene']:<10} {d['controller']:<14} {d['held']:>4}/{d['runs']:<5}  "
                         f"{mm(d['drift_m'])} {mm(d['slip_m'])}")
    lines += _auc_table(summary.get("auc", []))
    return "\n".join(line.rstrip() for line in lines)


def _auc_table(rows: list[dict[str, Any]]) -> list[str]:
    """The AUC rows of :func:`summarize` as a table: one line per hand and controller, one column per figure."""
    if not rows:
        return []
    figures = list(dict.fromkeys(r["figure"] for r in rows))
    by_key = {(r["hand"], r["controller"], r["figure"]): r for r in rows}
    groups = list(dict.fromkeys((r["hand"], r["controller"]) for r in rows))
    lines = ["", "does a static figure predict holding? ROC AUC of held against dropped runs (1: always, "
             "0.5: chance), DeLong 95% interval",
             "(higher predicts holding: " + ", ".join(f for f in figures if FIGURES[f].higher_holds)
             + "; lower: " + ", ".join(f for f in figures if not FIGURES[f].higher_holds) + ")",
             f"{'hand':<20} {'controller':<14} {'held/dropped':>12}  " + " ".join(f"{f:<19}" for f in figures)]

    def cell(r: dict[str, Any]) -> str:
        if r["auc"] is None:
            return "-"
        ci = "" if r["low"] is None else f" [{r['low']:.2f},{r['high']:.2f}]"
        return f"{r['auc']:.2f}{ci}"

    for hand, controller in groups:
        most = min((by_key[hand, controller, f] for f in figures), key=lambda r: r["missing"])
        counts = f"{most['held']}/{most['dropped']}"
        lines.append(f"{hand:<20} {controller:<14} {counts:>12}  "
                     + " ".join(f"{cell(by_key[hand, controller, f]):<19}" for f in figures))
    overall = [by_key["all", "all", f] for f in figures if ("all", "all", f) in by_key]
    if any(r["unholdable"] for r in overall):
        lines.append("runs whose grasp cannot hold its weight (ranked worst): "
                     + ", ".join(f"{r['figure']} {r['unholdable']}" for r in overall if r["unholdable"]))
    if any(r["missing"] for r in overall):
        lines.append("runs without the figure (left out; their figure_errors say why): "
                     + ", ".join(f"{r['figure']} {r['missing']}" for r in overall if r["missing"]))
    return lines


def plot_success_rates(ax: Any, summary: dict[str, Any], *, design: str = "one_at_a_time",
                       cmap: str = "RdYlGn") -> Any:
    """A heat map of the success rate over (scene: axis = value) x controller on ``ax``; each cell
    says held/n.  Only ``ax``'s (and its figure's) methods are called; returns the image."""
    rows = [r for r in summary["rates"] if r["design"] == design]
    if design not in ("one_at_a_time", "random"):
        raise ValueError(f"design={shown(design)}: must be 'one_at_a_time' or 'random'")
    labels = list(dict.fromkeys(f"{r['scene']}: {r['axis']} = {r['label']}" for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    grid = np.full((len(labels), len(controllers)), np.nan)
    for r in rows:
        i, j = labels.index(f"{r['scene']}: {r['axis']} = {r['label']}"), controllers.index(r["controller"])
        grid[i, j] = r["rate"]
        ax.text(j, i, f"{r['held']}/{r['n']}", ha="center", va="center", fontsize=7)
    image = ax.imshow(grid, cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(controllers)), controllers, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.set_xlabel("controller")
    ax.set_ylabel("scene: axis = value")
    ax.set_title(f"success rate ({design.replace('_', ' ')})")
    ax.figure.colorbar(image, ax=ax, label="success rate, held / runs [-]")
    return image


# --------------------------------------------------------------------------- does a figure predict holding?


def _scores(values: Any, name: str) -> NDArray[np.float64]:
    x = np.asarray(values, dtype=float).reshape(-1)
    if np.isnan(x).any():
        raise ValueError(f"{name}={shown(values)}: must be numbers, not NaN (-inf: the worst score)")
    return x


def roc_auc(held: Any, dropped: Any, z: float = Z95) -> tuple[float, float | None, float | None]:
    """The ROC AUC of scores separating held runs from dropped ones, with DeLong's interval.

    AUC = U / (m n), U the Mann-Whitney statistic of the m held scores against the n dropped ones:
    the number of (held, dropped) pairs in which the held run scores higher, a tie counting 1/2;
    so 1 when every held run scores above every dropped one, 0 when below, 1/2 for identical
    scores.  From midranks: V_i = (R_i - r_i) / n for held run i (R_i its rank among all scores,
    r_i among the held ones: the share of dropped runs it beats), W_j = 1 - (R_j - r_j) / m for
    dropped run j; AUC = mean V.  DeLong, DeLong & Clarke-Pearson (1988), Biometrics 44: var =
    s_V^2 / m + s_W^2 / n (sample variances); the interval AUC -+ z sqrt(var), clipped to [0, 1]
    (None, None with fewer than 2 runs of either kind; [1, 1] at perfect separation).
    """
    from scipy.stats import rankdata

    x, y = _scores(held, "held"), _scores(dropped, "dropped")
    m, n = len(x), len(y)
    if m == 0 or n == 0:
        raise ValueError(f"held: {m} scores, dropped: {n}: the AUC needs at least one of each")
    ranks = rankdata(np.concatenate([x, y]))
    v = (ranks[:m] - rankdata(x)) / n
    w = 1.0 - (ranks[m:] - rankdata(y)) / m
    auc = float(v.mean())
    if m < 2 or n < 2:
        return auc, None, None
    half = z * math.sqrt(float(v.var(ddof=1)) / m + float(w.var(ddof=1)) / n)
    return auc, max(0.0, auc - half), min(1.0, auc + half)


def roc_curve(held: Any, dropped: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ROC curve of scores, held runs the positives: (false-positive rate, true-positive rate) at
    each threshold t (a run is predicted to hold when its score >= t), t from above the largest score
    down to the smallest, from (0, 0) to (1, 1); its trapezoid area is :func:`roc_auc`'s AUC."""
    x, y = _scores(held, "held"), _scores(dropped, "dropped")
    thresholds = np.unique(np.concatenate([x, y]))[::-1]

    def share_at_or_above(v: NDArray[np.float64]) -> NDArray[np.float64]:
        if not len(v):
            return np.zeros(len(thresholds) + 1)
        above = len(v) - np.searchsorted(np.sort(v), thresholds, side="left")
        return np.concatenate([[0.0], above / len(v)])

    return share_at_or_above(y), share_at_or_above(x)


#: The figures that rank a grasp unable to hold its own weight (``weight_held`` False: no static plan,
#: so eps is infinite and no load can be added) below every other grasp, instead of leaving it out.
WORST_WHEN_UNHOLDABLE = ("max_eps", "capacity_ratio")


def _figure_scores(records: Iterable[dict[str, Any]], figure: str) -> tuple[list[tuple[dict[str, Any], float]], int]:
    """(record, score) of the records that ran and have ``figure``, the score oriented so that higher
    predicts holding (-inf: a grasp that cannot hold its weight, :data:`WORST_WHEN_UNHOLDABLE`); and how
    many ran without it."""
    if figure not in FIGURES:
        raise ValueError(f"figure={shown(figure)}: must be one of {', '.join(FIGURES)}")
    sign = 1.0 if FIGURES[figure].higher_holds else -1.0
    out, missing = [], 0
    for r in records:
        if r.get("error") is not None or not isinstance(r.get("held"), bool):
            continue
        figures = r.get("figures") or {}
        value = figures.get(figure)
        if isinstance(value, bool | int | float) and math.isfinite(value):
            out.append((r, sign * float(value)))
        elif figure in WORST_WHEN_UNHOLDABLE and figures.get("weight_held") is False:
            out.append((r, -math.inf))
        else:
            missing += 1
    return out, missing


def figure_auc(records: Iterable[dict[str, Any]], figure: str, *, per_controller: bool = True,
               z: float = Z95) -> list[dict[str, Any]]:
    """How well one static figure (:data:`FIGURES`) separates the held runs from the dropped ones.

    The AUC (:func:`roc_auc`: the chance that a held run's figure is better than a dropped run's, ties
    1/2) with the figure oriented by ``FIGURES[figure].higher_holds``: a higher capacity ratio,
    Ferrari-Canny epsilon or force closure, a lower max eps counts as better.  So 1: the figure ranks
    every held run above every dropped one; 1/2: no better than chance; below 1/2: the wrong way.

    Returns JSON-ready rows: every run (``hand`` and ``controller`` ``"all"``), each hand (``hand``:
    the record's hand name), and with ``per_controller`` each controller overall and on each hand.
    Each row: ``figure``, ``higher_holds``, ``hand``, ``controller``, ``held``, ``dropped`` (runs with
    the figure), ``unholdable`` (of those, the runs whose grasp cannot hold its weight, ranked worst on
    :data:`WORST_WHEN_UNHOLDABLE`), ``missing`` (runs without the figure: their ``figure_errors`` say
    why), ``auc`` and DeLong's
    ``low``, ``high`` (None where there are too few runs of either kind).  Records with an ``error``
    are left out.
    """
    records = list(records)
    scored, _ = _figure_scores(records, figure)
    keys: list[tuple[str, str]] = [("all", "all")]
    hands = sorted({str(r.get("hand")) for r in records if r.get("error") is None and r.get("hand") is not None})
    controllers = sorted({str(r["controller"]) for r in records if r.get("error") is None})
    keys += [(h, "all") for h in hands]
    if per_controller:
        keys += [(h, c) for c in controllers for h in ["all", *hands]]
    rows = []
    for hand, controller in keys:
        def inside(r: dict[str, Any], hand: str = hand, controller: str = controller) -> bool:
            return (hand == "all" or r.get("hand") == hand) and (controller == "all" or r["controller"] == controller)

        group = [(r, s) for r, s in scored if inside(r)]
        missing = _figure_scores([r for r in records if inside(r)], figure)[1]
        held = [s for r, s in group if r["held"]]
        dropped = [s for r, s in group if not r["held"]]
        auc = low = high = None
        if held and dropped:
            auc, low, high = roc_auc(held, dropped, z)
        rows.append({"figure": figure, "higher_holds": FIGURES[figure].higher_holds, "hand": hand,
                     "controller": controller, "held": len(held), "dropped": len(dropped),
                     "unholdable": sum(math.isinf(s) for _, s in group), "missing": missing,
                     "auc": auc, "low": low, "high": high})
    return rows


def plot_roc(ax: Any, records: Iterable[dict[str, Any]], figures: Sequence[str] | None = None, *,
             hand: str = "all", controller: str = "all") -> list[Any]:
    """The ROC curve of each static figure (default all of :data:`FIGURES`) on ``ax``, held runs the
    positives, each labelled with its AUC (:func:`figure_auc`), and the chance diagonal.  Only the runs
    of ``hand`` and ``controller`` (``"all"``: every one).  Only ``ax``'s methods are called; returns the
    curves' lines."""
    records = [r for r in records if (hand == "all" or r.get("hand") == hand)
               and (controller == "all" or r.get("controller") == controller)]
    lines = []
    for figure in FIGURES if figures is None else figures:
        scored, _ = _figure_scores(records, figure)
        held = [s for r, s in scored if r["held"]]
        dropped = [s for r, s in scored if not r["held"]]
        if not (held and dropped):
            continue
        fpr, tpr = roc_curve(held, dropped)
        auc, low, high = roc_auc(held, dropped)
        ci = "" if low is None or high is None else f" [{low:.2f}, {high:.2f}]"
        (line,) = ax.plot(fpr, tpr, marker=".", ms=3,
                          label=f"{figure}: AUC {auc:.2f}{ci} ({len(held)} held, {len(dropped)} dropped)")
        lines.append(line)
    ax.plot([0.0, 1.0], [0.0, 1.0], color="0.6", lw=0.8, ls="--", label="chance")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("dropped runs the figure calls held (false-positive rate) [-]")
    ax.set_ylabel("held runs the figure calls held (true-positive rate) [-]")
    where = "every run" if hand == controller == "all" else f"hand {hand}, controller {controller}"
    ax.set_title(f"ROC of the static figures ({where})", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    return lines
