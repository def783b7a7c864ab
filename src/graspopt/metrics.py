"""Standard grasp-quality metrics, in bulk: B grasps of one contact layout at a time.

The grasps share their contacts' parameters (mu, K', model, limits: a template
:class:`~graspopt.Grasp` or a sequence of :class:`~graspopt.Contact`) and differ in where the
contacts are: ``positions`` (B, k, 3) and inward ``normals`` (B, k, 3), world frame, m, and the
point ``origins`` (B, 3) about which moments are taken (the object's centre of mass).  Contact
frames follow :func:`graspopt.contact.tangent_frames` (the frames of every plan), so a metric of
one grasp here is that of ``Grasp.from_arrays(positions[b], normals[b], template, origins[b])``.

- :func:`force_closure`, :func:`ferrari_canny`: the epsilon (Q1) metric of Ferrari & Canny
  (1992), "Planning optimal grasps", ICRA, in its L1 and L-infinity forms (Miller & Allen 1999;
  Roa & Suarez 2015, "Grasp quality measures: review and performance", Autonomous Robots 38).
- :func:`grasp_matrix_singular_values`: the smallest singular value of the grasp matrix and the
  isotropy index sigma_min / sigma_max (Li & Sastry 1988, "Task-oriented optimal grasping by
  multifingered robot hands", IEEE J. Robotics and Automation 4; Klein & Blaho 1987).
- :func:`load_capacity_along_gravity`: :func:`graspopt.load_capacity` along gravity, per grasp.
- :func:`metrics_table`: all of them by name, for a results table.

**Primitive wrenches** (the linearisation, docs/metrics.md).  Each contact is linearised at a
unit normal force, f_n = 1:

- the friction cone by the pyramid of ``edges`` edges f_j = n + mu (cos th_j t1 + sin th_j t2),
  th_j = 2 pi j / edges, with (t1, t2, n) the contact's frame; the edges lie on the cone, so the
  pyramid is inscribed in it (every linearised force is one the contact can apply: the metric is
  conservative, by a factor cos(pi / edges) in the tangential reach at worst);
- a soft contact adds the two pure torsional wrenches f = n, m = +-K' n.  The hull of the edges
  and these two points is exactly graspopt's linearised soft-finger limit surface (eq. 9,
  mu |m| + K' |f_t| <= K' mu f_n) with its friction circle replaced by the inscribed polygon:
  eq. 9 at f_n = 1 is the double cone over the circle |f_t| <= mu with apexes m = +-K'.

Wrench of a primitive: w = (f, ((p - origin) x f + m n) / L), with L the **torque scale** (m), so
that every coordinate is a force (N per N of normal force: the metrics are dimensionless).
Default L: each grasp's largest distance from its origin to a contact (1 m where every contact
sits at the origin); give one value for every grasp (e.g. the object's radius) when epsilons of
different grasps of one object are to be compared on the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import MAX_MAGNITUDE, real_array, shown
from graspopt.contact import Contact, tangent_frames
from graspopt.grasp import Grasp, grip_transform

if TYPE_CHECKING:
    from graspopt.capacity import LoadCapacity

__all__ = [
    "FORCE_CLOSURE_RTOL", "LINF_MAX_POINTS", "GravityCapacity", "ferrari_canny", "force_closure",
    "grasp_matrix_singular_values", "load_capacity_along_gravity", "metrics_table", "primitive_wrenches",
    "torque_scales",
]

#: "Zero is in the hull" is decided on the hull's nearest facet: the origin counts as strictly
#: inside (force closure, epsilon > 0) when every facet passes farther than FORCE_CLOSURE_RTOL
#: times the largest primitive wrench's norm from it.  Qhull's facet offsets carry rounding of
#: ~1e-15 of that norm (times a small factor), so 1e-9 separates "on the boundary" from "inside"
#: with a wide margin; a grasp within it (e.g. exactly on the boundary) is not force closure and
#: its epsilon is 0.
FORCE_CLOSURE_RTOL = 1e-9

#: The L-infinity hull's candidate points (one primitive or none per contact, every combination:
#: prod_i (primitives_i + 1)) beyond which :func:`ferrari_canny` refuses (ValueError).  The 6-D
#: hull of a Minkowski sum has many facets: measured on one shared 2-core machine, 4 point
#: contacts with 4 edges (625 candidates) took ~0.9 s a grasp, 4 soft ones with 4 edges (2401)
#: ~3 s, 4 point ones with 8 edges (6561) ~15 s, 4 soft ones with 8 edges (14641) ~45 s; 5 soft
#: contacts with 8 edges (161051) are refused.
LINF_MAX_POINTS = 20_000

_NORMS = ("L1", "Linf")


# ------------------------------------------------------------------------------------------------
# inputs


def _contacts(template: Any) -> tuple[Contact, ...]:
    if isinstance(template, Grasp):
        contacts = template.contacts
    elif isinstance(template, Sequence) and not isinstance(template, str | bytes) and all(
            isinstance(c, Contact) for c in template):
        contacts = tuple(template)
    else:
        raise ValueError(f"grasp_template={shown(template)}: must be a graspopt.Grasp or a sequence of "
                         "graspopt.Contact (the contact parameters every grasp shares)")
    if not contacts:
        raise ValueError("grasp_template: has no contacts; a metric needs at least one")
    return contacts


def _layout(template: Any, positions: ArrayLike, normals: ArrayLike, origins: ArrayLike) -> tuple[
        tuple[Contact, ...], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(contacts, positions (B, k, 3), unit normals (B, k, 3), frames (B, k, 3, 3), origins (B, 3)), checked."""
    contacts = _contacts(template)
    k = len(contacts)
    p = real_array("positions", positions)
    n = real_array("normals", normals)
    o = real_array("origins", origins)
    if p.ndim != 3 or p.shape[1:] != (k, 3):
        raise ValueError(f"positions of shape {p.shape}: must be (B, {k}, 3), one point per contact of the "
                         f"template's {k}, per grasp")
    if n.shape != p.shape:
        raise ValueError(f"normals of shape {n.shape}: must be {p.shape}, the shape of positions")
    if o.shape != (p.shape[0], 3):
        raise ValueError(f"origins of shape {o.shape}: must be ({p.shape[0]}, 3), one point per grasp")
    for name, arr in (("positions", p), ("normals", n), ("origins", o)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: entries must be finite; got {shown(arr[~np.isfinite(arr)].flat[0])}")
    for name, arr in (("positions", p), ("origins", o)):
        if arr.size and np.abs(arr).max() > MAX_MAGNITUDE:
            raise ValueError(f"{name}: coordinates must be within +-{MAX_MAGNITUDE:g} m; got "
                             f"{shown(arr[np.abs(arr) > MAX_MAGNITUDE].flat[0])}")
    if n.size:
        big = np.abs(n).max(axis=-1)
        if not np.all(big >= 1e-12):
            b, i = np.argwhere(big < 1e-12)[0]
            raise ValueError(f"normals[{b}, {i}]={shown(n[b, i])}: must be a non-zero vector (length >= 1e-12)")
    unit, frames = tangent_frames(n.reshape(-1, 3))
    return contacts, p.copy(), unit.reshape(p.shape), frames.reshape(*p.shape, 3), o.copy()


def _edges(edges: Any) -> int:
    if isinstance(edges, bool | np.bool_) or not isinstance(edges, int | np.integer):
        raise ValueError(f"edges={shown(edges)}: must be an integer >= 3 (the friction pyramid's edges)")
    if edges < 3:
        raise ValueError(f"edges={shown(edges)}: must be >= 3 (a friction pyramid needs three edges at least)")
    return int(edges)


def _norm(norm: Any) -> str:
    if not isinstance(norm, str) or norm not in _NORMS:
        raise ValueError(f"norm={shown(norm)}: must be 'L1' or 'Linf'")
    return norm


def torque_scales(positions: NDArray[np.float64], origins: NDArray[np.float64],
                  torque_scale: ArrayLike | None) -> NDArray[np.float64]:
    """The torque scale L (B,) of each grasp, m: ``torque_scale`` (one value or one per grasp, each
    finite and > 0) or, when None, the largest distance from the grasp's origin to a contact (1 m
    where that is 0 or below 1e-12 m: every contact at the origin)."""
    B = positions.shape[0]
    if torque_scale is None:
        r = np.linalg.norm(positions - origins[:, None, :], axis=-1).max(axis=-1, initial=0.0)
        return np.where(r >= 1e-12, r, 1.0)
    L = real_array("torque_scale", torque_scale)
    if L.ndim == 0:
        L = np.full(B, float(L))
    if L.shape != (B,) or not np.all(np.isfinite(L)) or not np.all(L >= 1e-12) or not np.all(L <= MAX_MAGNITUDE):
        raise ValueError(f"torque_scale={shown(torque_scale)}: must be one length or {B} lengths (one per grasp), "
                         f"each finite and in [1e-12, {MAX_MAGNITUDE:g}] m")
    return L.astype(float, copy=True)


# ------------------------------------------------------------------------------------------------
# primitive wrenches and hulls


def _primitives(contacts: tuple[Contact, ...], positions: NDArray[np.float64], frames: NDArray[np.float64],
                origins: NDArray[np.float64], L: NDArray[np.float64], edges: int) -> tuple[NDArray[np.float64], list[
                    slice]]:
    """Scaled primitive wrenches (B, P, 6) and each contact's slice of the P rows."""
    B, k = positions.shape[:2]
    th = 2.0 * np.pi * np.arange(edges) / edges
    mu = np.array([c.mu for c in contacts])
    t1, t2, n = frames[..., 0], frames[..., 1], frames[..., 2]  # (B, k, 3)
    # pyramid edges (B, k, edges, 3)
    f = n[:, :, None, :] + mu[None, :, None, None] * (np.cos(th)[None, None, :, None] * t1[:, :, None, :]
                                                       + np.sin(th)[None, None, :, None] * t2[:, :, None, :])
    r = positions - origins[:, None, :]  # (B, k, 3)
    m = np.cross(r[:, :, None, :], f)
    blocks, slices, start = [], [], 0
    inv = (1.0 / L)[:, None, None]
    for i, c in enumerate(contacts):
        w = np.concatenate([f[:, i], m[:, i] * inv], axis=-1)  # (B, edges, 6)
        if c.is_soft:
            tors = float(c.torsion or 0.0) * n[:, i, None, :] * np.array([1.0, -1.0])[None, :, None]  # (B, 2, 3)
            mt = (np.cross(r[:, i], n[:, i])[:, None, :] + tors) * inv
            w = np.concatenate([w, np.concatenate([np.repeat(n[:, i, None, :], 2, axis=1), mt], axis=-1)], axis=1)
        blocks.append(w)
        slices.append(slice(start, start + w.shape[1]))
        start += w.shape[1]
    return np.concatenate(blocks, axis=1).reshape(B, start, 6), slices


def primitive_wrenches(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike, normals: ArrayLike,
                       origins: ArrayLike, *, edges: int = 8, torque_scale: ArrayLike | None = None
                       ) -> NDArray[np.float64]:
    """The scaled primitive wrenches (B, P, 6) the metrics take their hulls of (the module notes).

    Contact i contributes ``edges`` rows (its pyramid's edges, at f_n = 1), then, for a soft
    contact, two (its torsional wrenches +-K' n); rows in contact order, so P = k edges + 2 (soft
    contacts).  Coordinates (f [N], moment / L [N]) per N of normal force, moments about each
    grasp's origin; L as in :func:`torque_scales`.
    """
    contacts, p, _, frames, o = _layout(grasp_template, positions, normals, origins)
    L = torque_scales(p, o, torque_scale)
    return _primitives(contacts, p, frames, o, L, _edges(edges))[0]


def _offset(points: NDArray[np.float64]) -> float:
    """The signed distance from the origin to the nearest facet of the hull of ``points`` (> 0:
    inside); -inf when the hull is flat in 6-D (qhull refuses it) or has too few points."""
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 7:
        return -math.inf
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):  # flat (every wrench in a hyperplane): no interior at all
        return -math.inf
    return float(-hull.equations[:, -1].max())


