"""The closed loop in MuJoCo: physics at 2 kHz, a controller at its own rate, with delay.

:func:`simulate` runs one controller on a :class:`~graspopt.physics.scene.PhysicsScene`:

1. *acquisition* (``settle`` seconds before t = 0): the object is held at its initial
   pose while the controller runs on the readings with the known static load, so that
   the fingertips press in to their planned forces;
2. at t = 0 the object is released; every control tick (``control_rate`` Hz) reads the
   fingertip F/T sensors and the joint state, runs the controller, and adds the fingers'
   gravity compensation from Pinocchio (:meth:`Hand.gravity_torques`); the torques act
   ``delay`` ticks later (one tick: the command computed from the readings at t_k acts
   from t_(k+1));
3. each physics step applies the disturbance wrench on the object (``xfrc_applied``,
   world frame, at its centre of mass) and integrates each contact's slip: the speed of
   the object's material point at MuJoCo's contact point relative to the fingertip's,
   its part tangent to the contact, integrated over time (rolling does not count, sliding
   and creep do).

Recorded per tick: object drift from its pose at release (relative to the palm, which is
the fixed world frame), slip, MuJoCo's contact forces, the commanded torques against the
limits, the sensing estimate's error against MuJoCo's contact (point, force, torsion), the
controller's wall time; a drop ends the run.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import nonnegative, positive, shown, whole_number
from graspopt.physics._contacts import ContactReader
from graspopt.physics.assets import mujoco_warnings
from graspopt.sim import BandLimitedNoise, Disturbance, Sinusoid

__all__ = [
    "DROP_DISTANCE",
    "ObjectWrench",
    "SimulationResult",
    "band_limited_wrench",
    "simulate",
    "vertical_sinusoid",
]

FloatArray = NDArray[np.float64]

#: The object counts as dropped when it has moved this far from its pose at release, m,
#: or when fewer than two fingertips touch it.
DROP_DISTANCE = 0.02


@dataclass(frozen=True)
class ObjectWrench:
    """A 6-D disturbance wrench on the object, one :class:`graspopt.sim.Disturbance` per axis.

    ``channels`` maps an axis (0-2 force x, y, z in N; 3-5 moment x, y, z in N*m, world
    frame, about the object's centre of mass) to a Disturbance (Impulse, Ramp, Sinusoid,
    BandLimitedNoise, Constant or a sum); missing axes are zero.
    """

    channels: dict[int, Disturbance] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        for axis, d in self.channels.items():
            if axis not in range(6):
                raise ValueError(f"channels: axis {shown(axis)} must be 0-5 (fx, fy, fz, mx, my, mz)")
            if not isinstance(d, Disturbance):
                raise ValueError(f"channels[{axis}]={d!r}: must be a graspopt.sim.Disturbance")

    def __call__(self, t: float) -> FloatArray:
        return self.sample(np.array([float(t)]))[0]

    def sample(self, t: ArrayLike) -> FloatArray:
        """The wrench at each of the times ``t`` (s), shape (n, 6) (vectorised per channel)."""
        ts = np.asarray(t, dtype=float).reshape(-1)
        w = np.zeros((ts.size, 6))
        for axis, d in self.channels.items():
            w[:, axis] = np.asarray(d(ts), dtype=float).reshape(-1)
        return w


def vertical_sinusoid(amplitude: float = 3.0, frequency: float = 4.0) -> ObjectWrench:
    """Scene A's disturbance: a vertical force amplitude * sin(2 pi f t), N (default 3 N at 4 Hz)."""
    return ObjectWrench({2: Sinusoid(amplitude=amplitude, frequency=frequency)},
                        label=f"{amplitude:g} N vertical sinusoid at {frequency:g} Hz")


def band_limited_wrench(force_rms: float = 2.0, moment_rms: float = 0.02, *, duration: float = 10.0,
                        cutoff: float = 5.0, seed: int = 0, per_axis: bool = False) -> ObjectWrench:
    """Scene B's disturbance: a band-limited random force and moment (rms in N, N*m).

    Six independent :class:`graspopt.sim.BandLimitedNoise` channels (4th-order Butterworth
    at ``cutoff`` Hz, seeds ``seed`` .. ``seed + 5``), each rescaled over ``duration``.  The
    rms values are those of the force and moment *vectors* (each axis gets rms / sqrt(3)),
    or, with ``per_axis``, of each axis.
    """
    scale = 1.0 if per_axis else 1.0 / math.sqrt(3.0)
    ch: dict[int, Disturbance] = {
        a: BandLimitedNoise(std=(force_rms if a < 3 else moment_rms) * scale, cutoff=cutoff,
                            duration=duration, seed=seed + a) for a in range(6)}
    kind = "per axis" if per_axis else "vector"
    return ObjectWrench(ch, label=f"band-limited random wrench, {force_rms:g} N / {moment_rms:g} N*m rms "
                                  f"({kind}), {cutoff:g} Hz")


