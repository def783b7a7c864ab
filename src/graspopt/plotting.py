"""Matplotlib helpers for the notebooks: the paper's figures, hands, objects, fingertips.

Nothing here imports matplotlib at module level: the mesh and skeleton
functions return NumPy arrays, and the ``draw_*`` / ``plot_*`` functions take
an existing matplotlib ``Axes`` (a 3-D one, ``projection="3d"``, where they draw
in space) and only call its methods.  So ``import graspopt.plotting`` works
without matplotlib, and the package never picks a backend.

Conventions (docs/conventions.md): SI units, world frame; a contact force
arrow is what the finger applies on the object, drawn with its tip at the
contact point (the finger pushes from outside the object).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import shown
from graspopt.contact import tangent_basis

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.axes import Axes
    from mpl_toolkits.mplot3d.axes3d import Axes3D

    from graspopt.robot import Hand
    from graspopt.solution import ForcePlan

__all__ = [
    "HandSkeleton",
    "draw_contact_forces",
    "draw_hand",
    "draw_surface",
    "hand_skeleton",
    "label_axes_3d",
    "limit_surface_mesh",
    "log_scale_readable",
    "plot_admissible_region",
    "plot_torques",
    "set_axes_equal",
    "shade_slip",
    "slip_intervals",
    "surface_mesh",
]

FloatArray = NDArray[np.float64]
Mesh = tuple[FloatArray, FloatArray, FloatArray]


def _count(name: str, n: Any, minimum: int = 3) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < minimum:
        raise ValueError(f"{name}={shown(n)}: must be an integer >= {minimum}")
    return int(n)


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}={shown(value)}: must be a finite number > 0") from exc
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name}={shown(value)}: must be a finite number > 0")
    return v


# --------------------------------------------------------------------------- the law's regions


def limit_surface_mesh(mu: float, torsion: float, f_n_max: float, *, n: int = 25, n_around: int = 49) -> Mesh:
    """The boundary of the slip-safe region of eq. 9 in (f_n, f_t, m) space, as a mesh.

    The linearised limit surface mu |m| + K' |f_t| <= K' mu f_n is a pyramid with
    apex at the origin whose cross-section at normal force f_n is the diamond
    |f_t| / (mu f_n) + |m| / (K' f_n) <= 1 (f_t signed: one tangential axis).
    The mesh walks ``n`` normal forces in [0, f_n_max] and ``n_around`` points
    around each diamond.

    Parameters
    ----------
    mu : float
        Friction coefficient, > 0.
    torsion : float
        K', m, > 0.
    f_n_max : float
        Largest normal force drawn, N, > 0.

    Returns
    -------
    F_n, F_t, M : (n, n_around) ndarray
        Normal force (N), signed tangential force (N) and torsional moment
        (N*m) on the boundary, ready for ``Axes3D.plot_surface``.
    """
    mu = _positive("mu", mu)
    k = _positive("torsion", torsion)
    f_max = _positive("f_n_max", f_n_max)
    n = _count("n", n, 2)
    n_around = _count("n_around", n_around, 5)
    f_n = np.linspace(0.0, f_max, n)
    theta = np.linspace(0.0, 2.0 * np.pi, n_around)
    c, s = np.cos(theta), np.sin(theta)
    l1 = np.abs(c) + np.abs(s)  # the unit L1 diamond, walked by angle
    F_n = np.repeat(f_n[:, None], n_around, axis=1)
    F_t = F_n * (mu * c / l1)[None, :]
    M = F_n * (k * s / l1)[None, :]
    return F_n, F_t, M


def plot_admissible_region(
    ax: Axes,
    *,
    mu: float,
    f_crush: float,
    f_min: float = 0.0,
    f_t_max: float | None = None,
    color: str = "tab:green",
    labels: bool = True,
) -> None:
    """Fig. 2 of the paper: the admissible region of one contact in the f_n - f_t plane.

    Shades f_min <= f_n <= F_crush, |f_t| <= mu f_n (f_n on the horizontal axis,
    f_t vertical, both signs of f_t) and draws the slip lines f_t = +-mu f_n,
    F_crush and F_min.

    Parameters
    ----------
    ax : matplotlib Axes (2-D)
    mu : float
        Friction coefficient, > 0.
    f_crush, f_min : float
        Crush limit and sensor noise threshold, N (0 <= f_min < f_crush).
    f_t_max : float, optional
        Vertical extent of the plot, N; default mu * F_crush * 1.1.
    """
    mu = _positive("mu", mu)
    f_crush = _positive("f_crush", f_crush)
    if not (np.isfinite(f_min) and 0.0 <= f_min < f_crush):
        raise ValueError(f"f_min={shown(f_min)}: must satisfy 0 <= f_min < f_crush={shown(f_crush)}")
    top = 1.1 * mu * f_crush if f_t_max is None else _positive("f_t_max", f_t_max)
    f = np.linspace(f_min, f_crush, 200)
    ax.fill_between(f, -mu * f, mu * f, color=color, alpha=0.2,
                    label="admissible (no slip, no crush)" if labels else None)
    f_line = np.linspace(0.0, 1.1 * f_crush, 2)
    ax.plot(f_line, mu * f_line, "k-", lw=1.2, label=r"slip line $f_t = \pm\mu f_n$" if labels else None)
    ax.plot(f_line, -mu * f_line, "k-", lw=1.2)
    ax.axvline(f_crush, color="tab:red", ls="--", lw=1.2, label=r"$F_{crush}$" if labels else None)
    if f_min > 0.0:
        ax.axvline(f_min, color="tab:purple", ls=":", lw=1.2, label=r"$F_{min}$ (noise)" if labels else None)
    ax.set_xlim(0.0, 1.1 * f_crush)
    ax.set_ylim(-top, top)
    ax.set_xlabel(r"normal force $f_n$ [N]")
    ax.set_ylabel(r"tangential force $f_t$ [N]")


# --------------------------------------------------------------------------- time series


def slip_intervals(t: ArrayLike, slip: ArrayLike) -> list[tuple[float, float]]:
    """The time intervals [t_start, t_end] during which ``slip`` is True.

    Each maximal run of consecutive True samples gives one interval, from its
    first sample's time to its last one's (a single sample gives t_start = t_end).
    The number of intervals is the number of slip events counted from the start
    (a run at t[0] counts).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    s = np.asarray(slip, dtype=bool).reshape(-1)
    if t.shape != s.shape:
        raise ValueError(f"t of shape {t.shape} and slip of shape {s.shape}: must have the same length")
    if s.size == 0:
        return []
    edges = np.diff(np.concatenate(([0], s.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)]


def shade_slip(ax: Axes, t: ArrayLike, slip: ArrayLike, *, color: str = "tab:red",
               alpha: float = 0.15, label: str | None = "slipping") -> int:
    """Shade the slip intervals of a time series on ``ax``; return how many there are."""
    spans = slip_intervals(t, slip)
    t = np.asarray(t, dtype=float).reshape(-1)
    half = 0.5 * float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a - half, b + half, color=color, alpha=alpha, lw=0, label=label if i == 0 else None)
    return len(spans)


# --------------------------------------------------------------------------- axes


def _plain_number(v: float, _pos: Any = None) -> str:
    """A log axis' tick label as a plain number (0.001, 0.5, 20), powers of ten beyond 1e-4 .. 1e5."""
    if v <= 0.0 or not np.isfinite(v):
        return ""
    if 1e-4 <= v < 1e5:
        return f"{v:.6g}"
    exponent = np.log10(v)
    if np.isclose(exponent, round(exponent)):
        return rf"$10^{{{round(exponent)}}}$"
    return f"{v:.0e}"


#: The tick multiples a readable log axis tries per decade, fewest first.
_LOG_SUBS = ((1.0,), (1.0, 2.0, 5.0), (1.0, 2.0, 3.0, 5.0, 7.0), tuple(float(i) for i in range(1, 10)))


def log_scale_readable(ax: Axes, which: str = "y", *, min_ticks: int = 3) -> None:
    """A log scale on the x or y axis of ``ax`` with at least ``min_ticks`` labelled ticks, as plain numbers.

    Each time the axis is drawn its major ticks are the decades (1, 10, 100) where the view
    spans enough of them, else 1, 2 and 5 per decade, else 1, 2, 3, 5, 7, else every integer
    multiple, else (a view too narrow for these) evenly spaced ticks as on a linear axis; the
    labels read 0.01, 0.2, 5 rather than 10^-2 (powers of ten outside 1e-4 .. 1e5).
    Minor ticks stay unlabelled.  (Matplotlib's own log axis labels only the decades, so a
    quantity between 0.001 and 3 mm gets about two labels; ``symlog`` with a linear range
    around 0 shows "0" and "10^0".)  Non-positive values are not drawn on a log axis: an
    all-zero start of a series disappears.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    min_ticks = _count("min_ticks", min_ticks, 1)
    if which not in ("x", "y"):
        raise ValueError(f"which={which!r}: must be 'x' or 'y'")

    class ReadableLogLocator(LogLocator):
        """LogLocator with the fewest subs that give ``min_ticks`` ticks in view."""

        def tick_values(self, vmin: float, vmax: float) -> Any:
            lo, hi = min(vmin, vmax), max(vmin, vmax)
            for subs in _LOG_SUBS:
                self.set_params(subs=subs)
                ticks = np.asarray(super().tick_values(vmin, vmax), dtype=float)
                inside = np.count_nonzero((ticks >= lo * (1 - 1e-9)) & (ticks <= hi * (1 + 1e-9)))
                if inside >= min_ticks:
                    return ticks
            linear = np.asarray(MaxNLocator(nbins=max(min_ticks, 4), steps=[1, 2, 5, 10]).tick_values(lo, hi))
            return linear[linear > 0.0]

    axis = ax.yaxis if which == "y" else ax.xaxis
    (ax.set_yscale if which == "y" else ax.set_xscale)("log")
    axis.set_major_locator(ReadableLogLocator(base=10.0))
    axis.set_major_formatter(FuncFormatter(_plain_number))
    axis.set_minor_formatter(NullFormatter())


# --------------------------------------------------------------------------- hands


class HandSkeleton(NamedTuple):
    """A hand's kinematic skeleton at one configuration, world frame (m).

    Attributes
    ----------
    segments : (S, 2, 3) ndarray
        Line segments: parent joint -> child joint for every joint (a root
        joint's parent is the hand's base origin), then fingertip frame's
        joint -> fingertip centre for every finger.
    joints : (nj, 3) ndarray
        Joint positions (the universe/base excluded).
    tips : (k, 3) ndarray
        Fingertip sphere centres, in finger order.
    joint_names : tuple of str
        Names of the joints in ``joints`` order.
    """

    segments: FloatArray
    joints: FloatArray
    tips: FloatArray
    joint_names: tuple[str, ...]


def hand_skeleton(hand: Hand, q: ArrayLike) -> HandSkeleton:
    """Joint placements and link segments of ``hand`` at ``q`` (Pinocchio forward kinematics).

    Runs ``pinocchio.forwardKinematics`` and ``updateFramePlacements`` on ``hand.data``,
    the hand's work space (its :class:`~graspopt.robot.HandState` keeps copies, so the
    hand's kinematics at another q are not disturbed).
    """
    import pinocchio as pin

    model, data = hand.model, hand.data
    qq = np.asarray(q, dtype=float).reshape(-1)
    if qq.shape != (model.nq,) or not np.all(np.isfinite(qq)):
        raise ValueError(f"q: must be {model.nq} finite joint positions, got shape {np.shape(q)}")
    pin.forwardKinematics(model, data, qq)
    pin.updateFramePlacements(model, data)
    pos = np.array([np.array(data.oMi[j].translation) for j in range(model.njoints)])
    segments = [(pos[model.parents[j]], pos[j]) for j in range(1, model.njoints)]
    tips = []
    for fid in hand.fingertip_frame_ids:
        tip = np.array(data.oMf[fid].translation)
        segments.append((pos[model.frames[fid].parentJoint], tip))
        tips.append(tip)
    return HandSkeleton(
        segments=np.array(segments, dtype=float).reshape(-1, 2, 3),
        joints=pos[1:],
        tips=np.array(tips, dtype=float).reshape(-1, 3),
        joint_names=tuple(str(model.names[j]) for j in range(1, model.njoints)),
    )


def draw_hand(
    ax: Axes3D,
    hand: Hand,
    q: ArrayLike,
    *,
    color: str = "0.35",
    tip_color: str = "tab:orange",
    linewidth: float = 3.0,
    n: int = 12,
) -> HandSkeleton:
    """Draw ``hand`` at ``q`` on a 3-D axes: links as lines, joints as dots, fingertip spheres.

    Returns the :class:`HandSkeleton` that was drawn.
    """
    from graspopt.robot import Sphere

    sk = hand_skeleton(hand, q)
    for a, b in sk.segments:
        ax.plot(*np.column_stack((a, b)), color=color, lw=linewidth, solid_capstyle="round")
    ax.scatter(*sk.joints.T, color="k", s=12, depthshade=False)
    for centre, r in zip(sk.tips, hand.fingertip_radii, strict=True):
        draw_surface(ax, Sphere(centre, float(r)), n=n, color=tip_color, alpha=0.35)
    return sk


def plot_torques(ax: Axes, hand: Hand, tau: ArrayLike, *, limits: ArrayLike | None = None,
                 label: str = "planned") -> None:
    """Bar chart of joint torques (N*m) against +-limits (default ``hand.torque_limits``)."""
    tau = np.asarray(tau, dtype=float).reshape(-1)
    if tau.shape != (hand.nv,):
        raise ValueError(f"tau of shape {tau.shape}: must be ({hand.nv},), one per joint")
    lim = np.asarray(hand.torque_limits if limits is None else limits, dtype=float).reshape(-1)
    if lim.size == 1:
        lim = np.full(hand.nv, float(lim[0]))
    if lim.shape != (hand.nv,):
        raise ValueError(f"limits of shape {lim.shape}: must be ({hand.nv},) or one number")
    x = np.arange(hand.nv)
    active = np.isfinite(lim) & (np.abs(tau) >= lim * (1.0 - 1e-6))
    ax.bar(x, tau, color=np.where(active, "tab:red", "tab:blue"), label=label)
    finite = np.isfinite(lim)
    ax.scatter(x[finite], lim[finite], marker="_", s=200, color="k", label=r"$\pm\tau_{max}$")
    ax.scatter(x[finite], -lim[finite], marker="_", s=200, color="k")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels(hand.dof_names, rotation=70, ha="right", fontsize=8)
    ax.set_xlabel("joint")
    ax.set_ylabel(r"joint torque $\tau$ [N m]")


# --------------------------------------------------------------------------- shapes


def _sphere_mesh(center: FloatArray, lin: FloatArray, n: int) -> Mesh:
    u = np.linspace(0.0, 2.0 * np.pi, 2 * n)
    v = np.linspace(0.0, np.pi, n)
    unit = np.stack([np.outer(np.cos(u), np.sin(v)), np.outer(np.sin(u), np.sin(v)),
                     np.outer(np.ones_like(u), np.cos(v))], axis=-1)
    pts = center + unit @ lin.T
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _tube(base: FloatArray, axis: FloatArray, radius: float, length: float, n: int) -> Mesh:
    u, w, _ = tangent_basis(axis).T
    th = np.linspace(0.0, 2.0 * np.pi, 2 * n)
    z = np.linspace(0.0, length, 2)
    ring = np.cos(th)[:, None] * u + np.sin(th)[:, None] * w
    pts = base + z[None, :, None] * axis + radius * ring[:, None, :]
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _disc(centre: FloatArray, axis: FloatArray, radius: float, n: int) -> Mesh:
    u, w, _ = tangent_basis(axis).T
    th = np.linspace(0.0, 2.0 * np.pi, 2 * n)
    r = np.linspace(0.0, radius, 2)
    ring = np.cos(th)[:, None] * u + np.sin(th)[:, None] * w
    pts = centre + r[None, :, None] * ring[:, None, :]
    return pts[..., 0], pts[..., 1], pts[..., 2]


def surface_mesh(shape: Any, *, n: int = 16) -> list[Mesh]:
    """Surface patches (X, Y, Z grids, m) of an object or a fingertip, for ``plot_surface``.

    Understands the grasped objects of :mod:`graspopt.robot` (``Sphere``,
    ``Cylinder`` with its caps, ``Box``: six faces) and the fingertips of
    :mod:`graspopt.sensing` (``SphereTip``, ``EllipsoidTip``, ``CapsuleTip``:
    the cylinder side and the hemispherical cap, not the mounting disc).
    ``n`` sets the resolution (points along a half circle).
    """
    from graspopt.robot import Box, Cylinder, Sphere
    from graspopt.sensing import CapsuleTip, EllipsoidTip, SphereTip

    n = _count("n", n)
    if isinstance(shape, Sphere | SphereTip):
        return [_sphere_mesh(np.asarray(shape.center), shape.radius * np.eye(3), n)]
    if isinstance(shape, EllipsoidTip):
        lin = np.asarray(shape.rotation) * np.asarray(shape.semi_axes)
        return [_sphere_mesh(np.asarray(shape.center), lin, n)]
    if isinstance(shape, Cylinder):
        a = np.asarray(shape.axis)
        base = np.asarray(shape.center) - 0.5 * shape.height * a
        return [_tube(base, a, shape.radius, shape.height, n),
                _disc(base, a, shape.radius, n), _disc(base + shape.height * a, a, shape.radius, n)]
    if isinstance(shape, CapsuleTip):
        a = np.asarray(shape.axis)
        side = _tube(np.asarray(shape.center), a, shape.radius, shape.length, n)
        # hemisphere: polar angle from the axis 0..pi/2 about tip_center
        u, w, _ = tangent_basis(a).T
        th = np.linspace(0.0, 2.0 * np.pi, 2 * n)
        ph = np.linspace(0.0, 0.5 * np.pi, max(n // 2, 2))
        d = (np.cos(ph)[None, :, None] * a
             + np.sin(ph)[None, :, None] * (np.cos(th)[:, None, None] * u + np.sin(th)[:, None, None] * w))
        cap = np.asarray(shape.tip_center) + shape.radius * d
        return [side, (cap[..., 0], cap[..., 1], cap[..., 2])]
    if isinstance(shape, Box):
        rot, half, c = np.asarray(shape.rotation), 0.5 * np.asarray(shape.size), np.asarray(shape.center)
        faces = []
        s = np.array([-1.0, 1.0])
        for k in range(3):
            i, j = [x for x in range(3) if x != k]
            for sign in (-1.0, 1.0):
                a_, b_ = np.meshgrid(s * half[i], s * half[j], indexing="ij")
                local = np.zeros((2, 2, 3))
                local[..., i], local[..., j], local[..., k] = a_, b_, sign * half[k]
                pts = c + local @ rot.T
                faces.append((pts[..., 0], pts[..., 1], pts[..., 2]))
        return faces
    raise ValueError(
        f"shape={shape!r}: must be a graspopt Sphere, Cylinder, Box, SphereTip, EllipsoidTip or CapsuleTip"
    )


def draw_surface(ax: Axes3D, shape: Any, *, n: int = 16, color: str = "tab:blue", alpha: float = 0.3,
                 **kwargs: Any) -> None:
    """Draw an object or fingertip (see :func:`surface_mesh`) on a 3-D axes."""
    for X, Y, Z in surface_mesh(shape, n=n):
        ax.plot_surface(X, Y, Z, color=color, alpha=alpha, linewidth=0, shade=True, **kwargs)


def draw_contact_forces(
    ax: Axes3D,
    plan: ForcePlan,
    *,
    scale: float = 0.01,
    color: str = "tab:red",
    normals: bool = False,
    label: str | None = "contact force",
) -> None:
    """Arrows of the forces a plan's fingers apply on the object, tips at the contact points.

    ``scale`` is the arrow length per newton, m/N.  With ``normals=True`` the
    inward contact normals are drawn too, as short grey segments of length
    ``scale`` (1 N worth).
    """
    scale = _positive("scale", scale)
    p = plan.grasp.positions
    f = np.asarray(plan.forces_world, dtype=float)
    ax.quiver(*p.T, *f.T, length=scale, pivot="tip", color=color, arrow_length_ratio=0.25,
              linewidth=2, label=label)
    ax.scatter(*p.T, color=color, s=15, depthshade=False)
    if normals:
        nrm = plan.grasp.normals
        ax.quiver(*p.T, *nrm.T, length=scale, pivot="tip", color="0.5", arrow_length_ratio=0.0, linewidth=1)


def set_axes_equal(ax: Axes3D, points: Sequence[ArrayLike] | ArrayLike | None = None, *, pad: float = 0.05) -> None:
    """Give a 3-D axes equal scales on x, y, z (a sphere looks round).

    The cube is centred on the bounding box of ``points`` ((N, 3), m) or, by
    default, of the current axis limits, enlarged by ``pad`` (relative).
    """
    if points is None:
        lo = np.array([ax.get_xlim3d()[0], ax.get_ylim3d()[0], ax.get_zlim3d()[0]])
        hi = np.array([ax.get_xlim3d()[1], ax.get_ylim3d()[1], ax.get_zlim3d()[1]])
    else:
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo)) * (1.0 + pad)
    half = half if half > 0.0 else 1.0
    ax.set_xlim3d(centre[0] - half, centre[0] + half)
    ax.set_ylim3d(centre[1] - half, centre[1] + half)
    ax.set_zlim3d(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def label_axes_3d(ax: Axes3D, *, unit: str = "mm", nbins: int = 4) -> None:
    """Label a 3-D axes drawn in metres "x/y/z [unit]", with ticks in that unit.

    ``unit`` is ``"mm"`` (tick values x 1e3) or ``"m"``; at most ``nbins`` ticks per
    axis, so that the ticks of a small object seen at an angle do not overlap.
    """
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    factor = {"mm": 1e3, "m": 1.0}.get(unit)
    if factor is None:
        raise ValueError(f"unit={unit!r}: must be 'mm' or 'm'")
    fmt = FuncFormatter(lambda v, _pos: f"{factor * v:.3g}")
    for name, axis in (("x", ax.xaxis), ("y", ax.yaxis), ("z", ax.zaxis)):
        axis.set_major_locator(MaxNLocator(nbins))
        axis.set_major_formatter(fmt)
        axis.set_label_text(f"{name} [{unit}]")
