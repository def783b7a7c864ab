"""The paper's Fig. 7 finger-object simulation model and its disturbances.

Model
-----
Bicchi, Salisbury & Dario (ICRA 1989, section 4) reduce actuator, transmission
and finger to the actuator axis: one equivalent mass ``m_eq`` driven by the
actuator force F_A, touching the object through an equivalent stiffness
``k_eq`` and damping ``b_eq``.  The object is held fixed along the contact
normal by the other (passive) fingers.  With x the compression of the contact
(x > 0 pressing, m) and v = dx/dt:

    m_eq dv/dt = F_A(t) - f_n - b_act v,
    f_n = max(0, k_eq x + b_eq v)                       (unilateral contact)

``b_act`` is an optional viscous friction of the actuator/transmission.  The
tangential load f_t(t) on the object (gravity, inertial, external forces) is
the disturbance: the contact friction must carry it, and the contact slips
when the state (f_n, f_t, m) is outside the friction cone f_t <= mu f_n (or the
soft-finger limit surface, eq. 9).  Slip is flagged, not modelled: the
tangential motion of the object is not simulated, so f_t is imposed as given.

Integration
-----------
Fixed-step classical Runge-Kutta (RK4) at ``dt`` (default 0.5 ms, 2 kHz), F_A
held constant over each step (zero-order hold).  The controller
(:class:`graspopt.control.AdaptiveGrip`) is sampled every ``control_period``
(default 5 ms) on the sensed (f_n, f_t, m) at that instant; its command
reaches the actuator ``delay`` seconds later (default 10 ms), modelling the
"long cycling times" of the paper's message-passing architecture.  Both are
rounded to whole numbers of ``dt``.

Units are SI throughout.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from graspopt._validate import finite_number as _real
from graspopt._validate import nonnegative as _nonneg
from graspopt._validate import positive as _positive
from graspopt._validate import shown
from graspopt.control import AdaptiveGrip, GripCommand

__all__ = [
    "BandLimitedNoise",
    "Constant",
    "Disturbance",
    "Impulse",
    "Plant",
    "Ramp",
    "SimResult",
    "Sinusoid",
    "simulate",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- disturbances


class Disturbance:
    """A load history f(t) (N, or N*m for a moment), vectorised over t (s).

    Subclasses implement :meth:`__call__`; ``a + b`` sums two disturbances.
    Calling with a scalar returns a float, with an array an array of its shape.
    """

    def _eval(self, t: FloatArray) -> FloatArray:
        raise NotImplementedError

    def __call__(self, t: ArrayLike) -> FloatArray | float:
        arr = np.asarray(t, dtype=float)
        out = np.asarray(self._eval(arr), dtype=float)
        out = np.broadcast_to(out, arr.shape).copy() if out.shape != arr.shape else out
        return float(out) if out.ndim == 0 else out

    def __add__(self, other: Disturbance) -> Disturbance:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return _Sum(self, other)


@dataclass(frozen=True)
class _Sum(Disturbance):
    a: Disturbance
    b: Disturbance

    def _eval(self, t: FloatArray) -> FloatArray:
        return np.asarray(self.a(t), dtype=float) + np.asarray(self.b(t), dtype=float)


@dataclass(frozen=True)
class Constant(Disturbance):
    """f(t) = value (N) for t >= t0, 0 before."""

    value: float
    t0: float = 0.0

    def __post_init__(self) -> None:
        _real("value", self.value)
        _real("t0", self.t0)

    def _eval(self, t: FloatArray) -> FloatArray:
        return np.where(t >= self.t0, float(self.value), 0.0)


@dataclass(frozen=True)
class Impulse(Disturbance):
    """A rectangular pulse: f(t) = magnitude (N) for t0 <= t < t0 + width (s), else 0.

    A finite-width stand-in for an impulse of area ``magnitude * width`` (N s).
    """

    magnitude: float
    t0: float = 0.0
    width: float = 0.01

    def __post_init__(self) -> None:
        _real("magnitude", self.magnitude)
        _real("t0", self.t0)
        _positive("width", self.width)

    def _eval(self, t: FloatArray) -> FloatArray:
        on = (t >= self.t0) & (t < self.t0 + self.width)
        return np.where(on, float(self.magnitude), 0.0)


@dataclass(frozen=True)
class Ramp(Disturbance):
    """f(t) = slope (t - t0) for t >= t0 (0 before), saturating at ``limit`` (N).

    ``slope`` in N/s; ``limit`` None means no saturation (|f| grows without bound).
    """

    slope: float
    t0: float = 0.0
    limit: float | None = None

    def __post_init__(self) -> None:
        _real("slope", self.slope)
        _real("t0", self.t0)
        if self.limit is not None:
            _nonneg("limit", self.limit)

    def _eval(self, t: FloatArray) -> FloatArray:
        out = float(self.slope) * np.maximum(t - self.t0, 0.0)
        if self.limit is not None:
            out = np.clip(out, -float(self.limit), float(self.limit))
        return out


@dataclass(frozen=True)
class Sinusoid(Disturbance):
    """f(t) = offset + amplitude sin(2 pi frequency t + phase).

    ``amplitude`` and ``offset`` in N, ``frequency`` in Hz (> 0), ``phase`` in rad.
    """

    amplitude: float
    frequency: float
    offset: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        _real("amplitude", self.amplitude)
        _positive("frequency", self.frequency)
        _real("offset", self.offset)
        _real("phase", self.phase)

    def _eval(self, t: FloatArray) -> FloatArray:
        w = 2.0 * math.pi * float(self.frequency)
        return float(self.offset) + float(self.amplitude) * np.sin(w * t + float(self.phase))


@dataclass(frozen=True)
class BandLimitedNoise(Disturbance):
    """Band-limited random load: low-pass filtered Gaussian white noise.

    White noise sampled every ``sample_period`` on [0, duration] from
    ``numpy.random.default_rng(seed)`` is filtered by a zero-phase 4th-order
    Butterworth low-pass at ``cutoff`` (Hz), rescaled to standard deviation
    ``std`` (N) and shifted to ``mean`` (N); f(t) interpolates it linearly and
    holds the end values outside [0, duration].  Same seed, same history.

    Parameters
    ----------
    std : float
        Standard deviation of the filtered noise, N, >= 0.
    cutoff : float
        Low-pass cut-off frequency, Hz, > 0 and below the Nyquist frequency
        1 / (2 sample_period).
    duration : float
        Length of the generated history, s, > 0.
    seed : int
        Seed of the numpy Generator.
    mean : float, default 0
        Mean load, N (e.g. the object's weight share).
    sample_period : float, default 1e-3
        Sampling period of the underlying white noise, s.
    """

    std: float
    cutoff: float
    duration: float
    seed: int
    mean: float = 0.0
    sample_period: float = 1e-3
    _t: FloatArray = field(init=False, repr=False, compare=False)
    _f: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _nonneg("std", self.std)
        cutoff = _positive("cutoff", self.cutoff)
        duration = _positive("duration", self.duration)
        ts = _positive("sample_period", self.sample_period)
        _real("mean", self.mean)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ValueError(f"seed={shown(self.seed)}: must be an integer")
        if cutoff >= 0.5 / ts:
            raise ValueError(
                f"cutoff={shown(self.cutoff)}: must be below the Nyquist frequency {0.5 / ts} Hz"
            )
        n = int(math.ceil(duration / ts)) + 1
        t = np.arange(n) * ts
        rng = np.random.default_rng(int(self.seed))
        # Pad so that the zero-phase filter's edge transients fall outside [0, duration].
        pad = int(math.ceil(4.0 / (cutoff * ts)))
        white = rng.standard_normal(n + 2 * pad)
        sos = signal.butter(4, cutoff, btype="low", fs=1.0 / ts, output="sos")
        filtered = signal.sosfiltfilt(sos, white)[pad : pad + n]
        sd = float(np.std(filtered))
        scaled = filtered / sd * float(self.std) if sd > 0.0 else np.zeros(n)
        f = float(self.mean) + scaled
        t.flags.writeable = False
        f.flags.writeable = False
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_f", f)

    def _eval(self, t: FloatArray) -> FloatArray:
        return np.interp(t, self._t, self._f)


# --------------------------------------------------------------------------- plant


@dataclass(frozen=True)
class Plant:
    """The Fig. 7 equivalent system reduced to the actuator axis.

    Parameters
    ----------
    m_eq : float, default 0.2
        Equivalent mass of actuator rotor, transmission and finger, kg, > 0.
        A few hundred grams is typical of a tendon-driven finger (Salisbury hand).
    k_eq : float, default 3000
        Equivalent stiffness of transmission, finger and fingertip-object
        contact, N/m, > 0 (a compliant fingertip cover on a rigid object).
    b_eq : float, default 25
        Equivalent contact damping, N s/m, >= 0; with the defaults the
        contact mode has damping ratio b/(2 sqrt(k m)) ~ 0.5 at ~ 19 Hz.
    b_act : float, default 0
        Viscous friction of the actuator/transmission, N s/m, >= 0.
    """

    m_eq: float = 0.2
    k_eq: float = 3000.0
    b_eq: float = 25.0
    b_act: float = 0.0

    def __post_init__(self) -> None:
        _positive("m_eq", self.m_eq)
        _positive("k_eq", self.k_eq)
        _nonneg("b_eq", self.b_eq)
        _nonneg("b_act", self.b_act)

    def contact_force(self, x: float, v: float) -> float:
        """f_n = max(0, k_eq x + b_eq v), N."""
        return max(0.0, self.k_eq * x + self.b_eq * v)

    def derivative(self, x: float, v: float, f_a: float) -> tuple[float, float]:
        """(dx/dt, dv/dt) under the actuator force f_a (N)."""
        f_n = max(0.0, self.k_eq * x + self.b_eq * v)
        return v, (f_a - f_n - self.b_act * v) / self.m_eq

    def rk4_step(self, x: float, v: float, f_a: float, dt: float) -> tuple[float, float]:
        """One classical Runge-Kutta step of length dt (s) with f_a held."""
        k1x, k1v = self.derivative(x, v, f_a)
        k2x, k2v = self.derivative(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, f_a)
        k3x, k3v = self.derivative(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, f_a)
        k4x, k4v = self.derivative(x + dt * k3x, v + dt * k3v, f_a)
        return (
            x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        )


# --------------------------------------------------------------------------- simulation


@dataclass(frozen=True)
class SimResult:
    """Time series of one :func:`simulate` run (arrays of length n, SI units).

    Attributes
    ----------
    t : s.  x : compression, m.  v : compression rate, m/s.
    f_n : true contact normal force, N.  f_t : tangential load as generated
        (signed; its magnitude enters the law and the slip test), N.
        m : torsional moment, N*m.
    f_a : actuator force applied at each sample (after the delay), N.
    set_point : set-point of the command being applied, N.
    f_opt : the optimal trajectory f_n*(f_t(t), m(t)) on the true, undelayed
        load (the reference drawn in the paper's Fig. 8), N.
    margin : signed distance of the true state from the friction limit, N.
    slip : margin < 0 (the true state is outside the friction cone / limit surface).
    t_ctrl : control instants, s; ``commands`` the :class:`GripCommand` issued at each.
    """

    t: FloatArray
    x: FloatArray
    v: FloatArray
    f_n: FloatArray
    f_t: FloatArray
    m: FloatArray
    f_a: FloatArray
    set_point: FloatArray
    f_opt: FloatArray
    margin: FloatArray
    slip: NDArray[np.bool_]
    t_ctrl: FloatArray
    commands: tuple[GripCommand, ...] = field(repr=False)

    @property
    def slip_fraction(self) -> float:
        """Fraction of samples at which the contact slips."""
        return float(np.mean(self.slip)) if self.slip.size else 0.0

    @property
    def slip_events(self) -> int:
        """Number of slip onsets (rising edges of ``slip``; slipping at t[0] counts)."""
        s = self.slip.astype(np.int8)
        return int(np.count_nonzero(np.diff(s, prepend=0) == 1))

    @property
    def min_margin(self) -> float:
        """Smallest slip margin over the run, N (negative if it ever slipped)."""
        return float(np.min(self.margin))

    @property
    def rms_tracking_error(self) -> float:
        """RMS of f_n - f_opt, N: how far the closed loop is from the optimal trajectory."""
        return float(np.sqrt(np.mean((self.f_n - self.f_opt) ** 2)))


def _samples(name: str, value: float, dt: float, minimum: int) -> int:
    n = int(round(value / dt))
    if n < minimum:
        raise ValueError(
            f"{name}={shown(value)}: must be at least {minimum} integration step(s) of dt={shown(dt)} s"
        )
    return n


def simulate(
    grip: AdaptiveGrip,
    disturbance: Callable[[ArrayLike], ArrayLike],
    *,
    duration: float,
    plant: Plant | None = None,
    moment: Callable[[ArrayLike], ArrayLike] | None = None,
    dt: float = 5e-4,
    control_period: float = 5e-3,
    delay: float = 10e-3,
    x0: float | None = None,
    v0: float = 0.0,
) -> SimResult:
    """Simulate the Fig. 7 finger-object system under a tangential load.

    The grip is :meth:`~graspopt.control.AdaptiveGrip.reset` first, so a run is
    a deterministic function of its arguments.

    Parameters
    ----------
    grip : AdaptiveGrip
        Controller of the active finger (contact parameters and actuator law).
    disturbance : callable
        Tangential load f_t(t), N, vectorised over t (s): e.g. :class:`Sinusoid`.
    duration : float
        Simulated time, s, > 0.
    plant : Plant, optional
        Equivalent mass/stiffness/damping; default ``Plant()``.
    moment : callable, optional
        Torsional moment m(t), N*m, for a soft contact; default 0.
    dt : float, default 5e-4
        RK4 integration step, s.
    control_period : float, default 5e-3
        Controller sampling period, s (rounded to a multiple of dt, >= dt).
    delay : float, default 10e-3
        Sensing-to-actuation delay, s (rounded to a multiple of dt, >= 0).
    x0 : float, optional
        Initial compression, m.  Default: the static equilibrium at the initial
        set-point, x0 = f_n*(f_t(0), m(0)) / k_eq: the grasp has been acquired
        and balanced before t = 0.  Until the first command has passed the
        delay, the actuator applies the feedforward of that set-point.
    v0 : float, default 0
        Initial compression rate, m/s.

    Returns
    -------
    SimResult
    """
    if not isinstance(grip, AdaptiveGrip):
        raise ValueError(f"grip={grip!r}: must be an AdaptiveGrip")
    if not callable(disturbance):
        raise ValueError(f"disturbance={disturbance!r}: must be callable f_t(t)")
    if moment is not None and not callable(moment):
        raise ValueError(f"moment={moment!r}: must be callable m(t) or None")
    plant = Plant() if plant is None else plant
    if not isinstance(plant, Plant):
        raise ValueError(f"plant={plant!r}: must be a graspopt.sim.Plant")
    duration = _positive("duration", duration)
    dt = _positive("dt", dt)
    _nonneg("delay", delay)
    n_ctrl = _samples("control_period", _positive("control_period", control_period), dt, 1)
    n_delay = _samples("delay", delay, dt, 0)
    v0 = _real("v0", v0)

    grip.reset()
    n = int(round(duration / dt)) + 1
    t = np.arange(n, dtype=np.float64) * dt
    f_t = np.asarray(np.broadcast_to(disturbance(t), t.shape), dtype=float)
    m_t = (
        np.zeros(n)
        if moment is None
        else np.asarray(np.broadcast_to(moment(t), t.shape), dtype=float)
    )
    if not (np.all(np.isfinite(f_t)) and np.all(np.isfinite(m_t))):
        raise ValueError("disturbance/moment: must be finite over the simulated interval")

    contact = grip.contact
    rest = grip.optimal(float(f_t[0]), float(m_t[0]))[0]
    ctrl = grip.controller
    x = rest / plant.k_eq if x0 is None else _real("x0", x0)
    v = v0
    f_a = ctrl.saturate(ctrl.feedforward(rest))
    sp = rest
    pending: deque[tuple[int, float, float]] = deque()

    xs = np.empty(n)
    vs = np.empty(n)
    fns = np.empty(n)
    fas = np.empty(n)
    sps = np.empty(n)
    t_ctrl: list[float] = []
    commands: list[GripCommand] = []
    ft_list = f_t.tolist()
    m_list = m_t.tolist()
    for i in range(n):
        f_n = plant.contact_force(x, v)
        if i % n_ctrl == 0:
            cmd = grip.step(f_n, ft_list[i], m_list[i])
            t_ctrl.append(float(t[i]))
            commands.append(cmd)
            pending.append((i + n_delay, cmd.command, cmd.set_point))
        while pending and pending[0][0] <= i:
            _, f_a, sp = pending.popleft()
        xs[i], vs[i], fns[i], fas[i], sps[i] = x, v, f_n, f_a, sp
        x, v = plant.rk4_step(x, v, f_a, dt)

    margin = contact.slip_margin(fns, f_t, m_t)
    f_opt = grip.trajectory(f_t, m_t)
    return SimResult(
        t=t,
        x=xs,
        v=vs,
        f_n=fns,
        f_t=f_t,
        m=m_t,
        f_a=fas,
        set_point=sps,
        f_opt=f_opt,
        margin=np.asarray(margin, dtype=float),
        slip=np.asarray(margin, dtype=float) < 0.0,
        t_ctrl=np.asarray(t_ctrl),
        commands=tuple(commands),
    )