def _rotation_angle(R: FloatArray) -> FloatArray:
    """The angle of each rotation matrix R (..., 3, 3), rad."""
    return np.arccos(np.clip(0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0))


@dataclass
class SimulationResult:
    """One closed-loop run (arrays per control tick after release; SI units).

    Attributes
    ----------
    controller, scene : str
        Labels.
    t : (n,) ndarray
        Tick times, s.
    drift : (n,) ndarray
        Distance of the object's centre from its position at release, m.
    rotation : (n,) ndarray
        Object rotation since release, rad.
    slip : (n, k) ndarray
        Cumulative slip distance of each contact, m.
    normal_force, tangential_force, torsion : (n, k) ndarrays
        MuJoCo's contact forces (what each finger applies on the object), N and N*m.
    torques : (n, nv) ndarray
        Commanded joint torques (controller + gravity compensation), N*m.
    torque_use : (n,) ndarray
        max_j |tau_j| / limit_j of the command (> 1: the motor clips).
    estimate_point_error, estimate_force_error, estimate_torsion_error : (n, k) ndarrays
        Sensing estimate (graspopt.sensing on the tared readings) against MuJoCo's contact:
        point distance (m), force difference norm (N), torsion difference (N*m); NaN where
        either has no contact.
    in_contact : (n, k) bool ndarray
        MuJoCo reports the contact.
    ok : (n,) bool ndarray
        The controller's tick was not flagged.
    tick_time : (n,) ndarray
        Wall time of the controller call, s.
    dropped : bool
    drop_time : float or None
    duration : float
        Requested simulated time, s.
    params : dict
        Rates, delay, disturbance label, wall time.
    flags : list of str
        MuJoCo's warnings during the run (``"MuJoCo: ..."``: an unstable simulation, whose state
        MuJoCo then resets, a full contact buffer, a bad control); the first one stops the run
        and the run does not count as held.
    stop_time : float or None
        When a warning stopped the run, s (negative: during the acquisition).
    """

    controller: str
    scene: str
    t: FloatArray
    drift: FloatArray
    rotation: FloatArray
    slip: FloatArray
    normal_force: FloatArray
    tangential_force: FloatArray
    torsion: FloatArray
    torques: FloatArray
    torque_use: FloatArray
    estimate_point_error: FloatArray
    estimate_force_error: FloatArray
    estimate_torsion_error: FloatArray
    in_contact: NDArray[np.bool_]
    ok: NDArray[np.bool_]
    tick_time: FloatArray
    dropped: bool
    drop_time: float | None
    duration: float
    params: dict[str, Any] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)
    stop_time: float | None = None

    # ------------------------------------------------------------------ figures
    @property
    def max_drift(self) -> float:
        """Largest object drift over the run, m (inf when dropped)."""
        return math.inf if self.dropped else float(self.drift.max(initial=0.0))

    @property
    def max_slip(self) -> float:
        """Largest total slip of any contact, m."""
        return float(self.slip[-1].max()) if len(self.t) else 0.0

    @property
    def max_torque_use(self) -> float:
        """Largest |tau_j| / limit_j commanded (<= 1: within the limits throughout)."""
        return float(self.torque_use.max(initial=0.0))

    @property
    def mean_normal_force(self) -> FloatArray:
        """Each finger's mean normal force over the run, N (k,)."""
        return self.normal_force.mean(axis=0) if len(self.t) else np.zeros(self.slip.shape[1])

    @property
    def held(self) -> bool:
        """Not dropped, and MuJoCo did not warn (an unstable run holds nothing)."""
        return not self.dropped and not self.flags

    def estimate_errors(self) -> dict[str, float]:
        """Median and max of the sensing estimate's error against MuJoCo's contacts."""
        out: dict[str, float] = {}
        for key, arr in (("point_m", self.estimate_point_error), ("force_N", self.estimate_force_error),
                         ("torsion_Nm", self.estimate_torsion_error)):
            vals = np.abs(arr[np.isfinite(arr)])
            out[f"{key}_median"] = float(np.median(vals)) if vals.size else math.nan
            out[f"{key}_max"] = float(vals.max()) if vals.size else math.nan
        return out

    def summary(self) -> dict[str, Any]:
        """The run's figures (JSON-ready; inf drift of a drop is None)."""
        drift = self.max_drift
        return {
            "controller": self.controller, "scene": self.scene, "held": self.held,
            "drop_time_s": self.drop_time, "simulated_s": float(self.t[-1]) if len(self.t) else 0.0,
            "max_drift_m": None if math.isinf(drift) else drift,
            "final_drift_m": float(self.drift[-1]) if len(self.t) else 0.0,
            "max_rotation_rad": float(self.rotation.max(initial=0.0)),
            "max_slip_m": self.max_slip, "slip_m": self.slip[-1].tolist() if len(self.t) else [],
            "max_torque_use": self.max_torque_use, "torques_within_limits": self.max_torque_use <= 1.0 + 1e-9,
            "mean_normal_force_N": self.mean_normal_force.tolist(),
            "flagged_ticks": int((~self.ok).sum()),
            "tick_time_median_s": float(np.median(self.tick_time)) if len(self.t) else math.nan,
            "tick_time_p99_s": float(np.percentile(self.tick_time, 99)) if len(self.t) else math.nan,
            "estimate_error": self.estimate_errors(),
            "flags": list(self.flags), "stop_time_s": self.stop_time,
            **{k: v for k, v in self.params.items() if k != "wall_s"},
            "wall_s": self.params.get("wall_s"),
        }

    def to_json(self, *, series: bool = False, indent: int | None = 2) -> str:
        """The summary as strict JSON (``series``: also the per-tick time series)."""
        out = self.summary()
        if series:
            out["series"] = {"t": self.t.tolist(), "drift": self.drift.tolist(), "slip": self.slip.tolist(),
                             "normal_force": self.normal_force.tolist(), "torque_use": self.torque_use.tolist()}
        return json.dumps(_jsonable(out), indent=indent)

    def verdict(self) -> str:
        """One line: held, dropped or unstable, drift, slip, torques."""
        if self.flags:
            return (f"UNSTABLE at t = {self.stop_time:.4f} s ({self.controller}): the run stopped at "
                    f"{self.flags[0]}")
        if self.dropped:
            return (f"DROPPED at t = {self.drop_time:.3f} s ({self.controller}); "
                    f"max slip before {self.max_slip * 1e3:.2f} mm")
        return (f"HELD ({self.controller}): max drift {self.max_drift * 1e3:.3f} mm, max contact slip "
                f"{self.max_slip * 1e3:.3f} mm, torques {'within' if self.max_torque_use <= 1 else 'OVER'} "
                f"limits (max use {self.max_torque_use:.0%})")

    def table(self) -> str:
        """Per-contact table: slip, mean / max normal force, estimate error."""
        lines = [f"{'contact':>7} {'slip [mm]':>10} {'mean f_n [N]':>12} {'max f_n [N]':>11} "
                 f"{'est. point err [mm]':>19} {'est. force err [N]':>18}"]
        for i in range(self.slip.shape[1]):
            pe = self.estimate_point_error[:, i]
            fe = self.estimate_force_error[:, i]
            pe_s = f"{np.nanmedian(pe) * 1e3:19.3f}" if np.isfinite(pe).any() else f"{'-':>19}"
            fe_s = f"{np.nanmedian(fe):18.4f}" if np.isfinite(fe).any() else f"{'-':>18}"
            lines.append(f"{i:>7} {self.slip[-1, i] * 1e3 if len(self.t) else 0:10.4f} "
                         f"{self.mean_normal_force[i]:12.3f} {self.normal_force[:, i].max(initial=0):11.3f} "
                         f"{pe_s} {fe_s}")
        return "\n".join(lines)

    def plot(self, axes: Sequence[Any] | None = None) -> Any:
        """Drift, slip and torque use against time (three axes); returns the figure."""
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        else:
            fig = axes[0].figure
        axes[0].plot(self.t, self.drift * 1e3, label=self.controller)
        axes[0].set_ylabel("drift [mm]")
        axes[1].plot(self.t, self.slip.max(axis=1) * 1e3, label=self.controller)
        axes[1].set_ylabel("max contact slip [mm]")
        axes[2].plot(self.t, self.torque_use, label=self.controller)
        axes[2].axhline(1.0, color="k", lw=0.8, ls="--")
        axes[2].set_ylabel("torque / limit [-]")
        axes[2].set_xlabel("t [s]")
        axes[0].legend(loc="upper left", fontsize=8)
        axes[0].set_title(self.scene)
        return fig


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _sensing_errors(scene: Any, q: FloatArray, forces: FloatArray, moments: FloatArray, truth: Any
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The sensing estimate's error against MuJoCo's contacts ``truth`` (a MujocoContact or the loop's
    ContactReader): point distance (m), force difference norm (N), torsion difference (N*m) per
    fingertip; NaN where either has no contact.  One estimate_contacts call per fingertip radius."""
    from graspopt import sensing

    k = scene.n_fingers
    pe, fe, te = (np.full(k, np.nan) for _ in range(3))
    touching = np.flatnonzero(truth.in_contact)
    if not touching.size:
        return pe, fe, te
    state = scene.hand.state(q)
    radii = np.asarray(scene.hand.fingertip_radii, dtype=float)[touching]
    for r in np.unique(radii):
        rows = touching[radii == r]
        est = sensing.estimate_contacts(sensing.SphereTip(radius=float(r)), forces[rows], moments[rows],
                                        threshold=0.05)
        seen = est.valid & est.in_contact
        rows, R, p = rows[seen], state.fingertip_rotations[rows[seen]], state.fingertip_positions[rows[seen]]
        point = p + np.einsum("kij,kj->ki", R, est.point[seen])
        normal = np.einsum("kij,kj->ki", R, est.normal[seen])
        force = np.einsum("kij,kj->ki", R, est.normal_force[seen, None] * est.normal[seen]
                          + est.tangential_force[seen])
        pe[rows] = np.linalg.norm(point - truth.point[rows], axis=1)
        fe[rows] = np.linalg.norm(force - truth.force[rows], axis=1)
        te[rows] = est.torsion[seen] * np.einsum("ki,ki->k", normal, truth.normal[rows]) - truth.torsion[rows]
    return pe, fe, te


def _pair(name: str, value: Any) -> tuple[float, float]:
    """(force N, moment N*m), each finite and >= 0 (simulate's ft_noise, ft_bias)."""
    try:
        f, mo = value
    except (TypeError, ValueError):
        raise ValueError(f"{name}={shown(value)}: must be a pair (force N, moment N*m)") from None
    return (nonnegative(f"{name}[0]", f, "N"), nonnegative(f"{name}[1]", mo, "N*m"))


def simulate(
    scene: Any,
    controller: Any,
    *,
    duration: float = 1.0,
    control_rate: float = 500.0,
    delay: int = 1,
    disturbance: ObjectWrench | Callable[[float], ArrayLike] | None = None,
    settle: float = 0.1,
    gravity_compensation: bool = True,
    drop_distance: float = DROP_DISTANCE,
    progress: bool = False,
    sensing_error_every: int = 5,
    label: str | None = None,
    ft_noise: tuple[float, float] = (0.0, 0.0),
    ft_bias: tuple[float, float] = (0.0, 0.0),
    noise_seed: int = 0,
) -> SimulationResult:
    """Run ``controller`` on ``scene`` in closed loop (module docstring).

    Parameters
    ----------
    scene : PhysicsScene
        Reset here (hand at q0, object at its initial pose).
    controller : a :mod:`graspopt.physics.controllers` controller
    duration : float
        Simulated time after release, s.
    control_rate : float
        Controller rate, Hz (a hand's loop: 200-1000); a whole number of physics steps per tick.
    delay : int
        Ticks between reading the sensors and the torques acting (>= 0).
    disturbance : ObjectWrench or callable t -> (6,), optional
        External wrench on the object besides gravity, world frame, N and N*m.
    settle : float
        Grasp acquisition before release, s (the object held still).
    gravity_compensation : bool
        Add the fingers' gravity torques from Pinocchio to every command.
    drop_distance : float
        Drift (m) at which the object counts as dropped; the run stops there.
    progress : bool
        A tqdm bar over the ticks.
    sensing_error_every : int
        Compare the sensing estimate with MuJoCo's contacts every this many ticks.
    label : str, optional
        Scene label in the result.
    ft_noise : (force_sd N, moment_sd N*m)
        White Gaussian noise added to every axis of each fingertip F/T reading the controller
        gets, every tick (acquisition included), standard deviations; (0, 0): exact readings.
        The recorded sensing error (``estimate_*_error``) is that of the exact readings.
    ft_bias : (force_bias N, moment_bias N*m)
        A constant offset of each sensor's readings: a random direction per sensor, drawn once
        from ``noise_seed``, of these norms.
    noise_seed : int
        Seed of the noise and the bias directions (the same seed, the same readings).

    Returns
    -------
    SimulationResult
    """
    import mujoco

    duration = positive("duration", duration, "s")
    control_rate = positive("control_rate", control_rate, "Hz")
    if not (isinstance(delay, int) and not isinstance(delay, bool) and delay >= 0):
        raise ValueError(f"delay={shown(delay)}: must be an integer number of ticks >= 0")
    settle = nonnegative("settle", settle, "s")
    drop_distance = positive("drop_distance", drop_distance, "m")
    if not (isinstance(sensing_error_every, int) and not isinstance(sensing_error_every, bool)
            and sensing_error_every >= 0):
        raise ValueError(f"sensing_error_every={shown(sensing_error_every)}: must be an integer number of ticks "
                         ">= 0 (0: never)")
    noise_sd = _pair("ft_noise", ft_noise)
    bias_norm = _pair("ft_bias", ft_bias)
    noise_seed = whole_number("noise_seed", noise_seed)
    dt = scene.timestep
    sub = int(round(1.0 / (control_rate * dt)))
    if sub < 1 or abs(sub * dt * control_rate - 1.0) > 1e-6:
        raise ValueError(f"control_rate={shown(control_rate)}: must give a whole number of physics steps "
                         f"of {dt:g} s per tick (e.g. 200, 250, 500, 1000 Hz)")
    period = sub * dt
    n_ticks = int(round(duration / period))
    n_settle = int(round(settle / period))
    m, d = scene.model, scene.data
    hand = scene.hand
    k, nv = scene.n_fingers, hand.nv
    limits = np.asarray(hand.torque_limits, dtype=float)
    dist = disturbance if disturbance is not None else (lambda t: np.zeros(6))
    rng = np.random.default_rng(noise_seed)
    bias_f, bias_m = (b * u / np.linalg.norm(u, axis=1, keepdims=True)
                      for b, u in zip(bias_norm, (rng.standard_normal((k, 3)), rng.standard_normal((k, 3))),
                                      strict=True))
    noisy = bool(noise_sd[0] or noise_sd[1] or bias_norm[0] or bias_norm[1])
    history = None
    if isinstance(disturbance, ObjectWrench):  # the whole run's wrench at once (one call per step is slow)
        history = disturbance.sample(np.arange(n_ticks * sub) * dt)
    with mujoco_warnings() as caught:  # MuJoCo's warnings become the result's flags, not stderr
        scene.reset()
        if gravity_compensation:  # the hand holds its own weight before the grasp starts
            scene.set_torques(hand.gravity_torques(scene.q0))
            mujoco.mj_forward(m, d)
        controller.start(scene)
        a = scene.object_qpos
        obj_qpos0 = d.qpos[a:a + 7].copy()
        dof = scene.object_dof
        # views into MuJoCo's data, taken once: the object's free joint, its applied wrench, its pose
        obj_qpos, obj_qvel = d.qpos[a:a + 7], d.qvel[dof:dof + 6]
        obj_wrench = d.xfrc_applied[scene.object_body]
        obj_xpos, obj_xmat = d.xpos[scene.object_body], d.xmat[scene.object_body]
        contacts = ContactReader(scene)  # every step's contacts, read into its arrays

        rec_t = np.zeros(n_ticks)
        drift = np.zeros(n_ticks)
        R_obj = np.zeros((n_ticks, 9))
        slip_rec = np.zeros((n_ticks, k))
        f_n = np.zeros((n_ticks, k))
        force = np.zeros((n_ticks, k, 3))
        normal = np.zeros((n_ticks, k, 3))
        tors = np.zeros((n_ticks, k))
        torques = np.zeros((n_ticks, nv))
        pe, fe, te = (np.full((n_ticks, k), np.nan) for _ in range(3))
        touching = np.zeros((n_ticks, k), dtype=bool)
        ok = np.ones(n_ticks, dtype=bool)
        tick_time = np.zeros(n_ticks)
        slip = np.zeros(k)
        queue: deque[FloatArray] = deque()
        dropped, drop_time = False, None
        p_ref, R_ref = scene.object_pose()
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=n_ticks, desc=f"simulate {controller.name}", unit="tick", leave=False)
        wall0 = time.perf_counter()
        n_done = 0
        stop_time = None if not caught else -n_settle * period  # MuJoCo warned at the initial state
        for tick in range(-n_settle, n_ticks) if not caught else ():
            acquiring = tick < 0
            t = tick * period
            q, v = scene.hand_state()
            F, M = scene.sensor_readings()
            if noisy:
                F = F + bias_f + noise_sd[0] * rng.standard_normal((k, 3))
                M = M + bias_m + noise_sd[1] * rng.standard_normal((k, 3))
            start = time.perf_counter()
            tau_c, tick_ok = controller.tick(q, v, F, M, acquiring)
            elapsed = time.perf_counter() - start
            tau = np.asarray(tau_c, dtype=float) + (hand.gravity_torques(q) if gravity_compensation else 0.0)
            queue.append(tau)
            applied = queue.popleft() if len(queue) > delay else None
            if applied is not None:
                scene.set_torques(applied)
            for s in range(sub):
                ts = t + s * dt
                if acquiring:
                    obj_qpos[:] = obj_qpos0
                    obj_qvel[:] = 0.0
                    obj_wrench[:] = 0.0
                elif history is not None:
                    obj_wrench[:] = history[tick * sub + s]
                else:
                    obj_wrench[:] = np.asarray(dist(ts), dtype=float)
                mujoco.mj_step(m, d)
                if caught:  # MuJoCo warned: its state is not the simulation's any more (it resets an unstable one)
                    break
                if acquiring:
                    continue
                contacts.read()
                contacts.add_slip(slip, dt)
            if caught:
                stop_time = float(ts + dt)
                break
            if acquiring:
                if tick == -1:
                    p_ref, R_ref = scene.object_pose()
                continue
            # record the state at the end of this tick's interval (the contacts: the last step's)
            j = tick
            rec_t[j] = t + period
            drift[j] = float(np.linalg.norm(obj_xpos - p_ref))
            R_obj[j] = obj_xmat
            slip_rec[j] = slip
            f_n[j] = contacts.normal_force
            force[j] = contacts.force
            normal[j] = contacts.normal
            tors[j] = contacts.torsion
            torques[j] = tau
            touching[j] = contacts.in_contact
            ok[j] = tick_ok
            tick_time[j] = elapsed
            if sensing_error_every and j % sensing_error_every == 0:
                q_now, _ = scene.hand_state()
                F_now, M_now = scene.sensor_readings()
                pe[j], fe[j], te[j] = _sensing_errors(scene, q_now, F_now, M_now, contacts)
            n_done = j + 1
            if bar is not None:
                bar.update(1)
            if drift[j] > drop_distance or np.count_nonzero(touching[j]) < 2:
                dropped, drop_time = True, float(rec_t[j])
                break
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - wall0
    sl = slice(0, n_done)
    # the figures of each recorded tick, at once: rotation since release, tangential force, torque use
    rotation = _rotation_angle(np.matmul(R_ref.T, R_obj[sl].reshape(-1, 3, 3)))
    f_t = np.linalg.norm(force[sl] - f_n[sl, :, None] * np.nan_to_num(normal[sl]), axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        use = np.max(np.where(np.isfinite(limits), np.abs(torques[sl]) / limits, 0.0), axis=1)
    label = label or f"{hand.name}, {type(scene.obj).__name__.lower()} {scene.mass * 1e3:g} g"
    dist_label = getattr(disturbance, "label", "" if disturbance is None else "custom")
    return SimulationResult(
        controller=controller.name, scene=label, t=rec_t[sl], drift=drift[sl], rotation=rotation,
        slip=slip_rec[sl], normal_force=f_n[sl], tangential_force=f_t, torsion=tors[sl],
        torques=torques[sl], torque_use=use, estimate_point_error=pe[sl], estimate_force_error=fe[sl],
        estimate_torsion_error=te[sl], in_contact=touching[sl], ok=ok[sl], tick_time=tick_time[sl],
        dropped=dropped, drop_time=drop_time, duration=float(duration),
        params={"control_rate_hz": float(control_rate), "physics_rate_hz": 1.0 / dt, "delay_ticks": delay,
                "settle_s": float(settle), "disturbance": dist_label, "ft_noise": list(noise_sd),
                "ft_bias": list(bias_norm), "noise_seed": noise_seed, "wall_s": wall},
        flags=[f"MuJoCo: {w}" for w in caught], stop_time=stop_time,
    )
