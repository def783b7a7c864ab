"""A validated, immutable fingertip contact.

Conventions (docs/conventions.md): SI units, world frame.  ``normal`` is the
object's *inward* normal at the contact, the direction in which the finger
pushes on the object; the normal force f_n >= 0 acts along it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt import analytic
from graspopt._validate import (
    MAX_MAGNITUDE,
    MAX_SLIP_TERM,
    MIN_MAGNITUDE,
    direction3,
    finite_number,
    point3,
    shown,
    within_range,
)

__all__ = [
    "MAX_MAGNITUDE", "MIN_MAGNITUDE", "Contact", "ContactModel", "tangent_basis", "tangent_frames", "unit_frame",
]

ContactModel = Literal["soft", "point"]


def tangent_frames(normals: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit normals (k, 3) and their right-handed frames [t1, t2, n] (k, 3, 3, as columns).

    t1 is the world axis least aligned with n (the first one on a tie),
    projected onto the tangent plane and normalised; t2 = n x t1.  Deterministic,
    so a plan's local tangential forces are reproducible.  For k non-zero,
    finite normals (normalised here).

    Scalar arithmetic per contact: a grasp has a handful of contacts, and at
    that size Python floats are ~3x faster than NumPy calls (7 vs 18 us for 4
    contacts, measured), which matters in ForcePlanner's per-tick path.
    """
    unit, frames = [], []
    for x, y, z in np.asarray(normals, dtype=float).reshape(-1, 3).tolist():
        x, y, z, u, v, w, p, q, r = unit_frame(x, y, z)
        unit.append((x, y, z))
        frames.append(((u, p, x), (v, q, y), (w, r, z)))  # rows of [t1, t2, n]
    return np.array(unit, dtype=float).reshape(-1, 3), np.array(frames, dtype=float).reshape(-1, 3, 3)


def unit_frame(x: float, y: float, z: float) -> tuple[float, float, float, float, float, float, float, float, float]:
    """The unit normal n, t1 and t2 = n x t1 of one finite, non-zero normal (x, y, z), as 9 floats.

    t1 is e_a - (e_a . n) n, normalised, for the world axis e_a least aligned with n (the
    first one on a tie).  Plain float arithmetic, so that :mod:`graspopt.kernels` compiles
    this same function for the per-tick geometry (one definition of the frames).
    """
    sq = x * x + y * y + z * z
    if not (sq > 1e-150 and sq < 1e150):
        # the squares of a huge (1e160) or tiny normal over/underflow: rescale first, or a
        # huge normal would become the zero vector (one comparison per contact otherwise)
        big = max(abs(x), abs(y), abs(z))
        x, y, z = x / big, y / big, z / big
        sq = x * x + y * y + z * z
    s = 1.0 / math.sqrt(sq)
    x, y, z = x * s, y * s, z * s
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax <= ay and ax <= az:
        u, v, w = 1.0 - x * x, -x * y, -x * z
    elif ay <= az:
        u, v, w = -y * x, 1.0 - y * y, -y * z
    else:
        u, v, w = -z * x, -z * y, 1.0 - z * z
    s = 1.0 / math.sqrt(u * u + v * v + w * w)
    u, v, w = u * s, v * s, w * s
    return x, y, z, u, v, w, y * w - z * v, z * u - x * w, x * v - y * u


def tangent_basis(normal: ArrayLike) -> NDArray[np.float64]:
    """The (3, 3) frame [t1, t2, n] of one unit normal (:func:`tangent_frames`)."""
    return tangent_frames(normal)[1][0]


