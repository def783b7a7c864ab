"""The compiled steps of GraspController's tick against the numpy rules they replaced, to the bit.

- :func:`graspopt.sensing.estimation.estimate_rows` on a sphere or ellipsoid (one compiled call)
  against the three-call path any tip takes (screen, the tip's own ``solve``, the figures);
- :func:`graspopt.control._tick.world_contacts_compiled` against the tick's former numpy
  arithmetic (einsum rotations, masked sums, ``Layout.slip_margins`` of |f_t|).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspopt import analytic
from graspopt.control._tick import BAD, LOST, SLIP, world_contacts_compiled
from graspopt.layout import Layout
from graspopt.sensing import EllipsoidTip, SphereTip
from graspopt.sensing.estimation import _contact_figures, _screen_readings, estimate_rows
from graspopt.sensing.inversion import SensingStatus
from graspopt.testing import random_grasp

FIELDS = ("point", "normal", "status", "f_n", "f_t", "torsion")


def _three_calls(tip, f, m, threshold, moment_threshold, max_ratio):
    """The generic path: screen the readings, the tip's own solve, the per-row figures."""
    B = f.shape[0]
    f_solve, no_force = np.empty((B, 3)), np.empty(B, dtype=np.bool_)
    usable = _screen_readings(f, m, threshold, f_solve, no_force)
    point, normal, status = tip.solve(f_solve, np.where(usable[:, None], m, 0.0))
    point, normal = np.ascontiguousarray(point), np.ascontiguousarray(normal)
    status = np.ascontiguousarray(status, dtype=np.int8)
    fn, ft, torsion = np.empty(B), np.empty((B, 3)), np.empty(B)
    _contact_figures(f, m, usable, no_force, moment_threshold, max_ratio, point, normal, status, fn, ft, torsion)
    return point, normal, status, fn, ft, torsion


def _readings(rng, tip, B):
    """Readings of every kind: contacts, tangent pushes, NaN, no contact, pure moments, out of range."""
    pts, nrm = tip.sample_surface(B, rng)
    f = -(nrm * rng.uniform(0.0, 3.0, (B, 1)) + 0.8 * rng.normal(size=(B, 3)))
    m = np.cross(pts, f) + 0.003 * rng.normal(size=(B, 3))
    kind = rng.integers(0, 8, B)
    f[kind == 1] = np.nan
    f[kind == 2] *= 1e-5
    m[kind == 2] *= 1e-7
    f[kind == 3] *= 1e-5
    m[kind == 4] = np.inf
    f[kind == 5] = 2e12
    f[kind == 6] = 0.0
    return np.ascontiguousarray(f), np.ascontiguousarray(m)


def test_one_call_estimate_is_the_three_call_estimate_to_the_bit(rng):
    tips = [SphereTip(radius=0.012), SphereTip(radius=0.02, center=[0.001, -0.002, 0.003]),
            EllipsoidTip(semi_axes=[0.01, 0.02, 0.015], center=[0.0, 0.001, 0.0],
                         rotation=Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix())]
    seen = set()
    for tip in tips:
        for trial in range(40):
            f, m = _readings(rng, tip, int(rng.integers(1, 10)))
            threshold = (1e-3, 0.05, 0.0)[trial % 3]
            max_ratio = (10.0, 0.5, np.inf)[trial % 3]
            moment_threshold = threshold * tip.bounding_radius
            one = estimate_rows(tip, f, m, threshold, moment_threshold, max_ratio)
            ref = _three_calls(tip, f, m, threshold, moment_threshold, max_ratio)
            for name, a, b in zip(FIELDS, one, ref, strict=True):
                assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), (tip, trial, name, a, b)
            seen.update(int(s) for s in one[2])
    assert seen >= {int(s) for s in (SensingStatus.OK, SensingStatus.NO_CONTACT, SensingStatus.NON_FINITE,
                                     SensingStatus.PURE_MOMENT, SensingStatus.TANGENT, SensingStatus.OUT_OF_RANGE)}


