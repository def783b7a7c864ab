"""Input validation shared by every module: messages name the field, the value and the rule."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["finite_number", "finite_vector", "nonnegative", "positive", "shown", "vector3"]


def shown(value: Any, limit: int = 80) -> str:
    """repr of a user value for an error message, cut to ``limit`` characters (a 50 MB array
    must not come back as a 50 MB message)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def finite_number(name: str, value: Any) -> float:
    """``value`` as a float; ValueError unless it is one finite real number (bools refused)."""
    if isinstance(value, bool | str | bytes):
        raise ValueError(f"{name}={shown(value)}: must be a finite number")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name}={shown(value)}: must be a finite number") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name}={shown(value)}: must be a finite number")
    return out


def positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0; ``unit`` (e.g. ``"m"``) goes into the message."""
    out = finite_number(name, value)
    if out <= 0.0:
        raise ValueError(f"{name}={shown(value)}: must be > 0" + (f" ({unit})" if unit else ""))
    return out


def nonnegative(name: str, value: Any, unit: str = "") -> float:
    """A finite number >= 0."""
    out = finite_number(name, value)
    if out < 0.0:
        raise ValueError(f"{name}={shown(value)}: must be >= 0" + (f" ({unit})" if unit else ""))
    return out


def finite_vector(name: str, value: ArrayLike, size: int, rule: str) -> NDArray[np.float64]:
    """``size`` finite numbers as a new flat float array; ValueError "<name>=<value>: must be <rule>"."""
    if isinstance(value, str | bytes):
        raise ValueError(f"{name}={shown(value)}: must be {rule}")
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError, RecursionError) as exc:  # Overflow: a 10**400 int
        raise ValueError(f"{name}={shown(value)}: must be {rule}") from exc
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={shown(value)}: must be {rule}")
    return arr


def vector3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Three finite numbers as a new float array of shape (3,)."""
    return finite_vector(name, value, 3, "three finite numbers")
