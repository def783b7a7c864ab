"""The examples under examples/ run and do what their README snippet says."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from graspopt.cli import main

EXAMPLES = Path(__file__).parents[1] / "examples"
SCENES = sorted((EXAMPLES / "scenes").glob("*.toml"))


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_closed_loop_example_holds_the_ball(capsys):
    summary = load("closed_loop").main(ticks=120, rate=500.0)
    # the loop re-planned every tick without a flag, and the fingers never left their friction cones
    assert summary["ticks"] == 120 and summary["flagged"] == 0
    assert summary["min_margin_N"] > 0.0
    assert 0.0 < summary["max_torque_use"] <= 1.0
    assert "no finger slipped" in capsys.readouterr().out


def test_the_scene_examples_cover_bare_contacts_and_three_hands():
    assert {p.name for p in SCENES} >= {"three_finger_cylinder.toml", "salisbury_hand.toml", "allegro_hand.toml",
                                        "urdf_hand.toml"}


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_every_scene_example_plans_and_is_held(path, capsys):
    # as a user runs it: graspopt plan FILE --json, from any working directory (paths are the file's)
    status = main(["plan", str(path), "--json"])
    out = capsys.readouterr()
    assert status == 0, out.err
    report = json.loads(out.out)
    assert report["held"] and report["verdict"].startswith("HELD") and not report["warnings"]
    assert len(report["results"]) > 1  # every example sweeps a disturbance
    names = [c["name"] for c in report["results"][0]["contacts"]]
    assert all(n and not n.startswith("contact ") for n in names)  # every example names its contacts
