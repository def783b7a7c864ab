"""The paper's section 4 simulations: Fig. 8 (sinusoid) and Fig. 9 (random load).

Bicchi, Salisbury & Dario (ICRA 1989) simulate "a possible robotic hand"
without giving its numbers, so the parameters below are chosen to be plausible
for a tendon-driven finger such as the Salisbury hand's, and to exhibit the
paper's point: the control loop lags the optimal trajectory, and a
conservative dependability figure alpha/beta absorbs the lag.

Parameters (all SI)
-------------------
Plant (:data:`HAND_PLANT`)
    m_eq = 0.2 kg (actuator rotor, cable and phalanges reduced to the actuator
    axis: a few hundred grams), k_eq = 3000 N/m (a compliant fingertip cover:
    1 N compresses it by 0.33 mm), b_eq = 25 N s/m (damping ratio ~ 0.5 of the
    ~ 19 Hz contact mode).
Contact (:func:`hand_contact`)
    point contact, mu = 0.4 (steel or rubber on a slick object), F_nom = 1.5 N
    (a light precision grasp), F_crush = 15 N (a fragile object), F_min = 0.05 N
    (sensor noise threshold).
Control loop
    K_p = 0.4 (:data:`graspopt.control.DEFAULT_GAIN`), actuator saturation
    [0, 20] N, feedforward = set-point; controller sampled every 5 ms and its
    command applied 10 ms later: the "long cycling times" of the paper's
    sensor-based control, which ran at the top of a message-passing hierarchy.
Integration
    RK4 at 0.5 ms (:func:`graspopt.sim.simulate`).

alpha/beta
----------
alpha weighs |f_n - F_nom| (N) and beta the inverse slip distance (1/N), so
with eps dimensionless alpha is in 1/N, beta in N and alpha/beta in 1/N^2.
Here alpha = 1 /N and beta = 1 / (alpha/beta) N; alpha/beta = inf means
beta = 0 (total confidence in mu, set-point on the slip line).  The set-point
then keeps the state sqrt(beta/alpha) sqrt(sin phi) N away from the slip line,
i.e. f_n* exceeds f_t/mu by sqrt(beta/alpha)/sqrt(sin phi): 0.82 N for
alpha/beta = 4 and 0.37 N for alpha/beta = 20 with mu = 0.4.

Disturbances
------------
Fig. 8: f_t(t) = 1.5 sin(2 pi 1 t) N over 4 s (peaks at f_t/mu = 3.75 N,
rates of change of the optimal trajectory up to 24 N/s).
Fig. 9: band-limited random load, mean 0.8 N, standard deviation 0.5 N,
4th-order Butterworth cut-off 3 Hz, over 6 s, seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspopt._validate import shown
from graspopt.contact import Contact
from graspopt.control import DEFAULT_GAIN, AdaptiveGrip, NormalForceController
from graspopt.sim import BandLimitedNoise, Disturbance, Plant, SimResult, Sinusoid, simulate

__all__ = [
    "CONTROL_PERIOD",
    "DELAY",
    "HAND_PLANT",
    "ExperimentResult",
    "GraspLoopResult",
    "figure8",
    "figure9",
    "hand_contact",
    "hand_grip",
    "salisbury_grasp_loop",
    "weights_from_ratio",
]

FloatArray = NDArray[np.float64]

#: Equivalent finger of "a possible robotic hand" (see the module docstring).
HAND_PLANT = Plant(m_eq=0.2, k_eq=3000.0, b_eq=25.0)
#: Controller sampling period, s.
CONTROL_PERIOD = 5e-3
#: Sensing-to-actuation delay, s.
DELAY = 10e-3

_FIG8_DURATION = 4.0
_FIG9_DURATION = 6.0


def weights_from_ratio(alpha_over_beta: float) -> tuple[float, float]:
    """(alpha, beta) for a dependability figure alpha/beta (1/N^2): alpha = 1, beta = 1/ratio.

    ``float('inf')`` gives beta = 0.

    Raises
    ------
    ValueError
        If alpha/beta is not a number > 0 (NaN, 0, negative, non-numeric).
    """
    if isinstance(alpha_over_beta, bool | str | bytes):
        raise ValueError(f"alpha_over_beta={shown(alpha_over_beta)}: must be a number > 0 (inf allowed)")
    try:
        ratio = float(alpha_over_beta)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(
            f"alpha_over_beta={shown(alpha_over_beta)}: must be a number > 0 (inf allowed)"
        ) from exc
    if math.isnan(ratio) or ratio <= 0.0:
        raise ValueError(f"alpha_over_beta={shown(alpha_over_beta)}: must be a number > 0 (inf allowed)")
    return 1.0, (0.0 if math.isinf(ratio) else 1.0 / ratio)


def hand_contact(alpha_over_beta: float) -> Contact:
    """The simulated fingertip contact (point contact, mu = 0.4, F_nom = 1.5 N, F_crush = 15 N)."""
    alpha, beta = weights_from_ratio(alpha_over_beta)
    return Contact(
        position=np.zeros(3),
        normal=np.array([0.0, 0.0, 1.0]),
        mu=0.4,
        f_nom=1.5,
        f_crush=15.0,
        f_min=0.05,
        alpha=alpha,
        beta=beta,
        model="point",
    )


def hand_grip(alpha_over_beta: float) -> AdaptiveGrip:
    """An :class:`AdaptiveGrip` on :func:`hand_contact` with K_p = 0.4, saturation [0, 20] N."""
    controller = NormalForceController(DEFAULT_GAIN, f_a_min=0.0, f_a_max=20.0)
    return AdaptiveGrip(hand_contact(alpha_over_beta), controller)


@dataclass(frozen=True)
class ExperimentResult:
    """One simulated figure: time series and slip metrics.

    Attributes
    ----------
    figure : str
        ``"8"`` or ``"9"``.
    alpha_over_beta, alpha, beta : float
        The dependability figure (1/N^2) and the weights used (1/N, N).
    seed : int or None
        Seed of the random disturbance (Fig. 9), None for Fig. 8.
    t, f_n, f_t, f_opt, set_point, f_a, margin : ndarray
        Time (s), normal force, tangential load, optimal trajectory
        f_n*(f_t(t)) on the undelayed load, applied set-point, actuator force
        (N) and slip margin (N) at every integration step.
    slip : ndarray of bool
        True where the contact slips (f_t > mu f_n).
    slip_fraction : float
        Fraction of time slipping.
    slip_events : int
        Number of slip onsets (rising edges of ``slip``).
    min_margin : float
        Smallest slip margin, N (negative when it slipped).
    rms_tracking_error : float
        RMS of f_n - f_opt, N.
    sim : SimResult
        The full simulation record (control ticks and commands included).
    """

    figure: str
    alpha_over_beta: float
    alpha: float
    beta: float
    seed: int | None
    t: FloatArray = field(repr=False, compare=False)
    f_n: FloatArray = field(repr=False, compare=False)
    f_t: FloatArray = field(repr=False, compare=False)
    f_opt: FloatArray = field(repr=False, compare=False)
    set_point: FloatArray = field(repr=False, compare=False)
    f_a: FloatArray = field(repr=False, compare=False)
    margin: FloatArray = field(repr=False, compare=False)
    slip: NDArray[np.bool_] = field(repr=False, compare=False)
    slip_fraction: float
    slip_events: int
    min_margin: float
    rms_tracking_error: float
    sim: SimResult = field(repr=False, compare=False)


def _run(
    figure: str, alpha_over_beta: float, disturbance: Disturbance, duration: float,
    seed: int | None,
) -> ExperimentResult:
    alpha, beta = weights_from_ratio(alpha_over_beta)
    sim = simulate(
        hand_grip(alpha_over_beta),
        disturbance,
        duration=duration,
        plant=HAND_PLANT,
        control_period=CONTROL_PERIOD,
        delay=DELAY,
    )
    return ExperimentResult(
        figure=figure,
        alpha_over_beta=float(alpha_over_beta),
        alpha=alpha,
        beta=beta,
        seed=seed,
        t=sim.t,
        f_n=sim.f_n,
        f_t=sim.f_t,
        f_opt=sim.f_opt,
        set_point=sim.set_point,
        f_a=sim.f_a,
        margin=sim.margin,
        slip=sim.slip,
        slip_fraction=sim.slip_fraction,
        slip_events=sim.slip_events,
        min_margin=sim.min_margin,
        rms_tracking_error=sim.rms_tracking_error,
        sim=sim,
    )


def figure8(alpha_over_beta: float = math.inf) -> ExperimentResult:
    """Fig. 8: response to a sinusoidal tangential load, f_t = 1.5 sin(2 pi t) N, 4 s.

    The paper compares alpha/beta = inf (a: the finger lags the optimal
    trajectory, which lies on the slip line, and slips) with alpha/beta = 4
    (b: the margin absorbs the lag).  Deterministic.

    Parameters
    ----------
    alpha_over_beta : float, default inf
        Dependability figure, 1/N^2 (alpha = 1, beta = 1/alpha_over_beta).
    """
    return _run("8", alpha_over_beta, Sinusoid(amplitude=1.5, frequency=1.0), _FIG8_DURATION, None)


def figure9(alpha_over_beta: float = math.inf, seed: int = 0) -> ExperimentResult:
    """Fig. 9: response to a band-limited random tangential load, 6 s.

    Load: mean 0.8 N, standard deviation 0.5 N, white noise low-passed at
    3 Hz (:class:`graspopt.sim.BandLimitedNoise` seeded with ``seed``).  The
    paper compares alpha/beta = inf (a: scattered points beyond the slip
    line) with alpha/beta = 20 (b).  Deterministic for a given seed.

    Parameters
    ----------
    alpha_over_beta : float, default inf
        Dependability figure, 1/N^2 (alpha = 1, beta = 1/alpha_over_beta).
    seed : int, default 0
        Seed of the disturbance's numpy Generator.
    """
    noise = BandLimitedNoise(
        std=0.5, cutoff=3.0, duration=_FIG9_DURATION, seed=seed, mean=0.8
    )
    return _run("9", alpha_over_beta, noise, _FIG9_DURATION, int(seed))


# --------------------------------------------------------------------------- #
# Multi-finger: the Salisbury hand's quasi-static grasp loop
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class GraspLoopResult:
    """Time series and metrics of :func:`salisbury_grasp_loop`.

    Attributes
    ----------
    t : (n,) ndarray
        Tick times, s.
    wrench : (n, 6) ndarray
        True external wrench on the object (weight + disturbance), N, N*m.
    slip : (n, k) bool ndarray
        Contact i slips at tick n: the forces that actually act (commanded
        internal forces plus the share of the unbalanced load) leave its limit surface.
    margins : (n, k) ndarray
        Those forces' distances from the slip boundary (eq. 10).
    normal_forces : (n, k) ndarray
        Actual normal forces, N.
    flagged : (n,) bool ndarray
        The controller flagged the tick (held torques, slip seen by the sensors...).
    tick_times : (n,) ndarray
        Controller wall time per tick, s.
    period : float
        Control period, s (the time budget of a tick).
    """

    t: FloatArray
    wrench: FloatArray
    slip: NDArray[np.bool_]
    margins: FloatArray
    normal_forces: FloatArray
    flagged: NDArray[np.bool_]
    tick_times: FloatArray
    period: float

    @property
    def slip_events(self) -> int:
        """Number of ticks at which some contact starts slipping."""
        any_slip = np.asarray(self.slip.any(axis=1), dtype=bool)
        return int(np.count_nonzero(any_slip[1:] & ~any_slip[:-1]) + int(any_slip[0]))

    @property
    def slip_fraction(self) -> float:
        """Fraction of ticks with a slipping contact."""
        return float(self.slip.any(axis=1).mean())

    @property
    def min_margin(self) -> float:
        """Smallest distance from slip over the run."""
        return float(self.margins.min())

    def tick_time_percentiles(self) -> dict[str, float]:
        """Median and 99th percentile of the controller's tick time, s."""
        return {"median": float(np.median(self.tick_times)), "p99": float(np.percentile(self.tick_times, 99))}


