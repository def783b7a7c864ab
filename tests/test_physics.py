"""graspopt.physics: the MuJoCo scene, its sensors against MuJoCo's contacts, the closed loop.

Short runs (at most ~1 s simulated).  Every figure is checked against something computed
independently: Pinocchio's kinematics and gravity for MuJoCo's, MuJoCo's own geom-derived
inertia for the closed forms, MuJoCo's contact list for the sensing estimate.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from graspopt import SceneError, Sphere  # noqa: E402
from graspopt.physics import (  # noqa: E402
    band_limited_wrench,
    build_scene,
    load_physics_scene,
    make_controller,
    simulate,
    vertical_sinusoid,
)
from graspopt.physics.assets import object_inertia, resolve_package_uris  # noqa: E402
from graspopt.robot import Box, Cylinder, Hand  # noqa: E402
from graspopt.scene import demo_scene_path  # noqa: E402

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long


@pytest.fixture(scope="module")
def salisbury():
    return load_physics_scene(demo_scene_path("salisbury"))


@pytest.fixture(scope="module")
def allegro():
    return load_physics_scene(demo_scene_path("allegro"))


@pytest.fixture(scope="module")
def held(salisbury):
    """graspopt's loop on scene A (Salisbury, 100 g sphere, 3 N at 4 Hz), 0.6 s, 500 Hz, one tick delay."""
    return simulate(salisbury, make_controller("graspopt"), duration=0.6, disturbance=vertical_sinusoid(),
                    sensing_error_every=2)


@pytest.mark.parametrize("name, nv, k, n_meshes", [("salisbury", 9, 3, 0), ("allegro", 16, 4, 21)])
def test_scene_loads_both_hands(request, name, nv, k, n_meshes):
    ps = request.getfixturevalue(name)
    m = ps.model
    assert m.nu == nv and m.nq == nv + 7 and m.nsensor == 2 * k and m.npair == k
    assert len(ps.meshes) == n_meshes and all(p.is_file() for p in ps.meshes)
    # MuJoCo's fingertip sites are Pinocchio's fingertip frames
    for i, pl in enumerate(ps.hand.fingertip_placements(ps.q0)):
        np.testing.assert_allclose(ps.data.site_xpos[ps.tip_sites[i]], pl.translation, atol=1e-12)
        np.testing.assert_allclose(ps.data.site_xmat[ps.tip_sites[i]].reshape(3, 3), pl.rotation, atol=1e-12)
    # motors: the hand's torque limits, in Pinocchio's joint order
    np.testing.assert_allclose(m.actuator_ctrlrange[ps.actuator_index, 1], ps.hand.torque_limits)
    # contact pairs: mu and K' of the grasp
    for i, c in enumerate(ps.grasp.contacts):
        np.testing.assert_allclose(m.pair_friction[i, :3], [c.mu, c.mu, c.torsion])
        assert m.pair_dim[i] == 4


@pytest.mark.parametrize("name", ["salisbury", "allegro"])
def test_gravity_compensation_matches_mujoco(request, name):
    ps = request.getfixturevalue(name)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = ps.hand.clip(ps.q0 + rng.normal(scale=0.3, size=ps.hand.nq))
        g_pin = ps.hand.gravity_torques(q)
        np.testing.assert_allclose(ps.gravity_torques(q), g_pin, atol=1e-10 * max(1.0, np.abs(g_pin).max()))


def test_object_inertia_matches_mujocos_solid():
    import mujoco

    shapes = [Sphere([0, 0, 0], 0.03), Cylinder([0, 0, 0], [0, 0, 1], 0.02, 0.09),
              Box([0, 0, 0], np.eye(3), [0.04, 0.07, 0.02])]
    xml = ("<mujoco><worldbody><body><freejoint/><geom type='sphere' size='0.03' mass='0.1'/></body>"
           "<body><freejoint/><geom type='cylinder' size='0.02 0.045' mass='0.1'/></body>"
           "<body><freejoint/><geom type='box' size='0.02 0.035 0.01' mass='0.1'/></body></worldbody></mujoco>")
    m = mujoco.MjModel.from_xml_string(xml)
    for b, shape in enumerate(shapes, start=1):
        inertia, _ = object_inertia(shape, 0.1)
        np.testing.assert_allclose(np.sort(inertia), np.sort(m.body_inertia[b]), rtol=1e-9)


def test_sensor_estimate_matches_mujocos_contacts(held):
    """graspopt.sensing on the tared fingertip readings recovers MuJoCo's contact point and force."""
    err = held.estimate_errors()
    # MuJoCo's contact point is mid-penetration, the estimate on the fingertip surface: half the
    # depth apart (a few micrometres with the 1 ms contacts; measured max 11 um); forces differ
    # by the fingertip's inertia, which the tare leaves in (measured median 0.7 mN, max 3.5 mN)
    assert err["point_m_max"] < 5e-5
    assert err["force_N_median"] < 5e-3 and err["force_N_max"] < 0.02
    assert err["torsion_Nm_max"] < 1e-5
    assert np.isfinite(held.estimate_point_error).sum() >= 3 * 100


