"""The multi-finger grasp loop: F/T readings -> contacts -> ForcePlanner -> joint torques.

:class:`GraspController` runs the paper's sensor-driven loop for every finger of a
hand at once: it estimates each contact from its fingertip reading
(:mod:`graspopt.sensing`), re-plans the grasp forces with a
:class:`graspopt.ForcePlanner` and returns the joint torques of the plan as a
:class:`GraspCommand`.  One tick runs the hand's forward kinematics once
(:class:`graspopt.robot.HandState`).  SI units: N, N*m, m, rad.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt import analytic
from graspopt._validate import finite_number as _finite
from graspopt._validate import real_or_why, shown
from graspopt.contact import Contact
from graspopt.layout import Layout
from graspopt.sensing import CapsuleTip, SphereTip
from graspopt.sensing.estimation import MAX_FRICTION_RATIO, default_moment_threshold, estimate_rows
from graspopt.status import ACCEPTED, DEADLINE

__all__ = ["GraspCommand", "GraspController"]

@dataclass(frozen=True)
class GraspCommand:
    """One tick of :class:`GraspController`.

    Attributes
    ----------
    joint_torques : (nv,) ndarray
        Torques to command, N*m: the plan's, or the last good ones on a flagged tick.
    plan : ForcePlan or None
        The tick's plan (None when planning was skipped).
    slip : (k,) bool ndarray
        The *measured* contact state of finger i is outside its limit surface.
    no_contact : (k,) bool ndarray
        Finger i's reading is below the sensing threshold: its last valid contact
        geometry was used.
    bad_reading : (k,) bool ndarray
        Finger i's reading was refused (non-finite, tangent force, pure moment...).
    infeasible : bool
        The planner found no plan (``reason`` says why); the last torques are held.  False when
        the planner ran out of its deadline (``deadline_missed``).
    crush_limited : bool
        No plan within F_crush (the planner's reason is ``"crush"``).
    held : bool
        The torques are the held last command, not this tick's plan.
    reason : str
        ``"ok"`` or why the tick is flagged.
    wrench : (6,) ndarray
        External wrench used for planning (given, or estimated from the readings), N, N*m.
    tick_time : float
        Wall time of the tick, s.
    deadline_missed : bool
        The planner's solve could not finish within its deadline (``ForcePlanner(deadline=...)``, plan
        status ``"deadline"``): the last good torques are held, ``reason`` saying so.
    """

    joint_torques: NDArray[np.float64]
    plan: Any
    slip: NDArray[np.bool_]
    no_contact: NDArray[np.bool_]
    bad_reading: NDArray[np.bool_]
    infeasible: bool
    crush_limited: bool
    held: bool
    reason: str
    wrench: NDArray[np.float64]
    tick_time: float
    deadline_missed: bool = False

    @property
    def ok(self) -> bool:
        """True when the tick planned normally and no finger flagged anything."""
        return not (self.held or self.slip.any() or self.no_contact.any() or self.bad_reading.any())


class GraspController:
    """Multi-finger sensor-driven grasp loop (the paper's loop, for every finger).

    Each :meth:`tick` takes the joint configuration and one fingertip F/T reading
    per finger (the wrench the object applies on the fingertip, in the fingertip
    frame, moment about its origin: docs/conventions.md), and

    1. estimates each contact (point, normal, f_n, f_t, torsion) with
       :func:`graspopt.sensing.estimate_contacts` on the finger's tip surface and
       maps it to the world frame with the fingertip placement (Pinocchio FK);
    2. flags slip where the measured state is outside the limit surface;
    3. estimates the external wrench from equilibrium, w = -sum_i [f_i; (p_i - o) x f_i + m_i n_i],
       unless one is given;
    4. re-plans with ``planner.solve(w, positions, normals, q=q)``
       (a :class:`graspopt.ForcePlanner` built on the same contacts), and
    5. returns the joint torques tau = T(q) c of the plan.

    It never raises inside the loop: bad readings, lost contacts, an infeasible
    plan, a plan the planner's deadline cut short (``deadline_missed``) or anything unexpected
    give a flagged :class:`GraspCommand` that holds the last good torques (zeros before the
    first).  The constructor validates.

    The constructor loads the tick's own compiled functions from numba's cache (it runs one tick
    with no finger in contact at the hand's ``q_home``, which plans nothing, then :meth:`reset`);
    the planner's are loaded by its first ``solve``.  So a loop that calls ``planner.solve`` once
    before it starts has no slow first tick (before: 24-45 ms on the Salisbury hand, against
    0.8 ms for the next tick).

    Parameters
    ----------
    hand : graspopt.robot.Hand
    planner : graspopt.ForcePlanner
        Built for a grasp with one contact per finger, in finger order (its
        contact parameters are used for the slip flags).
    tips : sequence of sensing tip surfaces, optional
        One per finger, in the fingertip frame; default a
        :class:`graspopt.sensing.SphereTip` of the finger's fingertip radius,
        centred at the frame origin (the model :meth:`Hand.grasp` uses).
    threshold : float, default 0.05
        Force below which a finger is taken to be out of contact, N.
    """

    def __init__(self, hand: Any, planner: Any, *, tips: Any = None, threshold: float = 0.05) -> None:
        self.hand = hand
        self.planner = planner
        self.contacts: tuple[Contact, ...] = tuple(planner.grasp.contacts)
        k = hand.n_fingers
        if len(self.contacts) != k:
            raise ValueError(f"planner has {len(self.contacts)} contacts for a hand with {k} fingers")
        if tips is None:  # one surface per distinct radius: the tick estimates each surface's fingers at once
            shared: dict[float, SphereTip] = {}
            tips = [shared.setdefault(float(r), SphereTip(radius=float(r))) for r in hand.fingertip_radii]
        self.tips = tuple(tips)
        if len(self.tips) != k:
            raise ValueError(f"tips: {len(self.tips)} surfaces for {k} fingers")
        self.threshold = _finite("threshold", threshold)
        if self.threshold <= 0:
            raise ValueError(f"threshold={shown(threshold)}: must be > 0 (N)")
        self.origin = np.array(planner.grasp.origin)
        # the fingers' slip margins, all at once (from the grasp: a planner need only have grasp and solve)
        self._layout = Layout.from_grasp(planner.grasp)
        # per distinct tip surface: its fingers, its no-contact moment threshold (estimate_contacts' default,
        # fixed: tips are immutable) and its ellipsoid map, all once, not every tick
        self._tip_rows = [
            (tip, np.array([i for i in range(k) if self.tips[i] == tip]), default_moment_threshold(tip, self.threshold),
             None if isinstance(tip, CapsuleTip) else tip.ellipsoid_map())
            for tip in dict.fromkeys(self.tips)]
        from graspopt.control import _tick  # numba, on first use

        self._world_contacts = _tick.world_contacts_compiled
        self._no_wrench = _tick.BAD | _tick.LOST  # the flags with which the wrench cannot be estimated
        lay = self._layout
        # the slip law's constants (Layout's), once; the tick's work arrays, reused every tick (not returned)
        self._law = (lay.offsets, lay.soft, lay.mu, lay.torsion, analytic.limit_surface_norm(lay.mu, lay.torsion))
        self._work = (np.empty(6), np.empty(lay.n_vars), np.empty(k))
        self._sensed = (np.empty((k, 3)), np.empty((k, 3)), np.empty(k, dtype=np.int8), np.empty(k),
                        np.empty((k, 3)), np.empty(k))
        self._positions = np.array([c.position for c in self.contacts])
        self._normals = np.array([c.normal for c in self.contacts])
        self._tau = np.zeros(hand.nv)
        q_home = getattr(hand, "q_home", None)
        if q_home is not None:  # numba loads the sensing and world-frame kernels now, not in the loop
            self.tick(q_home, np.zeros((k, 3)), np.zeros((k, 3)))  # (never raises; no contact: no plan)
            self.reset()

    def reset(self) -> None:
        """Forget the held torques and the last geometry (back to the planner's grasp)."""
        self._positions = np.array([c.position for c in self.contacts])
        self._normals = np.array([c.normal for c in self.contacts])
        self._tau = np.zeros(self.hand.nv)

    def _flagged(self, start: float, reason: str, k: int, *, bad: Any = None, wrench: Any = None,
                 infeasible: bool = False, crush: bool = False, plan: Any = None,
                 slip: Any = None, no_contact: Any = None, deadline_missed: bool = False) -> GraspCommand:
        z = np.zeros(k, dtype=bool)
        return GraspCommand(
            joint_torques=self._tau.copy(), plan=plan, slip=z if slip is None else slip,
            no_contact=z if no_contact is None else no_contact, bad_reading=z if bad is None else bad,
            infeasible=infeasible, crush_limited=crush, held=True, reason=reason,
            wrench=np.full(6, np.nan) if wrench is None else wrench, tick_time=time.perf_counter() - start,
            deadline_missed=deadline_missed)

    def tick(self, q: ArrayLike, forces: ArrayLike, moments: ArrayLike,
             wrench: ArrayLike | None = None) -> GraspCommand:
        """One control tick; see the class docstring.  Never raises."""
        start = time.perf_counter()
        k = len(self.contacts)
        try:
            return self._tick(start, q, forces, moments, wrench)
        except Exception as exc:  # noqa: BLE001 - the loop must not die; the flag says why
            return self._flagged(start, f"unexpected error: {type(exc).__name__}: {exc}", k,
                                 bad=np.ones(k, dtype=bool))

    def _tick(self, start: float, q: Any, forces: Any, moments: Any, wrench: Any) -> GraspCommand:
        k = len(self.contacts)
        # real numbers only (a dtype-kind test per array: _validate.real_or_why); else a flagged tick
        (q, why_q), (F, why_f), (M, why_m) = real_or_why(q), real_or_why(forces), real_or_why(moments)
        for name, why in (("q", why_q), ("forces", why_f), ("moments", why_m)):
            if why is not None:
                return self._flagged(start, f"{name} must be {why}", k, bad=np.ones(k, dtype=bool))
        q, F, M = q.reshape(-1), F.reshape(k, 3), M.reshape(k, 3)
        if q.shape != (self.hand.nq,) or not np.isfinite(q).all():
            return self._flagged(start, "bad joint configuration q", k, bad=np.ones(k, dtype=bool))
        # one batch estimate per distinct tip surface (the fingers usually share one), gathered per finger
        point_s, normal_s, status, f_n, f_t, m = sensed = self._sensed
        if len(self._tip_rows) == 1:
            tip, _, moment_threshold, ellipsoid = self._tip_rows[0]
            estimate_rows(tip, np.ascontiguousarray(F), np.ascontiguousarray(M), self.threshold, moment_threshold,
                          MAX_FRICTION_RATIO, ellipsoid, out=sensed)
        else:
            for tip, rows, moment_threshold, ellipsoid in self._tip_rows:
                point_s[rows], normal_s[rows], status[rows], f_n[rows], f_t[rows], m[rows] = estimate_rows(
                    tip, F[rows], M[rows], self.threshold, moment_threshold, MAX_FRICTION_RATIO, ellipsoid)
        # the tick's one forward-kinematics pass: the planner's torque map (solve(..., q=q)) and
        # hand.joint_torques below read this same state, which the hand keeps for q
        state = self.hand.state(q)
        # the fingers with a contact (the others take no part) to the world frame, their wrench, slip
        # margins and flags in one compiled call; the last valid geometry is kept for the others
        total, c, margins = self._work
        bad, lost, slip = np.empty(k, dtype=bool), np.empty(k, dtype=bool), np.empty(k, dtype=bool)
        flags = self._world_contacts(status, point_s, normal_s, f_n, f_t, m, state.fingertip_rotations,
                                     state.fingertip_positions, self.origin, *self._law, self._positions,
                                     self._normals, total, c, margins, bad, lost, slip)
        if wrench is None:
            if flags & self._no_wrench:
                return self._flagged(start, "cannot estimate the external wrench without every finger's reading",
                                     k, bad=bad, no_contact=lost, slip=slip)
            w = -total
        else:
            w, why = real_or_why(wrench)
            if why is not None:
                return self._flagged(start, f"wrench must be {why}", k, bad=bad, no_contact=lost, slip=slip)
            w = w.reshape(6)
        plan = self.planner.solve(w, self._positions, self._normals, q=q)
        if plan.status not in ACCEPTED:
            reason = str(plan.info.get("reason", plan.status))
            late = plan.status == DEADLINE  # (no plan in time: not a statement about the grasp)
            return self._flagged(start, f"no plan: {reason}", k, bad=bad, no_contact=lost, slip=slip, wrench=w,
                                 infeasible=not late, crush="crush" in reason, plan=plan, deadline_missed=late)
        tau = plan.joint_torques if plan.joint_torques is not None else self.hand.joint_torques(q, plan)
        self._tau = np.asarray(tau, dtype=float).copy()
        flagged = flags != 0
        return GraspCommand(
            joint_torques=self._tau.copy(), plan=plan, slip=slip, no_contact=lost, bad_reading=bad,
            infeasible=False, crush_limited=False, held=False,
            reason="ok" if not flagged else "planned; some fingers flagged", wrench=w,
            tick_time=time.perf_counter() - start)
