"""The grasp controllers compared in MuJoCo, all on the same sensing and loop.

Every controller maps one tick's fingertip F/T readings (graspopt's convention,
:meth:`PhysicsScene.sensor_readings`) and the joint state to joint torques, N*m,
for the fingers to exert on the object; :func:`graspopt.physics.simulate` adds the
fingers' gravity compensation (Pinocchio) and applies them one or more ticks later.

- :class:`PlannerController` (``"graspopt"``): :class:`graspopt.control.GraspController`
  on a :class:`graspopt.ForcePlanner`: sensed contacts, the external wrench estimated from
  equilibrium with the readings, plus an object impedance (the object's displacement
  estimated from the fingertip kinematics) in the wrench it plans for, the min-max plan
  within the torque limits, tau = T(q) c.
  ``beta=0`` gives the paper's non-robust law (alpha/beta = infinity, ``"beta0"``).
- :class:`AnalyticLawController` (``"analytic"``): the same loop with the paper's
  closed form applied per finger (:func:`graspopt.baseline.analytic_law_plan`)
  instead of the min-max plan.
- :class:`ConstantTorqueController`: torques fixed at grasp time:
  :func:`open_loop` (``"open_loop"``: the min-max plan for the static load, held) and
  :func:`constant_squeeze` (``"squeeze"``: the static plan's tangential forces with
  every normal force set to a given squeeze, e.g. the closed loop's mean).

Controllers never raise inside the loop (GraspController flags and holds instead).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt.baseline import analytic_law_plan
from graspopt.grasp import Grasp
from graspopt.status import CONVERGED, OPTIMAL, OPTIMAL_INACCURATE

__all__ = [
    "CONTROLLERS",
    "DEFAULT_IMPEDANCE",
    "AnalyticLawController",
    "ConstantTorqueController",
    "Controller",
    "PlannerController",
    "constant_squeeze",
    "make_controller",
    "open_loop",
    "static_wrench",
]

FloatArray = NDArray[np.float64]

#: Controller names accepted by :func:`make_controller` (and ``graspopt simulate --controller``).
CONTROLLERS = ("graspopt", "analytic", "beta0", "squeeze", "open_loop")


class Controller(Protocol):
    """What :func:`graspopt.physics.simulate` drives."""

    name: str

    def start(self, scene: Any) -> None:
        """Called once before the run (grasp acquisition), the object held at its initial pose."""

    def tick(self, q: FloatArray, v: FloatArray, forces: FloatArray, moments: FloatArray,
             acquiring: bool) -> tuple[FloatArray, bool]:
        """Joint torques (nv,) N*m for the fingers' contact wrenches, and whether the tick was ok."""
        ...


def static_wrench(scene: Any) -> FloatArray:
    """The object's weight as an external wrench at its centre [N, N*m] (what the grasp must hold at rest)."""
    w = np.zeros(6)
    w[:3] = scene.mass * scene.gravity
    return w


def _planning_hand(scene: Any) -> Any:
    """The hand with its torque limits less the fingers' gravity torques at q0 (N*m).

    The loop adds gravity compensation to the plan's torques; planning within the reduced
    limits keeps the sum within the motors' range (the gravity torques change little over
    the small motions of a held grasp).
    """
    hand = scene.hand
    limits = np.asarray(hand.torque_limits, dtype=float)
    if not np.all(np.isfinite(limits)):
        return hand
    spare = limits - np.abs(hand.gravity_torques(scene.q0))
    return hand.with_torque_limits(np.maximum(spare, 0.05 * limits))


def _with_beta(grasp: Grasp, beta: float | None) -> Grasp:
    if beta is None:
        return grasp
    return Grasp([c.replace(beta=float(beta)) for c in grasp.contacts], grasp.origin)


class _LawPlanner:
    """ForcePlanner's ``solve`` interface around the analytic-law baseline (for GraspController).

    GraspController accepts a plan whose status is "optimal" or "optimal_inaccurate":
    a converged law plan is passed as the first, a not-converged one (still in
    equilibrium) as the second; ``info["law_status"]`` keeps the baseline's own status.
    The law does not know the torque limits (MuJoCo's motors clip what exceeds them).
    """

    def __init__(self, grasp: Grasp, hand: Any, q: ArrayLike, max_iter: int) -> None:
        self.grasp = grasp
        self.max_iter = max_iter
        self._template = grasp.contacts
        self._hand = hand

    def solve(self, wrench: ArrayLike, positions: ArrayLike, normals: ArrayLike, q: ArrayLike) -> Any:
        grasp = Grasp.from_arrays(positions, normals, self._template, self.grasp.origin)
        plan = analytic_law_plan(grasp, wrench, max_iter=self.max_iter)
        info = dict(plan.info)
        info["law_status"] = plan.status
        status = OPTIMAL if plan.status == CONVERGED else OPTIMAL_INACCURATE
        return dataclasses.replace(plan, status=status, info=info,
                                   joint_torques=self._hand.joint_torques(q, plan))