def _numpy_world(status, point_s, normal_s, f_n, f_t, m, R, tips, origin, layout, positions, normals):
    """The tick's former numpy arithmetic (graspopt 87d1204, GraspController._tick)."""
    use = status == SensingStatus.OK
    point_s, normal_s, f_t, f_n, m = point_s.copy(), normal_s.copy(), f_t.copy(), f_n.copy(), m.copy()
    point_s[~use], normal_s[~use], f_t[~use] = 0.0, 0.0, 0.0
    f_n[~use], m[~use] = 0.0, 0.0
    point = tips + np.einsum("kij,kj->ki", R, point_s)
    normal = np.einsum("kij,kj->ki", R, normal_s)
    force = np.einsum("kij,kj->ki", R, f_n[:, None] * normal_s + f_t)
    positions[use], normals[use] = point[use], normal[use]
    total = np.zeros(6)
    total[:3] = force[use].sum(axis=0)
    total[3:] = (np.cross(point - origin, force) + m[:, None] * normal)[use].sum(axis=0)
    return total, layout.slip_margins(f_n, np.linalg.norm(f_t, axis=1), m)


def test_world_contacts_is_the_numpy_rule_to_the_bit(rng):
    compared = edge = 0
    for trial in range(300):
        k = int(rng.integers(1, 7))
        grasp = random_grasp(rng, k, passive=trial % 4 == 0)
        layout = Layout.from_grasp(grasp)
        status = rng.choice(np.array([0, 0, 0, 1, 2, 4], dtype=np.int8), size=k)
        if trial % 3 == 0:
            status[:] = 0
        scale = (1e-3, 1.0, 40.0)[trial % 3]
        normal_s = rng.normal(size=(k, 3))
        normal_s /= np.linalg.norm(normal_s, axis=1, keepdims=True)
        point_s = 0.02 * normal_s
        f_n = scale * rng.uniform(0.0, 3.0, k)
        f_t = scale * rng.normal(size=(k, 3))
        f_t -= np.einsum("ij,ij->i", f_t, normal_s)[:, None] * normal_s
        m = scale * 0.01 * rng.normal(size=k)
        if trial % 5 == 0:  # on the slip line / cone: margin 0 to rounding, the flag's edge
            f_t[0] *= layout.mu[0] * f_n[0] / max(np.linalg.norm(f_t[0]), 1e-300)
            m[0] = 0.0
        bad = status >= 2  # refused rows are NaN, idle ones zero: neither may leak into the sums
        point_s[bad], normal_s[bad], f_t[bad], f_n[bad], m[bad] = np.nan, np.nan, np.nan, np.nan, np.nan
        idle = status == 1
        point_s[idle], normal_s[idle] = np.nan, np.nan
        f_t[idle], f_n[idle], m[idle] = 0.0, 0.0, 0.0
        R = Rotation.random(k, random_state=int(rng.integers(1 << 31))).as_matrix()
        tips = rng.normal(scale=0.1, size=(k, 3))
        origin = rng.normal(scale=0.05, size=3)
        last_p, last_n = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
        pos_ref, nrm_ref = last_p.copy(), last_n.copy()
        total_ref, margins_ref = _numpy_world(status, point_s, normal_s, f_n, f_t, m, R, tips, origin, layout,
                                              pos_ref, nrm_ref)
        positions, normals = last_p.copy(), last_n.copy()
        total, c, margins = np.empty(6), np.empty(layout.n_vars), np.empty(k)
        bad, lost, slip = np.empty(k, dtype=bool), np.empty(k, dtype=bool), np.empty(k, dtype=bool)
        flags = world_contacts_compiled(status, point_s, normal_s, f_n, f_t, m, R, tips, origin, layout.offsets,
                                        layout.soft, layout.mu, layout.torsion,
                                        analytic.limit_surface_norm(layout.mu, layout.torsion), positions, normals,
                                        total, c, margins, bad, lost, slip)
        assert np.array_equal(positions, pos_ref) and np.array_equal(normals, nrm_ref), trial
        use = status == SensingStatus.OK
        if use.any():  # (without a contact the tick does not use the sum)
            assert np.array_equal(total, total_ref), (trial, total, total_ref)
        assert np.array_equal(margins[use], margins_ref[use]), (trial, margins, margins_ref)
        assert np.array_equal(layout.figures(c).margins, margins_ref)  # c: the measured state, Layout's layout
        # the flags as the tick computed them from the estimate's status and the margins
        valid = use | (status == SensingStatus.NO_CONTACT)
        ref_flags = (~valid, valid & ~use, use & (margins_ref < 0.0))
        for got, want in zip((bad, lost, slip), ref_flags, strict=True):
            assert np.array_equal(got, want), (trial, status, got, want)
        assert flags == sum(bit for bit, want in zip((BAD, LOST, SLIP), ref_flags, strict=True) if want.any())
        edge += bool(slip.any())
        compared += 1
    assert compared == 300 and edge > 10  # slipping contacts among them


