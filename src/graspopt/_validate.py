"""Input validation shared by every module: messages name the field, the value and the rule."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MAX_MAGNITUDE", "MAX_SLIP_TERM", "MIN_MAGNITUDE", "RANGES", "PhysicalRange",
    "direction3", "finite_number", "finite_vector", "float_array", "in_range",
    "load_direction", "nonnegative", "plannable", "point3", "positive", "ranges_table", "read_bounded", "readonly",
    "real_array",
    "real_or_why", "shown", "vector3", "within_range",
]

#: Magnitudes graspopt accepts for physical parameters (SI units; 0 too where a parameter allows
#: it).  Nothing physical is near the ends (mu ~ 0.1-2, K' ~ mm, forces mN-kN, fingertips ~ cm),
#: and the computations form products of three such numbers (K' mu f_n, r^3 of a fingertip) and
#: squares (N of eq. 10), which must stay normal doubles for a 1e-8..1e-10 solver tolerance to
#: mean anything (mu = 1e155 overflowed, alpha = 1e154 planned garbage).
MIN_MAGNITUDE = 1e-12
MAX_MAGNITUDE = 1e12


class PhysicalRange(NamedTuple):
    """The accepted values of one physical parameter: [low, high] in ``unit`` (0 too when ``zero_ok``)."""

    low: float
    high: float
    unit: str
    zero_ok: bool
    why: str


#: The physical range of each parameter (docs/ranges.md is generated from this table and checked
#: against it).  Inside these ranges every backend's plan matches an independent computation
#: (tests/test_ranges.py plans the corners); outside them the solvers were measured to return
#: wrong optima or fail, and no real hand or object needs them.
RANGES: Mapping[str, PhysicalRange] = MappingProxyType({
    "mu": PhysicalRange(
        1e-3, 10.0, "", False,
        "friction coefficients: lubricated or PTFE contacts (~0.01) to rubber and adhesive pads (a few); "
        "mu = 1e9 planned 1 % above the optimum, 1e12 45 times above"),
    "torsion": PhysicalRange(
        1e-4, 0.1, "m", False,
        "K' is of the order of the contact patch's radius: 0.1 mm to 10 cm; a smaller patch is a point "
        "contact (model='point'); at K' = 1e-5 m the solvers failed on grasps holding well"),
    "f_crush": PhysicalRange(
        0.1, 1e3, "N", False,
        "crushing forces of objects and finger strengths from 0.1 N (soft fruit, tissue) to 1 kN (a strong "
        "hand's finger); at 1e4 N the native plan was 7e-5 above the optimum, at 0.01 N the solvers failed"),
    "f_nom": PhysicalRange(MIN_MAGNITUDE, 1e3, "N", True, "a normal force between f_min and f_crush; a "
                            "subnormal one (5e-324) is no number to compute with"),
    "f_min": PhysicalRange(MIN_MAGNITUDE, 1e3, "N", True, "a force sensor's noise threshold, below f_crush"),
    "alpha": PhysicalRange(
        1e-2, 1e2, "1/N", True,
        "weight of the force error (eq. 1): about 1 / F_nom for forces from 0.01 N to 100 N; 0 leaves the "
        "slip term alone"),
    "beta": PhysicalRange(
        MIN_MAGNITUDE, 1e3, "N", True,
        "weight of the inverse slip distance: beta / alpha of up to a few F_nom^2 (the paper's regime c); "
        "with mu, K' and F_crush it must also keep the least slip term below MAX_SLIP_TERM; 0 is total "
        "confidence in mu"),
    "torque_limit": PhysicalRange(
        1e-4, 1e4, "N*m (N for a prismatic joint)", False,
        "actuator limits from a micro-motor's 0.1 mN*m to an industrial joint's 10 kN*m; limits of 1e-9 "
        "and below made the infeasibility diagnosis fail"),
    "fingertip_radius": PhysicalRange(1e-4, 0.1, "m", False, "fingertip spheres from 0.1 mm to 10 cm"),
    "object_size": PhysicalRange(
        1e-4, 10.0, "m", False, "radii, heights and edge lengths of grasped objects: 0.1 mm to 10 m"),
})


#: The largest "least slip term" a contact may have: beta N / (K' mu F_crush) (soft) or beta N / (mu
#: F_crush) (point), eq. 3's slip term at the largest slip distance the contact can reach (F_crush, no
#: load): every plan's eps is at least this.  Plans were exact up to 1e5 (K' = 1e-4 m, F_crush = 0.1 N,
#: beta = 1 N); at 1e6 the native solver and Clarabel failed on grasps that hold.
MAX_SLIP_TERM = 1e5


def ranges_table() -> str:
    """:data:`RANGES` as the Markdown table of docs/ranges.md (one row per parameter)."""
    rows = ["| parameter | accepted | unit | why |", "|---|---|---|---|"]
    for name, r in RANGES.items():
        accepted = f"[{r.low:g}, {r.high:g}]" + (" or 0" if r.zero_ok and r.low > 0 else "")
        rows.append(f"| `{name}` | {accepted} | {r.unit or '-'} | {r.why} |")
    return "\n".join(rows)


def within_range(name: str, value: float, key: str | None = None) -> float:
    """``value`` if it lies in the physical range ``RANGES[key or name]`` (or is 0 where that range
    allows it), else ValueError "name=value: must be within [low, high] unit (the physical range,
    docs/ranges.md)".  A few comparisons: cheap enough for any entry point."""
    r = RANGES[key or name]
    if r.low <= value <= r.high or (value == 0.0 and r.zero_ok):
        return value
    unit = f" {r.unit}" if r.unit else ""
    zero = "0 or " if r.zero_ok and r.low > 0 else ""
    raise ValueError(f"{name}={shown(value)}: must be {zero}within [{r.low:g}, {r.high:g}]{unit} "
                     "(the physical range, docs/ranges.md)")