def salisbury_grasp_loop(
    *,
    beta: float = 0.02,
    duration: float = 1.0,
    rate: float = 500.0,
    disturbance_std: float = 0.6,
    noise: float = 0.005,
    seed: int = 0,
    backend: str = "native",
    tie_break: bool = True,
) -> GraspLoopResult:
    """The multi-finger loop on the Salisbury hand holding a 100 g sphere (r = 30 mm).

    Quasi-static: the hand holds its configuration (from
    :meth:`Hand.grasp_configuration`); the object does not move. Every tick:

    1. the true external wrench is the weight plus a band-limited random force
       (per axis: std ``disturbance_std`` N, 5 Hz cut-off) and moment
       (std 0.005 N*m);
    2. the forces that actually act are the last command plus the minimum-norm
       share of the unbalanced load, c = c_cmd + G^+ (-w - G c_cmd) (the
       fingertips' compliance passes the change through; a stiffer model would
       share it otherwise), and a contact whose state leaves its limit surface
       is counted as slipping;
    3. each fingertip sensor reads the object's wrench on it (Gaussian noise:
       ``noise`` N on forces, ``noise`` x 1 cm N*m on moments);
    4. :class:`graspopt.control.GraspController` estimates the contacts and the
       wrench from the readings, re-plans with a :class:`graspopt.ForcePlanner`
       and commands the plan for the next tick: one tick of delay.

    ``backend`` and ``tie_break`` configure the :class:`graspopt.ForcePlanner`
    (``tie_break=False``: min t only, no tie-break; both one interior-point solve per tick).
    ``beta`` sets every contact's slip-distance weight (alpha = 1): beta = 0
    plans on the slip boundary and slips under the delayed disturbance; a
    conservative beta keeps a margin that absorbs it, as in Fig. 9.
    """
    from graspopt.control import GraspController
    from graspopt.force_planner import ForcePlanner
    from graspopt.robot import Hand, Sphere

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, alpha=1.0, beta=beta)
    planner = ForcePlanner(grasp, backend=backend, hand=hand, q=q, tie_break=tie_break)
    controller = GraspController(hand, planner)
    period = 1.0 / rate
    n = int(round(duration * rate))
    t = np.arange(n, dtype=np.float64) * period
    gen = [BandLimitedNoise(std=disturbance_std, cutoff=5.0, duration=duration, seed=seed + a)
           for a in range(3)]
    gen += [BandLimitedNoise(std=0.005, cutoff=5.0, duration=duration, seed=seed + 3 + a) for a in range(3)]
    weight = np.array([0.0, 0.0, -0.1 * 9.81, 0.0, 0.0, 0.0])
    wrench = weight + np.column_stack([g(t) for g in gen])
    rng = np.random.default_rng(seed + 100)

    from graspopt.sensing import sensor_reading
    from graspopt.solution import contact_figures

    G_pinv = np.linalg.pinv(grasp.G)
    tips = hand.fingertip_placements(q)
    first = planner.solve(wrench[0], q=q)
    f_cmd, m_cmd = first.forces_world.copy(), first.moments_world.copy()
    k = len(grasp)
    slip = np.zeros((n, k), dtype=bool)
    margins = np.zeros((n, k))
    normal_forces = np.zeros((n, k))
    flagged = np.zeros(n, dtype=bool)
    tick_times = np.zeros(n)
    for step in range(n):
        w = wrench[step]
        # commanded world forces in the true contact frames, then the load share
        c = grasp.local_vector(f_cmd, m_cmd)
        c = c + G_pinv @ (-w - grasp.G @ c)
        fig = contact_figures(grasp, c)
        margins[step], normal_forces[step] = fig["margins"], fig["normal_forces"]
        slip[step] = fig["margins"] < 0.0
        forces, moments = grasp.world_wrenches(c)
        # sensor readings: the object's wrench on each fingertip, fingertip frame
        readings_f = np.zeros((k, 3))
        readings_m = np.zeros((k, 3))
        for i, placement in enumerate(tips):
            R, p = placement.rotation, placement.translation
            c_i = grasp.contacts[i]
            m_i = float(moments[i] @ c_i.normal)
            readings_f[i], readings_m[i] = sensor_reading(R.T @ (c_i.position - p), R.T @ c_i.normal,
                                                          R.T @ forces[i], m_i)
            readings_f[i] += rng.normal(scale=noise, size=3)
            readings_m[i] += rng.normal(scale=noise * 0.01, size=3)
        command = controller.tick(q, readings_f, readings_m)
        flagged[step] = not command.ok
        tick_times[step] = command.tick_time
        if command.plan is not None and not command.held:
            f_cmd, m_cmd = command.plan.forces_world.copy(), command.plan.moments_world.copy()
    return GraspLoopResult(t=t, wrench=wrench, slip=slip, margins=margins, normal_forces=normal_forces,
                           flagged=flagged, tick_times=tick_times, period=period)
