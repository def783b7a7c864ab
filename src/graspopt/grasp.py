"""The grasp: a set of contacts on one object and its grip transform G.

Each contact i has local wrench coordinates c_i = (f_t1, f_t2, f_n[, m]) in
its frame [t1, t2, n] (:func:`graspopt.contact.tangent_basis`): the force the
finger applies on the object is f_i = f_t1 t1 + f_t2 t2 + f_n n and, for a
soft contact, the torsional moment is m n.  The grip transform stacks

    G_i = [[R_i[:, :3]            (3 x dim_i, force part)          ],
           [(p_i - origin) x R_i,  n_i (moment part, soft only)     ]]

so that G c is the total wrench the fingers apply on the object, moments
about ``origin``.  Equilibrium with an external wrench w is G c = -w.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import lru_cache

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import finite_number, finite_vector, float_array, in_range, point3, shown
from graspopt.contact import Contact

__all__ = ["Grasp", "as_wrench", "grip_transform", "local_to_world", "skew", "world_to_local"]

# cyclic index permutations for vectorised cross products: (a x b)_i = a_{i+1} b_{i+2} - a_{i+2} b_{i+1}
_Y = np.array([1, 2, 0])
_Z = np.array([2, 0, 1])


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """The matrix [v]x with [v]x u = v x u."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def as_wrench(wrench: ArrayLike, name: str = "wrench") -> NDArray[np.float64]:
    """Validate a wrench [fx, fy, fz, mx, my, mz] (N, N*m): six finite numbers."""
    return finite_vector(name, wrench, 6, "six finite numbers [fx, fy, fz, mx, my, mz]")