#: NumPy dtype kinds that are real numbers: signed and unsigned integers, floats.
_REAL_KINDS = "iuf"
#: What the other kinds are, for "must be real numbers, not ..." (bools are not numbers here:
#: numpy would read True as 1.0; complex ones would lose their imaginary part; strings would be parsed).
_KIND_NAMES = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects",
               "M": "datetimes", "m": "timedeltas", "V": "raw records"}
_REAL_TYPES = (int, float, np.integer, np.floating)
_FLOAT64 = np.dtype(np.float64)


def real_or_why(value: Any) -> tuple[NDArray[Any], str | None]:
    """``value`` as an array and, when it is not real numbers, why not.

    (a float64 array of ``value``'s shape, None) for integers and floats (``value`` itself when it
    already is a float64 array: a dtype-kind test, no loop over the entries); (the array as NumPy
    reads it, what it must be: e.g. ``"real numbers, not booleans"``) for bools, complex numbers,
    strings, bytes, other objects, and an integer beyond the range of a double (10**400).  An
    object array is looked at entry by entry (Python ints too large for int64 make one).  The
    values are not checked (NaN and inf pass).
    Raises ValueError (a message without the field's name: the caller names it) only for what is
    no array at all (ragged nesting, an object NumPy cannot read).  The one rule for "real numbers" of every public
    entry point, the per-tick ones included (which flag what this refuses rather than raise).
    """
    if isinstance(value, np.ndarray):
        if value.dtype is _FLOAT64:  # (the usual tick: no further test)
            return value, None
        raw: NDArray[Any] = value
    elif isinstance(value, str | bytes):
        return np.asarray(value), "real numbers, not strings"
    else:
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError, OverflowError, RecursionError) as exc:
            raise ValueError("not an array of numbers (ragged nesting, or an object NumPy cannot read)") from exc
    kind = raw.dtype.kind
    if kind == "f" and raw.dtype == np.float64:
        return raw, None
    if kind == "O":
        if not all(isinstance(x, _REAL_TYPES) and not isinstance(x, bool) for x in raw.reshape(-1).tolist()):
            return raw, "real numbers, not other objects"
    elif kind not in _REAL_KINDS:
        return raw, f"real numbers, not {_KIND_NAMES.get(kind, str(raw.dtype))}"
    try:
        with np.errstate(over="ignore"):  # a long double beyond the float range: inf, found by the finite checks
            return raw.astype(np.float64), None
    except (OverflowError, TypeError, ValueError):  # a Python int of 10**400
        return raw, "real numbers within the range of a double (|x| <= 1.8e308)"


