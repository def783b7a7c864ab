"""Scene files: every mistake gives exit status 2 and one line naming the file, the section and the key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import TWO_SIDED_SCENE

from graspopt.cli import main
from graspopt.robot import Hand, salisbury_urdf_path
from graspopt.scene import MAX_SCENE_BYTES, SCHEMA, load_scene, parse_scene

SCENE = TWO_SIDED_SCENE

HAND_SCENE = """
[object]
mass = 0.1
shape = "sphere"
center = [0.0, 0.0, 0.105]
radius = 0.03

[hand]
name = "salisbury"

[defaults]
mu = 0.8
torsion = 0.004
f_nom = 1.0
f_crush = 15.0
beta = 0.02
"""


def run_plan(tmp_path: Path, text: str, capsys, *extra: str) -> tuple[int, str, str]:
    path = tmp_path / "scene.toml"
    path.write_text(text)
    status = main(["plan", str(path), *extra])
    out, err = capsys.readouterr()
    return status, out, err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspopt: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    "edit, needles",
    [
        # unknown keys, in every section, with a did-you-mean
        (lambda s: s.replace("mass = 0.2", "mas = 0.2"), ["object.mas: unknown key", "did you mean 'mass'"]),
        (lambda s: s.replace("[wrench]\nforce", "[wrench]\nforse"), ["wrench.forse", "did you mean 'force'"]),
        (lambda s: s.replace("amplitudes =", "amplitude ="), ["sweep.amplitude", "did you mean 'amplitudes'"]),
        (lambda s: s + "\n[planner]\nobjectiv = 'sum'\n", ["planner.objectiv", "did you mean 'objective'"]),
        (lambda s: s.replace("beta = 0.02", "betta = 0.02"), ["defaults.betta", "did you mean 'beta'"]),
        (lambda s: s.replace('model = "point"', 'colour = "red"'), ["contacts[1].colour: unknown key"]),
        (lambda s: s.replace("[object]\nmass = 0.2", "[object]\nmass = 0.2\nmu = 0.3"),
         ["object.mu: unknown key", "belongs in [defaults]"]),
        (lambda s: s.replace("[wrench]", "[wrenches]"), ["[wrenches]: unknown section", "did you mean 'wrench'"]),
        # values: the section the value came from, not the contact it was applied to
        (lambda s: s.replace("mu = 0.6", "mu = -0.6"), ["defaults.mu=-0.6: must be > 0"]),
        (lambda s: s.replace("f_crush = 20.0", "f_crush = 0.5"), ["defaults.f_nom=1.0", "[0.0, 0.5]"]),
        (lambda s: s.replace('model = "point"', 'model = "point"\nmu = -1.0'), ["contacts[1].mu=-1.0"]),
        (lambda s: s.replace('model = "point"', 'model = "stiff"'), ["contacts[1].model = 'stiff'", "'soft'"]),
        (lambda s: s.replace("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0]"),
         ["contacts[2].normal = [0.0, 0.0]: must be 3 finite numbers"]),
        (lambda s: s.replace("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]"),
         ["contacts[2].normal", "non-zero"]),
        (lambda s: s.replace("mass = 0.2", "mass = -1"), ["object.mass = -1.0: must be >= 0"]),
        (lambda s: s.replace("mass = 0.2", "mass = true"), ["object.mass = True: must be a number"]),
        (lambda s: s.replace("mass = 0.2", "mass = inf"), ["object.mass = inf: must be a finite number"]),
        (lambda s: s + "\n[planner]\nobjective = 'best'\n", ["planner.objective = 'best'", "'minmax'"]),
        (lambda s: s.replace("amplitudes = [0.0, 0.5]", "amplitudes = []"), ["sweep.amplitudes = []"]),
        # each valid alone, beyond the plannable range combined: the file and the key, not "wrench=[...]"
        (lambda s: s.replace("mass = 0.2", "mass = 1e300"),
         ["object.mass = 1e+300: the weight object.mass x object.gravity is [0, 0, -9.81e+300] N",
          "within +-1e+12 (N, N*m)"]),
        (lambda s: s.replace("mass = 0.2", "mass = 1e200\ngravity = [0.0, 0.0, -1e200]"),
         ["object.mass = 1e+200: the weight", "-inf] N"]),  # the product overflows
        (lambda s: s.replace("mass = 0.2", "mass = 1.0\ngravity = [0.0, 0.0, -1e13]"),
         ["object.gravity = [0.0, 0.0, -10000000000000.0]: the weight"]),
        (lambda s: s.replace("force = [0.5, 0.0, 0.0]", "force = [1e300, 0.0, 0.0]"),
         ["wrench.force = [1e+300, 0.0, 0.0]: a planned wrench's entries must be within +-1e+12"]),
        (lambda s: s.replace("mass = 0.2", "mass = 1e10").replace("force = [0.5, 0.0, 0.0]", "force = [0, 0, -9.5e11]"),
         ["wrench.force = [0.0, 0.0, -950000000000.0]: with the weight [0, 0, -9.81e+10] N", "-1.0481e+12] N"]),
        (lambda s: s.replace("amplitudes = [0.0, 0.5]", "amplitudes = [0.0, 1e300]"),
         ["sweep.amplitudes = [0.0, 1e+300]: level 1 (amplitude 1e+300) plans the wrench [1e+300, 0,"]),
        (lambda s: s.replace("wrench = [1.0, 0.0", "wrench = [1e300, 0.0"), ["sweep.wrench = [1e+300, 0.0,"]),
        (lambda s: s.replace("origin = [0.0, 0.0, 0.0]", "origin = [1e300, 0.0, 0.0]"),
         ["object.origin=[1e+300, 0.0, 0.0]: coordinates must be within +-1e+12 m"]),
        # required fields named as such
        (lambda s: s.replace("position = [0.0, 0.0, -0.04]", ""), ["contacts[2].position: required"]),
        (lambda s: s.replace("f_nom = 1.0", ""), ["contacts[0].f_nom: required", "[defaults]"]),
        (lambda s: s.replace("torsion = 0.004", ""), ["contacts[0].torsion=None", "soft contact"]),
        (lambda s: s.replace("wrench = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]", ""), ["sweep.wrench: required"]),
        # structure
        (lambda s: s.replace("[[contacts]]", "[[contacts", 1), ["not valid TOML"]),
        (lambda s: s + "\n[hand]\nname = 'salisbury'\n", ["[[contacts]] and [hand] are exclusive"]),
        (lambda s: s.replace("mass = 0.2", "mass = 0.2\nradius = 0.03"), ["object.radius: only with [hand]"]),
        (lambda s: "wrench = 3\n" + s.replace("[wrench]\nforce = [0.5, 0.0, 0.0]\nmoment = [0.0, 0.01, 0.0]\n", ""),
         ["wrench: must be a table"]),
    ],
)
def test_scene_mistakes(tmp_path, capsys, edit, needles):
    text = edit(SCENE)
    assert text != SCENE
    status, out, err = run_plan(tmp_path, text, capsys)
    line = one_error_line(err)
    assert status == 2 and out == ""
    assert str(tmp_path / "scene.toml") in line
    for needle in needles:
        assert needle in line, line


@pytest.mark.parametrize(
    "edit, needles",
    [
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\ntorque_limit = 0.01'),
         ["hand.torque_limit: unknown key", "did you mean 'torque_limits'"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\nq_home = [0.0, 1.0]'),
         ["hand.q_home", "9 finite numbers"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\nfingertip_radii = [0.01, 0.01]'),
         ["hand.fingertip_radii", "3 finite radii"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\ntorque_limits = [1.0, 2.0]'),
         ["hand.torque_limits", "nv=9"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\ntorque_limits = -1.0'),
         ["hand.torque_limits[0]=-1.0: every torque limit must be finite and > 0"]),  # not np.float64(-1.0)
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\nfingertips = ["a"]'),
         ["hand.fingertips: only with a URDF path"]),
        (lambda s: s.replace('name = "salisbury"', f'name = "{salisbury_urdf_path()}"'),
         ["hand.fingertips: required"]),
        # an unknown hand: what it may be, and the built-in one meant (was "hand.fingertips: required")
        (lambda s: s.replace('name = "salisbury"', 'name = "Salisbury"'),
         ["hand.name = 'Salisbury': must be a built-in hand (salisbury | allegro) or the path of a URDF file",
          "did you mean 'salisbury'?"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "ALLEGRO"'), ["did you mean 'allegro'?"]),
        (lambda s: s.replace("center = [0.0, 0.0, 0.105]", "center = [0.0, 0.0, 1e300]"),
         ["object.center=[0.0, 0.0, 1e+300]: coordinates must be within +-1e+12 m"]),  # was "q: must be 9 ..."
        (lambda s: s.replace("radius = 0.03", "radius = 1e300"),
         ["object.radius=1e+300: must be within [0.0001, 10] m"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbury"\nfingertip_radii = 1e300'),
         ["hand.fingertip_radii[0]=1e+300: must be within [0.0001, 0.1] m"]),
        (lambda s: s.replace("center = [0.0, 0.0, 0.105]", "center = [0.0, 0.0, 0.3]"),
         ["the fingertips cannot all reach the object", "[hand] q_home"]),  # the scene's key, not "q0"
        (lambda s: s.replace('name = "salisbury"', 'name = "salisbur"'), ["did you mean 'salisbury'?"]),
        (lambda s: s.replace('name = "salisbury"', 'name = "shadow"\nfingertips = ["a"]'),
         ["hand.name = 'shadow': must be a built-in hand", "there is no file"]),
        (lambda s: s.replace('shape = "sphere"\n', ""), ["object.shape: required with [hand]"]),
        (lambda s: s.replace("radius = 0.03", ""), ["object.radius: required by shape = 'sphere'"]),
        (lambda s: s.replace("radius = 0.03", "radius = 0.03\nheight = 0.1"), ["object.height: not a parameter"]),
        (lambda s: s.replace("mu = 0.8\n", ""), ["defaults.mu: required with [hand]"]),
        (lambda s: s.replace("mu = 0.8", "mu = 0.0"), ["defaults.mu=0.0: must be > 0"]),
        (lambda s: s.replace("[hand]\n", "[hand]\nnam = 'x'\n").replace('name = "salisbury"', ""),
         ["hand.nam: unknown key", "did you mean 'name'"]),
        (lambda s: s + "\n[[contacts]]\nposition = [0, 0, 0]\nnormal = [0, 0, 1]\n", ["exclusive"]),
    ],
)
def test_hand_scene_mistakes(tmp_path, capsys, edit, needles):
    text = edit(HAND_SCENE)
    assert text != HAND_SCENE
    status, _, err = run_plan(tmp_path, text, capsys)
    line = one_error_line(err)
    assert status == 2
    for needle in needles:
        assert needle in line, line


def test_torque_limits_are_applied_not_ignored(tmp_path):
    """The key that used to be dropped silently: the hand really gets these limits."""
    path = tmp_path / "s.toml"
    path.write_text(HAND_SCENE.replace('name = "salisbury"', 'name = "salisbury"\ntorque_limits = 0.25'))
    scene = load_scene(path)
    assert np.all(scene.hand.torque_limits == 0.25)


def test_missing_object_is_a_warning_and_the_wrench_is_printed(tmp_path, capsys):
    text = SCENE.replace("[object]\nmass = 0.2\norigin = [0.0, 0.0, 0.0]\n", "")
    status, out, err = run_plan(tmp_path, text, capsys)
    assert status == 0
    assert "warning" in err and "no [object]" in err and "no weight" in err
    assert "force [0.5, 0, 0] N" in out  # the wrench planned, without a weight
    status, out, err = run_plan(tmp_path, text, capsys, "--json")
    data = json.loads(out)
    assert any("no [object]" in w for w in data["warnings"])
    assert data["results"][0]["wrench"] == pytest.approx([0.5, 0, 0, 0, 0.01, 0])


def test_outward_normal_is_warned_about(tmp_path, capsys):
    # "left" pushes outwards, away from the object: no plan, and a warning that says why
    text = SCENE.replace("normal = [-1.0, 0.0, 0.0]", "normal = [1.0, 0.0, 0.0]")
    status, _, err = run_plan(tmp_path, text, capsys)
    assert status == 1
    assert "contacts[0].normal points away" in err and "inward" in err


def test_urdf_hand_with_q_home_plans_as_the_builtin_hand(tmp_path):
    """A URDF path with the built-in hand's pre-shape and limits gives the built-in hand's grasp."""
    ref = Hand.salisbury()
    text = HAND_SCENE.replace(
        'name = "salisbury"',
        f'name = "{salisbury_urdf_path()}"\nfingertips = ["finger1_tip", "finger2_tip", "thumb_tip"]\n'
        f"q_home = {ref.q_home.tolist()}\nfingertip_radii = 0.01\n"
        f"torque_limits = {ref.torque_limits.tolist()}")
    urdf_scene = parse_scene(__import__("tomllib").loads(text), source=str(tmp_path / "s.toml"))
    builtin = parse_scene(__import__("tomllib").loads(HAND_SCENE), source=str(tmp_path / "s.toml"))
    np.testing.assert_allclose(urdf_scene.q, builtin.q, atol=1e-9)
    np.testing.assert_allclose(urdf_scene.grasp.positions, builtin.grasp.positions, atol=1e-9)
    # and the pre-shape matters: another q_home lands the fingertips elsewhere
    other = parse_scene(__import__("tomllib").loads(text.replace(
        f"q_home = {ref.q_home.tolist()}", f"q_home = {np.tile([0.0, -0.5, 1.2], 3).tolist()}")))
    assert np.abs(other.grasp.positions - builtin.grasp.positions).max() > 1e-4


def test_relative_urdf_path_and_default_radii(tmp_path):
    (tmp_path / "hand.urdf").write_text(salisbury_urdf_path().read_text())
    path = tmp_path / "s.toml"
    path.write_text(HAND_SCENE.replace(
        'name = "salisbury"',
        'name = "hand.urdf"\nfingertips = ["finger1_tip", "finger2_tip", "thumb_tip"]\n'
        f"q_home = {Hand.salisbury().q_home.tolist()}"))
    scene = load_scene(path)
    np.testing.assert_allclose(scene.hand.fingertip_radii, 0.01)  # read from the collision spheres


XXE = """<?xml version="1.0"?>
<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<robot name="r"><link name="base">&xxe;</link></robot>
"""
LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
          + "".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">' for i in range(8))
          + ']>\n<robot name="r"><link name="&i;"/></robot>\n')


@pytest.mark.parametrize("urdf", [XXE, LAUGHS, "<robot name='r'><link name='a'>", "not xml at all"])
def test_hostile_urdf_is_refused_cleanly(tmp_path, capsys, urdf):
    (tmp_path / "evil.urdf").write_text(urdf)
    text = HAND_SCENE.replace('name = "salisbury"', 'name = "evil.urdf"\nfingertips = ["base"]')
    status, _, err = run_plan(tmp_path, text, capsys)
    line = one_error_line(err)
    assert status == 2 and "hand.name=" in line
    assert "root:" not in line  # nothing of /etc/passwd is read or echoed
    if "ENTITY" in urdf:
        assert "Entities" in line or "entity" in line


def test_hostile_values_give_one_short_line(tmp_path, capsys):
    cases = {
        "huge integer": SCENE.replace("mass = 0.2", f"mass = {10**400}"),
        "integer beyond the digit limit": SCENE.replace("mass = 0.2", "mass = 1" + "0" * 5000),
        "huge integer in a vector": SCENE.replace("force = [0.5, 0.0, 0.0]", f"force = [{10**400}, 0, 0]"),
        "1000-deep array": SCENE.replace("force = [0.5, 0.0, 0.0]", "force = " + "[" * 1000 + "]" * 1000),
        "20-deep array": SCENE.replace("force = [0.5, 0.0, 0.0]", "force = " + "[" * 20 + "1" + "]" * 20),
        "long array": SCENE.replace("amplitudes = [0.0, 0.5]", "amplitudes = [" + "0.1, " * 100_000 + "]"),
        "big file": SCENE + "\n# " + "x" * MAX_SCENE_BYTES + "\n",
        "long key": SCENE.replace("mass = 0.2", "m" * 10_000 + " = 0.2"),
        "weight overflow": SCENE.replace("mass = 0.2", "mass = 1e308\ngravity = [0, 0, -1e10]"),
    }
    for what, text in cases.items():
        status, out, err = run_plan(tmp_path, text, capsys)
        line = one_error_line(err)
        assert status == 2, what
        assert len(line) < 700, (what, len(line))


def test_control_characters_are_refused_and_escaped(tmp_path, capsys):
    spoof = "\\u001b[2K\\rverdict: HELD"
    status, out, err = run_plan(tmp_path, SCENE.replace('name = "left"', f'name = "{spoof}"'), capsys)
    line = one_error_line(err)
    assert status == 2 and "contacts[0].name" in line and "printable" in line
    assert "\x1b" not in err and "\r" not in err and "\\x1b" in line
    # a key is user text too
    status, out, err = run_plan(tmp_path, SCENE.replace("mass = 0.2", f'"ma{spoof}ss" = 0.2'), capsys)
    assert status == 2 and "\x1b" not in err and "\r" not in err


def test_file_problems(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read" in one_error_line(capsys.readouterr().err)
    assert main(["plan", str(tmp_path)]) == 2  # a directory
    assert "not a regular file" in one_error_line(capsys.readouterr().err)
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe mass = 1")
    assert main(["plan", str(tmp_path / "bin.toml")]) == 2
    assert "not UTF-8" in one_error_line(capsys.readouterr().err)


def test_a_byte_order_mark_is_accepted(tmp_path):
    """Windows editors start UTF-8 files with a BOM; it was "Invalid statement (at line 1, column 1)"."""
    plain, bom = tmp_path / "plain.toml", tmp_path / "bom.toml"
    plain.write_text(SCENE, encoding="utf-8")
    bom.write_text(SCENE, encoding="utf-8-sig")
    assert bom.read_bytes().startswith(b"\xef\xbb\xbf")
    a, b = load_scene(plain), load_scene(bom)
    np.testing.assert_array_equal(a.wrench, b.wrench)
    np.testing.assert_array_equal(a.grasp.positions, b.grasp.positions)
    assert a.names == b.names


def test_schema_documents_every_key_of_the_demo_scenes():
    """The scene-file page's table and the schema agree (every schema key is documented there)."""
    readme = (Path(__file__).parents[1] / "docs" / "scenes.md").read_text()
    for section, keys in SCHEMA.items():
        assert f"`[{section}]`" in readme or f"`[[{section}]]`" in readme, section
        for key in keys:
            assert f"`{key}`" in readme, (section, key)
