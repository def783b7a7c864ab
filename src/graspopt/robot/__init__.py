"""Robot hands: fingertip kinematics, contact Jacobians, joint torques, grasps on shapes.

A :class:`Hand` is a thin layer over a :class:`pinocchio.Model`: one fingertip
frame per finger, each fingertip modelled as a sphere of radius
``fingertip_radii[i]`` centred on the origin of its frame.

- :mod:`graspopt.robot.hand`: :class:`Hand`, the model, its fingers and limits;
- :mod:`graspopt.robot.state`: :class:`HandState`, the kinematics at one
  configuration (forward kinematics once, then fingertip placements, Jacobians,
  the torque map);
- :mod:`graspopt.robot.shapes`: the grasped objects (:class:`Sphere`,
  :class:`Cylinder`, :class:`Box`, any :class:`Shape`);
- :mod:`graspopt.robot.grasping`: the grasp the fingertips make on a shape and the
  inverse kinematics that puts them on it;
- :mod:`graspopt.robot.urdf`: hand models from URDF files (safe parsing), the
  bundled Salisbury-style hand and the Allegro hand.

Conventions (docs/conventions.md): SI units (m, rad, N, N*m); the world frame
is the model's base frame.  Jacobians are LOCAL_WORLD_ALIGNED: they map joint
velocities to the twist [v; w] of a point on the finger, both in world axes,
v the velocity of that point.  Joint torques are

    tau = sum_i J_i(q)^T [f_i; m_i n_i],

with J_i the Jacobian of contact point i on finger i and [f_i; m_i n_i] what
finger i applies on the object: tau is what the actuators must apply so that
the fingers exert the plan (the hand's own weight is separate, see
:meth:`Hand.gravity_torques`).  A contact ``normal`` is the object's *inward*
normal; shapes report their *outward* normal.
"""

from __future__ import annotations

from graspopt.exceptions import GraspConfigurationError
from graspopt.robot.hand import Hand
from graspopt.robot.shapes import Box, Cylinder, Shape, Sphere
from graspopt.robot.state import HandState
from graspopt.robot.urdf import MAX_URDF_BYTES, salisbury_urdf_path

__all__ = [
    "MAX_URDF_BYTES",
    "Box",
    "Cylinder",
    "GraspConfigurationError",
    "Hand",
    "HandState",
    "Shape",
    "Sphere",
    "salisbury_urdf_path",
]
