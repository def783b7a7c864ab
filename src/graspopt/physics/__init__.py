"""Physics validation in MuJoCo: do the planned torques hold a real hand model's grasp?

Needs the ``sim`` extra (``pip install 'graspopt[sim]'``: ``mujoco-core``, headless).

- :mod:`graspopt.physics.scene`: :func:`build_scene` compiles a hand's URDF with a free
  object, fingertip F/T sensors, soft contacts with torsional friction and torque motors;
  :func:`load_physics_scene` does it from a scene file;
- :mod:`graspopt.physics.controllers`: the controllers compared (graspopt's loop; tuned
  baselines: the analytic law per finger capped at the torque limits, beta = 0, a balanced
  squeeze and the open-loop plan with joint impedance, F/T feedback with a least-squares
  distribution);
- :mod:`graspopt.physics.loop`: :func:`simulate`, the closed loop with its delay and
  disturbances, and its :class:`SimulationResult`;
- :mod:`graspopt.physics.sweep`: the validation matrix, :func:`sweep` over a :class:`Sweep`
  (:func:`load_sweep` from TOML) into JSON lines, :func:`summarize` and its table and heat map,
  each record's static grasp figures (:func:`grasp_figures`) and how well they predict holding
  (:func:`figure_auc`, :func:`plot_roc`);
- :func:`compare`: every controller on one scene and disturbance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from graspopt._validate import shown
from graspopt.exceptions import SceneError
from graspopt.physics.controllers import (
    CONTROLLERS,
    DEFAULT_IMPEDANCE,
    TUNED,
    TUNING_GRID,
    AnalyticLawController,
    JointImpedanceController,
    PlannerController,
    balanced_contact_vector,
    constant_squeeze,
    make_controller,
    open_loop,
    static_wrench,
)
from graspopt.physics.loop import (
    DROP_DISTANCE,
    ObjectWrench,
    SimulationResult,
    band_limited_wrench,
    simulate,
    vertical_sinusoid,
)
from graspopt.physics.scene import (
    MujocoContact,
    PhysicsScene,
    build_scene,
    check_gravity,
    check_length,
    check_mass,
    hand_urdf_path,
    mujoco_available,
)
from graspopt.physics.sweep import (
    Sweep,
    figure_auc,
    grasp_figures,
    load_sweep,
    plot_roc,
    plot_success_rates,
    read_results,
    summarize,
    summary_table,
    sweep,
    wilson_interval,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_IMPEDANCE",
    "DROP_DISTANCE",
    "TUNED",
    "TUNING_GRID",
    "AnalyticLawController",
    "JointImpedanceController",
    "MujocoContact",
    "ObjectWrench",
    "PhysicsScene",
    "PlannerController",
    "SimulationResult",
    "Sweep",
    "band_limited_wrench",
    "balanced_contact_vector",
    "build_scene",
    "compare",
    "constant_squeeze",
    "figure_auc",
    "grasp_figures",
    "hand_urdf_path",
    "load_physics_scene",
    "load_sweep",
    "make_controller",
    "mujoco_available",
    "open_loop",
    "physics_scene_inputs",
    "plot_roc",
    "plot_success_rates",
    "read_results",
    "simulate",
    "static_wrench",
    "summarize",
    "summary_table",
    "sweep",
    "vertical_sinusoid",
    "wilson_interval",
]


def load_physics_scene(path: str | Path, **kwargs: Any) -> PhysicsScene:
    """A :class:`PhysicsScene` from a scene file with ``[hand]`` and an ``[object]`` shape.

    ``build_scene(**physics_scene_inputs(path), **kwargs)``.
    """
    return build_scene(**physics_scene_inputs(path), **kwargs)


def physics_scene_inputs(path: str | Path) -> dict[str, Any]:
    """:func:`build_scene`'s arguments from a scene file with ``[hand]`` and an ``[object]`` shape:
    ``hand``, ``obj``, ``mass``, ``grasp``, ``q``, ``urdf``, ``gravity``.

    The grasp (IK configuration and contact parameters) is :func:`graspopt.scene.load_scene`'s;
    ``object.mass`` (kg) is the free body's mass.  The physics fields are checked first, by
    :func:`build_scene`'s rules, named by their keys: ``object.mass`` within
    :data:`~graspopt.physics.scene.MASS_RANGE`, ``object.gravity`` of norm at most
    :data:`~graspopt.physics.scene.MAX_GRAVITY`, the shape's ``radius``, ``height`` and ``size``
    within :data:`~graspopt.physics.scene.LENGTH_RANGE`.

    Raises
    ------
    SceneError
        No ``[hand]``, no mass, a physics field out of its range (``file: key = value: rule``),
        an unreachable object, a mesh outside the URDF's package (named).
    """
    from graspopt.scene import _read_toml, _shape, load_scene

    path = Path(path)
    source = str(path)
    data = _read_toml(path, source)  # as load_scene reads it (UTF-8, a BOM allowed)
    obj_table = data.get("object", {})
    obj_table = obj_table if isinstance(obj_table, dict) else {}
    if isinstance(data.get("hand"), dict):  # physics ranges before the IK (which an absurd size fails)
        if "mass" in obj_table:
            check_mass("object.mass", obj_table["mass"], source)
        if "gravity" in obj_table:
            check_gravity("object.gravity", obj_table["gravity"], source)
        for key in ("radius", "height"):
            if key in obj_table:
                check_length(f"object.{key}", obj_table[key], source)
        size = obj_table.get("size")
        if isinstance(size, list) and len(size) == 3:
            for i, edge in enumerate(size):
                check_length(f"object.size[{i}]", edge, source)
    scene = load_scene(path)
    if scene.hand is None:
        raise SceneError(f"{path}: [hand]: a physics scene needs a hand model (and an [object] shape)")
    mass = obj_table.get("mass", 0.0)
    if not isinstance(mass, int | float) or mass <= 0:
        raise SceneError(f"{path}: object.mass = {shown(mass)}: a physics scene needs the object's mass > 0 (kg)")
    hand_name = data["hand"].get("name")
    urdf = None
    if hand_name not in ("salisbury", "allegro"):
        urdf = Path(hand_name) if Path(hand_name).is_absolute() else path.parent / hand_name
    obj = _shape(source, obj_table)
    gravity = obj_table.get("gravity", [0.0, 0.0, -9.81])
    return {"hand": scene.hand, "obj": obj, "mass": float(mass), "grasp": scene.grasp, "q": scene.q,
            "urdf": urdf, "gravity": gravity}


def compare(scene: PhysicsScene, *, controllers: Any = CONTROLLERS, progress: bool = False,
            **simulate_kwargs: Any) -> dict[str, SimulationResult]:
    """Run each controller (:func:`make_controller`, the baselines at their tuned values) on
    ``scene`` with the same disturbance and loop settings."""
    return {name: simulate(scene, make_controller(name), progress=progress, **simulate_kwargs)
            for name in controllers}