def real_array(name: str, value: Any) -> NDArray[np.float64]:
    """``value`` as a float64 array of its own shape, values unchecked (NaN passes); ValueError
    "<name>=<value>: must be real numbers, not <what>" unless :func:`real_or_why` accepts it."""
    return float_array(name, value, rule=None)


def shown(value: Any, limit: int = 80) -> str:
    """A user value for an error message: numbers plain (``-1.0``, not ``np.float64(-1.0)``),
    arrays as plain lists (``[0.0, 0.0, 0.0]``, not ``array([0., 0., 0.])``), anything else its
    repr; cut to about ``limit`` characters (a 50 MB array must not come back as a 50 MB message).
    A list or array too long to show whole shows its first entries and how many there are."""
    text = _plain(value, limit)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _plain(value: Any, budget: int) -> str:
    """The text of ``shown`` before its cut; builds about ``budget`` characters of a long list
    or array, never the whole."""
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _plain(value[()], budget)
        if value.size <= budget:
            whole = _plain(value.tolist(), budget)
            if not whole.endswith(" items)]"):
                return whole
        what = "numbers" if value.dtype.kind in "biuf" else "entries"
        shape = "" if value.ndim == 1 else ", shape " + "x".join(str(n) for n in value.shape)
        return _head(value.reshape(-1)[: max(budget, 1)].tolist(), budget, f", ...] ({value.size} {what}{shape})")
    if isinstance(value, np.generic):  # before float: np.float64 is a float, whose repr is np.float64(...)
        return _plain(value.item(), budget)
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        return f"<an integer of about {int(value.bit_length() * 0.30103)} digits>"  # repr may refuse it
    if type(value) is list:
        whole = _head(value, budget, "]")
        return whole if len(whole) <= budget or len(value) < 2 else _head(value, budget, f", ...] ({len(value)} items)")
    if type(value) is tuple:
        return "(" + _head(list(value), budget, ",)" if len(value) == 1 else ")")[1:]
    return repr(value)


def _head(items: list[Any], budget: int, tail: str) -> str:
    """``[a, b, ...`` + ``tail``: as many leading ``items`` as fit in ``budget`` characters (at
    least one); all of them when ``tail`` is just the closing bracket."""
    closing = tail in ("]", ")", ",)")
    parts: list[str] = []
    used = 1 + len(tail)
    for x in items:
        part = _plain(x, max(budget - used, 8))
        if parts and not closing and used + len(part) + 2 > budget:
            break
        parts.append(part)
        used += len(part) + 2
        if closing and used > budget:  # the whole will not fit: the caller shortens
            parts.append("...")
            break
    return "[" + ", ".join(parts) + tail


def readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    """``arr`` itself, made read-only: the arrays a frozen value object hands out."""
    arr.flags.writeable = False
    return arr


def finite_number(name: str, value: Any) -> float:
    """``value`` as a float; ValueError unless it is one finite real number (bools, complex numbers,
    strings refused; a 0-d array is a number)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_ | str | bytes | complex | np.complexfloating):
        raise ValueError(f"{name}={shown(value)}: must be a finite number (a real one)")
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


def whole_number(name: str, value: Any, low: int = 0, unit: str = "") -> int:
    """An integer >= ``low`` (not a bool); ``unit`` (e.g. ``"ticks"``) goes into the message."""
    if not (isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= low):
        raise ValueError(f"{name}={shown(value)}: must be a whole number" + (f" of {unit}" if unit else "")
                         + f" >= {low}")
    return int(value)


def finite_vector(name: str, value: ArrayLike, size: int, rule: str) -> NDArray[np.float64]:
    """``size`` finite numbers as a new flat float array; ValueError "<name>=<value>: must be <rule>"
    (or "must be real numbers, not ..." for bools, complex numbers, strings: :func:`real_or_why`)."""
    try:
        raw, why = real_or_why(value)
    except ValueError as exc:
        raise ValueError(f"{name}={shown(value)}: must be {rule}") from exc.__cause__
    if why is not None:
        raise ValueError(f"{name}={shown(value)}: must be {why} ({rule})")
    arr = np.array(raw, dtype=float)
    # a (6,), (1, 6) or (6, 1) wrench, not a (2, 3) array that happens to hold six numbers
    if arr.size != size or (arr.ndim and max(arr.shape) != size) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={shown(value)}: must be {rule}")
    return arr.reshape(-1)


def vector3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Three finite numbers as a new float array of shape (3,)."""
    return finite_vector(name, value, 3, "three finite numbers")