def _verdict(offset: float, points: NDArray[np.float64]) -> float:
    """epsilon from the nearest facet's offset: 0 unless above the force-closure tolerance."""
    scale = float(np.linalg.norm(points, axis=1).max()) if len(points) else 0.0
    return offset if offset > FORCE_CLOSURE_RTOL * scale else 0.0


def _linf_points(W: NDArray[np.float64], slices: list[slice]) -> NDArray[np.float64]:
    """The points whose hull is the L-infinity wrench set: the Minkowski sum over the contacts of
    {0} and its primitives, reduced to the hull's vertices after each contact but the last where the
    partial sum is full-dimensional (a flat one is kept whole)."""
    from scipy.spatial import ConvexHull, QhullError

    acc = np.zeros((1, 6))
    for i, s in enumerate(slices):
        own = np.concatenate([np.zeros((1, 6)), W[s]])
        acc = (acc[:, None, :] + own[None, :, :]).reshape(-1, 6)
        if len(acc) > 7 and i < len(slices) - 1:  # (the last sum's hull is the metric's own)
            try:
                acc = acc[ConvexHull(acc).vertices]
            except (QhullError, ValueError):
                pass
    return acc


def _epsilons(W: NDArray[np.float64], slices: list[slice], norm: str) -> NDArray[np.float64]:
    out = np.empty(W.shape[0])
    for b in range(W.shape[0]):
        pts = W[b] if norm == "L1" else _linf_points(W[b], slices)
        out[b] = _verdict(_offset(pts), pts)
    return out


