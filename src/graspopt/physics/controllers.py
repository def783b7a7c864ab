"""The grasp controllers compared in MuJoCo, each with the sensing it would have.

Every controller maps one tick's fingertip F/T readings (graspopt's convention,
:meth:`PhysicsScene.sensor_readings`) and the joint state to joint torques, N*m,
for the fingers to exert on the object; :func:`graspopt.physics.simulate` adds the
fingers' gravity compensation (Pinocchio) and applies them one or more ticks later.

Two families, one class each:

- :class:`PlannerController`: :class:`graspopt.control.GraspController` on a planner (F/T
  sensing and joint encoders): sensed contacts, the external wrench estimated from
  equilibrium with the readings plus an object impedance (the object's displacement
  estimated from the fingertip kinematics), a contact vector c for that wrench, tau = T(q) c.
  The planners:

  - ``"graspopt"``: the min-max plan (:class:`graspopt.ForcePlanner`) within the torque limits;
  - ``"beta0"``: the same with beta = 0 (alpha/beta = infinity) and f_min the loop's sensing
    threshold, graspopt's own f_min (a contact's f_min is the force sensor's noise threshold);
  - ``"analytic"``: the paper's closed form per finger (:func:`graspopt.baseline.analytic_law_plan`),
    its internal squeeze capped so that every joint stays within the torque limits
    (:class:`LawPlanner`);
  - ``"least_squares"``: the textbook wrench-feedback controller without the min-max: the
    least-squares (minimum-norm, torsion-scaled) distribution of the wrench plus a fixed
    internal squeeze (:class:`LeastSquaresPlanner`).

- :class:`JointImpedanceController`: a contact vector fixed at grasp time (joint encoders only),
  tau = T(q0) c + Kp (q0 - q) - Kd v, clipped to the motors' range less the gravity
  compensation:

  - ``"open_loop"``: c the min-max plan for the static load (:func:`open_loop`);
  - ``"squeeze"``: c a normal-force level projected back onto equilibrium with the static
    load, G c = -w (:func:`constant_squeeze`, :func:`balanced_contact_vector`).

Each baseline's main gain was tuned once on a small grid (:data:`TUNING_GRID`; the values
chosen: :data:`TUNED`) by ``python benchmarks/tune_baselines.py``: 1 s runs on both nominal
scenes (scene A, the Salisbury hand under the 3 N sinusoid; scene B, the Allegro hand under the
band-limited random wrench), the best over both.  graspopt itself is not tuned.

Controllers never raise inside the loop (GraspController flags and holds instead).
"""

from __future__ import annotations

import math
import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import cross
from graspopt._validate import nonnegative, positive, shown, whole_number
from graspopt.baseline import analytic_law_plan
from graspopt.grasp import Grasp
from graspopt.layout import torsion_scale
from graspopt.sensing.conditioning import (
    BiasEstimate,
    ContactHysteresis,
    LowPassFilter,
    first_order_gain,
    inertial_wrench,
)
from graspopt.solution import ForcePlan
from graspopt.status import CONVERGED, OPTIMAL, OPTIMAL_INACCURATE

__all__ = [
    "CONTROLLERS",
    "DEFAULT_IMPEDANCE",
    "TUNED",
    "TUNING_GRID",
    "AnalyticLawController",
    "Controller",
    "JointImpedanceController",
    "LawPlanner",
    "LeastSquaresPlanner",
    "PlannerController",
    "balanced_contact_vector",
    "constant_squeeze",
    "make_controller",
    "open_loop",
    "planning_limits",
    "static_wrench",
]

FloatArray = NDArray[np.float64]

#: Controller names accepted by :func:`make_controller` (and ``graspopt simulate --controller``).
CONTROLLERS = ("graspopt", "analytic", "beta0", "squeeze", "least_squares", "open_loop")

