"""Exceptions raised by graspopt.

Every error graspopt raises on purpose derives from :class:`GraspOptError`.
Bad input values raise :class:`ValueError` (a built-in a caller expects),
problems without a feasible plan raise :class:`InfeasibleGraspError`, which
keeps the failing problem for inspection; a hand that cannot reach an object raises
:class:`GraspConfigurationError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = ["GraspConfigurationError", "GraspOptError", "InfeasibleGraspError", "SolverError", "SceneError"]


class GraspOptError(Exception):
    """Base class of graspopt's own exceptions."""


class InfeasibleGraspError(GraspOptError):
    """No contact forces satisfy equilibrium, the slip limits and the force limits.

    Attributes
    ----------
    reason : str
        A short machine-readable tag: ``"no_contacts"``, ``"degenerate_geometry"``,
        ``"friction"``, ``"crush"``, ``"torque_limits"``, ``"slip_unavoidable"``.
    grasp : Grasp or None
        The grasp that could not be planned.
    wrench : numpy.ndarray or None
        The external wrench that could not be resisted.
    details : dict
        Extra diagnostics (binding contacts or joints, required forces...).
    """

    def __init__(
        self,
        message: str,
        *,
        reason: str = "infeasible",
        grasp: Any = None,
        wrench: Any = None,
        details: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(message)
        self.reason = reason
        self.grasp = grasp
        self.wrench = wrench
        self.details = details or {}


class SolverError(GraspOptError):
    """The numerical solver failed for a reason other than infeasibility."""

    def __init__(self, message: str, *, status: str = "", problem: Any = None) -> None:
        super().__init__(message)
        self.status = status
        self.problem = problem


class SceneError(GraspOptError, ValueError):
    """A scene file is malformed: the message names the file, the key and the problem."""


class GraspConfigurationError(GraspOptError):
    """Inverse kinematics could not bring every fingertip onto the object.

    Attributes
    ----------
    finger : int
        Index of the worst finger (in ``Hand.fingertip_frames`` order).
    frame : str
        Its fingertip frame name.
    residual : float
        Its residual, m: signed distance from the fingertip surface to the
        object surface (> 0: gap, < 0: penetration).
    q : numpy.ndarray
        The last joint configuration reached.
    residuals : numpy.ndarray
        Residuals of all fingers, m.
    """

    def __init__(
        self,
        message: str,
        *,
        finger: int,
        frame: str,
        residual: float,
        q: NDArray[np.float64],
        residuals: NDArray[np.float64],
    ) -> None:
        super().__init__(message)
        self.finger = finger
        self.frame = frame
        self.residual = residual
        self.q = q
        self.residuals = residuals