def _check_linf_size(slices: list[slice]) -> None:
    count = math.prod(s.stop - s.start + 1 for s in slices)
    if count > LINF_MAX_POINTS:
        raise ValueError(f"norm='Linf' for {len(slices)} contacts of {[s.stop - s.start for s in slices]} primitive "
                         f"wrenches: {count} candidate points (prod of (primitives + 1)) exceed LINF_MAX_POINTS = "
                         f"{LINF_MAX_POINTS}; use fewer edges, norm='L1', or fewer contacts")


# ------------------------------------------------------------------------------------------------
# the metrics


def ferrari_canny(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike, normals: ArrayLike,
                  origins: ArrayLike, *, norm: str = "L1", edges: int = 8,
                  torque_scale: ArrayLike | None = None) -> NDArray[np.float64]:
    """The epsilon (Q1) metric of each grasp: the largest origin-centred ball inside its wrench set.

    Ferrari & Canny (1992), "Planning optimal grasps", ICRA; its L1 / L-infinity forms as in
    Miller & Allen (1999) and Roa & Suarez (2015), "Grasp quality measures: review and
    performance", Autonomous Robots 38, sec. 3.1.

    Parameters
    ----------
    grasp_template : Grasp or sequence of Contact
        The k contacts' parameters (mu, K', model); their positions, normals and the template's
        origin are not used.
    positions, normals : (B, k, 3) array_like
        Contact points (m) and inward normals (normalised here), world frame, per grasp.
    origins : (B, 3) array_like
        The point moments are taken about, per grasp (m).
    norm : {"L1", "Linf"}
        ``"L1"``: the sum of the normal forces is at most 1; the wrench set is the convex hull of
        the union of every contact's primitive wrenches (module notes).  ``"Linf"``: every normal
        force is at most 1; the set is the hull of the Minkowski sum over the contacts of {0} and
        the contact's primitives (one primitive or none per contact, every combination).  Ferrari &
        Canny write the sum without the 0; with it, the set is exactly "each f_n in [0, 1]", its
        force closure is the L1 one and its epsilon is at least the L1 one.  Cost: prod_i
        (primitives_i + 1) candidate points (pruned to hull vertices contact by contact) and a 6-D
        hull of them per grasp: seconds to a minute a grasp for four contacts (measured figures at
        :data:`LINF_MAX_POINTS`), against milliseconds for L1; beyond LINF_MAX_POINTS candidates it
        is refused.
    edges : int, default 8
        Edges of each friction pyramid, >= 3.
    torque_scale : float or (B,) array_like, optional
        The length L (m) moments are divided by, wrench = (f, m / L), so that the metric is
        unit-consistent (every coordinate a force); default per grasp :func:`torque_scales`.

    Returns
    -------
    (B,) ndarray
        epsilon, dimensionless (N of wrench per N of normal force): the distance from the origin
        to the hull's nearest facet (qhull, ``scipy.spatial.ConvexHull``, in 6-D).  0 where the
        origin is not strictly inside (:data:`FORCE_CLOSURE_RTOL`), and where the hull is flat in
        6-D (e.g. all contacts coplanar with their normals in the plane, or two antipodal point
        contacts: qhull's error is caught, not raised).

    Raises
    ------
    ValueError
        Malformed inputs (shapes, non-finite entries, zero normals, ``norm`` not "L1"/"Linf",
        ``edges`` < 3, a torque scale <= 0) or an L-infinity hull beyond :data:`LINF_MAX_POINTS`.
    """
    norm = _norm(norm)
    contacts, p, _, frames, o = _layout(grasp_template, positions, normals, origins)
    L = torque_scales(p, o, torque_scale)
    W, slices = _primitives(contacts, p, frames, o, L, _edges(edges))
    if norm == "Linf":
        _check_linf_size(slices)
    return _epsilons(W, slices, norm)