def test_a_capsule_tip_senses_in_the_tick_as_the_sphere_it_caps():
    """A capsule (numpy path, not the compiled ellipsoid one) whose cap is the fingertip sphere and holds
    every contact: the tick senses the same contacts as with the sphere, alone and beside spheres."""
    from graspopt.control import GraspController
    from graspopt.force_planner import ForcePlanner
    from graspopt.robot import Hand, Sphere
    from graspopt.sensing import CapsuleTip

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    planner = ForcePlanner(grasp, backend="native", hand=hand, q=q)
    plan = planner.solve([0.1, 0.0, -0.981, 0.0, 0.001, 0.0], q=q)
    F, M = [], []
    axis = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    for i, placement in enumerate(hand.fingertip_placements(q)):
        R, p = placement.rotation, placement.translation
        f, m = plan.forces_world[i], plan.moments_world[i]
        F.append(-R.T @ f)
        M.append(-R.T @ (np.cross(grasp.contacts[i].position - p, f) + m))
        assert (R.T @ (grasp.contacts[i].position - p)) @ axis > 0.0  # on the cap's hemisphere
    F, M = np.array(F), np.array(M)
    r = float(hand.fingertip_radii[0])
    cap = CapsuleTip(radius=r, length=0.02, center=-0.02 * axis, axis=axis)
    sphere = GraspController(hand, planner)
    want = sphere.tick(q, F, M)
    assert want.ok
    for tips in ([cap] * 3, [SphereTip(radius=r), cap, SphereTip(radius=r)]):
        controller = GraspController(hand, planner, tips=tips)
        got = controller.tick(q, F, M)
        assert got.ok, got.reason
        np.testing.assert_allclose(got.wrench, want.wrench, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(controller._positions, sphere._positions, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(controller._normals, sphere._normals, rtol=0.0, atol=1e-12)


def _rule_by_numpy(c, f_n, margins, eps, active, f_min, f_crush, tol, G, w):
    """The verdict's numbers by its former numpy arithmetic (solution.verdict before it was compiled)."""
    if not np.isfinite(np.concatenate([c, f_n, margins])).all():
        return False, 0, None, None
    slips = margins < -tol
    on_limit = ~slips & active & ~np.isfinite(eps)
    failing = int((slips | on_limit | (f_n < f_min - tol) | (f_n > f_crush + tol)).sum())
    with np.errstate(invalid="ignore"):
        scale = 1.0 + max(float(np.abs(w).max(initial=0.0)), float(np.abs(c).max(initial=0.0)))
        residual = float(np.abs(G @ c + w).max())
    return True, failing, residual, scale


def test_plan_rule_compiled_matches_the_numpy_rule():
    """kernels.plan_rule_compiled (what solution.verdict decides on) against the numpy rule on random
    plans with slipping, on-limit, crushing and NaN entries: the same flags and counts, the residual
    to rounding (a loop against BLAS), NaN where the numpy one is NaN."""
    from graspopt.kernels import plan_rule_compiled

    rng = np.random.default_rng(3)
    tol = 1e-9
    seen = {"nonfinite": 0, "failing": 0, "nan_wrench": 0, "clean": 0}
    for trial in range(400):
        k = int(rng.integers(1, 7))
        n = 4 * k
        c = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 3)
        f_n, margins, eps = rng.uniform(0, 10, k), rng.normal(size=k), rng.uniform(0, 5, k)
        margins[rng.random(k) < 0.2] = -tol / 2  # inside the tolerance
        eps[rng.random(k) < 0.2] = np.inf
        active = rng.random(k) < 0.7
        f_min, f_crush = rng.uniform(0, 2, k), rng.uniform(8, 12, k)
        G, w = rng.normal(size=(6, n)), rng.normal(size=6)
        kind = trial % 8
        if kind == 1:
            (c if rng.random() < 0.5 else margins)[0] = np.nan
        elif kind == 2:
            f_n[-1] = np.inf
        elif kind == 3:
            w[2] = np.nan
        elif kind == 4:  # a plan that passes every contact rule
            margins, eps, f_n = np.abs(margins) + 1.0, np.abs(eps), np.clip(f_n, f_min, f_crush)
        want = _rule_by_numpy(c, f_n, margins, eps, active, f_min, f_crush, tol, G, w)
        got = plan_rule_compiled(c, f_n, margins, eps, active, f_min, f_crush, tol, G, w)
        assert got[:2] == want[:2], (trial, got, want)
        # the contacts on their slip boundary (|margin| <= tol), counted in the same pass
        assert got[4] == (int((np.abs(margins) <= tol).sum()) if want[0] else 0), (trial, got)
        if not want[0]:
            seen["nonfinite"] += 1
            continue
        seen["failing" if want[1] else "clean"] += 1
        if np.isnan(want[2]):
            seen["nan_wrench"] += 1
            assert np.isnan(got[2]) and np.isnan(got[3])
        else:
            assert got[3] == want[3]
            assert abs(got[2] - want[2]) <= 1e-13 * (1.0 + np.abs(G).sum(axis=1).max() * np.abs(c).max())
    assert min(seen.values()) >= 20, seen


def test_small_compiled_rules_match_their_numpy_twins():
    """The tick's small compiled helpers against the numpy rules they stand for, on random data with
    NaN and boundary values: local_to_world (to rounding), outside_force_limits (any), the warm start's
    moved test."""
    from graspopt.grasp import local_to_world
    from graspopt.kernels import force_limits_missed_compiled, moved_beyond, world_wrenches_compiled
    from graspopt.layout import outside_force_limits

    rng = np.random.default_rng(8)
    outcomes = {"missed": 0, "kept": 0, "moved": 0, "still": 0}
    for trial in range(300):
        k = int(rng.integers(1, 7))
        frames = Rotation.random(k, random_state=int(rng.integers(1 << 30))).as_matrix()
        f_t, f_n, m = rng.normal(size=(k, 2)), rng.uniform(0, 10, k), rng.normal(size=k)
        forces, moments = np.empty((k, 3)), np.empty((k, 3))
        world_wrenches_compiled(frames, f_t, f_n, m, forces, moments)
        want_f, want_m = local_to_world(frames, np.column_stack([f_t, f_n]), m)
        assert np.allclose(forces, want_f, rtol=0, atol=1e-14 * (1 + np.abs(want_f).max()))
        assert np.array_equal(moments, want_m)
        x = rng.uniform(-1, 12, 4 * k)
        fn_index = 4 * np.arange(k) + 2
        f_min, f_crush = rng.uniform(0, 2, k), rng.uniform(8, 12, k)
        if trial % 5 == 0:
            x[fn_index[0]] = f_crush[0] + 1e-9  # on the tolerance: not outside
        if trial % 7 == 0:
            x[fn_index[-1]] = np.nan
        low, high = outside_force_limits(x[fn_index], f_min, f_crush)
        got = force_limits_missed_compiled(x, fn_index, f_min, f_crush, 1e-9)
        assert got == bool(low.any() or high.any())
        outcomes["missed" if got else "kept"] += 1
        G = rng.normal(size=(6, 4 * k))
        other = G + rng.normal(size=G.shape) * 10.0 ** rng.uniform(-4, 0)
        moved = moved_beyond(other, G, 0.1)
        assert moved == bool(np.abs(other - G).max() > 0.1 * np.abs(other).max())
        outcomes["moved" if moved else "still"] += 1
    assert min(outcomes.values()) >= 20, outcomes


def test_max_eps_and_tick_inputs_match_their_numpy_rules():
    """kernels.max_eps_compiled against Layout.max_eps' numpy rule (inf past the tolerance, the largest
    counted eps, NaN kept, 0 with nothing counted), and kernels.tick_input_figures against the numpy
    sums ForcePlanner used (overflow to inf, NaN and zero normals, inputs left out)."""
    from graspopt.kernels import max_eps_compiled, tick_input_figures

    rng = np.random.default_rng(9)
    kinds = {"inf": 0, "finite": 0, "nan": 0, "none_counted": 0}
    for trial in range(400):
        k = int(rng.integers(1, 7))
        margins, eps = rng.normal(size=k), rng.uniform(0, 5, k)
        counted = rng.random(k) < 0.7
        if trial % 9 == 0:
            counted[:] = False
        if trial % 7 == 0:
            eps[int(rng.integers(k))] = np.nan
        tol = (0.0, 1e-9, 0.5, np.inf)[trial % 4]
        if tol < np.inf and (margins < -tol).any():
            want = np.inf
        else:
            want = float(eps[counted].max()) if counted.any() else 0.0
        got = max_eps_compiled(margins, eps, counted, tol)
        assert (got == want) or (np.isnan(got) and np.isnan(want)), (trial, got, want)
        kinds["inf" if want == np.inf else "nan" if np.isnan(want) else
              "none_counted" if not counted.any() else "finite"] += 1
    assert min(kinds.values()) >= 10, kinds
    seen = {"overflow": 0, "nan": 0, "zero_normal": 0, "plain": 0}
    for trial in range(200):
        k = int(rng.integers(1, 6))
        w, P, N, q = rng.normal(size=6), rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), rng.normal(size=4)
        case = trial % 4
        if case == 1:
            P[0, 1] = 1e200  # its square overflows
        elif case == 2:
            (N if trial % 8 == 2 else w)[0] = np.nan
        elif case == 3:
            N[-1] = 0.0
        for P_, N_, q_ in ((P, N, q), (np.zeros((0, 3)), N, np.zeros(0)), (P, np.zeros((0, 3)), q)):
            total, smallest, finite = tick_input_figures(w, P_, N_, q_)
            with np.errstate(over="ignore", invalid="ignore"):
                want_total = float(w @ w) + float(np.vdot(P_, P_)) + float(q_ @ q_)
                norms = (N_ * N_).sum(axis=1)
            assert (np.isnan(total) and np.isnan(want_total)) or total == pytest.approx(want_total, rel=1e-12)
            assert finite == bool(np.isfinite(N_).all())
            if len(N_) == 0:
                assert smallest == np.inf
            elif finite:
                assert smallest == pytest.approx(norms.min(), rel=1e-12, abs=0.0)
        seen[("plain", "overflow", "nan", "zero_normal")[case]] += 1
    assert min(seen.values()) >= 20, seen


