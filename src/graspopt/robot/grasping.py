"""Fingertips on an object: the grasp they make at q, and the q that puts them there (IK).

:func:`fingertip_grasp` turns the fingertip spheres touching a shape into a
:class:`~graspopt.grasp.Grasp` (:meth:`graspopt.robot.Hand.grasp`).
:func:`place_fingertips` is the inverse kinematics
(:meth:`graspopt.robot.Hand.grasp_configuration`): damped least squares on the k
scalar residuals e_i = sd(c_i) - r_i, the signed distance from fingertip sphere i
(centre c_i, radius r_i) to the object surface; the row of e_i is n_i^T J_i, n_i the
outward normal at the object point closest to c_i.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import shown
from graspopt.contact import Contact
from graspopt.exceptions import GraspConfigurationError
from graspopt.grasp import Grasp
from graspopt.robot.shapes import Shape

if TYPE_CHECKING:
    from graspopt.robot.hand import Hand

__all__ = ["fingertip_grasp", "place_fingertips"]


def fingertip_grasp(
    hand: Hand, q: ArrayLike, obj: Shape, *, tol: float | None, origin: ArrayLike | None,
    contact_params: dict[str, Any],
) -> Grasp:
    """The grasp the fingertips make on ``obj`` at q (see :meth:`graspopt.robot.Hand.grasp`).

    ``obj`` is a checked Shape and ``tol`` (m) a finite number or None; a list, tuple or
    array in ``contact_params`` gives one value per finger.
    """
    k = hand.n_fingers
    per_finger: list[dict[str, Any]] = [{} for _ in range(k)]
    for key, value in contact_params.items():
        if key in ("position", "normal"):
            raise ValueError(f"{key}: set by the hand's kinematics, not a contact parameter")
        if isinstance(value, list | tuple) or (isinstance(value, np.ndarray) and value.ndim > 0):  # 0-d: a number
            if len(value) != k:
                raise ValueError(f"{key}={shown(value)}: a per-finger list needs {k} values, got {len(value)}")
            for i in range(k):
                per_finger[i][key] = value[i]
        else:
            for i in range(k):
                per_finger[i][key] = value
    for i, frame in enumerate(hand.fingertip_frames):  # contacts are named after their fingertips (or name=[...])
        if frame and frame.isprintable():
            per_finger[i].setdefault("name", frame)
    centres = hand.state(q).fingertip_positions
    contacts = []
    for i, c in enumerate(centres):
        point, n_out, dist = obj.project(c)
        gap = dist - float(hand.fingertip_radii[i])
        if tol is not None and abs(gap) > tol:
            raise ValueError(
                f"q: fingertip {i} ({hand.fingertip_frames[i]!r}) is {gap * 1e3:+.3f} mm from "
                f"the object surface; |gap| must be <= tol={tol * 1e3:.3f} mm "
                "(use grasp_configuration)"
            )
        contacts.append(Contact(position=point, normal=-n_out, **per_finger[i]))
    return Grasp(contacts, obj.center if origin is None else origin)


def place_fingertips(
    hand: Hand, obj: Shape, q: NDArray[np.float64], *, tol: float, max_iter: int, damping: float, max_step: float
) -> tuple[NDArray[np.float64], int, NDArray[np.float64]]:
    """(q, iterations, residuals) with every |residual| <= tol (m), from the start ``q``.

    Arguments as :meth:`graspopt.robot.Hand.grasp_configuration`'s, already validated
    (``q`` within the joint limits).  Joints stay within their limits: a joint at a limit
    is frozen while the step would push it further.

    Raises
    ------
    GraspConfigurationError
        When the residuals stay above ``tol``; it names the worst finger.
    """
    radii = hand.fingertip_radii
    k, nv = hand.n_fingers, hand.nv
    lam2 = damping * damping
    it = 0
    e = np.zeros(k)
    for it in range(max_iter + 1):
        state = hand.state(q)
        A = np.zeros((k, nv))
        for i in range(k):
            _, n_out, dist = obj.project(state.fingertip_positions[i])
            e[i] = dist - radii[i]
            A[i] = n_out @ state.fingertip_jacobians[i, :3]
        if np.max(np.abs(e)) <= tol or it == max_iter:
            break
        free = np.ones(nv, dtype=bool)
        dq = np.zeros(nv)
        for _ in range(nv + 1):
            Af = A * free
            dq = -Af.T @ np.linalg.solve(Af @ Af.T + lam2 * np.eye(k), e)
            if hand.nq != nv:  # limits are per q; only handled when q and v align
                break
            push_low = (q <= hand.lower + 1e-12) & (dq < 0.0) & free
            push_up = (q >= hand.upper - 1e-12) & (dq > 0.0) & free
            blocked = push_low | push_up
            if not np.any(blocked):
                break
            free &= ~blocked
        step = float(np.max(np.abs(dq)))
        if step > max_step:
            dq *= max_step / step
        q = hand.clip(pin.integrate(hand.model, q, dq))
    worst = int(np.argmax(np.abs(e)))
    if abs(e[worst]) > tol:
        raise GraspConfigurationError(
            f"grasp_configuration: finger {worst} ({hand.fingertip_frames[worst]!r}) is "
            f"{e[worst] * 1e3:+.4f} mm from the object surface after {it} iterations "
            f"(tol {tol * 1e3:.4f} mm): object out of reach or joint limits bind; "
            "move the object, or start from another pre-shape: Hand.grasp_configuration(obj, q0=...) "
            "(default: the hand's q_home; in a scene file, [hand] q_home)",
            finger=worst,
            frame=hand.fingertip_frames[worst],
            residual=float(e[worst]),
            q=q,
            residuals=e.copy(),
        )
    return q, it, e.copy()