def force_closure(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike, normals: ArrayLike,
                  origins: ArrayLike, *, edges: int = 8, torque_scale: ArrayLike | None = None
                  ) -> NDArray[np.bool_]:
    """Whether each grasp is force closure: the origin strictly inside the hull of its primitive wrenches.

    Equivalently the L1 epsilon of :func:`ferrari_canny` is > 0 (the same hull, the same rule):
    the contacts, each within its linearised limit surface (the module notes), can resist every
    wrench.  "Strictly inside" is decided on the hull's nearest facet: farther than
    :data:`FORCE_CLOSURE_RTOL` (1e-9) times the largest primitive wrench's norm from the
    origin.  A flat hull (every wrench in a 5-D subspace) is never force closure.  Parameters as
    :func:`ferrari_canny`; returns a (B,) bool array.  The linearisation is inscribed in each
    friction cone, so a grasp force closure here is force closure with the true cones too; a
    grasp just inside the true cones' closure may not be with few edges.
    """
    return ferrari_canny(grasp_template, positions, normals, origins, norm="L1", edges=edges,
                         torque_scale=torque_scale) > 0.0


def _scaled_G(contacts: tuple[Contact, ...], positions: NDArray[np.float64], frames: NDArray[np.float64],
              origins: NDArray[np.float64], L: NDArray[np.float64]) -> NDArray[np.float64]:
    soft = tuple(c.is_soft for c in contacts)
    n_vars = sum(4 if x else 3 for x in soft)
    G = np.empty((len(positions), 6, n_vars))
    for b in range(len(positions)):
        G[b] = grip_transform(positions[b], frames[b], soft, origins[b])
    G[:, 3:, :] /= L[:, None, None]
    dims = np.where(soft, 4, 3)
    moment_cols = (np.cumsum(dims) - 1)[np.array(soft, dtype=bool)]
    G[:, :, moment_cols] *= L[:, None, None]
    return G


