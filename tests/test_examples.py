"""The examples under examples/ run and do what their README snippet says."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).parents[1] / "examples"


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