#: Each baseline's main gain and the grid it was tuned on (``python benchmarks/tune_baselines.py``:
#: 1 s runs, 500 Hz, one tick of delay, on scene A (Salisbury, 3 N vertical sinusoid at 4 Hz) and
#: scene B (Allegro, band-limited random wrench 2 N / 0.02 N*m rms); the best over both scenes:
#: most scenes held, then the longest time held, then the least drift + slip).
TUNING_GRID: dict[str, tuple[str, tuple[float, ...]]] = {
    "open_loop": ("joint stiffness Kp, N*m/rad (Kd = 0.01 s * Kp)", (0.3, 1.0, 3.0, 10.0)),
    "squeeze": ("normal-force level, N (joint impedance: open_loop's tuned Kp)", (1.0, 2.0, 4.0, 6.0)),
    "least_squares": ("internal squeeze, N per finger", (1.0, 2.0, 4.0, 6.0)),
    "analytic": ("object impedance, times DEFAULT_IMPEDANCE", (0.5, 1.0, 2.0)),
    "beta0": ("object impedance, times DEFAULT_IMPEDANCE", (0.5, 1.0, 2.0)),
}

#: The value of :data:`TUNING_GRID` each baseline runs with (the tuning's choice).
TUNED: dict[str, float] = {
    "open_loop": 1.0,
    "squeeze": 6.0,
    "least_squares": 6.0,
    "analytic": 0.5,
    "beta0": 0.5,
}

#: Kd / Kp of the joint impedance, s.
JOINT_DAMPING_RATIO = 0.01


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


def planning_limits(scene: Any) -> FloatArray:
    """The torque limits the controllers plan within, N*m: the hand's less the fingers' gravity
    torques at q0 (at least 5% of each limit; the hand's own where they are infinite).

    The loop adds gravity compensation to the plan's torques; planning within the reduced
    limits keeps the sum within the motors' range (the gravity torques change little over
    the small motions of a held grasp).
    """
    limits = np.asarray(scene.hand.torque_limits, dtype=float)
    if not np.all(np.isfinite(limits)):
        return limits
    spare = limits - np.abs(scene.hand.gravity_torques(scene.q0))
    return np.maximum(spare, 0.05 * limits)


def _planning_hand(scene: Any) -> Any:
    """The hand with :func:`planning_limits`."""
    hand = scene.hand
    if not np.all(np.isfinite(np.asarray(hand.torque_limits, dtype=float))):
        return hand
    return hand.with_torque_limits(planning_limits(scene))


def _with_parameters(grasp: Grasp, beta: float | None, f_min: float | None) -> Grasp:
    if beta is None and f_min is None:
        return grasp
    changes: dict[str, float] = {}
    if beta is not None:
        changes["beta"] = float(beta)
    if f_min is not None:
        changes["f_min"] = float(f_min)
    return Grasp([c.replace(**changes) for c in grasp.contacts], grasp.origin)


def _normal_index(grasp: Grasp) -> NDArray[np.intp]:
    return np.asarray(grasp.offsets, dtype=np.intp) + 2


def balanced_contact_vector(grasp: Grasp, wrench: ArrayLike, c: ArrayLike | None = None) -> FloatArray:
    """The contact vector nearest ``c`` that balances ``wrench``: G c' = -w.

    c' = c - S G_S^+ (G c + w), the orthogonal projection onto equilibrium in the
    torsion-scaled coordinates x = c / S (:func:`graspopt.layout.torsion_scale`; every
    coordinate a force, N), as the analytic-law baseline projects: the change lies in the
    row space of G_S, orthogonal to every internal force.  ``c`` None: the minimum-norm
    (least-squares) distribution of the wrench.
    """
    w = np.asarray(wrench, dtype=float).reshape(6)
    G = grasp.G
    c0 = np.zeros(grasp.n_vars) if c is None else np.asarray(c, dtype=float)
    scale = torsion_scale(grasp)
    return np.asarray(c0 - scale * np.linalg.lstsq(G * scale, G @ c0 + w, rcond=None)[0])


def _squeezed(grasp: Grasp, wrench: ArrayLike, level: float) -> FloatArray:
    """Every normal force at ``level`` (N), projected back onto equilibrium with ``wrench``."""
    target = np.zeros(grasp.n_vars)
    target[_normal_index(grasp)] = level
    return balanced_contact_vector(grasp, wrench, target)


_Planned = tuple[FloatArray, bool, dict[str, Any]]


