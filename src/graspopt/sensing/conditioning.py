"""Conditioning of fingertip F/T readings before the contact estimate: filter, bias, contact test.

A real sensor's readings carry white noise and a slowly varying offset (bias), and a contact
test on ``|F| >= threshold`` flickers when the noise reaches the threshold: each flicker throws
the contact geometry away (no contact) or replaces it by the line of action of noise.  The
three pieces here run per tick on a batch of k sensors (numpy, no Python loop over fingers):

- :class:`LowPassFilter`: a first-order (exponential) low-pass of each reading's channels,
  cut-off in Hz at a known sample rate;
- :class:`BiasEstimate`: the mean of the readings taken while nothing touches the sensor
  (the tare), subtracted from every later reading;
- :class:`ContactHysteresis`: in contact above ``on`` (N), out of contact below ``off < on``,
  each change only after the condition held for ``dwell`` consecutive ticks;
- :func:`inertial_wrench`: the part of a reading that accelerates the fingertip's own mass
  (Newton-Euler), added back to the reading.

SI units: N, N*m, s, Hz.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import cross
from graspopt._validate import positive, shown, whole_number

__all__ = ["BiasEstimate", "ContactHysteresis", "LowPassFilter", "first_order_gain", "inertial_wrench"]

FloatArray = NDArray[np.float64]


def first_order_gain(cutoff: float, rate: float) -> float:
    """The gain a of the sampled first-order low-pass y_k = y_(k-1) + a (x_k - y_(k-1)).

    a = 1 - exp(-2 pi f_c / f_s): the exact discretisation of tau dy/dt = x - y with
    tau = 1 / (2 pi f_c) for an input held over each sample period 1 / f_s, so the step
    response after n samples is 1 - exp(-n / (tau f_s)).  ``cutoff`` f_c and ``rate`` f_s in Hz,
    f_c > 0 and below the Nyquist frequency f_s / 2.
    """
    fc = positive("cutoff", cutoff, "Hz")
    fs = positive("rate", rate, "Hz")
    if fc >= 0.5 * fs:
        raise ValueError(f"cutoff={shown(cutoff)}: must be below the Nyquist frequency rate / 2 = {0.5 * fs:g} Hz")
    return 1.0 - math.exp(-2.0 * math.pi * fc / fs)


class LowPassFilter:
    """First-order low-pass of a batch of signals, one update per sample (:func:`first_order_gain`).

    ``cutoff`` None passes the signal through unchanged.  The first sample after
    :meth:`reset` initialises the state (no start-up transient) unless ``reset(initial)``
    gives one.
    """

    def __init__(self, cutoff: float | None, rate: float) -> None:
        self.cutoff = None if cutoff is None else positive("cutoff", cutoff, "Hz")
        self.rate = positive("rate", rate, "Hz")
        self.gain = 1.0 if self.cutoff is None else first_order_gain(self.cutoff, self.rate)
        self._y: FloatArray | None = None

    def reset(self, initial: ArrayLike | None = None) -> None:
        """Forget the state (``initial``: start from it instead of the next sample)."""
        self._y = None if initial is None else np.array(initial, dtype=float)

    def __call__(self, x: ArrayLike) -> FloatArray:
        """The filtered value after sample ``x`` (any shape, the same every call)."""
        xs = np.asarray(x, dtype=float)
        if self.cutoff is None:
            return xs.copy()
        if self._y is None or self._y.shape != xs.shape or not np.all(np.isfinite(self._y)):
            self._y = xs.copy()
        else:
            self._y += self.gain * (xs - self._y)
        return self._y.copy()


class BiasEstimate:
    """Each sensor's offset: the mean of the readings added while nothing touches it.

    :meth:`add` accumulates readings (shape (k, n): k sensors, n channels, the same every call),
    :attr:`bias` is their mean (zeros before the first), :meth:`remove` subtracts it.  A
    non-finite reading is not counted.
    """

    def __init__(self) -> None:
        self._sum: FloatArray | None = None
        self._count: NDArray[np.int64] | None = None

    def reset(self) -> None:
        """Forget the readings (the bias goes back to zero)."""
        self._sum = self._count = None

    def add(self, x: ArrayLike) -> None:
        """Count one tick's readings into the mean."""
        xs = np.asarray(x, dtype=float)
        if self._sum is None or self._sum.shape != xs.shape:
            self._sum = np.zeros(xs.shape)
            self._count = np.zeros(xs.shape[:1], dtype=np.int64)
        assert self._count is not None
        good = np.all(np.isfinite(xs.reshape(len(xs), -1)), axis=1)
        self._sum[good] += xs[good]
        self._count += good

    @property
    def count(self) -> int:
        """The fewest readings any sensor's mean has."""
        return 0 if self._count is None or not self._count.size else int(self._count.min())

    @property
    def bias(self) -> FloatArray:
        """The mean reading per sensor (zeros where none was added)."""
        if self._sum is None or self._count is None:
            return np.zeros(0)
        return self._sum / np.maximum(self._count, 1).reshape((-1,) + (1,) * (self._sum.ndim - 1))

    def remove(self, x: ArrayLike) -> FloatArray:
        """``x`` less the bias (``x`` itself before any reading was added)."""
        xs = np.asarray(x, dtype=float)
        return xs.copy() if self._sum is None else xs - self.bias