def grasp_matrix_singular_values(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike,
                                 normals: ArrayLike, origins: ArrayLike, *,
                                 torque_scale: ArrayLike | None = None
                                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The smallest singular value of each grasp's grasp matrix and its isotropy index.

    Li & Sastry (1988), "Task-oriented optimal grasping by multifingered robot hands", IEEE J.
    Robotics and Automation 4 (sigma_min: the smallest wrench per unit contact force, how close
    the grasp is to losing a wrench direction); Klein & Blaho (1987) and Roa & Suarez (2015) sec.
    3.3 (isotropy sigma_min / sigma_max: how uniformly the contact forces reach every wrench).

    G is graspopt's grip transform (:func:`graspopt.grasp.grip_transform`, moments about each
    grasp's origin, frames as every plan's) made unit-consistent with the torque scale L:
    its moment rows are divided by L and a soft contact's torsional column multiplied by L (the
    torsional coordinate taken as m / L, a force), i.e. G_s = diag(I3, I3 / L) G diag(1, ..., L, ...).
    Every entry is then dimensionless and sigma is N of wrench per N of contact force.  With
    ``torque_scale=1`` the singular values are those of graspopt's G itself (SI).

    Parameters as :func:`ferrari_canny` (``torque_scale`` the same L).

    Returns
    -------
    sigma_min : (B,) ndarray
        The sixth (smallest of six) singular value of G_s; 0 where G has fewer than 6 columns
        (fewer than six contact coordinates cannot span the wrench space).
    isotropy : (B,) ndarray
        sigma_min / sigma_max, in [0, 1].
    """
    contacts, p, _, frames, o = _layout(grasp_template, positions, normals, origins)
    L = torque_scales(p, o, torque_scale)
    return _singular(_scaled_G(contacts, p, frames, o, L))


def _singular(G: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(sigma_6, sigma_6 / sigma_1) of a stack of G (B, 6, n); zeros where n < 6."""
    if G.shape[2] < 6 or G.shape[0] == 0:
        return np.zeros(G.shape[0]), np.zeros(G.shape[0])
    s = np.asarray(np.linalg.svd(G, compute_uv=False), dtype=np.float64)  # (B, 6), descending
    return s[:, 5].copy(), s[:, 5] / s[:, 0]