@lru_cache(maxsize=64)
def _grip_columns(soft: tuple[bool, ...]) -> tuple[int, NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """n_vars, the force columns (t1, t2, n per contact) and the moment columns of a layout."""
    dims = np.where(soft, 4, 3)
    offsets = np.concatenate(([0], np.cumsum(dims)[:-1]))
    force = (offsets[:, None] + np.arange(3)).reshape(-1)
    mask = np.array(soft, dtype=bool)
    return int(dims.sum()), force, offsets[mask] + 3, mask


def local_to_world(
    frames: NDArray[np.float64], local: NDArray[np.float64], m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The wrench each finger applies, world frame, from its local coordinates (the map G is made of).

    ``frames`` (k, 3, 3): contact frames [t1, t2, n] as columns; ``local`` (k, 3):
    (f_t1, f_t2, f_n) per contact, N; ``m`` (k,): torsional moments, N*m (0 for point
    contacts).  Returns forces (k, 3), f = f_t1 t1 + f_t2 t2 + f_n n, N, and moments
    (k, 3), m n, N*m.  :func:`world_to_local` is its inverse.
    """
    forces = (frames @ local[:, :, None])[:, :, 0]
    moments = m[:, None] * frames[:, :, 2]
    return forces, moments


def world_to_local(
    frames: NDArray[np.float64], forces: NDArray[np.float64], moments: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(local (k, 3), m (k,)) of world forces and moments (k, 3): the inverse of :func:`local_to_world`.

    local = R' f; m is the moment's component along the normal (a contact transmits
    no other moment, so any other component is dropped).
    """
    local = (frames.transpose(0, 2, 1) @ forces[:, :, None])[:, :, 0]
    m = np.einsum("ki,ki->k", moments, frames[:, :, 2])
    return local, m


def grip_transform(
    positions: NDArray[np.float64], frames: NDArray[np.float64], soft: tuple[bool, ...],
    origin: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """The grip transform G (6, n_vars) of contacts at ``positions`` (k, 3; m) with ``frames``.

    ``frames`` (k, 3, 3) are the contact frames [t1, t2, n] as columns
    (:func:`graspopt.contact.tangent_frames`), ``soft`` (a tuple: the layout's
    cache key) says which contacts carry a torsional moment (4 local coordinates; point contacts have 3); moments are
    about ``origin``.  G c is the wrench the fingers apply on the object (the
    module notes).  Vectorised over the contacts; no validation (callers have
    checked their inputs).
    """
    n_vars, force_cols, moment_cols, mask = _grip_columns(soft)
    k = len(frames)
    r = (np.asarray(positions, dtype=float) - origin).T
    blocks = np.empty((6, k, 3))
    blocks[:3] = frames.transpose(1, 0, 2)
    f = blocks[:3]
    blocks[3:] = r[_Y, :, None] * f[_Z] - r[_Z, :, None] * f[_Y]  # (p - origin) x each frame column
    G = np.zeros((6, n_vars))
    G[:, force_cols] = blocks.reshape(6, 3 * k)
    G[3:, moment_cols] = frames[mask, :, 2].T
    return G


class Grasp:
    """Contacts on one object, with the grip transform and its null space.

    Parameters
    ----------
    contacts : sequence of Contact
        The fingertip contacts, in finger order.
    origin : (3,) array_like
        Point about which wrench moments are taken, world frame, m (coordinates within +-1e12).

    Attributes
    ----------
    names : tuple of (str or None)
        Each contact's :attr:`Contact.name <graspopt.Contact.name>` (None: unnamed, known by its
        index), read once here (plans and a ForcePlanner's ticks share it).

    Raises
    ------
    ValueError
        ``contacts`` is not an iterable of :class:`Contact`, or ``origin`` not three finite numbers
        within +-1e12 m (a contact position's range).
    """

    def __init__(self, contacts: Iterable[Contact], origin: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        if isinstance(contacts, Contact | str | bytes):
            raise ValueError(f"contacts={shown(contacts)}: must be a sequence of graspopt.Contact "
                             "(a single contact goes in a list)")
        try:
            self.contacts: tuple[Contact, ...] = tuple(contacts)
        except TypeError as exc:  # Grasp(None), Grasp(5)
            raise ValueError(f"contacts={shown(contacts)}: must be a sequence of graspopt.Contact") from exc
        for i, c in enumerate(self.contacts):
            if not isinstance(c, Contact):
                raise ValueError(f"contacts[{i}]={shown(c)}: must be a graspopt.Contact")
        self.origin = point3("origin", origin)
        self.names: tuple[str | None, ...] = tuple(c.name for c in self.contacts)
        dims = [c.dim for c in self.contacts]
        #: index of contact i's first local coordinate in the stacked vector c
        self.offsets: tuple[int, ...] = tuple(int(x) for x in np.cumsum([0, *dims])[:-1])
        self.n_vars = int(sum(dims))
        self.G = self._grip_transform()

    def __len__(self) -> int:
        return len(self.contacts)

    def __repr__(self) -> str:
        models = ",".join(c.model for c in self.contacts)
        return f"Grasp({len(self)} contacts [{models}], origin={self.origin.tolist()})"

    @property
    def frames(self) -> NDArray[np.float64]:
        """Local contact frames, (k, 3, 3): columns t1, t2, n (inward normal)."""
        return np.array([c.frame for c in self.contacts]).reshape(len(self), 3, 3)

    @property
    def positions(self) -> NDArray[np.float64]:
        """Contact points, (k, 3), world frame, m."""
        return np.array([c.position for c in self.contacts]).reshape(len(self), 3)

    @property
    def normals(self) -> NDArray[np.float64]:
        """Inward contact normals, (k, 3), world frame."""
        return np.array([c.normal for c in self.contacts]).reshape(len(self), 3)

    @property
    def _soft(self) -> tuple[bool, ...]:
        return tuple(c.is_soft for c in self.contacts)

    def _grip_transform(self) -> NDArray[np.float64]:
        if not self.contacts:
            return np.zeros((6, 0))
        return grip_transform(self.positions, self.frames, self._soft, self.origin)

    def _vector(self, c: ArrayLike) -> NDArray[np.float64]:
        c = float_array("c", c, f"{self.n_vars} numbers (the stacked local contact vector)")
        if c.shape != (self.n_vars,):
            raise ValueError(f"c of shape {c.shape}: must be ({self.n_vars},), the stacked local contact vector")
        return c

    def split(self, c: ArrayLike) -> list[NDArray[np.float64]]:
        """Split a stacked local vector c (n_vars numbers) into per-contact pieces."""
        c = self._vector(c)
        return [c[j : j + k.dim] for k, j in zip(self.contacts, self.offsets, strict=True)]

    def world_wrenches(self, c: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Forces (k, 3) and torsional moments (k, 3) the fingers apply, world frame (:func:`local_to_world`).

        Entries of c beyond +-1e12 (N, N*m) are refused (ValueError)."""
        c = in_range("c", self._vector(c), "N or N*m")
        _, force_cols, moment_cols, soft = _grip_columns(self._soft)
        m = np.zeros(len(self))
        m[soft] = c[moment_cols]
        return local_to_world(self.frames, c[force_cols].reshape(-1, 3), m)

    def local_vector(self, forces: ArrayLike, moments: ArrayLike) -> NDArray[np.float64]:
        """The stacked local vector c of world forces and moments (k, 3) per contact (:func:`world_to_local`).

        The inverse of :meth:`world_wrenches` for moments along the normals; a point
        contact's moment, and any component off a normal, is dropped.  Entries beyond +-1e12
        (N, N*m) are refused (ValueError).
        """
        k = len(self)
        f = float_array("forces", forces, f"({k}, 3) numbers (N)")
        mo = float_array("moments", moments, f"({k}, 3) numbers (N*m)")
        for name, arr in (("forces", f), ("moments", mo)):
            if arr.shape != (k, 3):
                raise ValueError(f"{name} of shape {arr.shape}: must be ({k}, 3), one world vector per contact")
            in_range(name, arr, "N" if name == "forces" else "N*m")
        local, m = world_to_local(self.frames, f, mo)
        _, force_cols, moment_cols, soft = _grip_columns(self._soft)
        c = np.zeros(self.n_vars)
        c[force_cols] = local.reshape(-1)
        c[moment_cols] = m[soft]
        return c

    def particular_solution(self, wrench: ArrayLike) -> NDArray[np.float64]:
        """Minimum-norm local contact vector c_p with G c_p = -wrench (least squares)."""
        w = as_wrench(wrench)
        return np.asarray(np.linalg.lstsq(self.G, -w, rcond=None)[0])

    def internal_forces(self, rtol: float = 1e-10) -> NDArray[np.float64]:
        """Orthonormal basis E (n_vars, r) of the null space of G: the internal forces.

        Any equilibrium solution is c = c_p + E y.  ``rtol`` in (0, 1).
        """
        rtol = finite_number("rtol", rtol)
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"rtol={shown(rtol)}: must lie in (0, 1)")
        return np.asarray(scipy.linalg.null_space(self.G, rcond=rtol))

    def rank(self) -> int:
        """Rank of G (6 when the contacts can, in principle, resist every wrench)."""
        return int(np.linalg.matrix_rank(self.G)) if self.n_vars else 0

    @classmethod
    def from_arrays(
        cls,
        positions: ArrayLike,
        normals: ArrayLike,
        template: Contact | Sequence[Contact],
        origin: ArrayLike = (0.0, 0.0, 0.0),
    ) -> Grasp:
        """Grasp with new contact points and normals, parameters from ``template``."""
        p = float_array("positions", positions, "(k, 3) numbers")
        n = float_array("normals", normals, "(k, 3) numbers")
        if p.shape[-1:] != (3,) or p.shape != n.shape or p.ndim > 2:
            raise ValueError(f"positions {p.shape} and normals {n.shape}: must have the same shape (k, 3)")
        p, n = p.reshape(-1, 3), n.reshape(-1, 3)
        if isinstance(template, Contact):
            temps = [template] * len(p)
        elif isinstance(template, Sequence) and all(isinstance(t, Contact) for t in template):
            temps = list(template)
        else:
            raise ValueError(f"template={shown(template)}: must be a Contact or a sequence of Contacts")
        if len(temps) != len(p):
            raise ValueError(f"template: {len(temps)} contacts for {len(p)} positions")
        return cls((t.replace(position=pi, normal=ni) for t, pi, ni in zip(temps, p, n, strict=True)), origin)
