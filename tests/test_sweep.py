"""graspopt.physics.sweep (the validation matrix) and the scene parameters it varies.

Quick: the expansion and the summary need no simulation; the end-to-end sweep runs 4 cells of
0.1 s on two worker processes (a few seconds once numba's kernels are cached), the resume test
reruns two of them in this process.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from graspopt import SceneError  # noqa: E402
from graspopt.cli import main  # noqa: E402
from graspopt.physics import (  # noqa: E402
    Sweep,
    build_scene,
    load_physics_scene,
    make_controller,
    read_results,
    simulate,
    summarize,
    sweep,
    vertical_sinusoid,
    wilson_interval,
)
from graspopt.physics.sweep import (  # noqa: E402
    NOMINAL,
    _object_variant,
    cell_id,
    expand,
    load_sweep,
    met_targets,
    summary_table,
)
from graspopt.scene import demo_scene_path  # noqa: E402

Z = 1.959963984540054


@pytest.fixture(scope="module")
def demo():
    return load_physics_scene(demo_scene_path("salisbury"))


def _build(demo, **kw):
    return build_scene(demo.hand, demo.obj, **{"mass": demo.mass, **kw}, grasp=demo.grasp, q=demo.q0)


# --------------------------------------------------------------------------- the scene's new parameters


def test_planner_mu_scale_changes_the_planner_grasp_only(demo):
    scene = _build(demo, planner_mu_scale=1.3)
    mujoco_mu = scene.model.pair_friction[:, 0]  # MuJoCo's own numbers
    np.testing.assert_allclose(mujoco_mu, [c.mu for c in demo.grasp.contacts], rtol=0, atol=1e-12)
    np.testing.assert_allclose([c.mu for c in scene.grasp.contacts], 1.3 * mujoco_mu, rtol=1e-12)
    np.testing.assert_allclose(scene.mujoco_mu, mujoco_mu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(scene.grasp.positions, demo.grasp.positions, atol=1e-12)  # same hand model


def test_link_length_error_lengthens_every_finger_link_of_the_planner_model(demo):
    import pinocchio as pin

    e = 1e-3
    scene = _build(demo, link_length_error=e)
    nominal, believed = demo.hand, scene.hand
    q = demo.q0
    d0, d1 = nominal.model.createData(), believed.model.createData()
    pin.forwardKinematics(nominal.model, d0, q)
    pin.forwardKinematics(believed.model, d1, q)
    pin.updateFramePlacements(nominal.model, d0)
    pin.updateFramePlacements(believed.model, d1)
    m = nominal.model
    checked = 0
    for j in range(1, m.njoints):
        parent = m.parents[j]
        if parent == 0:  # a finger's first joint: the palm's offset, unchanged
            np.testing.assert_allclose(d1.oMi[j].translation, d0.oMi[j].translation, atol=1e-12)
            continue
        n0 = np.linalg.norm(d0.oMi[j].translation - d0.oMi[parent].translation)
        n1 = np.linalg.norm(d1.oMi[j].translation - d1.oMi[parent].translation)
        if n0 > 0:
            assert n1 == pytest.approx(n0 + e, abs=1e-12)
            checked += 1
    for fid in nominal.fingertip_frame_ids:
        joint = m.frames[fid].parentJoint
        n0 = np.linalg.norm(d0.oMf[fid].translation - d0.oMi[joint].translation)
        n1 = np.linalg.norm(d1.oMf[fid].translation - d1.oMi[joint].translation)
        assert n1 == pytest.approx(n0 + e, abs=1e-12)
    assert checked >= nominal.n_fingers
    # MuJoCo keeps the true hand: its fingertip sites are the nominal model's, not the believed one's
    sites = scene.data.site_xpos[scene.tip_sites]
    np.testing.assert_allclose(sites, nominal.fingertip_positions(q), atol=1e-9)
    assert np.linalg.norm(believed.fingertip_positions(q) - sites, axis=1).min() > 0.5 * e
    # the planner's grasp: its believed fingertips' contacts on the object
    for i, centre in enumerate(believed.fingertip_positions(q)):
        point = scene.grasp.contacts[i].position
        assert np.linalg.norm(point - demo.obj.center) == pytest.approx(demo.obj.radius, abs=1e-12)
        outward = (centre - demo.obj.center) / np.linalg.norm(centre - demo.obj.center)
        np.testing.assert_allclose(scene.grasp.contacts[i].normal, -outward, atol=1e-12)


def test_tip_mass_error_makes_mujoco_fingertips_heavier_than_the_model(demo):
    scene = _build(demo, tip_mass_error=0.2)
    tips = scene.tip_bodies
    np.testing.assert_allclose(scene.model.body_mass[tips], 1.2 * demo.model.body_mass[tips], rtol=1e-12)
    np.testing.assert_allclose(scene.model.body_inertia[tips], 1.2 * demo.model.body_inertia[tips], rtol=1e-9)
    np.testing.assert_allclose(scene.tip_mass, demo.model.body_mass[tips], rtol=1e-12)  # the model's tare
    others = np.setdiff1d(np.arange(scene.model.nbody), tips)
    np.testing.assert_array_equal(scene.model.body_mass[others], demo.model.body_mass[others])


def test_cone_and_condim(demo):
    scene = _build(demo, cone="pyramidal", condim=6)
    assert scene.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert set(scene.model.pair_dim.tolist()) == {6}
    assert demo.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert set(demo.model.pair_dim.tolist()) == {4}


@pytest.mark.parametrize(("key", "value", "rule"), [
    ("cone", "conical", "one of 'elliptic', 'pyramidal'"),
    ("condim", 3, "one of 4, 6"),
    ("condim", True, "one of 4, 6"),
    ("planner_mu_scale", 0.0, "within [0.5, 2]"),
    ("planner_mu_scale", math.nan, "within [0.5, 2]"),
    ("link_length_error", 0.01, "within [-0.005, 0.005] m"),
    ("tip_mass_error", -1.0, "within [-0.5, 0.5]"),
])
def test_bad_scene_parameters_are_refused_by_name(demo, key, value, rule):
    with pytest.raises(SceneError) as err:
        _build(demo, **{key: value})
    assert str(err.value).startswith(f"{key}={value!r}: must be") and rule in str(err.value)


def test_object_variants_keep_the_sphere_grasp(demo):
    from graspopt.physics import physics_scene_inputs

    inputs = physics_scene_inputs(demo_scene_path("salisbury"))
    for kind in ("cylinder", "box"):
        obj, q, grasp = _object_variant(kind, inputs)
        assert type(obj).__name__.lower() == kind
        assert np.abs(demo.hand.fingertip_gaps(q, obj)).max() < 1e-5  # every fingertip on the surface
        np.testing.assert_allclose([c.mu for c in grasp.contacts], [c.mu for c in demo.grasp.contacts])
    cylinder = _object_variant("cylinder", inputs)[2]
    # the cylinder's curved side holds the sphere's contact normals: the contacts move < 1 mm
    assert np.linalg.norm(cylinder.positions - demo.grasp.positions, axis=1).max() < 1e-3


# --------------------------------------------------------------------------- the sweep file and its cells


def _spec(**over):
    data = {"duration": 0.1, "controllers": ["graspopt", "open_loop"], "seeds": 1,
            "scenes": {"A": {"file": "demo:salisbury",
                             "disturbance": {"kind": "sinusoid", "amplitude": 3.0, "frequency": 4.0}}},
            "axes": {"mass": [0.1, 0.3]}}
    data.update(over)
    return Sweep.from_dict(data, source="s.toml")


def test_one_at_a_time_is_the_nominal_and_each_axis_value_once():
    axes = {"mass": [0.05, 0.1, 0.3], "mu": [0.4, 1.0], "cone": ["elliptic", "pyramidal"],
            "control": [[1000.0, 1], [500.0, 1], [200.0, 2]], "ft_noise": [[0.0, 0.0], [0.01, 0.001]]}
    spec = _spec(axes=axes, controllers=["graspopt"], seeds=[0, 3])
    cells = expand(spec)
    nominal = spec.scenes[0].nominal
    assert nominal["mass"] == 0.1 and nominal["mu"] == 0.8  # the demo file's
    for seed in (0, 3):
        mine = [c for c in cells if c["seed"] == seed]
        assert [c["design"] for c in mine].count("nominal") == 1
        varied = [(c["varied"], json.dumps(c["params"][c["varied"]])) for c in mine if c["design"] != "nominal"]
        expected = [(a, json.dumps(v)) for a, vs in axes.items() for v in vs if v != nominal[a]]
        assert sorted(varied) == sorted(expected)  # each off-nominal value exactly once
        for c in mine:
            differ = [a for a in NOMINAL if c["params"][a] != nominal[a]]
            assert differ == ([] if c["design"] == "nominal" else [c["varied"]])
    assert len({c["id"] for c in cells}) == len(cells)


def test_random_combinations_are_reproducible_distinct_and_seeded():
    axes = {"mass": [0.05, 0.1, 0.3], "mu": [0.4, 0.7, 1.0], "impratio": [1.0, 100.0]}
    a = expand(_spec(axes=axes, one_at_a_time=False, random=10, random_seed=7, controllers=["graspopt"]))
    b = expand(_spec(axes=axes, one_at_a_time=False, random=10, random_seed=7, controllers=["graspopt"]))
    c = expand(_spec(axes=axes, one_at_a_time=False, random=10, random_seed=8, controllers=["graspopt"]))
    assert [x["id"] for x in a] == [x["id"] for x in b]
    assert [x["id"] for x in a] != [x["id"] for x in c]
    combos = [json.dumps({k: x["params"][k] for k in axes}) for x in a]
    assert len(combos) == 10 and len(set(combos)) == 10
    for x in a:
        assert all(x["params"][k] in axes[k] for k in axes)
    everything = expand(_spec(axes=axes, one_at_a_time=False, random=100, controllers=["graspopt"]))
    assert len(everything) == 3 * 3 * 2  # no more combinations than there are


def test_cell_ids_are_a_hash_of_the_parameters():
    cells = expand(_spec())
    for c in cells:
        body = {k: v for k, v in c.items() if k != "id"}
        digest = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
        assert c["id"] == digest[:16]
        shuffled = dict(reversed(list(c.items())))
        assert cell_id(shuffled) == c["id"]
    assert [c["id"] for c in expand(_spec())] == [c["id"] for c in cells]
    assert {c["id"] for c in expand(_spec(duration=0.2))}.isdisjoint(c["id"] for c in cells)


@pytest.mark.parametrize(("change", "message"), [
    ({"speed": 1}, "s.toml: speed: not a sweep key"),
    ({"axes": {"masses": [0.1]}}, "s.toml: axes.masses: not an axis"),
    ({"axes": {"mass": [0.1, -1.0]}}, "s.toml: axes.mass[1] = -1.0: must be a finite number within [1e-06, 1000] kg"),
    ({"axes": {"control": [[500.0, 1.5]]}}, "s.toml: axes.control[0] = [500.0, 1.5]: must be [rate Hz, delay"),
    ({"axes": {"cone": ["conical"]}}, "s.toml: axes.cone[0] = 'conical': must be one of 'elliptic', 'pyramidal'"),
    ({"axes": {"mass": []}}, "s.toml: axes.mass = []: must be a non-empty list"),
    ({"controllers": ["pid"]}, "s.toml: controllers[0] = 'pid': must be one of 'graspopt'"),
    ({"duration": 0.0}, "s.toml: duration = 0.0: must be a finite number within"),
    ({"random": -1}, "s.toml: random = -1: must be a whole number"),
    ({"one_at_a_time": False}, "the sweep has no cells"),
    ({"scenes": {"A": {"file": "nowhere.toml"}}}, "s.toml: scenes.A.file = 'nowhere.toml': must be an existing"),
    ({"scenes": {"A": {"file": "demo:salisbury", "disturbance": {"kind": "sinusoid", "rms": 1}}}},
     "s.toml: scenes.A.disturbance.rms: not a parameter of kind = 'sinusoid'"),
    ({"scenes": {"A": {"file": "demo:salisbury", "nominal": {"mu": 20.0}}}},
     "s.toml: scenes.A.nominal.mu = 20.0: must be a finite number within [0.001, 10]"),
    ({"axes": {"timestep": [0.0005], "contact_timeconst": [0.0006]}},
     "contact_timeconst = 0.0006 s with timestep = 0.0005 s (scene A): the time constant must be >= 2"),
    ({"axes": {"timestep": [0.0003]}}, "control = 500 Hz with timestep = 0.0003 s (scene A)"),
])
def test_bad_sweep_files_are_refused_by_name(change, message):
    with pytest.raises(SceneError) as err:
        _spec(**change)
    assert message in str(err.value)


def test_load_sweep_reads_the_example(tmp_path):
    root = Path(__file__).resolve().parents[1] / "examples" / "sweeps"
    tiny = load_sweep(root / "tiny.toml")
    assert len(tiny.controllers) == 2 and len(tiny.axes) == 2 and tiny.duration == pytest.approx(0.2)
    full = load_sweep(root / "full_matrix.toml")
    assert full.duration == 5.0 and full.random >= 100 and len(full.seeds) >= 5
    assert len(full.scenes) == 2 and set(full.axes) == {a for a in NOMINAL}
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = "long"\n[scenes.A]\nfile = "demo:salisbury"\n')
    with pytest.raises(SceneError, match="bad.toml: duration = 'long': must be a finite number"):
        load_sweep(bad)


# --------------------------------------------------------------------------- the summary


@pytest.mark.parametrize("n", [1, 5, 40])
def test_wilson_interval_closed_forms(n):
    z2 = Z * Z
    lo, hi = wilson_interval(0, n)
    assert lo == 0.0 and hi == pytest.approx(z2 / (n + z2), rel=1e-12)
    lo, hi = wilson_interval(n, n)
    assert hi == 1.0 and lo == pytest.approx(n / (n + z2), rel=1e-12)


def test_wilson_interval_by_hand_and_against_scipy():
    # k = 5 of n = 10: centre 1/2, half-width z sqrt(1/40 + z^2/400) / (1 + z^2/10)
    z2 = Z * Z
    half = Z * math.sqrt(0.025 + z2 / 400) / (1 + z2 / 10)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), rel=1e-12)
    from scipy.stats import binomtest

    for k, n in ((1, 3), (7, 9), (13, 50)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), rel=1e-9)
    for k, n in ((-1, 3), (4, 3), (0, 0), (1.0, 2)):
        with pytest.raises(ValueError, match="0 <= k <= n"):
            wilson_interval(k, n)  # type: ignore[arg-type]


def _record(scene, controller, design, varied, params, held, drift, slip, error=None):
    return {"id": f"{scene}{controller}{design}{varied}{json.dumps(params)}{drift}", "scene": scene,
            "controller": controller, "design": design, "varied": varied, "params": params, "held": held,
            "max_drift_m": drift if held else None, "max_slip_m": slip, "plannable": True, "error": error}


def test_summary_counts_rates_and_quantiles():
    recs = [_record("A", "g", "nominal", None, {"mass": 0.1, "mu": 0.8}, True, 1e-4, 1e-5)]
    recs += [_record("A", "g", "one_at_a_time", "mass", {"mass": 0.3, "mu": 0.8}, held, 2e-4, 3e-5)
             for held in (True, False, False)]
    recs += [_record("A", "g", "one_at_a_time", "mu", {"mass": 0.1, "mu": 0.4}, False, None, 5e-4)]
    recs += [_record("A", "g", "one_at_a_time", "mu", {"mass": 0.1, "mu": 0.4}, False, None, 5e-4, error="X")]
    s = summarize(recs)
    assert s["runs"] == 6 and s["failed"] == 1
    rows = {(r["axis"], r["label"]): r for r in s["rates"]}
    assert (rows["mass", "0.1"]["held"], rows["mass", "0.1"]["n"]) == (1, 1)  # the nominal, in each axis
    assert (rows["mu", "0.8"]["held"], rows["mu", "0.8"]["n"]) == (1, 1)
    assert (rows["mass", "0.3"]["held"], rows["mass", "0.3"]["n"]) == (1, 3)
    assert (rows["mass", "0.3"]["low"], rows["mass", "0.3"]["high"]) == wilson_interval(1, 3)
    assert (rows["mu", "0.4"]["held"], rows["mu", "0.4"]["n"]) == (0, 1)
    (d,) = s["distributions"]
    held_drift = [1e-4, 2e-4]
    slips = [1e-5, 3e-5, 3e-5, 3e-5, 5e-4]
    assert d["drift_m"]["q50"] == pytest.approx(np.quantile(held_drift, 0.5))
    assert d["slip_m"]["q90"] == pytest.approx(np.quantile(slips, 0.9))
    assert d["slip_m"]["q100"] == pytest.approx(max(slips))
    json.dumps(s, allow_nan=False)


def test_the_targets_count_drift_and_slip_too():
    """A run meets the targets when it held with drift < 2 mm and slip < 1 mm: a held run over either limit
    does not; the totals count met runs per scene and controller, among all and among plannable cells."""
    assert met_targets(_record("A", "g", "nominal", None, {}, True, 1.9e-3, 0.9e-3))
    assert not met_targets(_record("A", "g", "nominal", None, {}, True, 2.1e-3, 0.1e-3))
    assert not met_targets(_record("A", "g", "nominal", None, {}, True, 1e-4, 1.1e-3))
    assert not met_targets(_record("A", "g", "nominal", None, {}, False, 1e-4, 1e-4))
    recs = [_record("A", "g", "one_at_a_time", "mass", {"mass": m}, True, drift, 1e-4)
            for m, drift in ((0.1, 1e-4), (0.2, 3e-3), (0.3, 5e-4))]
    recs[2]["plannable"] = False
    (total,) = summarize(recs)["totals"]
    assert (total["n"], total["held"], total["met"], total["plannable_n"], total["plannable_met"]) == (3, 3, 2, 2, 1)
    assert (total["low"], total["high"]) == wilson_interval(2, 3)
    assert "met the targets" in summary_table(summarize(recs))


# --------------------------------------------------------------------------- the sweep, end to end


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """The 4-cell sweep (nominal and mass 0.3 kg, graspopt and open_loop, 0.1 s) on two workers."""
    out = tmp_path_factory.mktemp("sweep") / "results.jsonl"
    spec = _spec()
    outcome = sweep(spec, out, workers=2)
    return spec, out, outcome


def test_sweep_writes_one_json_line_per_cell(finished):
    spec, out, outcome = finished
    cells = expand(spec)
    lines = out.read_text().splitlines()
    assert len(cells) == 4 and len(lines) == 4 and outcome.ran == 4 and outcome.failed == 0
    records = [json.loads(line) for line in lines]
    assert {r["id"] for r in records} == {c["id"] for c in cells}
    for r in records:
        assert r["error"] is None and isinstance(r["held"], bool) and isinstance(r["plannable"], bool)
        assert r["dropped"] == (r["drop_time_s"] is not None)
        if r["held"]:
            assert 0.0 <= r["max_drift_m"] < 0.02 and r["simulated_s"] == pytest.approx(0.1, abs=1e-9)


def test_a_sweep_record_is_the_direct_simulation(finished, demo):
    spec, out, _ = finished
    (r,) = [r for r in read_results(out) if r["design"] == "nominal" and r["controller"] == "graspopt"]
    direct = simulate(demo, make_controller("graspopt"), duration=0.1, disturbance=vertical_sinusoid(3.0, 4.0),
                      sensing_error_every=0)
    assert r["held"] == direct.held
    assert r["max_drift_m"] == pytest.approx(direct.max_drift, rel=1e-9, abs=1e-12)
    assert r["max_slip_m"] == pytest.approx(direct.max_slip, rel=1e-9, abs=1e-12)


def _planning(scene):
    """The hand with the controllers' planning limits and the object's weight (N), written out."""
    from graspopt.physics.controllers import planning_limits

    return scene.hand.with_torque_limits(planning_limits(scene)), np.r_[scene.mass * scene.gravity, np.zeros(3)]


def test_a_sweep_record_carries_its_grasps_static_figures(finished, demo):
    from graspopt import ForcePlanner, load_capacity, plan_forces
    from graspopt.metrics import ferrari_canny, force_closure

    _, out, _ = finished
    records = read_results(out)
    g = demo.grasp
    eps = ferrari_canny(g, g.positions[None], g.normals[None], g.origin[None])[0]
    for mass in (0.1, 0.3):
        rs = [r for r in records if r["params"]["mass"] == mass]
        assert len(rs) == 2 and rs[0]["figures"] == rs[1]["figures"]  # both controllers: one grasp
        f = rs[0]["figures"]
        assert rs[0]["figure_errors"] == {} and rs[0]["hand"] == demo.hand.name and rs[0]["figures_s"] >= 0.0
        scene = demo if mass == 0.1 else _build(demo, mass=mass)
        hand, weight = _planning(scene)
        plan = ForcePlanner(scene.grasp, hand=hand, q=scene.q0).solve(weight)
        assert f["weight_held"] is True
        assert f["max_eps"] == pytest.approx(plan.objective, rel=1e-12)
        reference = plan_forces(scene.grasp, weight, hand=hand, q=scene.q0)  # cvxpy, the modelling reference
        assert f["max_eps"] == pytest.approx(reference.objective, rel=1e-5)
        # the sinusoid acts along z only, its rms amplitude / sqrt(2): capacity along +z and -z over it
        caps = {s: load_capacity(scene.grasp, [0, 0, s, 0, 0, 0], base_wrench=weight, hand=hand, q=scene.q0).capacity
                for s in (1.0, -1.0)}
        rms = 3.0 / math.sqrt(2.0)
        assert f["disturbance_rms_n"] == pytest.approx(rms, rel=1e-12)
        assert f["capacity_n"] == pytest.approx(min(caps.values()), rel=1e-9)
        assert f["capacity_ratio"] == pytest.approx(min(caps.values()) / rms, rel=1e-9)
        assert f["capacity_direction"] == ("+z" if caps[1.0] <= caps[-1.0] else "-z")
        assert f["ferrari_canny"] == pytest.approx(eps, rel=1e-12)
        assert f["force_closure"] is bool(force_closure(g, g.positions[None], g.normals[None], g.origin[None])[0])


def test_the_capacity_ratio_of_the_random_wrench(demo):
    from graspopt import load_capacity
    from graspopt.physics import band_limited_wrench
    from graspopt.physics.sweep import grasp_figures

    figures, errors = grasp_figures(demo, band_limited_wrench(2.0, 0.02, duration=0.5))
    hand, weight = _planning(demo)
    ratios = []
    for axis in range(3):  # each force axis, rms 2 N / sqrt(3) (the force vector's 2 N rms split evenly)
        for sign in (1.0, -1.0):
            d = np.zeros(6)
            d[axis] = sign
            ratios.append(load_capacity(demo.grasp, d, base_wrench=weight, hand=hand, q=demo.q0).capacity
                          / (2.0 / math.sqrt(3.0)))
    assert errors == {}
    assert figures["disturbance_rms_n"] == pytest.approx(2.0 / math.sqrt(3.0), rel=1e-12)
    assert figures["capacity_ratio"] == pytest.approx(min(ratios), rel=1e-9)


def test_a_figure_that_fails_is_null_with_its_reason(demo, monkeypatch):
    import importlib

    import graspopt.capacity
    import graspopt.metrics
    from graspopt.physics import ObjectWrench
    from graspopt.physics.sweep import FIGURES, grasp_figures, run_cell
    from graspopt.sim import Constant

    figures, errors = grasp_figures(demo, None)  # no disturbance: no ratio, the rest as always
    assert figures["capacity_ratio"] is None and "no disturbance force" in errors["capacity_ratio"]
    assert set(errors) == {"capacity_ratio"} and figures["max_eps"] > 0 and figures["force_closure"] is True
    figures, errors = grasp_figures(demo, ObjectWrench({0: Constant(1.0)}))
    assert figures["capacity_ratio"] is None and "type Constant: its rms is not known" in errors["capacity_ratio"]
    # too heavy for the torque limits: no static plan, no capacity on top of the weight
    figures, errors = grasp_figures(_build(demo, mass=2.0), vertical_sinusoid(3.0, 4.0))
    assert figures["weight_held"] is False and figures["max_eps"] is None and figures["capacity_ratio"] is None
    assert "does not hold" in errors["max_eps"] and errors["capacity_ratio"].startswith("InfeasibleGraspError")
    assert figures["ferrari_canny"] > 0  # the geometry's figure does not depend on the load

    def broken(*args, **kwargs):
        raise RuntimeError("qhull broke")

    monkeypatch.setattr(graspopt.metrics, "ferrari_canny", broken)
    figures, errors = grasp_figures(demo, vertical_sinusoid(3.0, 4.0))
    assert figures["ferrari_canny"] is None and figures["force_closure"] is None
    assert errors == {"ferrari_canny": "RuntimeError: qhull broke", "force_closure": "RuntimeError: qhull broke"}
    assert figures["max_eps"] > 0 and figures["capacity_ratio"] > 0
    # in a cell: the run goes on, its record says which figure failed and why
    monkeypatch.setattr(graspopt.capacity, "load_capacity", broken)
    sweep_module = importlib.import_module("graspopt.physics.sweep")  # graspopt.physics.sweep is also the function
    monkeypatch.setattr(sweep_module, "_FIGURE_CACHE", {})
    (cell,) = [c for c in expand(_spec(controllers=["graspopt"], axes={})) if c["design"] == "nominal"]
    record = run_cell(cell, demo_scene_path("salisbury"))
    assert record["error"] is None and isinstance(record["held"], bool)
    assert {k for k in FIGURES if record["figures"][k] is None} == {"capacity_ratio", "ferrari_canny",
                                                                     "force_closure"}
    assert record["figure_errors"]["capacity_ratio"] == "RuntimeError: qhull broke"
    json.dumps(record, allow_nan=False)


def test_resume_runs_only_the_missing_cells(finished, tmp_path):
    spec, out, _ = finished
    lines = out.read_text().splitlines(keepends=True)
    partial = tmp_path / "partial.jsonl"
    partial.write_text(lines[0] + lines[1] + lines[2][: len(lines[2]) // 2])  # killed while writing line 3
    assert [r["id"] for r in read_results(partial)] == [json.loads(x)["id"] for x in lines[:2]]
    outcome = sweep(spec, partial, workers=1)
    assert (outcome.skipped, outcome.ran, outcome.failed) == (2, 2, 0)
    again = read_results(partial)
    assert len(partial.read_text().splitlines()) == 4
    assert sorted(r["id"] for r in again) == sorted(json.loads(x)["id"] for x in lines)
    assert sweep(spec, partial, workers=2).ran == 0  # complete: nothing to run


def test_a_corrupt_middle_line_is_refused(finished, tmp_path):
    _, out, _ = finished
    lines = out.read_text().splitlines(keepends=True)
    bad = tmp_path / "bad.jsonl"
    bad.write_text(lines[0] + "{not json\n" + lines[1])
    with pytest.raises(SceneError, match="bad.jsonl: line 2: not a JSON record"):
        read_results(bad)


def test_noise_axis_needs_simulate_support():
    """The noise and bias axes expand into cells (their runs need simulate(ft_noise=, ft_bias=))."""
    spec = _spec(axes={"ft_noise": [[0.0, 0.0], [0.05, 0.005]], "ft_bias": [[0.1, 0.01]]}, controllers=["graspopt"])
    cells = expand(spec)
    assert sorted(json.dumps([c["params"]["ft_noise"], c["params"]["ft_bias"]]) for c in cells) == sorted(
        [json.dumps([[0.0, 0.0], [0.0, 0.0]]), json.dumps([[0.05, 0.005], [0.0, 0.0]]),
         json.dumps([[0.0, 0.0], [0.1, 0.01]])])


# --------------------------------------------------------------------------- the command line


def _write_sweep(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


TINY = """duration = 0.1
controllers = ["graspopt", "open_loop"]
[scenes.A]
file = "demo:salisbury"
disturbance = { kind = "sinusoid", amplitude = 3.0, frequency = 4.0 }
[axes]
mass = [0.1, 0.3]
"""


def test_cli_sweep_json_and_exit_codes(finished, tmp_path, capsys):
    _, out, _ = finished
    spec = _write_sweep(tmp_path / "tiny.toml", TINY)
    results = tmp_path / "r.jsonl"
    results.write_text(out.read_text())  # the same 4 cells: nothing left to run
    assert main(["simulate", "--sweep", str(spec), "--out", str(results), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["cells"], report["skipped"], report["ran"], report["failed"]) == (4, 4, 0, 0)
    by_key = {(r["axis"], r["label"], r["controller"]): r for r in report["summary"]["rates"]}
    held = {(r["params"]["mass"], r["controller"]): r["held"] for r in read_results(out)}
    for (mass, controller), h in held.items():
        row = by_key["mass", f"{mass:g}", controller]
        assert (row["held"], row["n"]) == (int(h), 1)
    assert main(["simulate", "--sweep", str(spec), "--out", str(results)]) == 0
    assert "success rate (one at a time)" in capsys.readouterr().out
    bad = _write_sweep(tmp_path / "bad.toml", TINY.replace("mass = [0.1, 0.3]", "mass = [0.1, -3.0]"))
    assert main(["simulate", "--sweep", str(bad), "--out", str(results)]) == 2
    assert "axes.mass[1] = -3.0: must be" in capsys.readouterr().err
    assert main(["simulate", "scene.toml", "--sweep", str(spec)]) == 2
    assert main(["simulate"]) == 2
    assert "a scene file or --sweep SWEEP.toml is required" in capsys.readouterr().err


def test_cli_help_mentions_the_sweep(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "--sweep SWEEP.toml" in text and "--workers" in text and "--out FILE" in text