class GravityCapacity(NamedTuple):
    """Result of :func:`load_capacity_along_gravity`, one entry per grasp."""

    #: (B,) the largest load along gravity each grasp holds (N of weight per unit of ``gravity``'s
    #: norm: a unit direction gives N, g = (0, 0, -9.81) gives kg); NaN where not computed
    capacity: NDArray[np.float64]
    #: (B,) str: load_capacity's status ("optimal", "optimal_inaccurate"), or "infeasible:<reason>"
    #: (:class:`graspopt.InfeasibleGraspError`'s reason), "solver_error: <message>"
    status: NDArray[np.str_]
    #: (B,) str: the kind of the most sensitive binding limit ("slip", "crush", "f_min", "torque",
    #: "geometry"), "" where not computed
    limit: NDArray[np.str_]


def load_capacity_along_gravity(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike,
                                normals: ArrayLike, origins: ArrayLike, *,
                                gravity: ArrayLike = (0.0, 0.0, -1.0)) -> GravityCapacity:
    """:func:`graspopt.load_capacity` along gravity for each grasp: how heavy an object each holds.

    A plain loop over the grasps (one scaled cone program each, solved by Clarabel directly and certified:
    :func:`graspopt.load_capacity`, about 4 ms each for 4 contacts):
    the load is the pure force ``gravity`` (moments about each origin, the centre of mass: none),
    with every contact's limits from the template (slip, F_crush, F_min; no hand torque limits).
    A grasp that cannot be computed (:class:`graspopt.InfeasibleGraspError`,
    :class:`graspopt.SolverError`) gets NaN and its status says why; nothing is raised for it.

    Parameters
    ----------
    grasp_template, positions, normals, origins
        As :func:`ferrari_canny`.
    gravity : (3,) array_like, default (0, 0, -1)
        The direction of gravity, world frame (non-zero); its norm sets the unit of the capacity.
    """
    from graspopt.capacity import load_capacity
    from graspopt.exceptions import InfeasibleGraspError, SolverError

    contacts, p, n, _, o = _layout(grasp_template, positions, normals, origins)
    g = real_array("gravity", gravity)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or not np.abs(g).max() >= 1e-12:
        raise ValueError(f"gravity={shown(gravity)}: must be three finite numbers, not all zero")
    direction = np.concatenate([g, np.zeros(3)])
    B = len(p)
    cap = np.full(B, np.nan)
    status = np.full(B, "", dtype=object)
    limit = np.full(B, "", dtype=object)
    for b in range(B):
        grasp = Grasp.from_arrays(p[b], n[b], list(contacts), o[b])
        try:
            res: LoadCapacity = load_capacity(grasp, direction)
        except InfeasibleGraspError as exc:
            status[b] = f"infeasible:{exc.reason}"
            continue
        except SolverError as exc:
            status[b] = f"solver_error: {exc}"
            continue
        cap[b], status[b], limit[b] = res.capacity, res.status, res.limit.kind
    return GravityCapacity(cap, status.astype(str), limit.astype(str))