@dataclass(frozen=True, init=False)
class Contact:
    """One fingertip contact and the parameters of its force law.

    Parameters
    ----------
    position : (3,) array_like
        Contact point in the world frame, m.
    normal : (3,) array_like
        Object's inward normal (the direction the finger pushes), normalised on input.
    mu : float
        Static friction coefficient, > 0.
    f_nom : float
        Nominal normal force F_nom, N; in [f_min, f_crush].
    f_crush : float
        Largest normal force the object (or finger) tolerates, N; > f_min.
    torsion : float, optional
        Torsion coefficient K' of the linearised limit surface |m| <= K' f_n
        (eq. 8'), m.  Required (> 0) for ``model="soft"``; ignored for point contacts.
    f_min : float, default 0
        Sensor noise threshold F_min, N; the planner keeps f_n >= f_min.
    alpha, beta : float, default 1, 0
        Weights of eq. 3 (alpha on |f_n - F_nom| in 1/N... units as in the paper;
        beta on the inverse slip distance).  Finite, >= 0, not both zero.
        beta = 0 is alpha/beta = infinity: total confidence in mu.
    model : {"soft", "point"}
        ``"soft"``: soft finger (f_n, 2-D tangential force, torsional moment)
        with the linearised limit surface mu|m| + K'|f_t| <= K' mu f_n (eq. 9).
        ``"point"``: point contact with friction, Coulomb cone, no moment (eq. 7).
    active : bool, default True
        Active (sensorised) contacts enter the planner's objective; passive ones
        are only kept slip-safe and within their force limits.
    name : str, optional
        A label ("thumb"): non-empty, printable text.  It names the contact in plans'
        tables, reasons and JSON (:attr:`graspopt.ForcePlan.contact_names`); without
        one the contact is known by its index.  It does not enter the planning.

    Raises
    ------
    ValueError
        For any field that breaks its rule (the message names field, value and rule),
        including values outside their physical range (:data:`graspopt._validate.RANGES`,
        docs/ranges.md: mu in [1e-3, 10], K' in [1e-4, 0.1] m, F_crush in [0.1, 1e3] N, ...),
        inside which every backend plans exactly; position coordinates beyond 1e12 m.  A normal
        of any finite non-zero length (>= 1e-12) is normalised exactly, huge ones included.
    """

    position: NDArray[np.float64]
    normal: NDArray[np.float64]
    mu: float
    f_nom: float
    f_crush: float
    torsion: float | None = None
    f_min: float = 0.0
    alpha: float = 1.0
    beta: float = 0.0
    model: ContactModel = "soft"
    active: bool = True
    name: str | None = None
    frame: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __init__(
        self,
        *,
        position: ArrayLike,
        normal: ArrayLike,
        mu: float,
        f_nom: float,
        f_crush: float,
        torsion: float | None = None,
        f_min: float = 0.0,
        alpha: float = 1.0,
        beta: float = 0.0,
        model: str = "soft",
        active: bool = True,
        name: str | None = None,
    ) -> None:
        set_ = object.__setattr__
        p = point3("position", position)
        n = direction3("normal", normal)
        if not isinstance(model, str) or model not in ("soft", "point"):
            raise ValueError(f"model={shown(model)}: must be 'soft' or 'point'")
        mu_ = finite_number("mu", mu)
        if mu_ <= 0.0:
            raise ValueError(f"mu={shown(mu)}: must be > 0")
        within_range("mu", mu_)
        k: float | None = None
        if model == "soft":
            if torsion is None:
                raise ValueError("torsion=None: a soft contact needs its torsion coefficient K' > 0 (m)")
            k = finite_number("torsion", torsion)
            if k <= 0.0:
                raise ValueError(f"torsion={shown(torsion)}: must be > 0 (m) for a soft contact")
            within_range("torsion", k)
        elif torsion is not None:
            k = finite_number("torsion", torsion)
        lo = finite_number("f_min", f_min)
        if lo < 0.0:
            raise ValueError(f"f_min={shown(f_min)}: must be >= 0")
        within_range("f_min", lo)
        hi = finite_number("f_crush", f_crush)
        if hi <= lo:
            raise ValueError(f"f_crush={shown(f_crush)}: must be > f_min={shown(lo)}")
        within_range("f_crush", hi)
        nom = finite_number("f_nom", f_nom)
        if not lo <= nom <= hi:
            raise ValueError(f"f_nom={shown(f_nom)}: must lie in [f_min, f_crush] = [{lo}, {hi}]")
        within_range("f_nom", nom)
        a = finite_number("alpha", alpha)
        b = finite_number("beta", beta)
        if a < 0.0:
            raise ValueError(f"alpha={shown(alpha)}: must be >= 0")
        if b < 0.0:
            raise ValueError(f"beta={shown(beta)}: must be >= 0 (beta = 0 means alpha/beta = inf)")
        if a == 0.0 and b == 0.0:
            raise ValueError("alpha=0 and beta=0: at least one weight must be positive")
        within_range("alpha", a)
        within_range("beta", b)
        if not isinstance(active, bool | np.bool_):
            raise ValueError(f"active={shown(active)}: must be True or False")
        if name is not None:
            if not isinstance(name, str):
                raise ValueError(f"name={shown(name)}: must be a string (or None: the contact is known by its index)")
            if not name or not name.isprintable():
                raise ValueError(f"name={shown(name)}: must be non-empty printable text (no newlines, tabs or "
                                 "other control characters)")
        p.flags.writeable = False
        n.flags.writeable = False
        frame = tangent_basis(n)
        frame.flags.writeable = False
        for key, value in (
            ("position", p), ("normal", n), ("mu", mu_), ("torsion", k), ("f_min", lo),
            ("f_crush", hi), ("f_nom", nom), ("alpha", a), ("beta", b), ("model", model),
            ("active", bool(active)), ("name", None if name is None else str(name)), ("frame", frame),
        ):
            set_(self, key, value)
        if b > 0.0:
            # eq. 3's slip term at the largest slip distance (F_crush, no load): every plan's eps is above it
            least = b * self.slip_norm / (mu_ * hi * (k if k is not None and model == "soft" else 1.0))
            if least > MAX_SLIP_TERM:
                what = "K' mu F_crush" if model == "soft" else "mu F_crush"
                raise ValueError(f"beta={shown(beta)}: with mu={shown(mu_)}, torsion={shown(torsion)} and "
                                 f"f_crush={shown(hi)}, its least slip term beta N / ({what}) is {least:.3g}, above "
                                 f"{MAX_SLIP_TERM:g} (the physical range, docs/ranges.md)")

    @property
    def is_soft(self) -> bool:
        """True for the soft-finger model (with a torsional moment)."""
        return self.model == "soft"

    @property
    def dim(self) -> int:
        """Number of contact wrench components: 4 (f_n, f_t1, f_t2, m) soft, 3 point."""
        return 4 if self.is_soft else 3

    @property
    def k_torsion(self) -> float:
        """K' of a soft contact as a float, m (validated > 0); ValueError for a point contact."""
        if self.torsion is None or not self.is_soft:
            raise ValueError(f"model={self.model!r}: a point contact has no torsion coefficient")
        return self.torsion

    @property
    def slip_norm(self) -> float:
        """Norm of the slip-boundary normal: N of eq. 10 (soft) or sqrt(mu^2+1) (eq. 2)."""
        if self.is_soft:
            k = self.k_torsion
            return math.sqrt(k * k + self.mu**2 + k * k * self.mu**2)
        return math.sqrt(self.mu**2 + 1.0)

    def slip_margin(self, f_n: ArrayLike, f_t: ArrayLike, m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Signed distance of the state (f_n, |f_t|, m) from this contact's slip limit, N (> 0: safe).

        :func:`graspopt.analytic.slip_margin` with this contact's model and parameters
        (eq. 10 soft, eq. 2 point; ``m`` is not used for a point contact).  Vectorised.
        """
        return analytic.slip_margin(f_n, f_t, m, mu=self.mu, torsion=self._law_torsion)

    def error_figure(self, f_n: ArrayLike, f_t: ArrayLike, m: ArrayLike = 0.0) -> NDArray[np.float64]:
        """eps of eq. 3 at the state (f_n, |f_t|, m) with this contact's weights and model (inf when slipping).

        :func:`graspopt.analytic.error_figure`; the active flag does not enter (a single finger).
        """
        return analytic.error_figure(f_n, f_t, m, mu=self.mu, f_nom=self.f_nom, alpha=self.alpha, beta=self.beta,
                                     torsion=self._law_torsion)

    @property
    def _law_torsion(self) -> float | None:
        """K' where the model uses it (soft), None for a point contact (a given torsion is ignored there)."""
        return self.torsion if self.is_soft else None

    def replace(self, **changes: Any) -> Contact:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