#: Object impedance of the closed-loop controllers: translational stiffness (N/m) and damping
#: (N*s/m), rotational stiffness (N*m/rad) and damping (N*m*s/rad).  Pure force control leaves
#: the object's position undefined (the fingers follow it wherever it rolls); these terms hold it.
DEFAULT_IMPEDANCE = (1000.0, 10.0, 0.5, 0.005)


def _kabsch(p0: FloatArray, p: FloatArray) -> FloatArray:
    """Rotation vector (3,) of the best rigid rotation taking points p0 to p (both centred)."""
    H = p0.T @ p
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T)))])
    R = Vt.T @ D @ U.T
    angle = float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(axis))
    return axis * (angle / s) if s > 1e-12 else 0.5 * axis


class PlannerController:
    """graspopt's closed loop: :class:`graspopt.control.GraspController` on a planner.

    Each tick:

    1. the external wrench on the object is estimated from equilibrium with the readings,
       w_obs = -sum_i (wrench finger i applies) (the fingertip placement from Pinocchio FK
       maps each reading to the world frame), less the impedance wrench the acting torques
       added (``latency`` ticks old);
    2. the object's displacement since the grasp is estimated from the fingertip sphere
       centres (Pinocchio FK; rigid fit: translation of the centroid, rotation by Kabsch) and
       its velocity from the fingertips' (Jacobians times joint velocities); an impedance
       wrench w_imp = -(K x + D v, K_r theta + D_r omega) is what the fingers add;
    3. GraspController plans for w = w_obs - w_imp (sensed contacts, the min-max plan within
       the torque limits) and returns tau = T(q) c.

    While ``acquiring`` (the object held at its initial pose) it plans for the known static
    load (the scene's weight).

    Parameters
    ----------
    name : str
        Label in the results.
    beta : float, optional
        Replace every contact's beta (0: the paper's non-robust law, alpha/beta = inf).
    backend : str, optional
        ForcePlanner backend (default: ForcePlanner's default).
    law : bool
        Use the analytic-law baseline instead of the min-max ForcePlanner.
    threshold : float
        GraspController's contact threshold, N.
    law_max_iter : int
        ``max_iter`` of the analytic-law baseline (1000, as ``graspopt bench`` uses; its
        default of 50 leaves it unconverged on the demo grasps).
    impedance : (4,) tuple of float or None
        (K N/m, D N*s/m, K_r N*m/rad, D_r N*m*s/rad), default :data:`DEFAULT_IMPEDANCE`;
        None: GraspController's own wrench estimate only (pure force control).
    latency : int
        Ticks between a command and its effect (the loop's delay), for step 1.
    """

    def __init__(self, name: str = "graspopt", *, beta: float | None = None, backend: str | None = None,
                 law: bool = False, threshold: float = 0.05, law_max_iter: int = 1000,
                 impedance: tuple[float, float, float, float] | None = DEFAULT_IMPEDANCE,
                 latency: int = 1) -> None:
        self.name = name
        self.beta = beta
        self.backend = backend
        self.law = law
        self.threshold = threshold
        self.law_max_iter = law_max_iter
        self.impedance = impedance
        self.latency = latency
        self._ctrl: Any = None
        self._w0 = np.zeros(6)
        self.last: Any = None

    def start(self, scene: Any) -> None:
        from graspopt.control import GraspController
        from graspopt.force_planner import ForcePlanner

        grasp = _with_beta(scene.grasp, self.beta)
        hand = _planning_hand(scene)
        if self.law:
            planner: Any = _LawPlanner(grasp, scene.hand, scene.q0, self.law_max_iter)
        else:
            kw: dict[str, Any] = {} if self.backend is None else {"backend": self.backend}
            planner = ForcePlanner(grasp, hand=hand, q=scene.q0, **kw)
        self._hand = scene.hand
        self._ctrl = GraspController(scene.hand, planner, threshold=self.threshold)
        self._w0 = static_wrench(scene)
        self._origin = np.array(grasp.origin)
        self._tips0 = scene.hand.fingertip_positions(scene.q0)
        self._imp: list[FloatArray] = [np.zeros(6)] * (self.latency + 1)

    def _observed(self, q: FloatArray, forces: FloatArray, moments: FloatArray) -> FloatArray:
        w = np.zeros(6)
        for i, pl in enumerate(self._hand.fingertip_placements(q)):
            f = pl.rotation @ forces[i]  # the object's force on fingertip i, world
            w[:3] += f
            w[3:] += pl.rotation @ moments[i] + np.cross(pl.translation - self._origin, f)
        return w

    def _impedance(self, q: FloatArray, v: FloatArray) -> FloatArray:
        assert self.impedance is not None
        K, D, Kr, Dr = self.impedance
        tips = self._hand.fingertip_positions(q)
        J = self._hand.fingertip_jacobians(q)
        vel = J[:, :3] @ v
        c0, c = self._tips0.mean(axis=0), tips.mean(axis=0)
        x, xd = c - c0, vel.mean(axis=0)
        theta = _kabsch(self._tips0 - c0, tips - c)
        r = tips - c
        # omega: least squares of v_i - v_c = omega x r_i
        A = np.vstack([-np.array([[0, -ri[2], ri[1]], [ri[2], 0, -ri[0]], [-ri[1], ri[0], 0]]) for ri in r])
        omega = np.linalg.lstsq(A, (vel - xd).reshape(-1), rcond=None)[0]
        return np.concatenate([-(K * x + D * xd), -(Kr * theta + Dr * omega)])

    def tick(self, q: FloatArray, v: FloatArray, forces: FloatArray, moments: FloatArray,
             acquiring: bool) -> tuple[FloatArray, bool]:
        if acquiring:
            w = self._w0
        elif self.impedance is None:
            w = None
        else:
            try:
                imp = self._impedance(q, v)
                w = self._observed(q, forces, moments) + self._imp[0] - imp
                self._imp = [*self._imp[1:], imp]
            except Exception:  # noqa: BLE001 - never raise in the loop: GraspController's estimate
                w = None
        cmd = self._ctrl.tick(q, forces, moments, wrench=w)
        self.last = cmd
        return np.asarray(cmd.joint_torques, dtype=float), not cmd.held


