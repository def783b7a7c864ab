"""Sensor-driven normal-force control of one finger (paper, section 4).

Bicchi, Salisbury & Dario (ICRA 1989) close the loop of the active finger on
its intrinsic tactile sensor: every control tick the sensed contact wrench
(f_n, f_t, m) gives the optimal normal force f_n* of eq. 5 (planar / point
contact) or eq. 11 (soft finger), and the actuator force F_A is commanded by a
{proportional + saturation + feedforward} law on the sensed f_n.

Two pieces live here:

:class:`NormalForceController`
    F_A = sat(F_ff + K_p (f_set - f_meas)),  F_ff = k_ff f_set + F_bias,
    saturated to [F_A_min, F_A_max].  Never raises per tick; its only state is the
    last valid command, repeated on an unusable set-point.
:class:`AdaptiveGrip`
    One finger's adaptive grip: reading -> set-point (by the closed forms of
    :mod:`graspopt.analytic`) -> actuator command, returned as a
    :class:`GripCommand` with event flags.  It never raises inside the loop.

A multi-finger controller can compose one :class:`AdaptiveGrip` per active
finger (or replace the per-finger set-point by a planner's); the set-point law
is exposed separately as :meth:`AdaptiveGrip.optimal` for that purpose.

Units are SI: forces in N, moments in N*m, the torsion coefficient K' in m,
the gain K_p dimensionless (N of actuator force per N of normal-force error).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import finite_number as _finite
from graspopt._validate import shown
from graspopt.analytic import (
    optimal_normal_force_2d,
    optimal_normal_force_3d,
    unclipped_normal_force_2d,
    unclipped_normal_force_3d,
)
from graspopt.contact import Contact

__all__ = [
    "DEFAULT_GAIN",
    "ActuatorCommand",
    "AdaptiveGrip",
    "GripCommand",
    "NormalForceController",
]

#: Proportional gain validated on the Fig. 7 model of :mod:`graspopt.sim` with
#: its default plant (m_eq = 0.2 kg, k_eq = 3000 N/m, b_eq = 25 N s/m,
#: 5 ms control period, 10 ms sensing/actuation delay): the closed loop is
#: well damped and converges to a constant set-point without limit cycling.
#: With that lag the loop limit-cycles (against the saturation) from K_p ~ 0.87,
#: so 0.4 keeps a gain margin of about 2.
DEFAULT_GAIN = 0.4


class NormalForceController:
    """The {proportional + saturation + feedforward} normal-force law.

    F_A = clip(F_ff + K_p (f_set - f_meas), F_A_min, F_A_max),
    F_ff = k_ff f_set + F_bias.

    With the default feedforward (k_ff = 1, F_bias = 0) the actuator already
    pushes the set-point when the error is zero, so a statically balanced
    finger (F_A = f_n at rest) has no steady-state error; the proportional
    term only corrects dynamic errors.  F_bias models a known static load on
    the actuator (gravity of the finger, transmission preload), in N.

    Parameters
    ----------
    gain : float, default :data:`DEFAULT_GAIN`
        K_p, dimensionless, >= 0.  On the default :mod:`graspopt.sim` plant
        K_p = 0.4 converges without limit cycling; large gains combined with
        the loop delay oscillate (the limit cycles the paper reports).
    f_a_min, f_a_max : float, default 0, 20
        Actuator saturation limits, N; finite, f_a_min < f_a_max.  The
        default f_a_min = 0 is a finger that can only push.
    ff_gain : float, default 1
        k_ff, the feedforward gain on the set-point, finite, >= 0.
    ff_bias : float, default 0
        F_bias, the model term of the feedforward, N, finite.
    """

    __slots__ = ("gain", "f_a_min", "f_a_max", "ff_gain", "ff_bias", "_last")

    def __init__(
        self,
        gain: float = DEFAULT_GAIN,
        *,
        f_a_min: float = 0.0,
        f_a_max: float = 20.0,
        ff_gain: float = 1.0,
        ff_bias: float = 0.0,
    ) -> None:
        self.gain = _finite("gain", gain)
        if self.gain < 0.0:
            raise ValueError(f"gain={shown(gain)}: must be >= 0")
        self.f_a_min = _finite("f_a_min", f_a_min)
        self.f_a_max = _finite("f_a_max", f_a_max)
        if not self.f_a_min < self.f_a_max:
            raise ValueError(f"f_a_max={shown(f_a_max)}: must be > f_a_min={shown(f_a_min)}")
        self.ff_gain = _finite("ff_gain", ff_gain)
        if self.ff_gain < 0.0:
            raise ValueError(f"ff_gain={shown(ff_gain)}: must be >= 0")
        self.ff_bias = _finite("ff_bias", ff_bias)
        self._last = self.saturate(self.ff_bias)

    def __repr__(self) -> str:
        return (
            f"NormalForceController(gain={self.gain!r}, f_a_min={self.f_a_min!r}, "
            f"f_a_max={self.f_a_max!r}, ff_gain={self.ff_gain!r}, ff_bias={self.ff_bias!r})"
        )

    def feedforward(self, f_set: float) -> float:
        """F_ff = k_ff f_set + F_bias, in N (unsaturated)."""
        return self.ff_gain * float(f_set) + self.ff_bias

    def saturate(self, f_a: float) -> float:
        """Clip an actuator force to [F_A_min, F_A_max], in N."""
        return min(self.f_a_max, max(self.f_a_min, float(f_a)))

    def step(self, f_set: Any, f_meas: Any) -> float:
        """Actuator force command F_A, in N; never raises (a control-loop call).

        Parameters
        ----------
        f_set : float
            Normal-force set-point, N.  An unusable one (not one finite real number) is a
            fault upstream: the command then repeats the last valid one (before any, the
            saturated F_bias, what carries the actuator's known static load), flagged in
            :meth:`command`.
        f_meas : float or None
            Sensed normal force, N.  ``None``, a non-finite value or anything that is not
            one real number means "no valid measurement": the command is the saturated
            feedforward alone (open loop, hold the set-point).
        """
        return self.command(f_set, f_meas).force

    def command(self, f_set: Any, f_meas: Any) -> ActuatorCommand:
        """:meth:`step` with its flags: the command and whether it ran open loop or held. Never raises."""
        try:
            target = _scalar_reading(f_set)
            if target is None:
                return ActuatorCommand(self._last, open_loop=True, bad_set_point=True)
            ff = self.feedforward(target)
            meas = _scalar_reading(f_meas)
            if meas is None:
                out = ActuatorCommand(self.saturate(ff), open_loop=True)
            else:
                out = ActuatorCommand(self.saturate(ff + self.gain * (target - meas)))
            if not math.isfinite(out.force):  # ff of a 1e308 set-point: inf, saturated already; belt and braces
                return ActuatorCommand(self._last, open_loop=True, bad_set_point=True)
        except Exception:  # noqa: BLE001 - last line of defence: never raise in the loop
            return ActuatorCommand(self._last, open_loop=True, bad_set_point=True)
        self._last = out.force
        return out


@dataclass(frozen=True)
class ActuatorCommand:
    """What :meth:`NormalForceController.command` returns for one tick.

    Attributes
    ----------
    force : float
        Actuator force F_A, N, within [F_A_min, F_A_max].
    open_loop : bool
        No usable measurement (feedforward only), or a held command.
    bad_set_point : bool
        The set-point was unusable: ``force`` repeats the last valid command.
    """

    force: float
    open_loop: bool = False
    bad_set_point: bool = False


@dataclass(frozen=True)
class GripCommand:
    """What :meth:`AdaptiveGrip.step` returns for one control tick.

    Attributes
    ----------
    set_point : float
        Normal-force set-point f_n* actually used, N, in [f_min, f_crush].
    required : float
        The unclipped optimum f_n^ (eq. 4 or eq. 12), N; may exceed f_crush
        (or be inf for absurd readings).  On a bad reading or no contact it
        is the held set-point.
    command : float
        Actuator force command F_A, N, within the saturation limits.
    margin : float
        Signed distance of the sensed state from the friction limit (eq. 2's
        denominator / sqrt(mu^2 + 1), or eq. 10's), N; negative when slipping,
        NaN when the reading was unusable (bad reading or no contact).
    slip : bool
        The sensed state lies outside the friction cone / limit surface.
    crush_limited : bool
        f_n^ > F_crush: the set-point is clipped to F_crush and robustness is
        below the optimum (the finger may slip).
    no_contact : bool
        f_n < F_min (below the sensor noise threshold) or ``in_contact`` was
        False: the tangential reading is meaningless, the set-point is held.
    bad_reading : bool
        A reading was non-finite or malformed: the set-point is held and the
        actuator commanded open loop (feedforward only).
    """

    set_point: float
    required: float
    command: float
    margin: float
    slip: bool = False
    crush_limited: bool = False
    no_contact: bool = False
    bad_reading: bool = False

    @property
    def ok(self) -> bool:
        """True when no event flag is raised."""
        return not (self.slip or self.crush_limited or self.no_contact or self.bad_reading)


def _scalar_reading(value: Any) -> float | None:
    """A finite float, or None when the value is not one real finite number."""
    if isinstance(value, bool | np.bool_ | str | bytes):
        return None
    try:
        if isinstance(value, numbers.Real):
            out = float(value)
        else:
            arr = np.asarray(value)
            if arr.size != 1 or arr.dtype.kind not in "iuf":
                return None
            out = float(arr.reshape(()))
    except Exception:  # noqa: BLE001 - never raise inside the loop
        return None
    return out if math.isfinite(out) else None


def _tangential_reading(value: Any) -> float | None:
    """|f_t| from a scalar magnitude or a 2-component tangential vector."""
    scalar = _scalar_reading(value)
    if scalar is not None:
        return abs(scalar)
    if isinstance(value, str | bytes):
        return None
    try:
        arr = np.asarray(value)
        if arr.shape != (2,) or arr.dtype.kind not in "iuf":
            return None
        vec = arr.astype(float)
        if not np.all(np.isfinite(vec)):
            return None
        with np.errstate(over="ignore"):  # |f_t| beyond the float range: inf, refused below (no console warning)
            out = float(np.hypot(vec[0], vec[1]))
    except Exception:  # noqa: BLE001 - never raise inside the loop
        return None
    return out if math.isfinite(out) else None


class AdaptiveGrip:
    """One finger's adaptive grip: sensed contact -> optimal set-point -> F_A.

    Every tick (:meth:`step`) the sensed tangential force and torsional moment
    give the set-point f_n* by the paper's closed form, computed with
    :func:`graspopt.analytic.optimal_normal_force_2d` (eq. 4-5, point contact)
    or :func:`graspopt.analytic.optimal_normal_force_3d` (eq. 11-12, soft
    finger) from the contact's mu, K', F_nom, F_crush, F_min, alpha and beta;
    the actuator command comes from the :class:`NormalForceController`.

    The loop never raises: a malformed or non-finite reading yields a flagged
    command that holds the last valid set-point (clipped to [F_min, F_crush])
    open loop; a reading below F_min (or ``in_contact=False``) holds the last
    valid set-point in closed loop, which pushes the finger back onto the object.
    Before the first valid reading the held set-point is the at-rest optimum
    f_n*(f_t = 0, m = 0) >= F_nom.

    Parameters
    ----------
    contact : Contact
        The finger's contact and force-law parameters (``model`` decides between
        eq. 5 and eq. 11; position and normal are not used).
    controller : NormalForceController, optional
        Default: ``NormalForceController()`` (K_p = :data:`DEFAULT_GAIN`).

    Raises
    ------
    ValueError
        If ``contact`` is not a :class:`Contact` or ``controller`` not a
        :class:`NormalForceController`.
    """

    def __init__(self, contact: Contact, controller: NormalForceController | None = None) -> None:
        if not isinstance(contact, Contact):
            raise ValueError(f"contact={contact!r}: must be a graspopt.Contact")
        if controller is None:
            controller = NormalForceController()
        if not isinstance(controller, NormalForceController):
            raise ValueError(f"controller={controller!r}: must be a NormalForceController")
        self._contact = contact
        self._controller = controller
        self._torsion = float(contact.torsion) if contact.torsion is not None else 1.0
        self._rest = self.optimal(0.0, 0.0)[0]
        self._held = self._rest

    def __repr__(self) -> str:
        return f"AdaptiveGrip(contact={self.contact!r}, controller={self.controller!r})"

    @property
    def contact(self) -> Contact:
        """The contact whose parameters define the law (read-only)."""
        return self._contact

    @property
    def controller(self) -> NormalForceController:
        """The actuator law (read-only)."""
        return self._controller

    @property
    def held_set_point(self) -> float:
        """The last valid set-point (what a bad reading would hold), N."""
        return self._held

    def reset(self) -> None:
        """Forget the history: the held set-point returns to the at-rest optimum."""
        self._held = self._rest

    def optimal(self, f_t: float, m: float = 0.0) -> tuple[float, float]:
        """(f_n*, f_n^) for a tangential-force magnitude and torsional moment, N.

        f_n^ is the unclipped optimum (eq. 4 or eq. 12), f_n* = max(F_min,
        min(F_crush, f_n^)) (eq. 5 / eq. 11 with the sensor threshold).
        ``m`` is ignored for a point contact.  Vectorised inputs are not
        accepted here (ValueError unless each is one finite number); use
        :mod:`graspopt.analytic` directly for arrays.
        """
        return self._optimal(_finite("f_t", f_t), _finite("m", m))

    def _optimal(self, f_t: float, m: float) -> tuple[float, float]:
        # the closed forms' own f_n^ (eq. 4 / eq. 12, on the safe side of the slip boundary)
        # without re-validating the Contact's parameters every tick, then eq. 5 / eq. 11's clip
        c = self.contact
        if c.is_soft:
            f_hat = float(unclipped_normal_force_3d(abs(f_t), m, c.mu, self._torsion, c.f_nom, c.alpha, c.beta))
        else:
            f_hat = float(unclipped_normal_force_2d(abs(f_t), c.mu, c.f_nom, c.alpha, c.beta))
        return max(c.f_min, min(c.f_crush, f_hat)), f_hat

    def trajectory(self, f_t: ArrayLike, m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Vectorised f_n*(f_t, m), N: the optimal trajectory (eq. 5 / eq. 11), clipped to F_min."""
        c = self.contact
        common = {"f_nom": c.f_nom, "alpha": c.alpha, "beta": c.beta, "f_crush": c.f_crush}
        if c.is_soft:
            out = optimal_normal_force_3d(
                f_t, m, mu=c.mu, torsion=self._torsion, f_min=c.f_min, **common
            )
        else:
            out = optimal_normal_force_2d(f_t, mu=c.mu, f_min=c.f_min, **common)
        return np.asarray(out, dtype=float)

    def margin(self, f_n: float, f_t: float, m: float = 0.0) -> float:
        """Signed distance of (f_n, f_t, m) from the friction limit, N (< 0: slipping).

        ValueError unless each argument is one finite number.
        """
        return self._margin(_finite("f_n", f_n), _finite("f_t", f_t), _finite("m", m))

    def _margin(self, f_n: float, f_t: float, m: float) -> float:
        return float(self.contact.slip_margin(f_n, f_t, m))

    def _hold(self, f_meas: float | None, *, no_contact: bool, bad: bool) -> GripCommand:
        c = self.contact
        held = min(c.f_crush, max(c.f_min, self._held))
        return GripCommand(
            set_point=held,
            required=held,
            command=self.controller.step(held, None if bad else f_meas),
            margin=math.nan,
            no_contact=no_contact,
            bad_reading=bad,
        )

    def step(
        self, f_n: Any, f_t: Any, m: Any = 0.0, in_contact: Any = None
    ) -> GripCommand:
        """One control tick.  Never raises.

        Parameters
        ----------
        f_n : float
            Sensed normal force, N (the finger pushing on the object, >= 0).
        f_t : float or (2,) array_like
            Sensed tangential force: its magnitude, N, or its two tangential
            components (the magnitude is used; the sign of a scalar is ignored).
        m : float, default 0
            Sensed torsional moment about the normal, N*m (soft contact only;
            it must still be a finite number for a point contact).
        in_contact : bool or None, default None
            An external contact detector's verdict; None means "judge by f_n >= F_min".

        Returns
        -------
        GripCommand
            The set-point, the actuator command and the event flags.
        """
        try:
            return self._step(f_n, f_t, m, in_contact)
        except Exception:  # noqa: BLE001 - last line of defence: never raise in the loop
            return self._hold(None, no_contact=False, bad=True)

    def _step(self, f_n: Any, f_t: Any, m: Any, in_contact: Any) -> GripCommand:
        c = self.contact
        fn = _scalar_reading(f_n)
        ft = _tangential_reading(f_t)
        mm = _scalar_reading(m)
        contact_ok = in_contact is None or isinstance(in_contact, bool | np.bool_)
        if fn is None or ft is None or mm is None or not contact_ok:
            return self._hold(None, no_contact=False, bad=True)
        if in_contact is not None and not bool(in_contact):
            return self._hold(0.0, no_contact=True, bad=False)
        if fn < c.f_min:
            return self._hold(fn, no_contact=True, bad=False)
        with np.errstate(all="ignore"):
            f_star, f_hat = self._optimal(ft, mm)  # readings checked above
            margin = self._margin(fn, ft, mm)
        if not (math.isfinite(f_star) and math.isfinite(margin)) or math.isnan(f_hat):
            # Readings so large the arithmetic overflowed: not a physical state.
            return self._hold(None, no_contact=False, bad=True)
        self._held = f_star
        return GripCommand(
            set_point=f_star,
            required=f_hat,
            command=self.controller.step(f_star, fn),
            margin=margin,
            slip=margin < 0.0,
            crush_limited=f_hat > c.f_crush,
        )
