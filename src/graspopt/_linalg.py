"""Small linear-algebra helpers for the per-tick path."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["cross", "norm", "same_bits"]


def cross(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """a x b over the last axis (length 3), broadcasting like :func:`numpy.cross`.

    The same numbers as numpy.cross for 3-vectors at a third of its cost on the
    (k, 3) arrays of one tick (numpy.cross moves axes and checks shapes first).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def same_bits(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """True when two float arrays hold the same shape and bits: a tick's cache test (~0.2 us, ~10x
    cheaper than numpy.array_equal; NaN equals the same NaN)."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def norm(a: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Euclidean norm over ``axis`` without squaring: finite wherever the norm is.

    numpy.linalg.norm squares first, so it overflows (inf, and a RuntimeWarning) from
    components of ~1.3e154 on; hypot never does.  An empty axis has norm 0.
    """
    a = np.asarray(a, dtype=float)
    if a.shape[axis] == 0:  # (hypot's reduction has no identity)
        return np.zeros(np.delete(a.shape, axis))
    with np.errstate(invalid="ignore"):  # (NaN in, NaN out, no warning: callers refuse it)
        return np.asarray(np.hypot.reduce(a, axis=axis))
