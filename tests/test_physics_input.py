"""graspopt.physics: every scene parameter checked, mesh files confined to the URDF's package,
MuJoCo's warnings in the result instead of stderr and MUJOCO_LOG.TXT.

Quick: scenes are built (a few ms each) and simulated for a few hundredths of a second with a
stub controller (no planner, nothing compiled).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from graspopt import SceneError, Sphere  # noqa: E402
from graspopt.physics import build_scene, load_physics_scene, simulate  # noqa: E402
from graspopt.physics.assets import mujoco_warnings, resolve_package_uris  # noqa: E402
from graspopt.physics.scene import LENGTH_RANGE, MASS_RANGE, MAX_GRAVITY, TIMESTEP_RANGE  # noqa: E402
from graspopt.robot import Hand, salisbury_urdf_path  # noqa: E402
from graspopt.robot.urdf import sphere_radii_from_urdf  # noqa: E402
from graspopt.scene import demo_scene_path  # noqa: E402


@pytest.fixture(scope="module")
def demo():
    """The Salisbury demo scene (its hand, object, grasp and q0 are reused with other parameters)."""
    return load_physics_scene(demo_scene_path("salisbury"))


def _build(demo, **kw):
    args = {"mass": demo.mass, "grasp": demo.grasp, "q": demo.q0} | kw
    obj = args.pop("obj", demo.obj)
    hand = args.pop("hand", demo.hand)
    return build_scene(hand, obj, **args)


# the physical ranges, written out here (not read from the module): a change of them is a decision
_BAD = [
    ("impratio", -1.0), ("impratio", 0.5), ("impratio", math.nan), ("impratio", math.inf), ("impratio", True),
    ("solref", (math.nan, 1.0)), ("solref", (0.0009, 1.0)),  # 0.9 ms < two 0.5 ms steps
    ("solref", (0.001, 0.0)), ("solref", (-1000.0, -10.0)), ("solref", (0.001,)),
    ("solimp", (1.5, 0.99, 0.001, 0.5, 2.0)), ("solimp", (0.95, 0.99, -0.001, 0.5, 2.0)),
    ("solimp", (0.95, 0.99, 0.001, 0.0, 2.0)), ("solimp", (0.95, 0.99, 0.001, 0.5, 0.5)),
    ("solimp", (0.95, 0.99, 0.001, 0.5, math.inf)),
    ("joint_damping", -5.0), ("joint_damping", math.nan), ("joint_damping", math.inf),
    ("armature", math.inf), ("armature", -1e-5), ("armature", "1e-5"),
    ("mass", 1e308), ("mass", 2e3), ("mass", 1e-9), ("mass", 0.0), ("mass", -0.1), ("mass", math.nan),
    ("gravity", [math.nan, 0.0, 0.0]), ("gravity", [0.0, 0.0, -1e4]), ("gravity", [0.0, 0.0]),
    ("timestep", 1e-300), ("timestep", 0.01), ("timestep", math.nan), ("timestep", 0.0),
]


@pytest.mark.parametrize("field, value", _BAD, ids=[f"{f}={v!r}" for f, v in _BAD])
def test_unphysical_parameter_is_refused_by_name(demo, field, value):
    with pytest.raises(ValueError) as info:
        _build(demo, **{field: value})
    message = str(info.value)
    assert message.startswith(f"{field}="), message
    assert "must be" in message


_EDGES = [
    ("impratio", 1.0), ("solref", (2 * 5e-4, 1.0)), ("solimp", (1e-4, 0.9999, 0.0, 0.9999, 1.0)),
    ("joint_damping", 0.0), ("armature", 0.0), ("mass", 1e-6), ("mass", 1e3), ("gravity", [0.0, 0.0, 0.0]),
    ("gravity", [0.0, 6e2, -8e2]), ("timestep", 1e-6), ("timestep", 5e-3),
]


@pytest.mark.parametrize("field, value", _EDGES, ids=[f"{f}={v!r}" for f, v in _EDGES])
def test_parameters_at_the_edges_of_their_ranges_build(demo, field, value):
    kw = {field: value}
    if field == "timestep":  # the default 1 ms solref is two steps of 0.5 ms, not of 5 ms
        kw["solref"] = (2 * value, 1.0)
    scene = _build(demo, **kw)
    m = scene.model
    if field == "impratio":
        assert m.opt.impratio == value
    elif field == "timestep":
        assert m.opt.timestep == value
    elif field == "gravity":
        np.testing.assert_array_equal(m.opt.gravity, value)
    elif field == "mass":
        assert m.body_mass[scene.object_body] == value
    elif field in ("solref", "solimp"):
        np.testing.assert_array_equal(getattr(m, f"pair_{field}")[0], value)
    else:
        attr = {"joint_damping": "dof_damping", "armature": "dof_armature"}[field]
        np.testing.assert_array_equal(getattr(m, attr)[scene.dof_index], value)


def test_the_ranges_are_the_documented_ones():
    # docs/physics.md and docs/scenes.md state these numbers
    assert MASS_RANGE == (1e-6, 1e3) and LENGTH_RANGE == (1e-4, 10.0) and MAX_GRAVITY == 1e3
    assert TIMESTEP_RANGE == (1e-6, 5e-3)


@pytest.mark.parametrize("radius", [1e5, 50.0, 5e-5])
def test_object_size_must_be_physical(demo, radius):
    # refused where the object is made (the shapes' physical range), before any scene is built
    with pytest.raises(ValueError, match=rf"^radius={radius!r}: must be within \[0.0001, 10\] m"):
        _build(demo, obj=Sphere(demo.obj.center, radius))


def test_fingertip_radius_must_be_physical(demo):
    hand = demo.hand
    with pytest.raises(ValueError, match=r"^fingertip_radii\[1\]=20\.0: must be within \[0.0001, 0.1\] m"):
        Hand(hand.model, hand.fingertip_frames, [0.01, 20.0, 0.01], torque_limits=hand.torque_limits,
             q_home=hand.q_home, name=hand.name)


def test_q_must_be_finite_joint_angles(demo):
    q = demo.q0.copy()
    q[2] = math.nan
    with pytest.raises(ValueError, match=r"^q=.*must be 9 finite joint angles"):
        _build(demo, q=q)


def test_a_link_of_unphysical_mass_is_refused(demo, tmp_path):
    text = salisbury_urdf_path().read_text()
    assert text.count('<mass value="0.300"/>') == 1  # the palm's
    urdf = tmp_path / "hand.urdf"
    urdf.write_text(text.replace('<mass value="0.300"/>', '<mass value="1e308"/>'))
    with pytest.raises(ValueError, match=r"link 'palm': mass = 1e\+308 kg.*within \[0, 1000\] kg"):
        _build(demo, urdf=urdf)


def test_urdf_with_entity_declarations_is_refused(demo, tmp_path):
    # MuJoCo gets only what the hand model's own reader (defusedxml, bounded) accepts
    text = salisbury_urdf_path().read_text().replace('<?xml version="1.0"?>', "")
    urdf = tmp_path / "hand.urdf"
    urdf.write_text('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY m "0.300">]>\n'
                    + text.replace('<mass value="0.300"/>', '<mass value="&m;"/>'))
    with pytest.raises(ValueError, match=r"^urdf: .*without entity declarations"):
        _build(demo, urdf=urdf)


# --------------------------------------------------------------------------- scene files


def _scene_file(tmp_path: Path, old: str, new: str) -> Path:
    text = demo_scene_path("salisbury").read_text()
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old, new, key", [
    ("mass = 0.1", "mass = 1e10", "object.mass = 10000000000.0"),
    ("mass = 0.1", "mass = 1e-9", "object.mass = 1e-09"),
    ("mass = 0.1", "mass = 0.1\ngravity = [0.0, 0.0, -1e5]", "object.gravity = [0.0, 0.0, -100000.0]"),
    ("radius = 0.03", "radius = 50.0", "object.radius = 50.0"),
    ("radius = 0.03", "radius = 1e-5", "object.radius = 1e-05"),
])
def test_scene_file_physics_fields_are_checked_by_key(tmp_path, old, new, key):
    path = _scene_file(tmp_path, old, new)
    with pytest.raises(SceneError) as info:
        load_physics_scene(path)
    assert str(info.value).startswith(f"{path}: {key}: must be "), str(info.value)


# --------------------------------------------------------------------------- mesh files


@pytest.fixture
def package(tmp_path):
    """tmp/pkg (a ROS package: package.xml) with urdf/hand.urdf and meshes/a.stl; tmp/outside.stl beside it."""
    root = tmp_path / "pkg"
    (root / "urdf").mkdir(parents=True)
    (root / "meshes").mkdir()
    (root / "package.xml").write_text("<package><name>pkg</name></package>")
    (root / "meshes" / "a.stl").write_text("solid a\nendsolid a\n")
    (tmp_path / "outside.stl").write_text("solid o\nendsolid o\n")
    (root / "meshes" / "link.stl").symlink_to(tmp_path / "outside.stl")
    return root


def _urdf_text(uri: str, quote: str = '"') -> str:
    return (f"<robot name='h'><link name='a'><visual><geometry><mesh filename={quote}{uri}{quote}/>"
            "</geometry></visual></link></robot>")


def _refusal(uri: str, urdf: Path, quote: str = '"') -> str:
    with pytest.raises(SceneError) as info:
        resolve_package_uris(_urdf_text(uri, quote), urdf)
    return str(info.value)


def test_mesh_outside_the_package_is_refused_as_a_missing_one_is(package):
    urdf = package / "urdf" / "hand.urdf"
    outside = package.parent / "outside.stl"
    missing = "../meshes/missing.stl"
    reference = _refusal(missing, urdf).replace(repr(missing), "URI")
    assert str(package) in reference  # the folder a mesh must be in
    hostile = [
        "../../outside.stl", "../../../../../../../../etc/passwd", "/etc/passwd", str(outside),
        "file:///etc/shadow", "file:///etc/passwd", f"file://{outside}", "file://localhost/etc/passwd",
        "../meshes/link.stl",  # inside by name, a link to a file outside
        "http://example.com/a.stl", "",
    ]
    for uri in hostile:
        # one message whatever the reason (missing, outside, a link out): it tells nothing about the file
        assert _refusal(uri, urdf).replace(repr(uri), "URI") == reference, uri
        assert _refusal(uri, urdf, quote="'").replace(repr(uri), "URI") == reference, uri
    for uri in ("package://pkg/../outside.stl", "package://pkg/../../../../etc/passwd", "package://pkg/meshes/gone.stl"):
        text = _refusal(uri, urdf).replace(repr(uri), "URI")
        assert text == reference.replace("the URDF's package folder", "package 'pkg'"), uri


def test_package_uri_must_name_a_ros_package(package, monkeypatch):
    urdf = package / "urdf" / "hand.urdf"
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    # a folder above the URDF, or beside one, is a package only with a package.xml: not /etc, not tmp
    for uri in ("package://etc/passwd", f"package://{package.parent.name}/outside.stl", "package://../outside.stl",
                "package:///etc/passwd"):
        assert "not found: package://PKG/... must name a ROS package" in _refusal(uri, urdf), uri


def test_mesh_inside_the_package_resolves(package, monkeypatch):
    urdf = package / "urdf" / "hand.urdf"
    mesh = (package / "meshes" / "a.stl").resolve()
    inside = ("../meshes/a.stl", "package://pkg/meshes/a.stl", f"file://{mesh}", str(mesh), "../urdf/../meshes/a.stl")
    for uri in inside:
        for quote in ('"', "'"):
            out, meshes = resolve_package_uris(_urdf_text(uri, quote), urdf)
            assert meshes == [mesh], uri
            assert f'filename="{mesh}"' in out
    # a package on ROS_PACKAGE_PATH, the URDF outside it
    other = package.parent / "other" / "hand.urdf"
    other.parent.mkdir()
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(package.parent))
    assert resolve_package_uris(_urdf_text("package://pkg/meshes/a.stl"), other)[1] == [mesh]


def test_a_urdf_without_a_package_keeps_its_meshes_in_its_folder(tmp_path):
    (tmp_path / "robot" / "meshes").mkdir(parents=True)
    (tmp_path / "robot" / "hand.urdf").write_text("")
    (tmp_path / "robot" / "meshes" / "a.stl").write_text("solid a\nendsolid a\n")
    (tmp_path / "b.stl").write_text("solid b\nendsolid b\n")
    urdf = tmp_path / "robot" / "hand.urdf"
    assert resolve_package_uris(_urdf_text("meshes/a.stl"), urdf)[1] == [(tmp_path / "robot/meshes/a.stl").resolve()]
    assert "must name an existing regular file inside" in _refusal("../b.stl", urdf)


def test_urdf_sphere_radius_that_is_no_number_is_named():
    import defusedxml.ElementTree as SafeET

    root = SafeET.fromstring("<robot name='h'><link name='tip'><collision><geometry><sphere radius='abc'/>"
                             "</geometry></collision></link></robot>")
    with pytest.raises(ValueError, match=r"^link 'tip': collision sphere radius='abc': must be 1 finite number"):
        sphere_radii_from_urdf(root, ["tip"])


# --------------------------------------------------------------------------- MuJoCo's warnings


class _Squeeze:
    """Constant torques pressing each fingertip on the object along its normal with 2 N (no planner)."""

    name = "squeeze"

    def start(self, scene):
        plan = SimpleNamespace(grasp=scene.grasp, forces_world=2.0 * scene.grasp.normals, moments_world=None)
        self.tau = scene.hand.joint_torques(scene.q0, plan)

    def tick(self, q, v, forces, moments, acquiring):
        return self.tau, True


def test_mujoco_warnings_become_flags_not_stderr_or_a_log_file(demo, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()

    def blow_up(t):  # NaN from the step that starts at 5 ms on: MuJoCo finds the simulation unstable
        return np.full(6, np.nan) if t > 0.00475 else np.zeros(6)

    res = simulate(demo, _Squeeze(), duration=0.02, settle=0.01, disturbance=blow_up, sensing_error_every=0)
    assert res.flags and all(f.startswith("MuJoCo: ") for f in res.flags)
    assert "unstable" in res.flags[0].lower()
    assert not res.held and not res.dropped
    # stopped within the tick (4-6 ms) whose steps went bad, at the step MuJoCo noticed it (its 0.5 ms
    # steps end at 5.5 or 6 ms); the two ticks before (2 ms each) are kept, the bad one is not
    assert res.stop_time in (pytest.approx(0.0055), pytest.approx(0.006))
    assert len(res.t) == 2 and res.verdict().startswith(f"UNSTABLE at t = {res.stop_time:.4f} s (squeeze)")
    assert res.summary()["flags"] == res.flags and res.summary()["held"] is False
    err = capfd.readouterr().err
    assert "WARNING" not in err and "unstable" not in err
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT
    assert mujoco.get_mju_user_warning() is before

    calm = simulate(demo, _Squeeze(), duration=0.01, settle=0.01, sensing_error_every=0)
    assert calm.flags == [] and calm.stop_time is None and calm.held == (not calm.dropped)


def test_warnings_are_collected_once_in_nested_blocks(capfd):
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body>"
                                       "</worldbody></mujoco>")
    m.opt.gravity[:] = [np.nan, 0.0, 0.0]
    d = mujoco.MjData(m)
    with mujoco_warnings() as outer:
        with mujoco_warnings() as inner:
            assert inner is outer
            mujoco.mj_step(m, d)
        assert len(outer) >= 1 and "QACC" in outer[0]
    assert "WARNING" not in capfd.readouterr().err


@pytest.mark.parametrize("kw, field", [
    ({"settle": -1.0}, "settle"), ({"settle": math.nan}, "settle"), ({"drop_distance": 0.0}, "drop_distance"),
    ({"sensing_error_every": -1}, "sensing_error_every"), ({"sensing_error_every": 1.5}, "sensing_error_every"),
    ({"duration": math.inf}, "duration"), ({"duration": "1"}, "duration"), ({"delay": True}, "delay"),
])
def test_simulate_refuses_bad_loop_settings(demo, kw, field):
    with pytest.raises(ValueError, match=rf"^{field}="):
        simulate(demo, _Squeeze(), **({"duration": 0.01} | kw))