class _ClosedFormPlanner:
    """ForcePlanner's ``solve`` interface around a baseline computed in closed form (for GraspController).

    Each tick it builds the sensed grasp, its torque map T(q) (the planning hand's kinematics)
    and calls :meth:`contact_vector`; the plan carries tau = T c.  A plan is passed as
    "optimal" (or "optimal_inaccurate", still in equilibrium, when the baseline says so).
    """

    objective_name = "baseline"

    def __init__(self, grasp: Grasp, hand: Any) -> None:
        self.grasp = grasp
        self._template = grasp.contacts
        self._hand = hand
        self.limits = np.asarray(hand.torque_limits, dtype=float)

    def contact_vector(self, grasp: Grasp, wrench: FloatArray, T: FloatArray) -> _Planned:
        """(c, exact, info) for the sensed grasp, the wrench and the torque map."""
        raise NotImplementedError

    def solve(self, wrench: ArrayLike, positions: ArrayLike, normals: ArrayLike, q: ArrayLike) -> ForcePlan:
        start = time.perf_counter()
        grasp = Grasp.from_arrays(positions, normals, self._template, self.grasp.origin)
        w = np.asarray(wrench, dtype=float).reshape(6)
        T = self._hand.torque_map(q, grasp)
        c, exact, info = self.contact_vector(grasp, w, T)
        return ForcePlan.from_contact_vector(grasp, w, c, status=OPTIMAL if exact else OPTIMAL_INACCURATE,
                                             solve_time=time.perf_counter() - start,
                                             objective_name=self.objective_name, joint_torques=T @ c, info=info)


class LawPlanner(_ClosedFormPlanner):
    """The paper's law per finger (:func:`graspopt.baseline.analytic_law_plan`), capped at the torque limits.

    The law's plan c_law and the least-squares distribution c_ls (:func:`balanced_contact_vector`)
    both balance the wrench, so every c = c_ls + lam (c_law - c_ls) does: the cap takes the
    largest lam in [0, 1] with |T c| <= limits at every joint (closed form: tau is affine in
    lam), lam = 0 when even c_ls exceeds them.  ``info``: ``law_status`` (the baseline's own
    status), ``cap`` (lam).  "optimal" when the law converged and the cap did not bind.
    """

    objective_name = "analytic_law_capped"

    def __init__(self, grasp: Grasp, hand: Any, max_iter: int) -> None:
        super().__init__(grasp, hand)
        self.max_iter = max_iter

    def contact_vector(self, grasp: Grasp, wrench: FloatArray, T: FloatArray) -> _Planned:
        law = analytic_law_plan(grasp, wrench, max_iter=self.max_iter)
        c_ls = balanced_contact_vector(grasp, wrench)
        d = np.asarray(law.contact_vector, dtype=float) - c_ls
        a, b, lim = T @ c_ls, T @ d, self.limits
        lam = 1.0
        if np.any(np.abs(a) > lim):
            lam = 0.0
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(b > 0, (lim - a) / b, np.where(b < 0, (lim + a) / -b, np.inf))
            lam = float(min(1.0, max(0.0, room.min())))
        info = {"law_status": law.status, "cap": lam, **law.info}
        return c_ls + lam * d, law.status == CONVERGED and lam == 1.0, info


class LeastSquaresPlanner(_ClosedFormPlanner):
    """F/T wrench feedback's textbook distribution: least squares plus a fixed internal squeeze.

    c = c_ls(w) + squeeze P e_n (:func:`balanced_contact_vector` of every normal force at
    ``squeeze``): the minimum-norm torsion-scaled solution of G c = -w plus the internal force
    nearest a uniform ``squeeze`` N per finger, the same every tick.  No torque limits (MuJoCo's
    motors clip what exceeds them).
    """

    objective_name = "least_squares"

    def __init__(self, grasp: Grasp, hand: Any, squeeze: float) -> None:
        super().__init__(grasp, hand)
        self.squeeze = squeeze

    def contact_vector(self, grasp: Grasp, wrench: FloatArray, T: FloatArray) -> _Planned:
        return _squeezed(grasp, wrench, self.squeeze), True, {"squeeze": self.squeeze}


