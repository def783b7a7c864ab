"""Contact names: validated on the Contact, carried through the grasp, plans, tables, JSON and scenes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import TWO_SIDED_SCENE

import graspopt as go
from graspopt.cli import main, plan_to_dict
from graspopt.scene import load_scene
from graspopt.solution import verdict

PARAMS = dict(mu=0.6, torsion=0.004, f_nom=1.0, f_crush=20.0, beta=0.02)


def named_grasp(names=("left", "right", None)) -> go.Grasp:
    positions = [[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0], [0.0, 0.0, -0.04]]
    normals = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    return go.Grasp([go.Contact(position=p, normal=n, name=name, **PARAMS)
                     for p, n, name in zip(positions, normals, names, strict=True)])


WRENCH = [0.5, 0.0, -1.96, 0.0, 0.01, 0.0]


def test_a_contact_keeps_its_name_and_is_unnamed_by_default():
    c = go.Contact(position=[0, 0, 0], normal=[0, 0, 1], name="thumb", **PARAMS)
    assert c.name == "thumb" and "name='thumb'" in repr(c)
    assert c.replace(mu=0.7).name == "thumb"  # replace (and Grasp.from_arrays) keep it
    assert go.Contact(position=[0, 0, 0], normal=[0, 0, 1], **PARAMS).name is None
    assert go.Contact(position=[0, 0, 0], normal=[0, 0, 1], name="pouce droit é", **PARAMS).name == "pouce droit é"


@pytest.mark.parametrize(("bad", "rule"), [
    ("", "non-empty printable"), ("a\nb", "non-empty printable"), ("\x1b[2K", "control characters"),
    (3, "must be a string"), (b"thumb", "must be a string"), (["thumb"], "must be a string"),
])
def test_a_bad_name_is_refused_naming_field_value_and_rule(bad, rule):
    with pytest.raises(ValueError, match="^name=") as info:
        go.Contact(position=[0, 0, 0], normal=[0, 0, 1], name=bad, **PARAMS)
    message = str(info.value)
    assert message.startswith(f"name={bad!r}: must") and rule in message
    assert message.isprintable()  # the value is echoed escaped


def test_names_round_trip_through_a_plan_its_table_and_json():
    grasp = named_grasp()
    assert grasp.names == ("left", "right", None)
    assert go.Grasp.from_arrays(grasp.positions, grasp.normals, list(grasp.contacts)).names == grasp.names
    plan = go.plan_forces(grasp, WRENCH)
    assert plan.contact_names == ("left", "right", None)
    assert plan.contact_labels() == ["left", "right", "contact 2"]
    rows = plan.table().splitlines()
    assert rows[0].split()[:2] == ["#", "name"]
    assert rows[1].split()[:2] == ["0", "left"] and rows[2].split()[:2] == ["1", "right"]
    assert rows[3].split()[:2] == ["2", "soft"]  # unnamed: its index alone
    data = json.loads(json.dumps(plan_to_dict(plan)))
    assert [c["name"] for c in data["contacts"]] == ["left", "right", "contact 2"]
    assert [c["name"] for c in plan_to_dict(plan, ["a", "b", "c"])["contacts"]] == ["a", "b", "c"]


def test_an_unnamed_grasp_keeps_the_index_table():
    plan = go.plan_forces(named_grasp((None, None, None)), WRENCH)
    assert plan.contact_names == (None, None, None)
    assert plan.table().splitlines()[0].split()[:2] == ["#", "model"]


def test_names_label_the_reasons_of_a_failing_plan():
    plan = go.plan_forces(named_grasp(), WRENCH)
    c = plan.contact_vector.copy()
    c[plan.grasp.offsets[0] + 2] = 25.0  # contact 'left' above its F_crush (and out of equilibrium)
    c[plan.grasp.offsets[2] + 2] = 30.0  # contact 2 (unnamed) too
    bad = go.ForcePlan.from_contact_vector(plan.grasp, plan.wrench, c, status="optimal", solve_time=0.0)
    reasons = verdict(bad).reasons
    assert any(r.startswith("contact 'left': f_n = 25 N > f_crush") for r in reasons)
    assert any(r.startswith("contact 2: f_n = 30 N > f_crush") for r in reasons)


def test_a_force_planner_carries_the_names_into_every_tick():
    grasp = named_grasp()
    planner = go.ForcePlanner(grasp)
    rng = np.random.default_rng(3)
    plan = planner.solve(WRENCH, positions=grasp.positions + rng.normal(scale=1e-4, size=(3, 3)))
    assert plan.status == "optimal"
    assert plan.contact_names == ("left", "right", None)
    assert [c.name for c in plan.grasp.contacts] == ["left", "right", None]


def test_a_capacity_names_its_binding_contacts():
    result = go.load_capacity(named_grasp(), [0, 0, -1, 0, 0, 0])
    names = {b.name for b in result.binding if b.contact is not None}
    assert names <= {"left", "right", "contact 2"} and names


def test_a_scene_file_names_its_contacts(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(TWO_SIDED_SCENE)
    scene = load_scene(path)
    assert scene.grasp.names == ("left", "right", "below") and scene.names == ["left", "right", "below"]
    assert main(["plan", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in data["results"][0]["contacts"]] == ["left", "right", "below"]
    # an unnamed [[contacts]] table: an unnamed Contact, labelled by its index as before
    path.write_text(TWO_SIDED_SCENE.replace('name = "right"\n', ""))
    scene = load_scene(path)
    assert scene.grasp.names == ("left", None, "below") and scene.names == ["left", "contact 1", "below"]


def test_a_bad_scene_name_is_refused_with_its_key(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(TWO_SIDED_SCENE.replace('name = "right"', 'name = "ri\\u001bght"'))
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert "contacts[1].name" in err and "printable" in err and "\x1b" not in err


def test_a_hand_grasp_names_its_contacts_after_the_fingertips():
    hand = go.Hand.salisbury()
    ball = go.Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    assert grasp.names == hand.fingertip_frames
    plan = go.plan_forces(grasp, [0, 0, -0.981, 0, 0, 0], hand=hand, q=q)
    assert plan.contact_names == hand.fingertip_frames
    own = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, name=["a", "b", "c"])
    assert own.names == ("a", "b", "c")