def point3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """A point, m: three finite numbers within +-MAX_MAGNITUDE (farther cannot be planned)."""
    p = vector3(name, value)
    if np.abs(p).max() > MAX_MAGNITUDE:
        raise ValueError(f"{name}={shown(value)}: coordinates must be within +-{MAX_MAGNITUDE:g} m; "
                         "larger ones cannot be planned in double precision")
    return p


def in_range(name: str, arr: NDArray[np.float64], unit: str) -> NDArray[np.float64]:
    """``arr`` if no entry exceeds MAX_MAGNITUDE in magnitude (NaN passes: NaN in, NaN out),
    else ValueError naming ``name``: beyond it, products overflow or lose every digit."""
    big = np.abs(arr) > MAX_MAGNITUDE
    if big.any():
        raise ValueError(f"{name}: entries must be within +-{MAX_MAGNITUDE:g} {unit}; "
                         f"got {float(arr[big].flat[0])!r}, which cannot be computed reliably in double precision")
    return arr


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


def direction3(name: str, value: ArrayLike, min_norm: float = 1e-12) -> NDArray[np.float64]:
    """The unit vector along three finite numbers of length >= ``min_norm``.

    Scaled by the largest component before normalising: the squares of a huge vector
    (1e200) overflow and a plain v / |v| would give the zero vector.
    """
    v = vector3(name, value)
    big = float(np.abs(v).max())
    if 1e-150 < big < 1e150:  # the squares are normal doubles: v / |v|, as it always was
        length = float(np.linalg.norm(v))
        if not length >= min_norm:
            raise ValueError(f"{name}={shown(value)}: must be a non-zero vector (length >= {min_norm:g})")
        return v / length
    unit = v / big if big > 0.0 else v
    length = float(np.linalg.norm(unit))
    if not length * big >= min_norm:
        raise ValueError(f"{name}={shown(value)}: must be a non-zero vector (length >= {min_norm:g})")
    out: NDArray[np.float64] = unit / length
    return out


def load_direction(name: str, value: ArrayLike, size: int, rule: str,
                   min_norm: float = MIN_MAGNITUDE) -> tuple[NDArray[np.float64], float]:
    """``size`` finite numbers (:func:`finite_vector`) and their norm, the largest |entry|, which
    must be at least ``min_norm``: a direction a caller divides by its norm (a subnormal one,
    1e-320, would give an infinite result).  ValueError "<name>=<value>: must have a norm of at
    least ..."."""
    v = finite_vector(name, value, size, rule)
    norm = float(np.abs(v).max())
    if not norm >= min_norm:
        raise ValueError(f"{name}={shown(value)}: must have a norm of at least {min_norm:g} (its largest |entry|); "
                         + ("it is zero" if norm == 0.0 else f"it is {norm:.3g}, too small to normalise"))
    return v, norm


def plannable(name: str, value: float, unit: str = "", zero_ok: bool = False) -> float:
    """``value`` if its magnitude lies in [MIN_MAGNITUDE, MAX_MAGNITUDE] (or is 0 and
    ``zero_ok``), else ValueError saying it cannot be planned."""
    if (value == 0.0 and zero_ok) or MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE:
        return value
    allowed = "0 or " if zero_ok else ""
    raise ValueError(f"{name}={shown(value)}: magnitude must be {allowed}within [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]"
                     f"{' ' + unit if unit else ''}; values outside cannot be computed reliably in double precision")


def float_array(name: str, value: ArrayLike, rule: str | None = "numbers") -> NDArray[np.float64]:
    """``value`` as a float array of any shape, values unchecked (NaN passes); ValueError naming
    ``name`` when it is not real numbers (strings, bools, complex numbers, objects, 10**400, ragged
    nesting: :func:`real_or_why`), with ``rule`` in the message (None: the rule is "real numbers")."""
    try:
        arr, why = real_or_why(value)
    except ValueError as exc:
        raise ValueError(f"{name}={shown(value)}: must be {rule or 'real numbers (an array of them)'}") \
            from exc.__cause__
    if why is not None:
        raise ValueError(f"{name}={shown(value)}: must be {why}" + (f" ({rule})" if rule else ""))
    return arr