class ContactHysteresis:
    """A per-sensor contact test with hysteresis and dwell.

    A sensor out of contact goes into contact when its magnitude is >= ``on`` for ``dwell``
    consecutive ticks; one in contact goes out when it is < ``off`` for ``dwell`` consecutive
    ticks (``0 < off < on``, N).  Noise whose peak-to-peak swing stays below ``on - off``
    toggles the state at most once per pass through the band [off, on].  A non-finite
    magnitude leaves the state as it is.
    """

    def __init__(self, on: float, off: float, dwell: int = 1) -> None:
        self.on = positive("on", on, "N")
        self.off = positive("off", off, "N")
        if not self.off < self.on:
            raise ValueError(f"off={shown(off)}: must be below on={shown(on)} (N; the hysteresis band)")
        self.dwell = whole_number("dwell", dwell, 1, "ticks")
        self._state: NDArray[np.bool_] | None = None
        self._run = np.zeros(0, dtype=np.int64)

    def reset(self) -> None:
        """Every sensor out of contact."""
        self._state = None

    @property
    def state(self) -> NDArray[np.bool_]:
        """The current in-contact state per sensor (empty before the first update)."""
        return np.zeros(0, dtype=bool) if self._state is None else self._state.copy()

    def __call__(self, magnitude: ArrayLike) -> NDArray[np.bool_]:
        """The in-contact state after one tick's magnitudes (k,)."""
        m = np.asarray(magnitude, dtype=float).reshape(-1)
        if self._state is None or self._state.shape != m.shape:
            self._state = np.zeros(m.shape, dtype=bool)
            self._run = np.zeros(m.shape, dtype=np.int64)
        state = self._state
        with np.errstate(invalid="ignore"):  # (NaN compares False both ways: no change asked)
            change = np.where(state, m < self.off, m >= self.on)  # this tick's value asks for the other state
        self._run = (self._run + 1) * change
        flip = self._run >= self.dwell
        if flip.any():
            state ^= flip
            self._run[flip] = 0
        return state.copy()



def inertial_wrench(mass: ArrayLike, com: ArrayLike, inertia: ArrayLike, acceleration: ArrayLike,
                    angular_acceleration: ArrayLike, angular_velocity: ArrayLike) -> FloatArray:
    """What each fingertip's own inertia takes from its F/T reading, (k, 6): [N, N*m], sensor frame.

    A sensor between a finger's link and its fingertip reads the contact wrench less what
    accelerates the fingertip's mass: with a_c = a + alpha x r + omega x (omega x r) the
    acceleration of the fingertip's centre of mass (r, sensor frame), the contact wrench on the
    fingertip is the (weight-tared) reading plus [m a_c; r x m a_c + I alpha + omega x I omega]
    (Newton-Euler, moments about the sensor origin; I the rotational inertia about the centre of
    mass, (k, 3, 3)).  ``acceleration`` is the classical (not spatial) acceleration of the sensor
    origin, m/s^2; ``angular_acceleration`` rad/s^2 and ``angular_velocity`` rad/s, all (k, 3) in
    the sensor frame; ``mass`` (k,) kg, ``com`` (k, 3) m.
    """
    m = np.asarray(mass, dtype=float).reshape(-1, 1)
    r = np.asarray(com, dtype=float)
    eye = np.asarray(inertia, dtype=float)
    a, al, w = (np.asarray(x, dtype=float) for x in (acceleration, angular_acceleration, angular_velocity))
    out = np.empty((len(m), 6))
    out[:, :3] = m * (a + cross(al, r) + cross(w, cross(w, r)))  # m a_c
    out[:, 3:] = (cross(r, out[:, :3]) + np.matmul(eye, al[:, :, None])[:, :, 0]
                  + cross(w, np.matmul(eye, w[:, :, None])[:, :, 0]))
    return out
