"""The benchmark: runs in quick mode, writes JSON with every field, markdown and PNGs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspopt import Grasp, bench
from graspopt.bench import DPPMinMax, grip_transform, run_benchmark
from graspopt.bench.timing import time_round_robin
from graspopt.planner import plan_forces
from graspopt.testing import random_grasp, random_wrench

METHODS = ["closed_form_scalar", "closed_form_vectorised", "solve_single_finger", "analytic_law_baseline",
           "plan_forces", "dpp_cvxpy_clarabel", "force_planner_native", "force_planner_native_stage1",
           "force_planner_clarabel", "force_planner_clarabel_stage1",
           "force_planner_qp", "force_planner_qp_daqp"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    result = run_benchmark(out, quick=True, seed=1, progress=False)
    return out, result


@pytest.mark.long
def test_quick_benchmark_writes_its_files(quick):
    out, result = quick
    for name in ("bench.json", "bench.md", "speed.png", "quality.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "speed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result["files"]["png"] == ["speed.png", "quality.png"]
    on_disk = json.loads((out / "bench.json").read_text())  # strict JSON: no NaN / Infinity
    assert on_disk == json.loads(json.dumps(result))
    md = (out / "bench.md").read_text()
    for heading in ("## Accuracy", "## Speed", "## Targets", "## Quality", "## QP backend"):
        assert heading in md
    assert "only ratios within one run are meaningful" in md
    assert "| method | k=2 | k=4 |" in md


@pytest.mark.long
def test_json_has_every_field(quick):
    _, r = quick
    assert r["meta"]["quick"] is True and r["meta"]["seed"] == 1
    for key in ("platform", "cpu_count", "python"):
        assert r["machine"][key]
    for lib in ("numpy", "scipy", "cvxpy", "clarabel", "qpsolvers", "osqp", "daqp", "pinocchio"):
        assert lib in r["versions"]
    assert r["versions"]["numpy"] == np.__version__

    acc = r["accuracy"]
    assert acc["n_cases"] >= 8 and set(acc["by_regime"]) == {"a", "b", "c", "crush"}
    assert all(v["n"] > 0 for v in acc["by_regime"].values())
    assert acc["max_rel_error"] < 1e-5

    sp = r["speed"]
    assert sp["contacts"] == [2, 4]
    assert set(sp["methods"]) == set(METHODS)
    for name in METHODS:
        if name.startswith("force_planner") and (not sp["force_planner_available"] or name in sp["errors"]):
            continue
        for k in ("2", "4"):
            s = sp["methods"][name][k]
            assert s["n"] >= 1 and 0 < s["median_us"] <= s["p99_us"], (name, k, s)
    assert sp["closed_form_per_contact"]["vectorised_batch"]["per_contact_ns_median"] > 0
    assert sp["closed_form_per_contact"]["scalar_call"]["median_us"] > 0

    tg = r["targets"]
    assert tg["contacts"] == 4 and tg["reference_median_us"] > 0
    for key in ("clarabel", "clarabel_stage1", "qp"):
        for field in ("median_us", "p99_us", "speedup", "speedup_target", "pass"):
            assert field in tg[key], (key, field)
        assert isinstance(tg[key]["pass"], bool)
    assert tg["clarabel"]["speedup_target"] == 4.0 and tg["clarabel"]["p99_target_us"] == 1000.0
    for key in ("qp", "qp_daqp"):
        assert tg[key]["speedup_target"] == 10.0 and "slip_safe" in tg[key] and tg[key]["unplanned_ticks"] >= 0
    # the same targets timed again with cold caches (single interleaved calls), reported beside them
    cold = sp["cold"]
    assert cold["contacts"] == 4 and set(cold["methods"]) == set(bench.COLD_METHODS)
    for key in ("native", "native_stage1", "clarabel", "clarabel_stage1", "qp", "qp_daqp"):
        assert tg[key]["cold_median_us"] > 0 and tg[key]["cold_speedup"] > 0
    # the native targets are judged on those cold timings
    assert tg["native"]["speedup_target"] == 30.0 and tg["native"]["p99_target_us"] == 250.0
    assert tg["native"]["pass"] == (tg["native"]["cold_speedup"] >= 30.0 and tg["native"]["cold_p99_us"] < 250.0)
    for key in ("native_growth", "plan_batch", "tick_p99", "first_solve"):
        assert {"measured", "target", "pass"} <= set(tg[key]), key
    nat = r["native"]
    assert nat["growth"]["stats"]["native_k16"]["median_us"] > 0
    assert nat["batch"]["grasps"] == 400 and nat["batch"]["optimal"] > 0
    assert nat["batch"]["plans_per_s_one_thread"] > 0 and nat["batch"]["thread_scaling"] > 0
    assert nat["batch"]["single_call_max_rel_diff"] <= 1e-9  # plan_batch = single calls
    assert nat["controller_tick"]["ticks"] == 200 and nat["controller_tick"]["p99_us"] > 0
    assert nat["first_use"]["cached"]["status"] == "optimal"
    nq = r["quality"]["force_planner_native_vs_plan_forces"]
    assert nq["n"] > 0 and nq["objective_rel_diff_max"] <= 1e-6

    q = r["quality"]
    assert q["n_grasps"] == q["n_feasible"] + q["n_infeasible"] >= 20
    for side in ("minmax", "baseline"):
        for field in ("worst_eps", "median_eps", "slip_unsafe_contacts", "margins"):
            assert field in q[side], (side, field)
        assert set(q[side]["margins"]) == {"min", "median"}
    b = q["baseline"]
    assert b["converged"] + b["not_converged"] == q["n_grasps"]
    assert b["better_than_minmax"] == 0  # optimality of the min-max plan
    ratio = q["eps_ratio_baseline_over_minmax"]
    assert ratio["n"] <= b["feasible_plans"]
    if ratio["n"]:
        assert ratio["min"] >= 1.0 - 1e-6
    for key in ("qp", "qp_daqp"):
        for field in ("n", "failures", "objective_loss_rel_median", "objective_loss_rel_max",
                      "slip_unsafe_contacts"):
            assert field in q[key]
        assert q[key]["slip_unsafe_contacts"] == 0
    assert "_plot" not in q


def test_grip_transform_matches_grasp():
    rng = np.random.default_rng(3)
    grasp = random_grasp(rng, 5)
    p = rng.normal(size=(5, 3)) * 0.05
    n = rng.normal(size=(5, 3))
    want = Grasp.from_arrays(p, n, list(grasp.contacts), origin=grasp.origin).G
    np.testing.assert_allclose(grip_transform(grasp, p, n), want, atol=1e-15)


def test_dpp_reference_matches_plan_forces_stage_one():
    rng = np.random.default_rng(4)
    for _ in range(3):
        grasp = random_grasp(rng, 4, model="soft")
        w = random_wrench(rng, force=1.0, moment=0.01)
        ref = DPPMinMax(grasp)
        status, t = ref.solve(w, grasp.positions, grasp.normals)
        plan = plan_forces(grasp, w)
        assert status == "optimal"
        assert t == pytest.approx(plan.info["stage_one"], rel=1e-6, abs=1e-8)
        # same parametrised problem, new geometry: equal to a fresh plan there
        other = random_grasp(rng, 4, model="soft")
        moved = Grasp.from_arrays(other.positions, other.normals, list(grasp.contacts), origin=grasp.origin)
        try:
            want = plan_forces(moved, w).info["stage_one"]
        except Exception:  # noqa: BLE001 - an infeasible draw
            continue
        status, t = ref.solve(w, moved.positions, moved.normals)
        assert t == pytest.approx(want, rel=1e-6, abs=1e-8)


def test_round_robin_blocks_record_all_but_the_first_call_of_each_turn():
    calls: dict[str, list[int]] = {"a": [], "b": []}
    methods = {"a": (calls["a"].append, 20), "b": (calls["b"].append, 5)}
    times = time_round_robin(methods, warmup=0, block=4)
    assert len(times["a"]) == 20 and len(times["b"]) == 5
    # turns of 3 recorded calls plus one unrecorded: a takes 7 turns, b 2; each sees 0, 1, 2, ...
    assert calls["a"] == list(range(20 + 7)) and calls["b"] == list(range(5 + 2))
    single = time_round_robin({"a": (lambda r: None, 6)}, warmup=0)
    assert len(single["a"]) == 6