def AnalyticLawController(name: str = "analytic", **kwargs: Any) -> PlannerController:  # noqa: N802
    """The paper's closed form per finger in graspopt's loop (:class:`PlannerController` with ``law=True``)."""
    return PlannerController(name, law=True, **kwargs)


class ConstantTorqueController:
    """Joint torques computed once at grasp time and held (no sensing).

    Parameters
    ----------
    name : str
    contact_vector : callable
        ``contact_vector(scene) -> c``, the stacked local contact vector (Grasp layout)
        at the grasp configuration; the torques are ``hand.torque_map(q0, grasp) @ c``.
    """

    def __init__(self, name: str, contact_vector: Any) -> None:
        self.name = name
        self._contact_vector_of = contact_vector
        self.tau = np.zeros(0)
        self.contact_vector_: FloatArray = np.zeros(0)

    def start(self, scene: Any) -> None:
        self.contact_vector_ = np.asarray(self._contact_vector_of(scene), dtype=float)
        self.tau = scene.hand.torque_map(scene.q0, scene.grasp) @ self.contact_vector_

    def tick(self, q: FloatArray, v: FloatArray, forces: FloatArray, moments: FloatArray,
             acquiring: bool) -> tuple[FloatArray, bool]:
        return self.tau.copy(), True


def _static_plan(scene: Any) -> Any:
    from graspopt.force_planner import ForcePlanner

    planner = ForcePlanner(scene.grasp, hand=_planning_hand(scene), q=scene.q0)
    return planner.solve_checked(static_wrench(scene))


def open_loop() -> ConstantTorqueController:
    """The min-max plan for the static load (the object's weight) at grasp time, held."""
    return ConstantTorqueController("open_loop", lambda scene: _static_plan(scene).contact_vector)


def constant_squeeze(normal_force: float | ArrayLike) -> ConstantTorqueController:
    """Constant torques: the static plan's tangential forces, every normal force set to ``normal_force``.

    ``normal_force`` (N, scalar or one per finger) is typically the closed loop's mean normal
    force (the comparison's rule: the same mean normal force as the min-max run).  The torsional moments
    are the static plan's.
    """
    def vector(scene: Any) -> FloatArray:
        c = np.array(_static_plan(scene).contact_vector, dtype=float)
        f = np.broadcast_to(np.asarray(normal_force, dtype=float), (len(scene.grasp),))
        for i, off in enumerate(scene.grasp.offsets):
            c[off + 2] = f[i]
        return c

    return ConstantTorqueController("squeeze", vector)


def make_controller(name: str, *, squeeze_force: float | ArrayLike | None = None,
                    backend: str | None = None) -> Any:
    """A controller by name (:data:`CONTROLLERS`); ``squeeze`` needs ``squeeze_force`` (N)."""
    if name == "graspopt":
        return PlannerController("graspopt", backend=backend)
    if name == "beta0":
        return PlannerController("beta0", beta=0.0, backend=backend)
    if name == "analytic":
        return AnalyticLawController()
    if name == "open_loop":
        return open_loop()
    if name == "squeeze":
        if squeeze_force is None:
            raise ValueError("controller 'squeeze': needs squeeze_force (N), e.g. the graspopt run's mean")
        return constant_squeeze(squeeze_force)
    raise ValueError(f"controller={name!r}: must be one of {', '.join(CONTROLLERS)}")