#: Object impedance of the closed-loop controllers: translational stiffness (N/m) and damping
#: (N*s/m), rotational stiffness (N*m/rad) and damping (N*m*s/rad).  Pure force control leaves
#: the object's position undefined (the fingers follow it wherever it rolls); these terms hold it.
DEFAULT_IMPEDANCE = (1000.0, 10.0, 0.5, 0.005)


def _kabsch(p0: FloatArray, p: FloatArray) -> FloatArray:
    """Rotation vector (3,) of the best rigid rotation taking points p0 to p (both centred)."""
    H = p0.T @ p
    U, _, Vt = np.linalg.svd(H)
    V, UT = Vt.T, U.T
    # R = V diag(1, 1, d) U', d the sign of det(V U') = +-1 (a triple product: the same sign as an LU's)
    M = V @ UT
    d = float(np.sign(M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
                      - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                      + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])))
    VD = V.copy()
    VD[:, 2] *= d
    R = VD @ UT
    angle = float(np.arccos(np.minimum(np.maximum(0.5 * ((R[0, 0] + R[1, 1] + R[2, 2]) - 1.0), -1.0), 1.0)))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sqrt(axis.dot(axis))
    return axis * (angle / s) if s > 1e-12 else 0.5 * axis


def _skew_rows(r: FloatArray) -> FloatArray:
    """(3k, 3): the matrices [r_i]x (:func:`graspopt.grasp.skew`) of the rows of r (k, 3), stacked."""
    S = np.zeros((len(r), 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -r[:, 2], r[:, 1]
    S[:, 1, 0], S[:, 1, 2] = r[:, 2], -r[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -r[:, 1], r[:, 0]
    return S.reshape(-1, 3)


_PLANNERS = ("minmax", "law", "least_squares")


def _tip_inertia(scene: Any) -> FloatArray:
    """Each fingertip body's rotational inertia about its centre of mass, (k, 3, 3), sensor frame, kg*m^2.

    MuJoCo's principal inertia (``body_inertia``) in its inertial frame (``body_iquat``); the
    sensor site sits at the body's origin without rotation, so the body frame is the sensor's.
    """
    import mujoco

    out = np.empty((len(scene.tip_bodies), 3, 3))
    R = np.empty(9)
    for i, b in enumerate(scene.tip_bodies):
        mujoco.mju_quat2Mat(R, scene.model.body_iquat[b])
        Ri = R.reshape(3, 3)
        out[i] = Ri @ np.diag(scene.model.body_inertia[b]) @ Ri.T
    return out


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
    3. GraspController plans for w = w_obs - w_imp (sensed contacts; ``planner``: the min-max
       plan within the torque limits, the capped law per finger or the least-squares
       distribution plus a squeeze) and returns tau = T(q) c.

    While ``acquiring`` (the object held at its initial pose) it plans for the known static
    load (the scene's weight).

    Parameters
    ----------
    name : str
        Label in the results.
    beta : float, optional
        Replace every contact's beta (0: the paper's non-robust law, alpha/beta = inf).
    f_min : float, optional
        Replace every contact's f_min, N.
    backend : str, optional
        ForcePlanner backend (default: ForcePlanner's default).
    planner : {"minmax", "law", "least_squares"}
        The min-max ForcePlanner, :class:`LawPlanner` (the analytic law per finger, capped at
        the torque limits) or :class:`LeastSquaresPlanner`.
    threshold : float
        GraspController's contact threshold, N.
    law_max_iter : int
        ``max_iter`` of the analytic-law baseline (1000, as ``graspopt bench`` uses; its
        default of 50 leaves it unconverged on the demo grasps).
    squeeze : float
        :class:`LeastSquaresPlanner`'s internal squeeze, N per finger.
    impedance : (4,) tuple of float or None
        (K N/m, D N*s/m, K_r N*m/rad, D_r N*m*s/rad), default :data:`DEFAULT_IMPEDANCE`;
        None: GraspController's own wrench estimate only (pure force control).
    latency : int
        Ticks between a command and its effect (the loop's delay), for step 1.
    control_rate : float
        The rate the controller is ticked at, Hz (:func:`graspopt.physics.simulate`'s
        ``control_rate``): the filter's sample rate and the finite differences' step.
    ft_cutoff : float or None
        Cut-off of the first-order low-pass on every reading channel, Hz
        (:class:`graspopt.sensing.conditioning.LowPassFilter`, below control_rate / 2); None:
        the readings unfiltered.
    contact_band : (on N, off N) or None
        The contact test with hysteresis (:class:`graspopt.sensing.conditioning.ContactHysteresis`,
        0 < off < on; default (0.15, 0.08)) on the conditioned force's norm; a finger out of
        contact gets a zero reading (GraspController keeps its last contact geometry), and
        GraspController's threshold is at most ``off``.  None: GraspController's ``threshold`` alone.
    contact_dwell : int
        Consecutive ticks the contact test's condition must hold before the state changes (>= 1).
    tare_time : float
        Seconds at the start of the acquisition (``round(tare_time * control_rate)`` ticks) with zero
        contact torques, whose mean reading is each sensor's bias
        (:class:`graspopt.sensing.conditioning.BiasEstimate`), subtracted from every later reading;
        it must be shorter than the acquisition (simulate's ``settle``, 0.1 s by default), which
        it shortens; 0 (the default): no tare.
    inertia_compensation : bool
        Add each fingertip's inertial wrench to its reading
        (:func:`graspopt.sensing.conditioning.inertial_wrench`: the scene's fingertip mass, centre of
        mass and inertia; the accelerations from Pinocchio's forward kinematics with the joint
        accelerations as finite differences of v over one tick).

    Notes
    -----
    The readings are conditioned in this order: bias removed, inertia compensated, low-pass,
    contact test; :attr:`readings` keeps the last tick's conditioned (forces, moments).
    """

    def __init__(self, name: str = "graspopt", *, beta: float | None = None, f_min: float | None = None,
                 backend: str | None = None, planner: str = "minmax", threshold: float = 0.05,
                 law_max_iter: int = 1000, squeeze: float = 0.0,
                 impedance: tuple[float, float, float, float] | None = DEFAULT_IMPEDANCE,
                 latency: int = 1, control_rate: float = 500.0, ft_cutoff: float | None = None,
                 contact_band: tuple[float, float] | None = (0.15, 0.08), contact_dwell: int = 1,
                 tare_time: float = 0.0, inertia_compensation: bool = False) -> None:
        if planner not in _PLANNERS:
            raise ValueError(f"planner={planner!r}: must be one of {', '.join(_PLANNERS)}")
        self.control_rate = positive("control_rate", control_rate, "Hz")
        self.ft_cutoff = None if ft_cutoff is None else positive("ft_cutoff", ft_cutoff, "Hz")
        if self.ft_cutoff is not None:
            first_order_gain(self.ft_cutoff, self.control_rate)  # below the Nyquist frequency
        self.contact_dwell = whole_number("contact_dwell", contact_dwell, 1, "ticks")
        self.contact_band: tuple[float, float] | None = None
        if contact_band is not None:
            rule = "must be a pair (on N, off N) with 0 < off < on"
            try:
                on, off = contact_band
            except (TypeError, ValueError):
                raise ValueError(f"contact_band={shown(contact_band)}: {rule}") from None
            try:
                band = ContactHysteresis(on, off, self.contact_dwell)
            except ValueError as exc:
                raise ValueError(f"contact_band={shown(contact_band)}: {rule} ({exc})") from None
            self.contact_band = (band.on, band.off)
        self.tare_time = nonnegative("tare_time", tare_time, "s")
        if not isinstance(inertia_compensation, bool):
            raise ValueError(f"inertia_compensation={shown(inertia_compensation)}: must be True or False")
        self.inertia_compensation = inertia_compensation
        #: The last tick's conditioned readings (forces, moments), (k, 3) each, as GraspController got them.
        self.readings: tuple[FloatArray, FloatArray] | None = None
        self.name = name
        self.beta = beta
        self.f_min = f_min
        self.backend = backend
        self.kind = planner
        self.threshold = threshold
        self.law_max_iter = law_max_iter
        self.squeeze = squeeze
        self.impedance = impedance
        self.latency = latency
        self._ctrl: Any = None
        self._w0 = np.zeros(6)
        self.last: Any = None
        #: The planner GraspController calls (set by :meth:`start`).
        self.planner: Any = None

    def start(self, scene: Any) -> None:
        from graspopt.control import GraspController
        from graspopt.force_planner import ForcePlanner

        grasp = _with_parameters(scene.grasp, self.beta, self.f_min)
        hand = _planning_hand(scene)
        planner: Any
        if self.kind == "law":
            planner = LawPlanner(grasp, hand, self.law_max_iter)
        elif self.kind == "least_squares":
            planner = LeastSquaresPlanner(grasp, hand, self.squeeze)
        else:
            kw: dict[str, Any] = {} if self.backend is None else {"backend": self.backend}
            planner = ForcePlanner(grasp, hand=hand, q=scene.q0, **kw)
        self.planner = planner
        # the planning hand (the scene's kinematics, other limits) throughout: every tick's kinematics,
        # the planner's torque map and GraspController's, come from its one forward pass at q
        self._hand = hand
        threshold = self.threshold if self.contact_band is None else min(self.threshold, self.contact_band[1])
        self._ctrl = GraspController(hand, planner, threshold=threshold)
        self._lowpass = LowPassFilter(self.ft_cutoff, self.control_rate)
        self._bias = BiasEstimate()
        self._contact = None if self.contact_band is None else ContactHysteresis(*self.contact_band,
                                                                                  self.contact_dwell)
        self._tare_left = int(round(self.tare_time * self.control_rate))
        self._conditioned = bool(self.ft_cutoff is not None or self.contact_band is not None or self._tare_left
                                 or self.inertia_compensation)
        self._v_prev: FloatArray | None = None
        self.readings = None
        if self.inertia_compensation:
            import pinocchio as pin

            self._pin = pin
            self._pin_data = hand.model.createData()
            self._tip_inertial = (np.asarray(scene.tip_mass, dtype=float), np.asarray(scene.tip_com, dtype=float),
                                  _tip_inertia(scene))
        self._w0 = static_wrench(scene)
        self._origin = np.array(grasp.origin)
        self._tips0 = scene.hand.fingertip_positions(scene.q0)
        self._c0 = self._tips0.mean(axis=0)
        self._p0 = self._tips0 - self._c0
        self._imp: list[FloatArray] = [np.zeros(6)] * (self.latency + 1)

    def _observed(self, q: FloatArray, forces: FloatArray, moments: FloatArray) -> FloatArray:
        state = self._hand.state(q)  # the tick's one forward-kinematics pass (GraspController's too)
        # each fingertip rotation R times its reading (the object's force and moment on fingertip i, world),
        # R column-major as Pinocchio's SE3 hands it: the products numpy gives for pl.rotation @ f
        R = state.fingertip_rotations.transpose(0, 2, 1).copy().transpose(0, 2, 1)
        f = np.matmul(R, np.asarray(forces, dtype=float)[:, :, None])[:, :, 0]
        m = np.matmul(R, np.asarray(moments, dtype=float)[:, :, None])[:, :, 0]
        w = np.zeros(6)
        w[:3] = f.sum(axis=0)
        w[3:] = (m + cross(state.fingertip_positions - self._origin, f)).sum(axis=0)
        return w

    def _impedance(self, q: FloatArray, v: FloatArray) -> FloatArray:
        assert self.impedance is not None
        K, D, Kr, Dr = self.impedance
        state = self._hand.state(q)
        tips = state.fingertip_positions
        vel = state.fingertip_jacobians[:, :3] @ v
        k = len(tips)
        c = tips.sum(axis=0) / k  # (the numbers of tips.mean(axis=0))
        x, xd = c - self._c0, vel.sum(axis=0) / k
        theta = _kabsch(self._p0, tips - c)
        # omega: least squares of v_i - v_c = omega x r_i
        omega = np.linalg.lstsq(-_skew_rows(tips - c), (vel - xd).reshape(-1), rcond=None)[0]
        return np.concatenate([-(K * x + D * xd), -(Kr * theta + Dr * omega)])

    def _inertial(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Each fingertip's inertial wrench (k, 6), sensor frame, from v's finite difference."""
        pin, model, data = self._pin, self._hand.model, self._pin_data
        a = np.zeros_like(v) if self._v_prev is None else (v - self._v_prev) * self.control_rate
        pin.forwardKinematics(model, data, q, v, a)
        acc, alpha, omega = (np.empty((self._hand.n_fingers, 3)) for _ in range(3))
        for i, fid in enumerate(self._hand.fingertip_frame_ids):
            acc[i] = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL).linear
            alpha[i] = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).angular
            omega[i] = pin.getFrameVelocity(model, data, fid, pin.LOCAL).angular
        return inertial_wrench(*self._tip_inertial, acc, alpha, omega)

    def _condition(self, q: FloatArray, v: FloatArray, forces: FloatArray,
                   moments: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The readings with the bias removed, the inertia compensated, filtered and contact-tested."""
        x = np.concatenate([np.asarray(forces, dtype=float), np.asarray(moments, dtype=float)], axis=1)
        bias = self._bias.bias
        if bias.size:
            x -= bias
        if self.inertia_compensation:
            x += self._inertial(q, v)
        if self._lowpass.cutoff is not None:
            x = self._lowpass(x)
        if self._contact is not None:
            f = x[:, :3]
            on = self._contact(np.sqrt(np.einsum("ij,ij->i", f, f)))
            if not on.all():
                x[~on & np.isfinite(x).all(axis=1)] = 0.0  # (a non-finite reading goes on, to be flagged)
        return x[:, :3], x[:, 3:]

    def tick(self, q: FloatArray, v: FloatArray, forces: FloatArray, moments: FloatArray,
             acquiring: bool) -> tuple[FloatArray, bool]:
        if self._tare_left > 0 and acquiring:  # taring: no contact torques, the readings' mean is the bias
            self._tare_left -= 1
            try:
                self._bias.add(np.concatenate([forces, moments], axis=1))
            except Exception:  # noqa: BLE001 - never raise in the loop: this reading is not counted
                pass
            self._v_prev = np.array(v, dtype=float)
            return np.zeros(self._hand.nv), True
        if self._conditioned:
            try:
                forces, moments = self._condition(q, v, forces, moments)
                self.readings = (forces, moments)
            except Exception:  # noqa: BLE001 - never raise in the loop: GraspController judges the raw readings
                pass
            self._v_prev = np.array(v, dtype=float)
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
    """The paper's closed form per finger, capped at the torque limits, in graspopt's loop
    (:class:`PlannerController` with ``planner="law"``)."""
    return PlannerController(name, planner="law", **kwargs)


class JointImpedanceController:
    """A contact vector fixed at grasp time plus a joint PD to q0 (joint encoders only, no F/T).

    tau = T(q0) c + Kp (q0 - q) - Kd v, each joint clipped to [-L - g(q), L - g(q)] (L the
    hand's torque limits, g(q) the gravity compensation the loop adds), so that the motors
    receive at most their limits.

    Parameters
    ----------
    name : str
    contact_vector : callable
        ``contact_vector(scene) -> c``, the stacked local contact vector (Grasp layout) at the
        grasp configuration.
    gains : (Kp N*m/rad, Kd N*m*s/rad)
        The joint impedance, the same for every joint; (0, 0): constant torques.
    """

    def __init__(self, name: str, contact_vector: Any, gains: tuple[float, float]) -> None:
        kp, kd = (float(x) for x in gains)
        if not (np.isfinite(kp) and np.isfinite(kd) and kp >= 0 and kd >= 0):
            raise ValueError(f"gains={shown(gains)}: must be (Kp N*m/rad, Kd N*m*s/rad), finite and >= 0")
        self.name = name
        self.gains = (kp, kd)
        self._contact_vector_of = contact_vector
        self.tau = np.zeros(0)
        self.contact_vector_: FloatArray = np.zeros(0)

    def start(self, scene: Any) -> None:
        self.contact_vector_ = np.asarray(self._contact_vector_of(scene), dtype=float)
        self.tau = scene.hand.torque_map(scene.q0, scene.grasp) @ self.contact_vector_
        self._q0 = np.asarray(scene.q0, dtype=float).copy()
        self._hand = scene.hand
        self._limits = np.asarray(scene.hand.torque_limits, dtype=float)

    def limits_at(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The range (lo, hi) of this controller's command at q, N*m: the limits less g(q)."""
        g = self._hand.gravity_torques(q)
        return -self._limits - g, self._limits - g

    def tick(self, q: FloatArray, v: FloatArray, forces: FloatArray, moments: FloatArray,
             acquiring: bool) -> tuple[FloatArray, bool]:
        kp, kd = self.gains
        tau = self.tau + kp * (self._q0 - q) - kd * v
        try:
            lo, hi = self.limits_at(q)
        except Exception:  # noqa: BLE001 - never raise in the loop: the hand's own limits
            lo, hi = -self._limits, self._limits
        return np.clip(tau, lo, hi), True


def _static_plan(scene: Any) -> Any:
    from graspopt.force_planner import ForcePlanner

    planner = ForcePlanner(scene.grasp, hand=_planning_hand(scene), q=scene.q0)
    return planner.solve_checked(static_wrench(scene))


def _joint_gains(kp: float) -> tuple[float, float]:
    return (kp, JOINT_DAMPING_RATIO * kp)


def open_loop(kp: float | None = None) -> JointImpedanceController:
    """The min-max plan for the static load (the object's weight) at grasp time, plus a joint PD to q0.

    ``kp`` N*m/rad (Kd = 0.01 s * Kp; default :data:`TUNED`'s).
    """
    gains = _joint_gains(TUNED["open_loop"] if kp is None else kp)
    return JointImpedanceController("open_loop", lambda scene: _static_plan(scene).contact_vector, gains)


def constant_squeeze(level: float | None = None, kp: float | None = None) -> JointImpedanceController:
    """A balanced squeeze with joint impedance: every normal force at ``level`` N, projected back
    onto equilibrium with the static load (:func:`balanced_contact_vector`), fixed at grasp time.

    ``level`` default :data:`TUNED`'s; ``kp`` as :func:`open_loop`'s (default its tuned value).
    """
    level = TUNED["squeeze"] if level is None else level
    if not (isinstance(level, int | float) and np.isfinite(level) and level > 0):
        raise ValueError(f"value={shown(level)}: the squeeze's normal-force level must be a finite number > 0 (N)")
    gains = _joint_gains(TUNED["open_loop"] if kp is None else kp)
    return JointImpedanceController("squeeze", lambda scene: _squeezed(scene.grasp, static_wrench(scene),
                                                                       float(level)), gains)


def make_controller(name: str, *, value: float | None = None, backend: str | None = None) -> Any:
    """A controller by name (:data:`CONTROLLERS`); ``value``: a baseline's main gain
    (:data:`TUNING_GRID`), default its tuned value (:data:`TUNED`).

    The F/T baselines (``beta0``, ``analytic``, ``least_squares``) test contact as they were tuned, on
    the single 0.05 N threshold (``contact_band=None``); ``graspopt`` has :class:`PlannerController`'s
    defaults.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"controller={name!r}: must be one of {', '.join(CONTROLLERS)}")
    if name == "graspopt":
        return PlannerController("graspopt", backend=backend)
    x = float(TUNED[name] if value is None else value)
    if not (np.isfinite(x) and x > 0):
        raise ValueError(f"value={shown(value)}: {name}'s {TUNING_GRID[name][0]} must be a finite number > 0")
    impedance = tuple(x * k for k in DEFAULT_IMPEDANCE)
    if name == "beta0":
        threshold = PlannerController().threshold
        return PlannerController("beta0", beta=0.0, f_min=threshold, backend=backend, contact_band=None,
                                 impedance=impedance)  # type: ignore[arg-type]
    if name == "analytic":
        return AnalyticLawController(impedance=impedance, contact_band=None)
    if name == "least_squares":
        return PlannerController("least_squares", planner="least_squares", squeeze=x, contact_band=None)
    if name == "open_loop":
        return open_loop(x)
    return constant_squeeze(x)
