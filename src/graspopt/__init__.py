"""graspopt: grasp-force planning for sensorised robot hands.

Implements and generalises Bicchi, Salisbury & Dario (ICRA 1989),
"Augmentation of grasp robustness using intrinsic tactile sensing".
Conventions (SI units, world frame, inward normals): docs/conventions.md.

Modules, one concept each:

- :mod:`graspopt.analytic`: the paper's closed-form single-finger law (eq. 1-12);
- :mod:`graspopt.contact`, :mod:`graspopt.grasp`: contacts and the grip transform;
- :mod:`graspopt.planner`: the multi-finger min-max SOCP (cvxpy + Clarabel);
- :mod:`graspopt.force_planner`: the same plan at control rate (Clarabel direct, or a QP);
- :mod:`graspopt.robot`: hands through Pinocchio (Jacobians, joint torques, IK);
- :mod:`graspopt.sensing`: contact estimation from fingertip F/T readings;
- :mod:`graspopt.control`, :mod:`graspopt.sim`, :mod:`graspopt.experiments`:
  the adaptive grip loop and the paper's simulations (Figs. 7-9).
"""

from graspopt import analytic, control, experiments, robot, sensing, sim
from graspopt.capacity import load_capacity
from graspopt.contact import Contact
from graspopt.exceptions import GraspOptError, InfeasibleGraspError, SceneError, SolverError
from graspopt.force_planner import ForcePlanner
from graspopt.grasp import Grasp
from graspopt.planner import plan_forces, solve_single_finger
from graspopt.robot import Box, Cylinder, GraspConfigurationError, Hand, Sphere
from graspopt.solution import ForcePlan, SingleFingerPlan

__version__ = "0.1.0"

__all__ = [
    "Box",
    "Contact",
    "Cylinder",
    "ForcePlan",
    "ForcePlanner",
    "Grasp",
    "GraspConfigurationError",
    "GraspOptError",
    "Hand",
    "InfeasibleGraspError",
    "SceneError",
    "SingleFingerPlan",
    "SolverError",
    "Sphere",
    "analytic",
    "control",
    "experiments",
    "load_capacity",
    "plan_forces",
    "robot",
    "sensing",
    "sim",
    "solve_single_finger",
]
