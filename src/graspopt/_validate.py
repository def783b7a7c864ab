"""Input validation shared by every module: messages name the field, the value and the rule."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["finite_number", "finite_vector", "nonnegative", "positive", "read_bounded", "vector3"]


def finite_number(name: str, value: Any) -> float:
    """``value`` as a float; ValueError unless it is one finite real number (bools refused)."""
    if isinstance(value, bool | str | bytes):
        raise ValueError(f"{name}={value!r}: must be a finite number")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name}={value!r}: must be a finite number") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name}={value!r}: must be a finite number")
    return out


def positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0; ``unit`` (e.g. ``"m"``) goes into the message."""
    out = finite_number(name, value)
    if out <= 0.0:
        raise ValueError(f"{name}={value!r}: must be > 0" + (f" ({unit})" if unit else ""))
    return out


def nonnegative(name: str, value: Any, unit: str = "") -> float:
    """A finite number >= 0."""
    out = finite_number(name, value)
    if out < 0.0:
        raise ValueError(f"{name}={value!r}: must be >= 0" + (f" ({unit})" if unit else ""))
    return out


def finite_vector(name: str, value: ArrayLike, size: int, rule: str) -> NDArray[np.float64]:
    """``size`` finite numbers as a new flat float array; ValueError "<name>=<value>: must be <rule>"."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}={value!r}: must be {rule}") from exc
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r}: must be {rule}")
    return arr


def vector3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Three finite numbers as a new float array of shape (3,)."""
    return finite_vector(name, value, 3, "three finite numbers")


def read_bounded(path: Path, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; ValueError saying why not.

    Reads at most ``limit + 1`` bytes, so a huge file or a device is never read whole.
    """
    try:
        if not path.is_file():
            raise ValueError("cannot read it (no such file, or not a regular file)")
        with path.open("rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise ValueError(f"cannot read it ({exc.strerror})") from None
    if len(raw) > limit:
        raise ValueError(f"larger than {limit} bytes")
    return raw
