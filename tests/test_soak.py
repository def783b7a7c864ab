"""A short soak (issue 12, "Tests"): benchmarks/soak.py's code for ~3 s.

The >= 1e5-tick run is ``python benchmarks/soak.py`` (its numbers are in the benchmark notes);
this runs the same loops for 1,500 ticks: ForcePlanner (default backend) and GraspController
(Salisbury hand) under NaN, jumps, flipped / zero / huge normals, saturation and huge values.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SOAK = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
#: A tick may not block: generous for a shared 2-core machine (a tick is ~0.1-5 ms; the first
#: of a new planner compiles nothing but can reach ~0.3 s), far below the 17 s seen in issue 12.
MAX_TICK_S = 2.0


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("soak", SOAK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_short_soak(soak) -> None:
    result = soak.run_soak(1_500, seed=1)
    print(f"\nsoak: {result['total_ticks']} ticks, {result['ticks_per_s']:.0f}/s, max tick {result['max_tick_s']}, "
          f"optimal checked {result['optimal']}, warnings {sum(result['warnings'].values())}")
    assert result["exceptions"] == []
    assert result["unsafe_optimal"] == []
    assert max(result["max_tick_s"].values()) < MAX_TICK_S, result["slowest_tick"]
    # the faults were exercised and flagged, and plans were checked, in both loops
    kinds = {key.split(":")[1] for key in result["status"]}
    assert set(soak.PLANNER_FAULTS) <= kinds and set(soak.SENSOR_FAULTS) <= kinds
    assert result["status"].get("planner:nan_wrench:bad_input", 0) > 0
    assert result["status"].get("planner:zero_normal:bad_input", 0) > 0
    assert not any(key.startswith("planner:nan") and key.endswith(":optimal") for key in result["status"])
    assert result["optimal"]["planner"] > 300 and result["optimal"]["controller"] > 150
