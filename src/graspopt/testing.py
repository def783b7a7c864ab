"""Random grasps, wrenches and near-limit loads for tests and benchmarks.

The generators the test-suite and ``graspopt bench`` draw their problems from, for your
own tests too.  Every draw comes from the :class:`numpy.random.Generator` passed in, so a
seed reproduces a case exactly:

```python
import numpy as np
import graspopt as go
from graspopt.testing import near_limit_wrench, random_grasp, random_wrench

rng = np.random.default_rng(7)
grasp = random_grasp(rng, 4)         # 4 contacts around a 5 cm sphere
w = random_wrench(rng)               # forces N(0, 3 N), moments N(0, 0.03 N*m) per axis
cap = go.load_capacity(grasp, w)     # how far w can grow before the grasp fails
hard = near_limit_wrench(cap, 1e-3)  # 0.1 % below that limit: only just holdable
plan = go.plan_forces(grasp, hard)
```

The parameter ranges are those of a small robot hand holding a light object (SI units:
m, N, N*m).  The benchmark's published numbers depend on the exact sequence of draws
below: a change to the order of ``rng`` calls changes its problem pools.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import finite_number, nonnegative, positive, shown
from graspopt.contact import Contact
from graspopt.grasp import Grasp

if TYPE_CHECKING:
    from graspopt.capacity import LoadCapacity

__all__ = [
    "SPHERE_RADIUS", "near_limit_wrench", "opposed_geometry", "random_contact", "random_grasp", "random_mixed_grasp",
    "random_unit", "random_wrench",
]

FloatArray = NDArray[np.float64]

#: Radius of the sphere the random contacts lie on, m.
SPHERE_RADIUS = 0.05
#: How far each normal leans from the grasp's squeezing axis (a random unit vector of this
#: length is added before normalising): ~35 degrees typical, so grasps vary but stay opposed.
_SPREAD = 0.7
#: Betas drawn: no confidence term, and three decades of it.
_BETAS = (0.0, 0.003, 0.03, 0.3)


def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng={shown(rng)}: must be a numpy.random.Generator (numpy.random.default_rng(seed))")
    return rng


def _check_count(k: Any, name: str = "k") -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"{name}={shown(k)}: must be an integer >= 1 (the number of contacts)")
    return int(k)


def _check_model(model: Any) -> str | None:
    if model is not None and model not in ("soft", "point"):
        raise ValueError(f"model={shown(model)}: must be 'soft', 'point' or None (a random one per contact)")
    return model  # type: ignore[no-any-return]


def random_unit(rng: np.random.Generator) -> FloatArray:
    """A unit vector uniformly distributed on the sphere.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draw (three normal variates).

    Returns
    -------
    (3,) ndarray
        Norm 1 (dimensionless).
    """
    v = _check_rng(rng).normal(size=3)
    return v / np.linalg.norm(v)  # type: ignore[no-any-return]


def opposed_geometry(rng: np.random.Generator, k: int, radius: float = SPHERE_RADIUS
                     ) -> tuple[FloatArray, FloatArray]:
    """Contact points and inward normals of ``k`` fingertips on a sphere, on alternating sides.

    A random squeezing axis ``a`` is drawn; contact i's normal is ``+a`` (i even) or ``-a``
    (i odd) plus a random unit vector times 0.7, normalised, so consecutive contacts face each
    other and can squeeze the object (most such grasps can hold a moderate wrench).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws (3 (k + 1) normal variates).
    k : int
        Number of contacts, >= 1.
    radius : float, default 0.05
        Sphere radius, m (the sphere is centred at the world origin).

    Returns
    -------
    positions : (k, 3) ndarray
        Contact points, m: ``-radius * normals``, on the sphere.
    normals : (k, 3) ndarray
        Inward unit normals (pointing from the contact towards the centre).
    """
    k = _check_count(k)
    r = positive("radius", radius, "m")
    base = random_unit(rng)
    normals = np.empty((k, 3))
    for i in range(k):
        n = (base if i % 2 == 0 else -base) + _SPREAD * random_unit(rng)
        normals[i] = n / np.linalg.norm(n)
    return -r * normals, normals


def random_contact(rng: np.random.Generator, position: ArrayLike | None = None, normal: ArrayLike | None = None,
                   *, model: str | None = None, active: bool = True) -> Contact:
    """A contact with random parameters in the ranges of a small hand and a light object.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws.
    position : (3,) array_like, optional
        Contact point, m; default ``-0.05 * normal`` (on the 5 cm sphere).
    normal : (3,) array_like, optional
        Inward normal; default a random unit vector (drawn first).
    model : {"soft", "point"}, optional
        Contact model; default one of the two at random.
    active : bool, default True
        Active (in the objective) or passive (only kept slip-safe and within limits).

    Returns
    -------
    Contact
        mu ~ U(0.3, 1.0); K' ~ U(0.002, 0.01) m (soft only); F_nom ~ U(0.5, 3) N;
        F_crush ~ U(10, 40) N; F_min ~ U(0, 0.3) N; alpha ~ U(0.2, 2); beta one of
        0, 0.003, 0.03, 0.3 (equally likely).  Always a valid Contact (F_min < F_nom < F_crush).
    """
    _check_rng(rng)
    model = _check_model(model)
    n = random_unit(rng) if normal is None else np.asarray(normal, dtype=float)
    p = -SPHERE_RADIUS * n if position is None else position
    # the order of the draws is part of the benchmark's problem pools (see the module notes)
    model = model or str(rng.choice(["soft", "point"]))
    return Contact(
        position=p, normal=n, mu=float(rng.uniform(0.3, 1.0)),
        torsion=float(rng.uniform(0.002, 0.01)) if model == "soft" else None,
        f_nom=float(rng.uniform(0.5, 3.0)), f_crush=float(rng.uniform(10.0, 40.0)),
        f_min=float(rng.uniform(0.0, 0.3)), alpha=float(rng.uniform(0.2, 2.0)),
        beta=float(rng.choice(_BETAS)), model=model, active=active,
    )


def random_grasp(rng: np.random.Generator, k: int, *, model: str | None = None, passive: bool = False) -> Grasp:
    """``k`` random contacts around a 5 cm sphere (:func:`opposed_geometry`, :func:`random_contact`).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws: the geometry first, then each contact's parameters, then the origin.
    k : int
        Number of contacts, >= 1.
    model : {"soft", "point"}, optional
        Every contact's model; default one at random per contact.
    passive : bool, default False
        Make the last contact passive (slip-safe and within limits, not in the objective).

    Returns
    -------
    Grasp
        Contacts on the sphere of radius 0.05 m centred at the world origin; the grasp's
        origin (the reference point of the object's wrench, m) ~ N(0, 0.01 m) per axis.
    """
    model = _check_model(model)
    p, n = opposed_geometry(rng, k)
    contacts = [random_contact(rng, p[i], n[i], model=model, active=not (passive and i == len(p) - 1))
                for i in range(len(p))]
    return Grasp(contacts, origin=rng.normal(scale=0.01, size=3))


def random_mixed_grasp(rng: np.random.Generator, k_min: int = 2, k_max: int = 8) -> Grasp:
    """A :func:`random_grasp` of a random size and mix: k ~ U{k_min..k_max} contacts, each point or soft
    at random, the last one passive one time in three.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws: k, whether a contact is passive, then :func:`random_grasp`'s.
    k_min, k_max : int, default 2 and 8
        Fewest and most contacts, 1 <= k_min <= k_max.

    Returns
    -------
    Grasp
        As :func:`random_grasp`.

    Raises
    ------
    ValueError
        ``k_min`` or ``k_max`` is not an integer >= 1, or ``k_min > k_max``.
    """
    lo, hi = _check_count(k_min, "k_min"), _check_count(k_max, "k_max")
    if lo > hi:
        raise ValueError(f"k_min={lo}, k_max={hi}: k_min must be <= k_max")
    _check_rng(rng)
    k = int(rng.integers(lo, hi + 1))
    passive = bool(rng.integers(0, 3) == 0)
    return random_grasp(rng, k, passive=passive)


def random_wrench(rng: np.random.Generator, force: float = 3.0, moment: float = 0.03) -> FloatArray:
    """A random external wrench on the object, [fx, fy, fz, mx, my, mz].

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws (six normal variates).
    force : float, default 3.0
        Standard deviation of each force component, N (>= 0).
    moment : float, default 0.03
        Standard deviation of each moment component, N*m (>= 0).

    Returns
    -------
    (6,) ndarray
        Forces in N, moments in N*m (about the grasp's origin when used with a Grasp).
    """
    _check_rng(rng)
    f = nonnegative("force", force, "N")
    m = nonnegative("moment", moment, "N*m")
    return np.concatenate([rng.normal(scale=f, size=3), rng.normal(scale=m, size=3)])


def near_limit_wrench(capacity: LoadCapacity, gap: float) -> FloatArray:
    """The load a fraction ``gap`` below the grasp's load capacity: ``w0 + (1 - gap) s* d``.

    Parameters
    ----------
    capacity : LoadCapacity
        The result of :func:`graspopt.load_capacity` (``capacity`` s*, ``direction`` d,
        ``base_wrench`` w0), with or without a hand.
    gap : float
        Relative distance below the limit, <= 1: 1e-6 is a load the grasp can only just hold;
        0 the limit load itself; a negative gap a load beyond it (which no plan can hold).

    Returns
    -------
    (6,) ndarray
        The wrench, N and N*m, moments about the grasp's origin.

    Raises
    ------
    ValueError
        ``capacity`` is not a LoadCapacity, or ``gap`` is not a finite number <= 1.
    """
    from graspopt.capacity import LoadCapacity  # cvxpy: only when a capacity is used

    if not isinstance(capacity, LoadCapacity):
        raise ValueError(f"capacity={shown(capacity)}: must be a LoadCapacity (graspopt.load_capacity(...))")
    e = finite_number("gap", gap)
    if e > 1.0:
        raise ValueError(f"gap={shown(gap)}: must be <= 1 (1 - gap is the fraction of the capacity)")
    return capacity.base_wrench + (1.0 - e) * capacity.capacity * capacity.direction  # type: ignore[no-any-return]
