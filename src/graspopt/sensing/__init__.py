"""Intrinsic contact sensing: the contact from one fingertip force/torque reading.

A fingertip carries a 6-axis force/torque sensor and a known convex sensing
surface.  From one reading the contact centroid, the contact normal, the
normal and tangential forces and the torsional moment are recovered in closed
form (Bicchi, Salisbury & Dario, ICRA 1989, section 4; Bicchi, Salisbury &
Brock, "Contact sensing from force measurements", IJRR 1993).  Friction is
estimated from the friction ratio at slip onset.

Conventions (docs/conventions.md): SI units (N, N*m, m); everything here is in
the *sensor frame*.  A reading ``(force, moment)`` is the wrench the object
applies on the fingertip, the moment taken about the sensor origin; it is minus
the wrench the finger applies on the object.  The estimate reports what the
*finger applies on the object*, like the planners do:

* ``normal``: the fingertip's outward unit normal at the contact, which is the
  object's inward normal there: the direction in which the finger pushes.
* ``normal_force`` f_n >= 0: the finger's push along ``normal``.
* ``tangential_force``: the finger's force on the object minus its normal
  part, ``f - f_n n`` with ``f = -force``.  It is the friction force the finger
  exerts on the object (the object exerts ``-tangential_force`` on the finger).
* ``torsion`` t: the finger's torsional moment on the object is ``t n``
  (signed, along the outward normal), ``t = -(moment - point x force) . n``.

The modules:

- :mod:`graspopt.sensing.surfaces`: the fingertip surfaces (:class:`SphereTip`,
  :class:`EllipsoidTip`, :class:`CapsuleTip`);
- :mod:`graspopt.sensing.inversion`: the closed-form inversion of a reading on a
  surface (the derivation) and its outcome codes (:class:`SensingStatus`);
- :mod:`graspopt.sensing.estimation`: :func:`estimate_contacts` (a batch, flags bad
  rows), :func:`estimate_contact` (raises on one), :class:`ContactEstimate`, and the
  forward model :func:`sensor_reading`;
- :mod:`graspopt.sensing.friction`: :func:`friction_coefficient_from_slip`.
"""

from __future__ import annotations

from graspopt.sensing.estimation import ContactEstimate, estimate_contact, estimate_contacts, sensor_reading
from graspopt.sensing.friction import friction_coefficient_from_slip
from graspopt.sensing.inversion import SensingStatus
from graspopt.sensing.surfaces import CapsuleTip, EllipsoidTip, FingertipSurface, SphereTip

__all__ = [
    "CapsuleTip",
    "ContactEstimate",
    "EllipsoidTip",
    "FingertipSurface",
    "SensingStatus",
    "SphereTip",
    "estimate_contact",
    "estimate_contacts",
    "friction_coefficient_from_slip",
    "sensor_reading",
]
