"""graspopt: grasp-force planning for sensorised robot hands.

Implements and generalises Bicchi, Salisbury & Dario (ICRA 1989),
"Augmentation of grasp robustness using intrinsic tactile sensing".
Conventions (SI units, world frame, inward normals): docs/conventions.md.

Modules, one concept each:

- :mod:`graspopt.analytic`: the paper's closed-form single-finger law (eq. 1-12);
- :mod:`graspopt.contact`, :mod:`graspopt.grasp`: contacts and the grip transform;
- :mod:`graspopt.layout`: a grasp's contacts as arrays and the per-contact figures of a plan;
- :mod:`graspopt.status`: the solver statuses and objective names every planner reports;
- :mod:`graspopt.planner`: the multi-finger min-max SOCP (cvxpy + Clarabel), with its cvxpy
  model in :mod:`graspopt.socp` and its infeasibility diagnosis in :mod:`graspopt.diagnosis`;
- :mod:`graspopt.single_finger`: the paper's one-finger problem as a cone program;
- :mod:`graspopt.problem`: the cone program, described once for every solver;
- :mod:`graspopt.force_planner`: the same plan at control rate through a backend of
  :mod:`graspopt.solvers` (a registry: Clarabel direct, graspopt's own compiled
  interior-point solver, or a QP);
- :mod:`graspopt.batch`: thousands of grasps at once (``plan_batch``), for grasp ranking;
- :mod:`graspopt.metrics`: standard grasp-quality metrics in bulk (force closure, Ferrari-Canny
  epsilon, grasp-matrix singular values, load capacity along gravity);
- :mod:`graspopt.robot`: hands through Pinocchio (Jacobians, joint torques, IK);
- :mod:`graspopt.sampling`: candidate grasps of a hand on a primitive object (sampled pre-shapes, IK);
- :mod:`graspopt.sensing`: contact estimation from fingertip F/T readings;
- :mod:`graspopt.control`, :mod:`graspopt.sim`, :mod:`graspopt.experiments`:
  the adaptive grip loop and the paper's simulations (Figs. 7-9).

Every name below is loaded on first use (module ``__getattr__``), so that
``import graspopt`` does not pull in cvxpy, Pinocchio, SciPy or matplotlib: a
command-line call or a control process pays only for what it uses.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> module that defines it; one line per export (add new ones here and in __all__)
_EXPORTS: dict[str, str] = {
    "BatchPlan": "graspopt.batch",
    "Box": "graspopt.robot.shapes",
    "CandidateSet": "graspopt.sampling",
    "Contact": "graspopt.contact",
    "Cylinder": "graspopt.robot.shapes",
    "ForcePlan": "graspopt.solution",
    "ForcePlanner": "graspopt.force_planner",
    "Grasp": "graspopt.grasp",
    "GraspConfigurationError": "graspopt.exceptions",
    "GraspController": "graspopt.control.loop",
    "GraspOptError": "graspopt.exceptions",
    "Hand": "graspopt.robot.hand",
    "InfeasibleGraspError": "graspopt.exceptions",
    "SceneError": "graspopt.exceptions",
    "SingleFingerPlan": "graspopt.solution",
    "SolverError": "graspopt.exceptions",
    "Sphere": "graspopt.robot.shapes",
    "Verdict": "graspopt.solution",
    "candidates": "graspopt.sampling",
    "compile_kernels": "graspopt.compile",
    "load_capacity": "graspopt.capacity",
    "plan_batch": "graspopt.batch",
    "plan_forces": "graspopt.planner",
    "plan_grasps": "graspopt.batch",
    "rank": "graspopt.ranking",
    "solve_single_finger": "graspopt.single_finger",
    "verdict": "graspopt.solution",
}
# submodules reachable as attributes (graspopt.analytic...) without importing them up front
_SUBMODULES = ("analytic", "control", "dataset", "experiments", "metrics", "robot", "sensing", "sim")

# explicit, for readers and linters; a test checks it equals the two tables above
__all__ = [
    "BatchPlan",
    "Box",
    "CandidateSet",
    "Contact",
    "Cylinder",
    "ForcePlan",
    "ForcePlanner",
    "Grasp",
    "GraspConfigurationError",
    "GraspController",
    "GraspOptError",
    "Hand",
    "InfeasibleGraspError",
    "SceneError",
    "SingleFingerPlan",
    "SolverError",
    "Sphere",
    "Verdict",
    "analytic",
    "candidates",
    "compile_kernels",
    "control",
    "dataset",
    "experiments",
    "load_capacity",
    "metrics",
    "plan_batch",
    "plan_forces",
    "plan_grasps",
    "rank",
    "robot",
    "sensing",
    "sim",
    "solve_single_finger",
    "verdict",
]

if TYPE_CHECKING:  # the static view of the same names, for type checkers and IDEs
    from graspopt import analytic, control, experiments, metrics, robot, sensing, sim
    from graspopt.batch import BatchPlan, plan_batch, plan_grasps
    from graspopt.capacity import load_capacity
    from graspopt.compile import compile_kernels
    from graspopt.contact import Contact
    from graspopt.control import GraspController
    from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SceneError, SolverError
    from graspopt.force_planner import ForcePlanner
    from graspopt.grasp import Grasp
    from graspopt.planner import plan_forces
    from graspopt.robot import Box, Cylinder, GraspConfigurationError, Hand, Sphere
    from graspopt.sampling import CandidateSet, candidates
    from graspopt.single_finger import solve_single_finger
    from graspopt.solution import ForcePlan, SingleFingerPlan, Verdict, verdict


def __getattr__(name: str) -> Any:
    """Import the module behind a public name on first access (PEP 562) and cache the value."""
    if name in _SUBMODULES:
        value: Any = importlib.import_module(f"graspopt.{name}")
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'graspopt' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