def test_sensing_sign_convention(salisbury):
    """A reading is the object's wrench on the fingertip: minus MuJoCo's contact force, in the tip frame."""
    res = simulate(salisbury, make_controller("graspopt"), duration=0.05)
    assert res.held
    F, M = salisbury.sensor_readings()
    truth = salisbury.contacts()
    R = salisbury.data.site_xmat[salisbury.tip_sites].reshape(-1, 3, 3)
    F_world = np.einsum("kij,kj->ki", R, F)
    np.testing.assert_allclose(F_world, -truth.force, atol=0.02)
    assert np.all(truth.normal_force > 0.5)


def test_closed_loop_holds_scene_a(held):
    """graspopt's loop holds the sphere under gravity + 3 N at 4 Hz: drift and slip well inside the targets."""
    assert held.held and not held.dropped
    assert held.max_drift < 2e-3
    assert held.max_slip < 1e-3 * 0.6 / 10  # the 10 s target (1 mm) prorated to the run
    assert held.max_torque_use <= 1.0
    assert held.ok.all()
    assert held.in_contact.all()
    # the loop balances the disturbance: contact forces follow the 4 Hz load
    total_fn = held.normal_force.sum(axis=1)
    assert total_fn.max() - total_fn.min() > 1.0


def test_closed_loop_holds_scene_b(allegro):
    """graspopt's loop holds the Allegro hand's sphere under the band-limited random wrench (0.5 s)."""
    res = simulate(allegro, make_controller("graspopt"), duration=0.5,
                   disturbance=band_limited_wrench(duration=0.5), sensing_error_every=0)
    assert res.held
    assert res.max_drift < 2e-3 and res.max_slip < 1e-3 * 0.5 / 10
    assert res.max_torque_use <= 1.0 + 1e-9
    # the open-loop plan, computed once for the weight, drops it under the same wrench
    assert simulate(allegro, make_controller("open_loop"), duration=0.5,
                    disturbance=band_limited_wrench(duration=0.5)).dropped


def test_non_robust_law_slips_more(salisbury, held):
    """beta = 0 (alpha/beta = inf) sits on the slip boundary: it slips >= 5x more or drops."""
    res = simulate(salisbury, make_controller("beta0"), duration=0.6, disturbance=vertical_sinusoid())
    assert res.dropped or res.max_slip >= 5 * held.max_slip


#: the baselines whose commands respect the torque limits (the least-squares distribution does not
#: know them; MuJoCo's motors clip it)
_WITHIN_LIMITS = ("analytic", "beta0", "squeeze", "open_loop")


@pytest.mark.parametrize("name", ["analytic", "beta0", "squeeze", "least_squares", "open_loop"])
def test_each_baseline_runs_in_the_loop(salisbury, name):
    """Every baseline on scene A (0.5 s, the 3 N sinusoid): no MuJoCo warning, every tick ok, the
    command plus gravity compensation within the motors' limits where the baseline caps it."""
    res = simulate(salisbury, make_controller(name), duration=0.5, disturbance=vertical_sinusoid(),
                   sensing_error_every=0)
    assert not res.flags and len(res.t) >= 1
    if name in _WITHIN_LIMITS:
        assert res.max_torque_use <= 1.0 + 1e-9
    if name in ("squeeze", "least_squares", "open_loop"):  # docs/physics.md: these hold scene A
        assert res.held and res.max_drift < 2e-3


def test_result_json_and_table(held):
    import json

    out = json.loads(held.to_json())
    assert out["held"] is True and out["controller"] == "graspopt"
    assert out["max_drift_m"] == pytest.approx(held.max_drift)
    assert out["torques_within_limits"] is True
    assert "slip [mm]" in held.table() and held.verdict().startswith("HELD")


def test_band_limited_wrench_has_its_rms():
    t = np.linspace(0, 5, 2001)
    w = band_limited_wrench(2.0, 0.02, duration=5.0, seed=4, per_axis=True)
    samples = w.sample(t)
    np.testing.assert_allclose(w(1.234), w.sample([1.234])[0])
    np.testing.assert_allclose(samples.std(axis=0), [2, 2, 2, 0.02, 0.02, 0.02], rtol=0.05)
    v = band_limited_wrench(2.0, 0.02, duration=5.0, seed=4).sample(t)
    np.testing.assert_allclose(np.sqrt((v[:, :3] ** 2).sum(axis=1).mean()), 2.0, rtol=0.05)
    np.testing.assert_allclose(np.sqrt((v[:, 3:] ** 2).sum(axis=1).mean()), 0.02, rtol=0.05)


def test_object_out_of_reach_is_a_scene_error():
    hand = Hand.salisbury()
    with pytest.raises(SceneError, match="out of the hand's reach"):
        build_scene(hand, Sphere([0.0, 0.0, 0.5], 0.03), mass=0.1, mu=0.8, torsion=0.004, f_nom=1.0,
                    f_crush=15.0)


