"""Tests of graspopt.sensing: intrinsic contact sensing and friction from slip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt.sensing import (
    CapsuleTip,
    ContactEstimate,
    EllipsoidTip,
    SensingStatus,
    SphereTip,
    estimate_contact,
    estimate_contacts,
    friction_coefficient_from_slip,
    sensor_reading,
)

TOL = 1e-9


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# the forward model of the sensing convention (docs/conventions.md), checked by hand below
reading = sensor_reading


def random_contacts(tip, count, rng, *, mu=1.0, torsion_scale=1.0, **sample_kw):
    """Random contacts on the tip: point, normal, normal force, tangential force, torsion."""
    point, normal = tip.sample_surface(count, rng, **sample_kw)
    fn = rng.uniform(0.1, 10.0, count)
    u = rng.standard_normal((count, 3))
    u -= np.einsum("ij,ij->i", u, normal)[:, None] * normal
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ft = (rng.uniform(0.0, mu, count) * fn)[:, None] * u
    # |t| <= K' f_n with K' of the order of the tip size.
    torsion = torsion_scale * rng.uniform(-1.0, 1.0, count) * 0.5 * tip.bounding_radius * fn
    return point, normal, fn, ft, torsion


def tips(rng: np.random.Generator):
    return {
        "sphere": SphereTip(0.02, center=(0.01, -0.005, 0.03)),
        "ellipsoid": EllipsoidTip(
            (0.012, 0.02, 0.03), center=(0.0, 0.01, 0.05), rotation=random_rotation(rng)
        ),
        "capsule": CapsuleTip(0.01, 0.03, center=(0.0, 0.01, 0.02), axis=(1.0, 1.0, 1.0)),
    }


def assert_close(actual, expected, atol, what):
    err = np.abs(np.asarray(actual) - np.asarray(expected))
    if err.ndim > np.ndim(atol):
        err = np.max(err, axis=-1)
    assert np.all(err <= atol), f"{what}: max error {np.max(err):.3g}, tolerance {np.min(atol):.3g}"


def assert_round_trip(tip, est, point, normal, fn, ft, torsion):
    """Estimate equals the generating contact to 1e-9, relative to the wrench's scale."""
    scale_f = np.sqrt(np.asarray(fn) ** 2 + np.sum(np.asarray(ft) ** 2, axis=-1))
    r = tip.bounding_radius
    assert np.all(est.valid)
    assert np.all(est.in_contact)
    assert_close(est.point, point, TOL * r, "point")
    assert_close(est.normal, normal, TOL, "normal")
    assert_close(est.normal_force, fn, TOL * scale_f, "normal_force")
    assert_close(est.tangential_force, ft, TOL * scale_f, "tangential_force")
    assert_close(est.torsion, torsion, TOL * r * scale_f, "torsion")


# --------------------------------------------------------------------------- surfaces