def metrics_table(grasp_template: Grasp | Sequence[Contact], positions: ArrayLike, normals: ArrayLike,
                  origins: ArrayLike, *, edges: int = 8, torque_scale: ArrayLike | None = None,
                  norms: Sequence[str] = ("L1",), capacity: bool = True,
                  gravity: ArrayLike = (0.0, 0.0, -1.0)) -> dict[str, NDArray[Any]]:
    """Every metric of this module for B grasps, by name: one column each of a results table.

    Parameters as :func:`ferrari_canny` (``norms``: the epsilon forms to compute, a subset of
    ("L1", "Linf")), ``capacity``: whether to run :func:`load_capacity_along_gravity` (one cone
    program per grasp, by far the slowest column) with ``gravity``.

    Returns
    -------
    dict of str to (B,) ndarray
        ``"torque_scale"`` (L, m), ``"force_closure"`` (bool), ``"epsilon_L1"`` and/or
        ``"epsilon_Linf"``, ``"sigma_min"``, ``"isotropy"``, and with ``capacity``:
        ``"capacity_gravity"``, ``"capacity_status"``, ``"capacity_limit"``.  Each equals what the
        function of that metric returns for the same inputs (one hull per grasp and norm).
    """
    if isinstance(norms, str) or not all(isinstance(x, str) for x in norms) or not norms:
        raise ValueError(f"norms={shown(norms)}: must be a non-empty sequence of 'L1' and/or 'Linf'")
    wanted = tuple(dict.fromkeys(_norm(x) for x in norms))
    contacts, p, n, frames, o = _layout(grasp_template, positions, normals, origins)
    L = torque_scales(p, o, torque_scale)
    W, slices = _primitives(contacts, p, frames, o, L, _edges(edges))
    if "Linf" in wanted:
        _check_linf_size(slices)
    out: dict[str, NDArray[Any]] = {"torque_scale": L}
    eps = {x: _epsilons(W, slices, x) for x in (*wanted, *(() if "L1" in wanted else ("L1",)))}
    out["force_closure"] = eps["L1"] > 0.0
    for x in wanted:
        out[f"epsilon_{x}"] = eps[x]
    out["sigma_min"], out["isotropy"] = _singular(_scaled_G(contacts, p, frames, o, L))
    if capacity:
        res = load_capacity_along_gravity(contacts, p, n, o, gravity=gravity)
        out["capacity_gravity"], out["capacity_status"], out["capacity_limit"] = res
    return out
