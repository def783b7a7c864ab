"""Sensor-driven grasp control: one finger's adaptive grip and the multi-finger loop.

Bicchi, Salisbury & Dario (ICRA 1989, section 4) close the loop of each finger on
its intrinsic tactile sensor: every control tick the sensed contact wrench gives
the optimal normal force, and the actuators are commanded towards it.

- :mod:`graspopt.control.grip`: one finger.  :class:`NormalForceController` is
  the {proportional + saturation + feedforward} actuator law,
  :class:`AdaptiveGrip` the paper's closed-form set-point (eq. 5 / eq. 11) on
  top of it, with :class:`GripCommand` / :class:`ActuatorCommand` per tick;
- :mod:`graspopt.control.loop`: every finger of a hand.  :class:`GraspController`
  estimates the contacts from the fingertip F/T readings, re-plans the grasp
  forces with a :class:`graspopt.ForcePlanner` and returns the joint torques as
  a :class:`GraspCommand`.

Neither raises inside the loop: a bad reading, a lost contact or an infeasible
plan gives a flagged command that holds a safe one.  SI units: N, N*m, m, rad.
"""

from __future__ import annotations

from graspopt.control.grip import DEFAULT_GAIN, ActuatorCommand, AdaptiveGrip, GripCommand, NormalForceController
from graspopt.control.loop import GraspCommand, GraspController

__all__ = [
    "DEFAULT_GAIN",
    "ActuatorCommand",
    "AdaptiveGrip",
    "GraspCommand",
    "GraspController",
    "GripCommand",
    "NormalForceController",
]