@pytest.mark.parametrize("name", ["sphere", "ellipsoid", "capsule"])
def test_surface_points_normals_and_implicit_agree(name):
    rng = np.random.default_rng(1)
    tip = tips(rng)[name]
    points, normals = tip.sample_surface(300, rng)
    np.testing.assert_allclose(tip.implicit(points), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(tip.normal(points), normals, atol=1e-9)
    # The normal is the direction of the implicit function's gradient, pointing outward.
    h = 1e-7
    grad = np.stack(
        [
            (tip.implicit(points + h * e) - tip.implicit(points - h * e)) / (2 * h)
            for e in np.eye(3)
        ],
        axis=1,
    )
    grad /= np.linalg.norm(grad, axis=1, keepdims=True)
    np.testing.assert_allclose(grad, normals, atol=1e-5)
    assert np.all(tip.implicit(points + 1e-4 * normals) > 0)
    assert np.all(tip.implicit(points - 1e-4 * normals) < 0)
    assert np.all(np.linalg.norm(points, axis=1) <= tip.bounding_radius + 1e-12)
    # a single point gives a scalar / a (3,) normal
    assert np.ndim(tip.implicit(points[0])) == 0
    assert tip.normal(points[0]).shape == (3,)


def test_capsule_pieces_sample_where_documented():
    rng = np.random.default_rng(2)
    tip = CapsuleTip(0.01, 0.03, center=(0.0, 0.0, 0.01), axis=(0.0, 1.0, 0.0))
    side, side_n = tip.sample_surface(200, rng, piece="side")
    z = (side - tip.center) @ tip.axis
    assert np.all((z >= 0) & (z <= tip.length))
    np.testing.assert_allclose(side_n @ tip.axis, 0.0, atol=1e-12)
    cap, cap_n = tip.sample_surface(200, rng, piece="cap")
    assert np.all((cap - tip.tip_center) @ tip.axis >= 0)
    np.testing.assert_allclose(np.linalg.norm(cap - tip.tip_center, axis=1), tip.radius)
    # the base disc is inside the solid's boundary but is not sensing surface
    assert tip.implicit(tip.center) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="piece='base'"):
        tip.sample_surface(3, rng, piece="base")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: SphereTip(0.0), r"radius=0\.0: must be > 0"),
        (lambda: SphereTip(-1.0), "radius=-1.0"),
        (lambda: SphereTip(float("nan")), "radius=nan: must be a finite number"),
        (lambda: SphereTip(0.01, center=(0, 0)), "center=.*three finite numbers"),
        (lambda: EllipsoidTip((0.01, 0.0, 0.02)), "semi_axes=.*each must be > 0"),
        (
            lambda: EllipsoidTip((0.01, 0.01, 0.02), rotation=2 * np.eye(3)),
            "rotation=.*orthonormal",
        ),
        (lambda: EllipsoidTip((0.01, 0.01, 0.02), rotation=-np.eye(3)), "determinant \\+1"),
        (lambda: EllipsoidTip((0.01, 0.01, 0.02), rotation=np.eye(2)), "rotation=.*3x3"),
        (lambda: CapsuleTip(0.01, 0.0), r"length=0\.0: must be > 0"),
        (lambda: CapsuleTip(0.01, 0.02, axis=(0, 0, 0)), "axis=.*non-zero"),
    ],
)
def test_tip_validation(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_tips_are_frozen_and_normalise_axis():
    tip = CapsuleTip(0.01, 0.02, axis=(0.0, 0.0, 5.0))
    np.testing.assert_array_equal(tip.axis, [0.0, 0.0, 1.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        tip.radius = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        tip.center[0] = 1.0


# --------------------------------------------------------------------------- round trip


def test_hand_worked_sphere_example():
    # Unit sphere at the origin, contact on top.  The finger pushes the object with
    # f = (1, 0, 2) and twists it by 0.5 N*m about +z.  The sensor reads minus that:
    # F = (-1, 0, -2), M = c x F - 0.5 n = (0, -1, 0) - (0, 0, 0.5).
    tip = SphereTip(1.0)
    est = estimate_contact(tip, [-1.0, 0.0, -2.0], [0.0, -1.0, -0.5])
    np.testing.assert_allclose(est.point, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(est.normal, [0, 0, 1], atol=1e-15)
    assert est.normal_force == pytest.approx(2.0)
    np.testing.assert_allclose(est.tangential_force, [1, 0, 0], atol=1e-15)
    assert est.torsion == pytest.approx(0.5)
    assert est.friction_ratio == pytest.approx(0.5)
    assert est.in_contact is True and est.valid is True
    assert est.status is SensingStatus.OK


def test_root_choice_is_the_point_where_the_force_pushes_in():
    # The object pulls the fingertip along +z through the centre: the only pushing
    # contact on the line of action is the bottom of the sphere, not the top.
    tip = SphereTip(0.5, center=(0.0, 0.0, 1.0))
    est = estimate_contact(tip, [0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(est.point, [0.0, 0.0, 0.5], atol=1e-15)
    np.testing.assert_allclose(est.normal, [0.0, 0.0, -1.0], atol=1e-15)
    assert est.normal_force == pytest.approx(3.0)


@pytest.mark.parametrize("name", ["sphere", "ellipsoid", "capsule"])
@pytest.mark.parametrize("torsion_scale", [1.0, 0.0, 1e-12, 1e3])
def test_round_trip_batch(name, torsion_scale):
    # torsion_scale 1e3: torsions far beyond any friction limit, still resolved exactly
    rng = np.random.default_rng([len(name), [1.0, 0.0, 1e-12, 1e3].index(torsion_scale)])
    tip = tips(rng)[name]
    point, normal, fn, ft, t = random_contacts(tip, 2000, rng, torsion_scale=torsion_scale)
    force, moment = reading(point, normal, fn[:, None] * normal + ft, t)
    est = estimate_contacts(tip, force, moment)
    assert_round_trip(tip, est, point, normal, fn, ft, t)
    assert np.all(est.status == SensingStatus.OK)
    if torsion_scale == 0.0:
        assert np.all(est.torsion == pytest.approx(0.0, abs=1e-15))
    if torsion_scale == 1e-12:
        # tiny torsions are resolved to the rounding level of the reading (~eps |M|),
        # far below the 1e-9 tolerance: no loss of accuracy near zero torsion
        scale_f = np.sqrt(fn**2 + np.sum(ft**2, axis=1))
        assert_close(est.torsion, t, 1e-13 * tip.bounding_radius * scale_f, "tiny torsion")


@pytest.mark.parametrize("piece", ["side", "cap"])
@pytest.mark.parametrize("torsion_scale", [1.0, 0.0, 1e-12])
def test_round_trip_capsule_pieces(piece, torsion_scale):
    rng = np.random.default_rng(7 if piece == "side" else 8)
    tip = CapsuleTip(0.008, 0.025, center=(0.003, -0.002, 0.01), axis=(0.2, -0.3, 1.0))
    point, normal, fn, ft, t = random_contacts(
        tip, 1500, rng, torsion_scale=torsion_scale, piece=piece
    )
    force, moment = reading(point, normal, fn[:, None] * normal + ft, t)
    est = estimate_contacts(tip, force, moment)
    assert_round_trip(tip, est, point, normal, fn, ft, t)


def test_single_reading_matches_batch_and_returns_scalars():
    rng = np.random.default_rng(3)
    tip = tips(rng)["ellipsoid"]
    point, normal, fn, ft, t = random_contacts(tip, 5, rng)
    force, moment = reading(point, normal, fn[:, None] * normal + ft, t)
    batch = estimate_contact(tip, force, moment)
    assert isinstance(batch, ContactEstimate) and batch.point.shape == (5, 3)
    for i in range(5):
        one = estimate_contact(tip, force[i], moment[i])
        assert one.point.shape == (3,) and isinstance(one.normal_force, float)
        assert isinstance(one.torsion, float) and isinstance(one.in_contact, bool)
        np.testing.assert_allclose(one.point, batch.point[i], rtol=0, atol=1e-15)
        assert one.normal_force == pytest.approx(batch.normal_force[i], rel=1e-14)


unit_vectors = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.1
).map(lambda v: v / np.linalg.norm(v))
offsets = st.tuples(*[st.floats(-0.05, 0.05)] * 3)
torsion_factor = st.one_of(st.sampled_from([0.0, 1e-12, -1e-12]), st.floats(-1.0, 1.0))


def _force(normal, tangent_dir, fn, friction):
    u = tangent_dir - (tangent_dir @ normal) * normal
    norm = np.linalg.norm(u)
    u = u / norm if norm > 1e-6 else np.zeros(3)
    return fn * normal + friction * fn * u


def _check_single(tip, point, normal, fn, friction, tangent_dir, tfac):
    f = _force(normal, tangent_dir, fn, friction)
    t = tfac * 0.5 * tip.bounding_radius * fn
    force, moment = reading(point, normal, f, t)
    est = estimate_contact(tip, force, moment)
    assert_round_trip(tip, est, point, normal, fn, f - fn * normal, t)
    np.testing.assert_allclose(tip.normal(est.point), est.normal, atol=1e-9)
    assert abs(tip.implicit(est.point)) < 1e-9


@settings(max_examples=150, deadline=None)
@given(
    radius=st.floats(0.005, 0.05), center=offsets, direction=unit_vectors,
    fn=st.floats(0.01, 100.0), friction=st.floats(0.0, 1.5), tangent_dir=unit_vectors,
    tfac=torsion_factor,
)
def test_round_trip_sphere_hypothesis(radius, center, direction, fn, friction, tangent_dir, tfac):
    tip = SphereTip(radius, center=center)
    _check_single(tip, tip.center + radius * direction, direction, fn, friction, tangent_dir, tfac)


@settings(max_examples=150, deadline=None)
@given(
    axes=st.tuples(*[st.floats(0.005, 0.04)] * 3), center=offsets,
    seed=st.integers(0, 2**32 - 1), direction=unit_vectors,
    fn=st.floats(0.01, 100.0), friction=st.floats(0.0, 1.5), tangent_dir=unit_vectors,
    tfac=torsion_factor,
)
def test_round_trip_ellipsoid_hypothesis(
    axes, center, seed, direction, fn, friction, tangent_dir, tfac
):
    rot = random_rotation(np.random.default_rng(seed))
    tip = EllipsoidTip(axes, center=center, rotation=rot)
    lin = rot * np.asarray(axes)
    point = tip.center + lin @ direction
    normal = np.linalg.solve(lin.T, direction)
    normal /= np.linalg.norm(normal)
    _check_single(tip, point, normal, fn, friction, tangent_dir, tfac)


@settings(max_examples=200, deadline=None)
@given(
    radius=st.floats(0.005, 0.03), length=st.floats(0.005, 0.06), center=offsets,
    axis=unit_vectors, on_cap=st.booleans(), zfrac=st.floats(0.0, 1.0),
    direction=unit_vectors, fn=st.floats(0.01, 100.0), friction=st.floats(0.0, 1.5),
    tangent_dir=unit_vectors, tfac=torsion_factor,
)
def test_round_trip_capsule_hypothesis(
    radius, length, center, axis, on_cap, zfrac, direction, fn, friction, tangent_dir, tfac
):
    tip = CapsuleTip(radius, length, center=center, axis=axis)
    a = tip.axis
    if on_cap:
        normal = direction if direction @ a >= 0 else -direction
        point = tip.tip_center + radius * normal
    else:
        radial = direction - (direction @ a) * a
        if np.linalg.norm(radial) < 1e-3:
            radial = np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        normal = radial / np.linalg.norm(radial)
        point = tip.center + zfrac * length * a + radius * normal
    _check_single(tip, point, normal, fn, friction, tangent_dir, tfac)


# --------------------------------------------------------------------------- noise


@pytest.mark.parametrize("name", ["sphere", "ellipsoid", "capsule"])
def test_one_percent_noise_gives_bounded_error(name):
    rng = np.random.default_rng(11)
    tip = tips(rng)[name]
    n = 4000
    point, normal, fn, ft, t = random_contacts(tip, n, rng, mu=1.0)
    force, moment = reading(point, normal, fn[:, None] * normal + ft, t)
    # 1% noise: force noise of norm ~1% of |F|, moment noise ~1% of |F| * R (full scale
    # for this force, R the tip's bounding radius).
    r = tip.bounding_radius
    scale = np.linalg.norm(force, axis=1)
    sigma = 0.01 / np.sqrt(3.0)
    noisy_force = force + sigma * scale[:, None] * rng.standard_normal((n, 3))
    noisy_moment = moment + sigma * (scale * r)[:, None] * rng.standard_normal((n, 3))
    est = estimate_contacts(tip, noisy_force, noisy_moment)
    ok = est.valid & est.in_contact
    # near the capsule's base rim some noisy readings fall off the sensing surface
    assert ok.mean() >= 0.98
    assert np.all(est.status[~ok] == SensingStatus.OFF_SURFACE)
    point_err = np.linalg.norm(est.point - point, axis=1)[ok] / r
    angle = np.degrees(np.arccos(np.clip(np.sum(est.normal * normal, axis=1), -1, 1)))[ok]
    fn_err = np.abs(est.normal_force - fn)[ok] / scale[ok]
    ft_err = np.linalg.norm(est.tangential_force - ft, axis=1)[ok] / scale[ok]
    t_err = np.abs(est.torsion - t)[ok] / (scale * r)[ok]
    errors = {
        "point/R": point_err, "normal deg": angle, "f_n/|f|": fn_err,
        "f_t/|f|": ft_err, "torsion/(|f|R)": t_err,
    }
    summary = ", ".join(
        f"{k} median {np.median(v):.3g} p95 {np.percentile(v, 95):.3g}" for k, v in errors.items()
    )
    print(f"\n{name} (R = {r:.3g} m, valid {ok.mean():.4f}): {summary}")
    # the estimate degrades gracefully: errors of the order of the noise times R / curvature radius
    # (measured, seed 11: point/R median <= 0.009, p95 <= 0.029; normal median <= 1.6 deg,
    # p95 <= 4.9 deg; f_n median <= 0.0075, p95 <= 0.035; f_t median <= 0.027, p95 <= 0.077;
    # torsion median <= 0.0054, p95 <= 0.017; the bounds leave about a factor 2)
    assert np.median(point_err) < 0.02 and np.percentile(point_err, 95) < 0.06
    assert np.median(angle) < 3.0 and np.percentile(angle, 95) < 10.0
    assert np.median(fn_err) < 0.015 and np.percentile(fn_err, 95) < 0.07
    assert np.median(ft_err) < 0.05 and np.percentile(ft_err, 95) < 0.15
    assert np.median(t_err) < 0.01 and np.percentile(t_err, 95) < 0.03
    # and noise-free readings would have been exact: the errors come from the noise
    assert np.median(point_err) > 1e-4


# --------------------------------------------------------------------------- refusals


def test_tangent_force_is_refused():
    tip = SphereTip(1.0)
    # the force grazes the top of the sphere: tangent at (0, 0, 1)
    force, moment = reading([0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="tangent to the surface.*TANGENT"):
        estimate_contact(tip, force, moment)


def test_steep_friction_ratio_is_refused_unless_allowed():
    tip = SphereTip(1.0)
    f = np.array([20.0, 0.0, 1.0])  # |f_t| / f_n = 20 > max_friction_ratio = 10
    force, moment = reading([0.0, 0.0, 1.0], [0.0, 0.0, 1.0], f, 0.0)
    with pytest.raises(ValueError, match="max_friction_ratio"):
        estimate_contact(tip, force, moment)
    est = estimate_contact(tip, force, moment, max_friction_ratio=25.0)
    assert est.friction_ratio == pytest.approx(20.0)


def test_line_of_action_missing_the_surface_is_refused():
    tip = SphereTip(0.02)
    # a force along x whose line passes 5 cm above a 2 cm sphere, no torsion
    force, moment = reading([0.0, 0.0, 0.05], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="line of action misses"):
        estimate_contact(tip, force, moment)
    # a small force (above the threshold) with a large moment orthogonal to it
    with pytest.raises(ValueError, match="line of action misses"):
        estimate_contact(tip, [0.0, 0.0, -2e-3], [1.0, 0.0, 0.0])
    # a force along x passing 5 cm from the axis of a 1 cm capsule
    capsule = CapsuleTip(0.01, 0.03)
    force, moment = reading([0.0, 0.05, 0.01], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="line of action misses.*TANGENT"):
        estimate_contact(capsule, force, moment)


def test_pure_moment_is_refused():
    tip = SphereTip(0.02)
    with pytest.raises(ValueError, match="pure moment"):
        estimate_contact(tip, [0.0, 0.0, 0.0], [0.0, 0.0, 0.1])
    with pytest.raises(ValueError, match="PURE_MOMENT"):
        estimate_contact(tip, [0.0, 1e-4, 0.0], [0.0, 0.01, 0.0], threshold=1e-3)


def test_capsule_pull_outward_is_refused():
    tip = CapsuleTip(0.01, 0.03)
    # The object pushes the fingertip along +axis: the only contact pushing in would be
    # on the base side (not sensing); on the cap the force would pull outward.
    with pytest.raises(ValueError, match="off the sensing surface.*OFF_SURFACE"):
        estimate_contact(tip, [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
    # A push on the cylinder side below the base (z < 0) is off the surface too.
    force, moment = reading([0.01, 0.0, -0.005], [1.0, 0.0, 0.0], [0.5, 0.0, 0.1], 0.0)
    with pytest.raises(ValueError, match="OFF_SURFACE"):
        estimate_contact(tip, force, moment)


def test_non_finite_reading_is_refused():
    with pytest.raises(ValueError, match="must be finite"):
        estimate_contact(SphereTip(0.02), [np.nan, 0.0, -1.0], [0.0, 0.0, 0.0])


def test_no_contact_below_threshold():
    tip = SphereTip(0.02)
    est = estimate_contact(tip, [0.0, 0.0, -1e-4], [1e-7, 0.0, 0.0])
    assert est.in_contact is False and est.valid is True
    assert est.status is SensingStatus.NO_CONTACT
    assert np.all(np.isnan(est.point)) and np.all(np.isnan(est.normal))
    assert est.normal_force == 0.0 and est.torsion == 0.0
    np.testing.assert_array_equal(est.tangential_force, 0.0)
    assert np.isnan(est.friction_ratio)
    # with threshold 0 the same reading is a contact
    est = estimate_contact(tip, [0.0, 0.0, -1e-4], [0.0, 0.0, 0.0], threshold=0.0)
    assert est.in_contact is True


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"threshold": -1.0}, "threshold=-1.0: must be >= 0"),
        ({"moment_threshold": -1.0}, "moment_threshold=-1.0"),
        ({"max_friction_ratio": 0.0}, "max_friction_ratio=0.0: must be > 0"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_contacts(SphereTip(0.02), [0.0, 0.0, -1.0], [0.0, 0.0, 0.0], **kwargs)


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"force of shape \(2, 3\), moment of shape \(3,\)"):
        estimate_contacts(SphereTip(0.02), np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="tip="):
        estimate_contacts("sphere", np.zeros(3), np.zeros(3))  # type: ignore[arg-type]


def test_batch_flags_bad_rows_and_never_raises():
    tip = CapsuleTip(0.01, 0.03)
    rng = np.random.default_rng(5)
    point, normal, fn, ft, t = random_contacts(tip, 4, rng)
    good_f, good_m = reading(point, normal, fn[:, None] * normal + ft, t)
    rows_f = [
        good_f[0], [np.nan, 0, 0], [0, 0, 0], [0, 0, 1e-5], [0, 0, 2.0], [-1.0, 0, 0],
        good_f[1], [np.inf, 1, 1],
    ]
    rows_m = [
        good_m[0], [0, 0, 0], [0, 0, 0.1], [0, 0, 0], [0, 0, 0], [0, -0.01, 0.05],
        good_m[1], [0, 0, 0],
    ]
    est = estimate_contacts(tip, rows_f, rows_m)
    expected = [
        SensingStatus.OK, SensingStatus.NON_FINITE, SensingStatus.PURE_MOMENT,
        SensingStatus.NO_CONTACT, SensingStatus.OFF_SURFACE, SensingStatus.TANGENT,
        SensingStatus.OK, SensingStatus.NON_FINITE,
    ]
    np.testing.assert_array_equal(est.status, expected)
    np.testing.assert_array_equal(est.valid, [1, 0, 0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(est.in_contact, [1, 0, 0, 0, 0, 0, 1, 0])
    bad = ~est.valid
    assert np.all(np.isnan(est.point[bad])) and np.all(np.isnan(est.normal_force[bad]))
    assert np.all(np.isnan(est.torsion[bad])) and np.all(np.isnan(est.tangential_force[bad]))
    np.testing.assert_allclose(est.point[[0, 6]], point[:2], atol=1e-12)
    np.testing.assert_allclose(est.torsion[[0, 6]], t[:2], atol=1e-12)
    # the raising front end names the first bad row
    with pytest.raises(ValueError, match=r"reading 1: .*must be finite"):
        estimate_contact(tip, rows_f, rows_m)


# --------------------------------------------------------------------------- friction


def slip_trace(mu, rng, *, n=600, noise=0.002, kinetic=0.7):
    """Tangential load ramped at a varying normal force until break-away at mu."""
    time = np.linspace(0.0, 1.0, n)
    fn = 4.0 + 0.5 * np.sin(7.0 * time)
    load = 12.0 * mu * time  # the commanded tangential load, N
    stick = load < mu * fn
    first_slip = int(np.argmin(stick))
    assert 0 < first_slip < n - 10  # the trace does slip
    stick[first_slip:] = False  # once slipping, it keeps slipping
    ft = np.where(stick, load, kinetic * mu * fn)
    ft = ft * (1.0 + noise * rng.standard_normal(n))
    return fn, np.abs(ft)


@pytest.mark.parametrize("mu", [0.2, 0.5, 0.9, 1.4])
def test_friction_from_slip_recovers_mu(mu):
    rng = np.random.default_rng(int(mu * 100))
    fn, ft = slip_trace(mu, rng)
    est = friction_coefficient_from_slip(fn, ft)
    assert est == pytest.approx(mu, rel=0.015)
    # tangential force vectors work as well as magnitudes
    angle = rng.uniform(0, 2 * np.pi, fn.size)
    vectors = ft[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    assert friction_coefficient_from_slip(fn, vectors) == pytest.approx(est, rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(mu=st.floats(0.1, 2.0), kinetic=st.floats(0.3, 0.85), seed=st.integers(0, 1000))
def test_friction_from_slip_hypothesis(mu, kinetic, seed):
    fn, ft = slip_trace(mu, np.random.default_rng(seed), kinetic=kinetic, noise=0.001)
    assert friction_coefficient_from_slip(fn, ft) == pytest.approx(mu, rel=0.01)


def test_friction_from_slip_skips_unloaded_samples():
    rng = np.random.default_rng(0)
    fn, ft = slip_trace(0.6, rng)
    fn = np.concatenate((np.zeros(20), fn))
    ft = np.concatenate((np.full(20, 0.01), ft))
    assert friction_coefficient_from_slip(fn, ft, min_normal_force=0.1) == pytest.approx(
        0.6, rel=0.015
    )


def test_friction_from_slip_refuses_traces_without_break_away():
    fn = np.full(100, 5.0)
    with pytest.raises(ValueError, match="no break-away found: .*never drops"):
        friction_coefficient_from_slip(fn, np.linspace(0.0, 3.0, 100))
    with pytest.raises(ValueError, match="peaks at the first usable sample"):
        friction_coefficient_from_slip(fn, np.linspace(3.0, 0.0, 100))
    # a 3% dip is below the default 5% drop
    ft = np.concatenate((np.linspace(0, 3, 50), np.full(50, 2.91)))
    with pytest.raises(ValueError, match="never drops by drop=0.05"):
        friction_coefficient_from_slip(fn, ft)
    assert friction_coefficient_from_slip(fn, ft, drop=0.02) == pytest.approx(0.6)


@pytest.mark.parametrize(
    ("fn", "ft", "kwargs", "match"),
    [
        (np.ones(5), np.ones(4), {}, r"tangential_force of shape \(4,\)"),
        (np.ones((5, 2)), np.ones(5), {}, "normal_force of shape"),
        (-np.ones(5), np.ones(5), {}, "normal_force: must be >= 0"),
        (np.ones(5), -np.ones(5), {}, "tangential_force: magnitudes must be >= 0"),
        (np.array([1.0, np.nan, 1.0]), np.ones(3), {}, "must be finite"),
        (np.ones(5), np.ones(5), {"drop": 1.5}, r"drop=1\.5: must lie in \(0, 1\)"),
        (np.array([0.0, 0.0, 1.0, 1.0]), np.ones(4), {}, "only 2 samples"),
        (np.ones(5), np.ones(5), {"min_normal_force": -1}, "min_normal_force=-1"),
    ],
)
def test_friction_from_slip_malformed(fn, ft, kwargs, match):
    with pytest.raises(ValueError, match=match):
        friction_coefficient_from_slip(fn, ft, **kwargs)


def test_sensor_reading_by_hand():
    # finger pushes 2 N along +z at the pole of a 10 mm sphere, 0.5 N along +x, torsion 1 mN*m
    r = 0.01
    force, moment = sensor_reading([0, 0, r], [0, 0, 1], [0.5, 0, 2.0], 1e-3)
    np.testing.assert_allclose(force, [-0.5, 0.0, -2.0])
    # M = -(c x f + t n) = -((0, 0.5 r, 0) + (0, 0, 1e-3))
    np.testing.assert_allclose(moment, [0.0, -0.5 * r, -1e-3])
    est = estimate_contact(SphereTip(radius=r), force, moment)
    np.testing.assert_allclose(est.point, [0, 0, r], atol=1e-15)
    assert est.normal_force == pytest.approx(2.0) and est.torsion == pytest.approx(1e-3)


def test_readings_beyond_the_plannable_range_are_refused_without_warnings():
    """A finite but huge reading (its squares overflow) is OUT_OF_RANGE, silently (no NumPy warning
    reaches a control loop), while the ordinary rows of the same batch are estimated as usual."""
    import warnings

    from graspopt.sensing import SphereTip, estimate_contacts
    from graspopt.sensing.inversion import SensingStatus

    tip = SphereTip(radius=0.01)
    forces = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1e200], [0.0, 0.0, -1.0]])
    moments = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1e13, 0.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est = estimate_contacts(tip, forces, moments)
    assert est.status.tolist() == [SensingStatus.OK, SensingStatus.OUT_OF_RANGE, SensingStatus.OUT_OF_RANGE]
    assert est.valid.tolist() == [True, False, False]
    single = estimate_contacts(tip, forces[:1], moments[:1])
    assert np.array_equal(est.point[0], single.point[0]) and est.normal_force[0] == single.normal_force[0]


def test_tip_parameters_out_of_range_are_refused_naming_the_field():
    """A tip centre beyond +-1e12 m (a contact's range), a 'rotation' whose entries exceed 1 (its R'R
    would overflow) and a sample count beyond MAX_SAMPLES are refused with the field and the rule,
    without a NumPy warning on the way (found by the fuzz tests with RuntimeWarning as an error)."""
    import warnings

    from graspopt.sensing.surfaces import MAX_SAMPLES

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for make in (lambda: SphereTip(0.01, center=[1.0, 1.3407807929942597e154, 0.0]),
                     lambda: EllipsoidTip([0.01, 0.01, 0.02], center=[0.0, 0.0, 2e12]),
                     lambda: CapsuleTip(0.01, 0.02, center=[-1e13, 0.0, 0.0])):
            with pytest.raises(ValueError, match=r"center=.*within \+-1e\+12 m"):
                make()
        with pytest.raises(ValueError, match="rotation=.*orthonormal"):
            EllipsoidTip([0.01, 0.01, 0.02], rotation=[[-2e272, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        with pytest.raises(ValueError, match=r"count=10000001: must be an integer in \[0, 10,000,000\]"):
            SphereTip(0.01).sample_surface(MAX_SAMPLES + 1)
    # the edges themselves are accepted
    assert SphereTip(0.01, center=[1e12, 0.0, 0.0]).bounding_radius == pytest.approx(1e12)
    assert len(SphereTip(0.01).sample_surface(0)[0]) == 0


def test_friction_from_slip_handles_magnitudes_whose_squares_overflow():
    """Tangential vectors of ~1e154 N (|f_t|^2 overflows) give the right ratio, and a ratio beyond the
    float range (f_n = 5e-324 N) is refused as a peak, never a NumPy warning."""
    import warnings

    big = 1.3407807929942597e154
    fn = np.array([1.0, 2.0, 2.0, 1.0])
    ft = np.array([[0.0, 0.0], [big, big], [0.0, 0.1], [0.0, 0.1]])  # peak sqrt(2) big / 2 N at sample 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert friction_coefficient_from_slip(fn, ft) == pytest.approx(big / np.sqrt(2.0), rel=1e-15)
        with pytest.raises(ValueError, match="peak friction ratio is inf|never drops|peaks at the first"):
            friction_coefficient_from_slip([1.0, 5e-324, 1.0, 1.0], [0.5, 1.0, 0.1, 0.1])