def test_torque_limits_missed_matches_the_numpy_rule():
    """kernels.torque_limits_missed_compiled (the native backend's and hold_torque_limits' per-tick check)
    against layout.outside_torque_limits on tau = Ts x: the count of joints outside, NaN and inf torques
    (outside, not finite), joints without a limit (inf), a torque on the tolerance (not outside)."""
    from graspopt.kernels import torque_limits_missed_compiled
    from graspopt.layout import LIMIT_TOL, outside_torque_limits
    from graspopt.solvers.base import torque_limits_missed

    rng = np.random.default_rng(10)
    seen = {"none": 0, "some": 0, "not_finite": 0}
    for trial in range(300):
        nv, n = int(rng.integers(1, 10)), int(rng.integers(3, 20))
        Ts, x = rng.normal(size=(nv, n)), rng.normal(size=n)
        tau = Ts @ x
        limits = np.abs(tau) * rng.uniform(0.5, 2.0, nv)
        if trial % 4 == 0:
            limits[0] = np.inf
        if trial % 5 == 0:  # exactly on the tolerance (Ts's one column picks x[0]): not outside
            Ts[-1] = 0.0
            Ts[-1, 0] = 1.0
            limits[-1] = abs(x[0]) - LIMIT_TOL
        if trial % 11 == 0:
            x[int(rng.integers(n))] = np.nan if trial % 2 else np.inf
        with np.errstate(invalid="ignore"):
            tau = Ts @ x
            want = int(outside_torque_limits(tau, limits).sum())
        got, finite = torque_limits_missed_compiled(Ts, x, limits, LIMIT_TOL)
        assert (got, finite) == (want, bool(np.isfinite(tau).all())), (trial, got, want, tau, limits)
        one = float(np.median(limits))  # solvers.base's wrapper: one limit for every joint, broadcast
        with np.errstate(invalid="ignore"):
            want_one = int(outside_torque_limits(tau, one).sum())
        assert torque_limits_missed(Ts, x, one) == (want_one, finite)
        seen["not_finite" if not finite else "some" if got else "none"] += 1
    assert min(seen.values()) >= 15, seen