def test_missing_mesh_is_a_scene_error(tmp_path):
    urdf = tmp_path / "robots" / "hand" / "urdf" / "hand.urdf"
    urdf.parent.mkdir(parents=True)
    (tmp_path / "robots" / "hand" / "meshes").mkdir()
    (tmp_path / "robots" / "hand" / "package.xml").write_text("<package><name>hand</name></package>")
    text = '<robot name="h"><link name="a"><visual><geometry><mesh filename="package://hand/meshes/gone.STL"/>' \
           '</geometry></visual></link></robot>'
    with pytest.raises(SceneError, match="gone.STL.*must name an existing regular file inside package 'hand'"):
        resolve_package_uris(text, urdf)
    with pytest.raises(SceneError, match="package 'nowhere' not found"):
        resolve_package_uris(text.replace("package://hand", "package://nowhere"), urdf)
    (tmp_path / "robots" / "hand" / "meshes" / "gone.STL").write_text("solid x\nendsolid x\n")
    out, meshes = resolve_package_uris(text, urdf)
    assert meshes == [(tmp_path / "robots" / "hand" / "meshes" / "gone.STL").resolve()]
    assert str(meshes[0]) in out


def test_physics_scene_needs_a_hand_and_a_mass(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(demo_scene_path("salisbury").read_text().replace("mass = 0.1", "mass = 0.0"))
    with pytest.raises(SceneError, match="object.mass"):
        load_physics_scene(path)
    with pytest.raises(SceneError, match=r"\[hand\]"):
        load_physics_scene(demo_scene_path())


def test_physics_scene_file_may_start_with_a_byte_order_mark(tmp_path, salisbury):
    # load_physics_scene reads the file a second time (for the mass and shape): it, too, skips a BOM
    path = tmp_path / "s.toml"
    path.write_text(demo_scene_path("salisbury").read_text(), encoding="utf-8-sig")
    scene = load_physics_scene(path)
    assert scene.mass == salisbury.mass
    np.testing.assert_array_equal(scene.q0, salisbury.q0)


def test_other_rates_delays_and_generators(salisbury):
    """250 Hz with two ticks of delay, under an impulse plus a ramp (graspopt.sim's generators)."""
    from graspopt.physics import ObjectWrench
    from graspopt.sim import Impulse, Ramp

    dist = ObjectWrench({0: Impulse(2.0, t0=0.05, width=0.02), 2: Ramp(-5.0, t0=0.05, limit=1.0)})
    np.testing.assert_allclose(dist(0.06), [2.0, 0, -0.05, 0, 0, 0])
    res = simulate(salisbury, make_controller("graspopt"), duration=0.25, control_rate=250.0, delay=2,
                   disturbance=dist, sensing_error_every=0)
    assert res.held and res.max_drift < 2e-3 and len(res.t) == 62
    assert res.params["control_rate_hz"] == 250.0 and res.params["delay_ticks"] == 2
    with pytest.raises(ValueError, match="axis"):
        ObjectWrench({6: Impulse(1.0)})


def test_simulate_rejects_bad_rates(salisbury):
    with pytest.raises(ValueError, match="control_rate"):
        simulate(salisbury, make_controller("graspopt"), duration=0.01, control_rate=300.0)
    with pytest.raises(ValueError, match="delay"):
        simulate(salisbury, make_controller("graspopt"), duration=0.01, delay=-1)


def test_cli_simulate(tmp_path, capsys):
    import json

    from graspopt.cli import main

    scene = str(demo_scene_path("salisbury"))
    plot = tmp_path / "sim.png"
    assert main(["simulate", scene, "--duration", "0.1", "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "verdict: HELD (graspopt)" in out and "slip [mm]" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # beta = 0 drops the object under the 3 N sinusoid: exit status 1, strict JSON
    assert main(["simulate", scene, "--controller", "beta0", "--duration", "0.3", "--json"]) == 1
    result = json.loads(capsys.readouterr().out)["results"]["beta0"]
    assert result["held"] is False and result["drop_time_s"] < 0.3
    assert main(["simulate", str(demo_scene_path())]) == 2  # no [hand]: a clear error
    assert "[hand]" in capsys.readouterr().err


def test_cli_simulate_without_mujoco(monkeypatch, capsys):
    from graspopt import physics
    from graspopt.cli import main

    monkeypatch.setattr(physics, "mujoco_available", lambda: False)
    assert main(["simulate", str(demo_scene_path("salisbury"))]) == 3  # an environment problem
    assert "pip install 'graspopt[sim]'" in capsys.readouterr().err


def test_bench_physics_section():
    from graspopt.bench import physics_section
    from graspopt.bench.report import physics_markdown

    section = physics_section(quick=True, duration=0.3)
    a = section["scenes"]["A"]["controllers"]
    assert set(a) == {"graspopt", "analytic", "beta0", "squeeze", "least_squares", "open_loop"}
    assert a["graspopt"]["held"] and a["graspopt"]["max_drift_m"] < 2e-3
    assert not a["beta0"]["held"]
    assert set(section["scenes"]["B"]["controllers"]) == set(a)
    md = physics_markdown(section)
    assert "## Physics (MuJoCo closed loop)" in md and "| graspopt | yes |" in md
