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


@pytest.mark.long
def test_rank_allegro_box_samples_ranks_and_plots(tmp_path):
    """The example end to end on a small dataset (24 candidates, one local Dask worker): every
    candidate ranked, the objectives those of plan_batch on the same rows, the figure written."""
    pytest.importorskip("dask.distributed")
    import numpy as np

    import graspopt

    summary = load("rank_allegro_box").main(n=24, out=tmp_path, progress=False, workers=1)
    assert summary["n_ok"] + summary["n_failed"] == 24 and summary["n_ok"] >= 12
    assert 0 < summary["n_planned"] <= summary["n_ok"] and np.isfinite(summary["spearman_rho"])
    assert (tmp_path / "objective_vs_ferrari_canny.png").stat().st_size > 10_000
    from graspopt.dataset import read_dataset, read_results

    ds = read_dataset(tmp_path / "dataset")
    (part,) = ds.partitions()
    rows = ds.read_partition(part)
    batch = graspopt.plan_batch(rows.positions, rows.normals, rows.wrenches, ds.layouts[part.layout_id],
                                origins=rows.origins)
    table = read_results(tmp_path / "ranked")
    order = np.argsort(rows.grasp_id)
    assert np.array_equal(table.column("grasp_id").to_numpy(), rows.grasp_id[order])
    assert np.array_equal(table.column("objective").to_numpy(), batch.objective[order])


def test_rank_allegro_box_marks_disagreements(tmp_path):
    import numpy as np

    ex = load("rank_allegro_box")
    rng = np.random.default_rng(0)
    eps = rng.uniform(0.0, 0.2, 300)
    obj = 1.0 / (eps + 0.05) + rng.normal(scale=2.0, size=300)
    obj[:5] = obj.max() + 1.0  # the worst plans
    eps[:5] = eps.max() + 0.01  # the best epsilons
    rho, bad = ex.agreement(obj, eps)
    assert rho < -0.5 and bad[:5].all() and bad.sum() < 60
    summary = ex.plot_agreement(obj, eps, tmp_path / "fig.png", n_unplanned=3)
    assert summary["n_disagree"] == int(bad.sum()) and (tmp_path / "fig.png").is_file()
