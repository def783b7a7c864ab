"""Tests of graspopt.plotting: meshes, skeletons and the draw helpers (Agg backend)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import graspopt as go  # noqa: E402
from graspopt import analytic, sensing  # noqa: E402
from graspopt import plotting as gp  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def salisbury():
    return go.Hand.salisbury()


def test_import_does_not_load_matplotlib():
    code = "import sys, graspopt.plotting; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------- limit surface


def test_limit_surface_mesh_lies_on_eq9_boundary():
    mu, k = 0.6, 0.004
    F_n, F_t, M = gp.limit_surface_mesh(mu, k, 8.0, n=11, n_around=33)
    assert F_n.shape == F_t.shape == M.shape == (11, 33)
    # every mesh point is on the boundary: zero distance from the linearised limit surface
    margin = analytic.slip_margin_3d(F_n, F_t, M, mu, k)
    assert np.abs(margin).max() < 1e-12
    # the diamond's vertices: pure friction mu f_n and pure torsion K' f_n
    assert np.isclose(np.abs(F_t).max(), mu * 8.0)
    assert np.isclose(np.abs(M).max(), k * 8.0)
    assert F_n[0].max() == 0.0 and np.allclose(F_n[-1], 8.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"mu": 0.0, "torsion": 0.004, "f_n_max": 1.0}, "mu"),
    ({"mu": 0.5, "torsion": -1.0, "f_n_max": 1.0}, "torsion"),
    ({"mu": 0.5, "torsion": 0.004, "f_n_max": np.inf}, "f_n_max"),
    ({"mu": 0.5, "torsion": 0.004, "f_n_max": 1.0, "n": 1}, "n="),
])
def test_limit_surface_mesh_validates(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gp.limit_surface_mesh(**kwargs)


def test_admissible_region_draws_the_fig2_limits():
    fig, ax = plt.subplots()
    gp.plot_admissible_region(ax, mu=0.5, f_crush=10.0, f_min=0.2)
    assert ax.get_xlim() == (0.0, 11.0)
    assert np.isclose(ax.get_ylim()[1], 5.5)
    labels = [t.get_text() for t in ax.legend().get_texts()]
    assert any("F_{crush}" in t for t in labels) and any("F_{min}" in t for t in labels)
    with pytest.raises(ValueError, match="f_min"):
        gp.plot_admissible_region(ax, mu=0.5, f_crush=10.0, f_min=10.0)


# --------------------------------------------------------------------------- slip intervals


def test_slip_intervals_and_shading():
    t = np.arange(10) * 0.5
    slip = np.array([1, 1, 0, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    assert gp.slip_intervals(t, slip) == [(0.0, 0.5), (2.0, 2.0), (3.5, 4.5)]
    assert gp.slip_intervals(t, np.zeros(10, bool)) == []
    assert gp.slip_intervals([], []) == []
    # as many intervals as the simulation counts slip events
    r = go.experiments.figure8(float("inf"))
    assert len(gp.slip_intervals(r.t, r.slip)) == r.slip_events
    fig, ax = plt.subplots()
    assert gp.shade_slip(ax, t, slip) == 3
    assert len(ax.patches) == 3
    with pytest.raises(ValueError, match="same length"):
        gp.slip_intervals(t, slip[:-1])


# --------------------------------------------------------------------------- hands


def test_hand_skeleton_matches_forward_kinematics(salisbury):
    q = salisbury.q_home
    sk = gp.hand_skeleton(salisbury, q)
    model = salisbury.model
    assert sk.joints.shape == (model.njoints - 1, 3)
    assert sk.segments.shape == (model.njoints - 1 + salisbury.n_fingers, 2, 3)
    assert sk.joint_names == tuple(model.names[1:])
    # fingertip centres are the hand's own fingertip positions
    assert np.allclose(sk.tips, salisbury.fingertip_positions(q))
    # each joint segment ends at that joint's placement, from its parent's
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    for j in range(1, model.njoints):
        assert np.allclose(sk.segments[j - 1, 1], data.oMi[j].translation)
        assert np.allclose(sk.segments[j - 1, 0], data.oMi[model.parents[j]].translation)
    # the last segment of each finger ends at its fingertip
    assert np.allclose(sk.segments[-salisbury.n_fingers:, 1], sk.tips)
    with pytest.raises(ValueError, match="q"):
        gp.hand_skeleton(salisbury, q[:-1])


def test_draw_hand_object_forces_and_torques(salisbury):
    ball = go.Sphere([0.0, 0.0, 0.105], 0.03)
    q = salisbury.grasp_configuration(ball)
    grasp = salisbury.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    plan = go.plan_forces(grasp, [0, 0, -0.981, 0, 0, 0], hand=salisbury, q=q)
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    sk = gp.draw_hand(ax, salisbury, q)
    assert len(ax.lines) == len(sk.segments)
    gp.draw_surface(ax, ball)
    gp.draw_contact_forces(ax, plan, scale=0.01, normals=True)
    gp.set_axes_equal(ax)
    lims = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    assert np.allclose(np.diff(lims, axis=1), np.diff(lims, axis=1)[0])
    fig.canvas.draw()

    fig, ax = plt.subplots()
    gp.plot_torques(ax, salisbury, plan.joint_torques)
    assert len(ax.patches) == salisbury.nv
    # a torque on its limit is drawn red, the others blue
    lim = np.abs(plan.joint_torques) + 1.0
    lim[7] = abs(plan.joint_torques[7])
    fig, ax = plt.subplots()
    gp.plot_torques(ax, salisbury, plan.joint_torques, limits=lim)
    colours = [matplotlib.colors.to_hex(p.get_facecolor()) for p in ax.patches]
    assert colours[7] == matplotlib.colors.to_hex("tab:red")
    assert colours.count(matplotlib.colors.to_hex("tab:red")) == 1
    with pytest.raises(ValueError, match="tau"):
        gp.plot_torques(ax, salisbury, plan.joint_torques[:3])


def test_set_axes_equal_from_points():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    gp.set_axes_equal(ax, [[0, 0, 0], [1, 0.2, 0.1]], pad=0.0)
    assert np.allclose(ax.get_xlim3d(), (0.0, 1.0))
    assert np.allclose(ax.get_ylim3d(), (-0.4, 0.6))
    assert np.allclose(ax.get_zlim3d(), (-0.45, 0.55))
    # equal scales: the box's sides are in the ratio of the limits' spans (matplotlib's default
    # box, 4:4:3, would draw a sphere as a flattened ellipsoid)
    spans = np.diff([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()], axis=1).ravel()
    box = np.asarray(ax.get_box_aspect())
    assert np.allclose(box / box[0], spans / spans[0])
    # and so after drawing more (the limits are set, autoscaling no longer moves them)
    ax.plot([0.0, 3.0], [0.0, 0.0], [0.0, 0.0])
    fig.canvas.draw()
    spans = np.diff([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()], axis=1).ravel()
    assert np.allclose(np.asarray(ax.get_box_aspect()) / box[0], spans / spans[0])


def _labelled_ticks(ax):
    """The labels of the y ticks inside the view, as drawn."""
    ax.figure.canvas.draw()
    lo, hi = sorted(ax.get_ylim())
    fmt = ax.yaxis.get_major_formatter()
    locs = [v for v in ax.yaxis.get_majorticklocs() if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9)]
    return [fmt(v) for v in locs if fmt(v)]


@pytest.mark.parametrize("lo, hi, expected", [
    # a drift in mm as in notebook 08: from 0.1 um to a few mm, one label per decade
    (1e-4, 3.0, ["0.0001", "0.001", "0.01", "0.1", "1"]),
    (0.05, 3.0, ["0.05", "0.1", "0.2", "0.5", "1", "2"]),  # under two decades: 1, 2, 5
    (0.2, 0.9, ["0.2", "0.3", "0.5", "0.7"]),  # within one decade: 1, 2, 3, 5, 7
    (0.2, 0.35, None),  # too narrow for 3 multiples: matplotlib's linear ticks (0.2, 0.22, ...)
    (1e-6, 1e3, None),  # many decades: powers of ten outside 1e-4 .. 1e5
])
def test_log_scale_readable_labels_enough_ticks(lo, hi, expected):
    fig, ax = plt.subplots(figsize=(6, 2.5))
    ax.plot([0.0, 0.5, 1.0], [0.0, lo, hi])  # a series starting at 0, as a drift does
    gp.log_scale_readable(ax)
    assert ax.get_yscale() == "log"
    labels = _labelled_ticks(ax)
    if expected is not None:
        assert labels == expected
    elif hi / lo > 10.0:
        # which decades matplotlib labels over many of them (each, or every other) is its own choice
        # and differs between releases: the labels must be powers of ten spanning the data
        def value(label: str) -> float:
            return 10.0 ** int(label[5:-2]) if label.startswith("$10^{") else float(label)
        values = [value(t) for t in labels]
        assert len(labels) >= 3 and all(np.isclose(np.log10(v), round(np.log10(v))) for v in values)
        assert values[0] <= 100 * lo and values[-1] >= hi / 100
    else:
        assert len(labels) >= 3 and all(lo / 1.1 <= float(t) <= hi * 1.1 for t in labels)
    # minor ticks stay unlabelled
    assert all(t.get_text() == "" for t in ax.yaxis.get_minorticklabels())
    # the axis stays readable when the limits change later
    ax.set_ylim(0.5, 4.0)
    assert _labelled_ticks(ax) == ["0.5", "1", "2"]


def test_log_scale_readable_x_and_validation():
    fig, ax = plt.subplots()
    ax.plot([1.0, 30.0], [0.0, 1.0])
    gp.log_scale_readable(ax, "x", min_ticks=4)
    assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
    fig.canvas.draw()
    lo, hi = ax.get_xlim()
    assert len([v for v in ax.xaxis.get_majorticklocs() if lo <= v <= hi]) >= 4
    with pytest.raises(ValueError, match="which"):
        gp.log_scale_readable(ax, "z")
    with pytest.raises(ValueError, match="min_ticks"):
        gp.log_scale_readable(ax, min_ticks=0)


# --------------------------------------------------------------------------- shapes


SHAPES = {
    "sphere": go.Sphere([0.1, 0.0, 0.0], 0.03),
    "cylinder": go.Cylinder([0.0, 0.1, 0.0], [1.0, 1.0, 0.0], 0.02, 0.08),
    "box": go.Box([0.0, 0.0, 0.1], np.eye(3)[[1, 2, 0]].T, [0.04, 0.06, 0.02]),
    "sphere tip": sensing.SphereTip(0.01, center=[0.0, 0.0, 0.02]),
    "ellipsoid tip": sensing.EllipsoidTip([0.008, 0.01, 0.014]),
    "capsule tip": sensing.CapsuleTip(0.008, 0.02, axis=[0.0, 1.0, 1.0]),
}


def _on_surface(name, shape, pts):
    if name in ("sphere", "cylinder", "box"):
        return np.array([shape.signed_distance(p) for p in pts])
    return shape.implicit(pts)


@pytest.mark.parametrize("name", SHAPES)
def test_surface_mesh_points_are_on_the_surface(name):
    shape = SHAPES[name]
    patches = gp.surface_mesh(shape, n=8)
    expected = {"sphere": 1, "cylinder": 3, "box": 6, "sphere tip": 1, "ellipsoid tip": 1, "capsule tip": 2}
    assert len(patches) == expected[name]
    pts = np.concatenate([np.stack(p, axis=-1).reshape(-1, 3) for p in patches])
    assert np.abs(_on_surface(name, shape, pts)).max() < 1e-12
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    gp.draw_surface(ax, shape, n=8)
    assert len(ax.collections) == len(patches)


def test_surface_mesh_covers_the_sphere():
    ball = SHAPES["sphere"]
    X, Y, Z = gp.surface_mesh(ball, n=16)[0]
    pts = np.stack([X, Y, Z], axis=-1).reshape(-1, 3) - ball.center
    # the grid (steps pi/15 in latitude) reaches the extremes to within ~1 - cos(pi/15) of the radius
    tol = 0.03 * (1.0 - np.cos(np.pi / 15))
    assert np.allclose(pts.min(axis=0), -0.03, atol=tol) and np.allclose(pts.max(axis=0), 0.03, atol=tol)


def test_surface_mesh_rejects_unknown_shapes():
    with pytest.raises(ValueError, match="shape="):
        gp.surface_mesh(object())
    with pytest.raises(ValueError, match="n="):
        gp.surface_mesh(SHAPES["sphere"], n=2)


# --------------------------------------------------------------------------- the benchmark's speed plot


def test_speed_plot_styles_every_method_apart():
    from graspopt.bench.methods import METHOD_LABELS, METHOD_STYLES
    from graspopt.bench.report import speed_figure

    assert list(METHOD_STYLES) == list(METHOD_LABELS)  # every method has a style, and only they
    ks = [2, 4]
    speed = {"contacts": ks, "methods": {
        name: {str(k): {"median_us": 10.0 * (i + 1) * k, "p99_us": 20.0 * (i + 1) * k} for k in ks}
        for i, name in enumerate(METHOD_LABELS)}}
    ax = speed_figure(speed).axes[0]
    by_label = {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}
    medians = [by_label[label] for label in METHOD_LABELS.values()]
    looks = [(matplotlib.colors.to_hex(line.get_color()), line.get_marker(), line.get_linestyle())
             for line in medians]
    assert len(set(looks)) == len(looks) == len(METHOD_LABELS)
    # pairwise distinct colours alone (the p99 line has only its colour), and markers alone
    assert len({c for c, _, _ in looks}) == len(looks)
    assert len({m for _, m, _ in looks}) == len(looks)
    # stable: a method's look does not depend on which other methods the run has
    fewer = {"contacts": ks, "methods": {n: speed["methods"][n] for n in list(METHOD_LABELS)[5:]}}
    ax2 = speed_figure(fewer).axes[0]
    for line in ax2.lines:
        if line.get_label() in by_label:
            ref = by_label[line.get_label()]
            assert (line.get_color(), line.get_marker()) == (ref.get_color(), ref.get_marker())
    # each p99 line: dotted, the colour of its method's median
    for i in range(len(METHOD_LABELS)):
        p99 = [ln for ln in ax.lines if ln.get_linestyle() == ":"
               and np.allclose(ln.get_ydata(), [20.0 * (i + 1) * k for k in ks])]
        assert len(p99) == 1 and matplotlib.colors.to_hex(p99[0].get_color()) == looks[i][0]
