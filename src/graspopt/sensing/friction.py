"""Friction identification: the static friction coefficient from a slip-onset trace.

:func:`friction_coefficient_from_slip` reads the static friction coefficient
off a slip-onset trace: the friction ratio |f_t| / f_n grows while the
tangential load is increased and drops when the contact breaks away; its peak
before the drop is mu.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from graspopt._linalg import norm
from graspopt._validate import finite_number, shown

__all__ = ["friction_coefficient_from_slip"]


def friction_coefficient_from_slip(
    normal_force: ArrayLike,
    tangential_force: ArrayLike,
    *,
    drop: float = 0.05,
    min_normal_force: float = 0.0,
) -> float:
    """Static friction coefficient from a slip-onset trace: the friction ratio at break-away.

    The trace is a time series recorded while the tangential load on a contact
    is increased until it slips.  The friction ratio r_k = |f_t|_k / f_n_k
    rises while the contact sticks and drops when it breaks away (kinetic
    friction is lower than static friction, and the load is relieved).

    Detection rule: samples with f_n <= ``min_normal_force`` are skipped.
    Break-away is the first sample j at which r_j falls below (1 - drop) times
    the running maximum max(r_0..r_j); the estimate is that running maximum,
    the peak of the ratio before the drop.  The peak must come after the first
    usable sample (the loading must be seen).  A trace whose ratio is only
    lowered by unloading without slip would be read as a break-away too.

    Parameters
    ----------
    normal_force : (T,) array_like
        f_n at each sample, N; finite and >= 0.
    tangential_force : (T,) or (T, k) array_like
        |f_t| at each sample (N, >= 0), or tangential force vectors whose norms are used.
    drop : float, default 0.05
        Relative drop of the ratio that signals break-away, in (0, 1); choose it
        above the ratio's relative noise.
    min_normal_force : float, default 0
        Samples with f_n at or below this (N) carry no usable ratio.

    Returns
    -------
    float
        The estimated static friction coefficient mu (dimensionless).

    Raises
    ------
    ValueError
        If the trace is malformed (shapes, non-finite or negative values, fewer
        than 3 usable samples) or no break-away is found.
    """
    try:
        fn = np.array(normal_force, dtype=float)
        ft = np.array(tangential_force, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError("normal_force, tangential_force: must be arrays of numbers") from exc
    if fn.ndim != 1:
        raise ValueError(f"normal_force of shape {fn.shape}: must be a 1-D time series (T,)")
    if ft.ndim == 2:
        ft = norm(ft, axis=1)  # (NaN rows stay NaN: refused as non-finite below)
    if ft.shape != fn.shape:
        raise ValueError(
            f"tangential_force of shape {np.shape(tangential_force)}: must be (T,) or (T, k) "
            f"with T = {fn.shape[0]} like normal_force"
        )
    if not (np.all(np.isfinite(fn)) and np.all(np.isfinite(ft))):
        raise ValueError("normal_force, tangential_force: must be finite")
    if np.any(fn < 0.0):
        raise ValueError(f"normal_force: must be >= 0 (N), min is {shown(fn.min())}")
    if np.any(ft < 0.0):
        raise ValueError(f"tangential_force: magnitudes must be >= 0 (N), min is {shown(ft.min())}")
    drop = finite_number("drop", drop)
    if not 0.0 < drop < 1.0:
        raise ValueError(f"drop={shown(drop)}: must lie in (0, 1)")
    min_fn = finite_number("min_normal_force", min_normal_force)
    if min_fn < 0.0:
        raise ValueError(f"min_normal_force={shown(min_normal_force)}: must be >= 0 (N)")
    usable = fn > min_fn
    if int(np.count_nonzero(usable)) < 3:
        raise ValueError(
            f"normal_force: only {int(np.count_nonzero(usable))} samples with f_n > "
            f"min_normal_force={shown(min_fn)}; need at least 3"
        )
    with np.errstate(over="ignore"):  # |f_t| / f_n beyond the float range is inf: refused as the peak below
        ratio = ft[usable] / fn[usable]
    running = np.maximum.accumulate(ratio)
    below = np.flatnonzero(ratio < (1.0 - drop) * running)
    if below.size == 0:
        raise ValueError(
            f"no break-away found: the friction ratio never drops by drop={shown(drop)} "
            f"({100 * drop:g}%) below its running peak (max ratio {running[-1]:.6g})"
        )
    j = int(below[0])
    peak = int(np.argmax(ratio[: j + 1]))
    if peak == 0:
        raise ValueError(
            "no break-away found: the friction ratio peaks at the first usable sample, "
            "so the trace does not show the loading before the drop"
        )
    mu = float(ratio[peak])
    if not math.isfinite(mu) or mu <= 0.0:
        raise ValueError(f"no break-away found: the peak friction ratio is {shown(mu)}")
    return mu
