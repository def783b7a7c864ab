"""The kinematic state of a hand at one configuration: forward kinematics once, then queries.

One control tick asks the hand several things at the same joint configuration q:
where the fingertips are (to carry the sensed contacts into the world frame), the
torque map T(q) (to plan) and the joint torques of the plan.  A :class:`HandState`
runs Pinocchio's forward pass once for q and answers all of them from what it kept
(the model is pink's ``Configuration``).  :meth:`graspopt.robot.Hand.state` makes
one and keeps the last, so every :class:`~graspopt.robot.Hand` method called with
that q, and a :class:`~graspopt.ForcePlanner` planning with the hand at it, share
the one pass.

A state holds copies, not the Pinocchio ``Data`` it was computed in: it stays
true after the hand has moved on to another configuration (or after anything else
wrote to ``hand.data``), and it is read-only.

Jacobians are LOCAL_WORLD_ALIGNED (docs/conventions.md): rows 0-2 map joint
velocities to the linear velocity of a point on the finger, rows 3-5 to the
finger's angular velocity, both in world axes.  Joint torques are

    tau = sum_i J_i(q)^T [f_i; m_i n_i],

J_i the Jacobian of contact point i on finger i and [f_i; m_i n_i] what finger i
applies on the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import float_array, readonly, shown, vector3
from graspopt.grasp import Grasp, skew

__all__ = ["HandState", "check_grasp"]

FloatArray = NDArray[np.float64]

LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def check_grasp(grasp: Any, n_fingers: int) -> None:
    """ValueError unless ``grasp`` is a Grasp with one contact per finger (contact i on finger i)."""
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp={shown(grasp)}: must be a graspopt.Grasp")
    if len(grasp) != n_fingers:
        raise ValueError(
            f"grasp: has {len(grasp)} contacts but the hand has {n_fingers} fingers "
            "(contact i is finger i)"
        )


@dataclass(frozen=True, eq=False)
class HandState:
    """Fingertip kinematics of a hand at one configuration q (read-only).

    Made by :meth:`graspopt.robot.Hand.state` (or :meth:`compute`); every query
    below reads what the one forward-kinematics pass left, without calling it again.

    Attributes
    ----------
    q : (nq,) numpy.ndarray
        The configuration, rad.
    fingertip_positions : (k, 3) numpy.ndarray
        World positions of the fingertip frame origins (the sphere centres), m.
    fingertip_rotations : (k, 3, 3) numpy.ndarray
        World orientations of the fingertip frames.
    fingertip_jacobians : (k, 6, nv) numpy.ndarray
        LOCAL_WORLD_ALIGNED Jacobians of the fingertip frame origins.
    """

    q: FloatArray
    fingertip_positions: FloatArray
    fingertip_rotations: FloatArray
    fingertip_jacobians: FloatArray

    @classmethod
    def compute(cls, model: pin.Model, data: pin.Data, frame_ids: tuple[int, ...], q: FloatArray) -> HandState:
        """Run forward kinematics at ``q`` (nq finite numbers) in ``data`` once and keep the fingertips'.

        ``pinocchio.computeJointJacobians`` computes the joint placements and Jacobians
        in one pass; ``updateFramePlacements`` carries them to the fingertip frames.
        """
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        # one read of each placement (the 4x4 [R p; 0 1]): each data.oMf access costs a wrapper
        placements = np.array([data.oMf[f].homogeneous for f in frame_ids])
        return cls(
            q=readonly(np.array(q, dtype=float)),
            fingertip_positions=readonly(placements[:, :3, 3].copy()),
            fingertip_rotations=readonly(placements[:, :3, :3].copy()),
            fingertip_jacobians=readonly(
                np.array([pin.getFrameJacobian(model, data, f, LOCAL_WORLD_ALIGNED) for f in frame_ids])
            ),
        )

    @property
    def n_fingers(self) -> int:
        """Number of fingers k."""
        return len(self.fingertip_positions)

    @property
    def nv(self) -> int:
        """Number of joint velocities (and torques)."""
        return int(self.fingertip_jacobians.shape[2])

    def fingertip_placements(self) -> list[pin.SE3]:
        """World placements (pinocchio.SE3) of the fingertip frames."""
        return [pin.SE3(R, p) for R, p in zip(self.fingertip_rotations, self.fingertip_positions, strict=True)]

    def contact_jacobian(self, finger: int, point_world: ArrayLike) -> FloatArray:
        """(6, nv) Jacobian of a point rigidly attached to fingertip ``finger`` (an index).

        ``point_world`` is the point at this configuration, world frame, m; see
        :meth:`graspopt.robot.Hand.contact_jacobian`.
        """
        if isinstance(finger, bool) or not isinstance(finger, int | np.integer) or not 0 <= finger < self.n_fingers:
            raise ValueError(f"finger={shown(finger)}: must be an integer in [0, {self.n_fingers})")
        return self._point_jacobian(int(finger), vector3("point_world", point_world))

    def contact_jacobians(self, points_world: ArrayLike) -> FloatArray:
        """(k, 6, nv) Jacobians of one point per finger (see :meth:`contact_jacobian`)."""
        pts = self._points(points_world)
        return np.array([self._point_jacobian(i, p) for i, p in enumerate(pts)])

    def _point_jacobian(self, i: int, point: FloatArray) -> FloatArray:
        # shift the frame Jacobian from the frame origin o to the point p: v_p = v_o + w x (p - o)
        J = np.array(self.fingertip_jacobians[i])
        J[:3] -= skew(point - self.fingertip_positions[i]) @ J[3:]
        return J

    def _points(self, points: ArrayLike, name: str = "points_world") -> FloatArray:
        k = self.n_fingers
        arr = float_array(name, points, f"({k}, 3) finite numbers, one per finger")
        if arr.shape != (k, 3) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: must be ({k}, 3) finite numbers, one per finger, got shape {arr.shape}")
        return arr

    def wrench_torques(
        self, points_world: ArrayLike, forces_world: ArrayLike, moments_world: ArrayLike | None = None
    ) -> FloatArray:
        """(nv,) tau = sum_i J_i^T [f_i; m_i], N*m, for wrenches the fingers apply at given points.

        See :meth:`graspopt.robot.Hand.wrench_torques` (points m, forces N, moments N*m,
        world frame, one row per finger).
        """
        pts = self._points(points_world)
        f = self._points(forces_world, "forces_world")
        m = np.zeros_like(f) if moments_world is None else self._points(moments_world, "moments_world")
        J = self.contact_jacobians(pts)
        return np.einsum("kij,ki->j", J, np.hstack((f, m)))

    def torque_map(self, grasp: Grasp) -> FloatArray:
        """(nv, grasp.n_vars) T with tau = T @ c, c the stacked local contact vector.

        See :meth:`graspopt.robot.Hand.torque_map`.
        """
        check_grasp(grasp, self.n_fingers)
        from graspopt.kernels import torque_map_compiled  # numba: not at import

        offsets = np.asarray(grasp.offsets, dtype=np.int64)  # (a contact's columns: 4 soft, 3 point)
        T = np.empty((self.nv, grasp.n_vars))
        torque_map_compiled(self.fingertip_jacobians, self.fingertip_positions, grasp.positions, grasp.frames,
                            offsets, T)
        return T
