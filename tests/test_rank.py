"""Datasets of candidate grasps (graspopt.dataset) and ranking them on Dask (graspopt.rank).

The reference everywhere is plan_batch on the same rows in this process: rank's results must equal
it row by row (statuses equal, objectives bit-identical), whatever the cluster did on the way (a re-run,
a killed worker, an external scheduler started with Dask's own commands).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("dask.distributed")

from graspopt import plan_batch  # noqa: E402
from graspopt.cli import main  # noqa: E402
from graspopt.dataset import read_dataset, read_results, result_path, write_dataset  # noqa: E402
from graspopt.ranking import rank  # noqa: E402
from graspopt.testing import random_grasp  # noqa: E402


def _dataset(path: Path, rows: int = 600, rows_per_group: int = 100, seed: int = 0):
    """Two layouts (3 soft contacts, 4 mixed ones), jittered geometry, a few rows that cannot be planned."""
    rng = np.random.default_rng(seed)
    g3, g4 = random_grasp(rng, 3, model="soft"), random_grasp(rng, 4)
    ids = rng.integers(0, 2, size=rows)
    positions = [(g3 if i == 0 else g4).positions + 1e-3 * rng.normal(size=(3 if i == 0 else 4, 3)) for i in ids]
    normals = [(g3 if i == 0 else g4).normals for i in ids]
    wrenches = np.tile([0.0, 0.0, -0.5, 0.0, 0.0, 0.0], (rows, 1)) + 0.05 * rng.normal(size=(rows, 6))
    wrenches[::97] *= 1e4  # beyond what these grasps hold: infeasible rows among the optimal ones
    grasp_ids = rng.permutation(10 * rows)[:rows]
    return write_dataset(path, {0: g3, 1: g4}, layout_ids=ids, positions=positions, normals=normals,
                         wrenches=wrenches, grasp_ids=grasp_ids, rows_per_group=rows_per_group)


def _reference(dataset) -> dict[int, tuple[str, float]]:
    """grasp_id -> (status, objective) from plan_batch on each partition's rows, in this process."""
    out = {}
    for p in dataset.partitions():
        rows = dataset.read_partition(p)
        batch = plan_batch(rows.positions, rows.normals, rows.wrenches, dataset.layouts[p.layout_id],
                           origins=rows.origins)
        out.update({int(g): (str(s), float(o)) for g, s, o in zip(rows.grasp_id, batch.status, batch.objective,
                                                                   strict=True)})
    return out


def _assert_results_equal_plan_batch(out: Path, dataset) -> None:
    table = read_results(out)  # raises if a grasp_id appears twice
    ids = table.column("grasp_id").to_numpy()
    reference = _reference(dataset)
    assert sorted(ids.tolist()) == sorted(reference)  # every grasp exactly once
    statuses = table.column("status").to_pylist()
    objectives = table.column("objective").to_numpy()
    for g, s, o in zip(ids, statuses, objectives, strict=True):
        ref_status, ref_objective = reference[int(g)]
        assert s == ref_status, (g, s, ref_status)
        # bit-identical: the same compiled code on the same rows (inf == inf for rows without a plan)
        assert o == ref_objective or (np.isnan(o) and np.isnan(ref_objective)), (g, o, ref_objective)
    assert "optimal" in statuses and any(s != "optimal" for s in statuses)


# --------------------------------------------------------------------------- the dataset


def test_a_dataset_round_trips_with_one_layout_a_partition(tmp_path):
    rng = np.random.default_rng(3)
    g3, g4 = random_grasp(rng, 3), random_grasp(rng, 4)
    ids = np.array([1, 0, 1, 1, 0, 1, 1])
    pos = [(g4 if i else g3).positions + 0.01 * j for j, i in enumerate(ids)]
    nrm = [(g4 if i else g3).normals * 2.0 for i in ids]  # any length: normalised on reading
    w = rng.normal(size=(7, 6))
    q = [None, np.arange(3.0), None, None, np.ones(2), None, None]
    ds = write_dataset(tmp_path / "d", {0: g3, 1: g4}, layout_ids=ids, positions=pos, normals=nrm, wrenches=w,
                       grasp_ids=np.arange(7) * 10, hand=["a", None, "a", "a", None, "a", "a"], q=q,
                       rows_per_group=2)
    again = read_dataset(tmp_path / "d")
    assert again.n_rows == 7 and [p.n_rows for p in again.partitions()] == [2, 2, 2, 1]
    for layout_id, template in ((0, g3), (1, g4)):
        for a, b in zip(again.layouts[layout_id].contacts, template.contacts, strict=True):
            assert (a.model, a.mu, a.torsion, a.f_nom, a.f_crush, a.f_min, a.alpha, a.beta, a.active, a.name) == (
                b.model, b.mu, b.torsion, b.f_nom, b.f_crush, b.f_min, b.alpha, b.beta, b.active, b.name)
    seen = {}
    for p in ds.partitions():
        rows = ds.read_partition(p)
        assert p.n_rows <= 2 and rows.layout_id == p.layout_id
        for j, g in enumerate(rows.grasp_id):
            seen[int(g)] = (rows.layout_id, rows.positions[j], rows.normals[j], rows.wrenches[j], rows.origins[j],
                            rows.hand[j], rows.q[j])
    assert sorted(seen) == list(range(0, 70, 10))
    for j in range(7):
        layout_id, p_, n_, w_, o_, h_, q_ = seen[10 * j]
        template = g4 if ids[j] else g3
        assert layout_id == ids[j]
        np.testing.assert_array_equal(p_, pos[j])
        np.testing.assert_allclose(n_, template.normals, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(w_, w[j])
        np.testing.assert_array_equal(o_, template.origin)  # the default: the layout Grasp's origin
        assert h_ == (None if j in (1, 4) else "a")
        assert (q_ is None) == (q[j] is None) and (q_ is None or np.array_equal(q_, q[j]))


def _rewrite(ds_path: Path, column: str, row: int, value) -> None:
    table = pq.read_table(ds_path / "grasps.parquet")
    values = table.column(column).to_pylist()
    values[row] = value
    table = table.set_column(table.schema.get_field_index(column), table.schema.field(column),
                             pa.array(values, type=table.schema.field(column).type))
    pq.write_table(table, ds_path / "grasps.parquet", row_group_size=len(values))


@pytest.mark.parametrize(("column", "value", "rule"), [
    ("positions", [0.0] * 8 + [float("nan")], "finite numbers"),
    ("positions", [0.0] * 6, "9 numbers"),
    ("normals", [0.0] * 9, "non-zero"),
    ("wrench", [0.0, 0.0, 1e13, 0.0, 0.0, 0.0], "within"),
    ("q", [0.0, float("inf")], "finite numbers"),
])
def test_a_bad_value_is_named_by_file_row_grasp_and_column(tmp_path, column, value, rule):
    rng = np.random.default_rng(1)
    g = random_grasp(rng, 3)
    write_dataset(tmp_path / "d", {5: g}, layout_ids=np.full(4, 5), positions=np.tile(g.positions, (4, 1, 1)),
                  normals=np.tile(g.normals, (4, 1, 1)), wrenches=np.zeros((4, 6)), grasp_ids=[7, 8, 9, 10])
    _rewrite(tmp_path / "d", column, 2, value)
    ds = read_dataset(tmp_path / "d")
    with pytest.raises(ValueError, match=rf"grasps.parquet: row 2 \(grasp_id 9\), column '{column}' = .*{rule}"):
        ds.read_partition(ds.partitions()[0])


def test_bad_files_and_arguments_are_refused_by_name(tmp_path):
    rng = np.random.default_rng(2)
    g = random_grasp(rng, 3)
    args = dict(layout_ids=[0, 0], positions=np.tile(g.positions, (2, 1, 1)), normals=np.tile(g.normals, (2, 1, 1)),
                wrenches=np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"layout_ids: \[3\] are not layouts"):
        write_dataset(tmp_path / "a", {0: g}, **{**args, "layout_ids": [0, 3]})
    with pytest.raises(ValueError, match="grasp_ids: must be unique"):
        write_dataset(tmp_path / "a", {0: g}, **args, grasp_ids=[1, 1])
    with pytest.raises(ValueError, match=r"positions\[1\]: 6 numbers; layout 0 has 3 contacts"):
        write_dataset(tmp_path / "a", {0: g}, **{**args, "positions": [g.positions, g.positions[:2]]})
    write_dataset(tmp_path / "a", {0: g}, **args)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_dataset(tmp_path / "a", {0: g}, **args)
    with pytest.raises(ValueError, match="not a grasp dataset"):
        read_dataset(tmp_path / "nothing")
    table = pq.read_table(tmp_path / "a" / "grasps.parquet")
    pq.write_table(table.drop(["origin"]), tmp_path / "a" / "grasps.parquet")
    with pytest.raises(ValueError, match="no column 'origin'"):
        read_dataset(tmp_path / "a")
    pq.write_table(table.set_column(1, "layout_id", pa.array([0, 0], pa.int64())), tmp_path / "a" / "grasps.parquet")
    with pytest.raises(ValueError, match="column 'layout_id' is int64; it must be int32"):
        read_dataset(tmp_path / "a")
    layouts = pq.read_table(tmp_path / "a" / "layouts.parquet")
    mu = layouts.column("mu").to_pylist()
    mu[1] = -1.0
    pq.write_table(layouts.set_column(layouts.schema.get_field_index("mu"), "mu", pa.array(mu)),
                   tmp_path / "a" / "layouts.parquet")
    with pytest.raises(ValueError, match=r"layouts.parquet: row 1 \(layout 0, contact 1\): mu=-1.0: must be > 0"):
        read_dataset(tmp_path / "a")


# --------------------------------------------------------------------------- ranking


def test_rank_equals_plan_batch_row_by_row_and_resumes(tmp_path):
    ds = _dataset(tmp_path / "d")
    first = rank(ds, tmp_path / "out", workers=2, metrics=True, progress=False)
    assert (first.partitions, first.skipped, first.planned, first.workers) == (len(ds.partitions()), 0, ds.n_rows, 2)
    _assert_results_equal_plan_batch(tmp_path / "out", ds)
    # the metrics columns: what graspopt.metrics gives for the same rows in this process
    from graspopt import metrics

    table = read_results(tmp_path / "out")
    by_id = {int(g): i for i, g in enumerate(table.column("grasp_id").to_numpy())}
    for p in ds.partitions():
        rows = ds.read_partition(p)
        local = metrics.metrics_table(ds.layouts[p.layout_id], rows.positions, rows.normals, rows.origins,
                                      capacity=False)
        where = [by_id[int(g)] for g in rows.grasp_id]
        for name in ("epsilon_L1", "force_closure", "sigma_min", "isotropy"):
            np.testing.assert_array_equal(table.column(name).to_numpy()[where], local[name], err_msg=name)
    again = rank(tmp_path / "d", tmp_path / "out", workers=2, metrics=True, progress=False)  # all done: nothing runs
    assert (again.skipped, again.planned) == (len(ds.partitions()), 0)
    with pytest.raises(ValueError, match=r"another run \(metrics, objective differ"):  # no mixing of two runs
        rank(ds, tmp_path / "out", objective="sum", progress=False)
    result_path(tmp_path / "out", ds.partitions()[1]).unlink()  # an interrupted run: one partition missing
    resumed = rank(ds, tmp_path / "out", workers=1, metrics=True, progress=False)
    assert (resumed.skipped, resumed.planned) == (len(ds.partitions()) - 1, ds.partitions()[1].n_rows)
    _assert_results_equal_plan_batch(tmp_path / "out", ds)


@pytest.mark.long
def test_a_killed_worker_loses_no_row_and_duplicates_none(tmp_path):
    """A worker process killed (SIGKILL) while partitions are running: Dask re-runs what it held, and
    every grasp appears exactly once in the results."""
    from dask.distributed import Client, LocalCluster

    ds = _dataset(tmp_path / "d", rows=2400, rows_per_group=60)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    try:
        pids = client.run(os.getpid)
        done: list[object] = []
        thread = threading.Thread(target=lambda: done.append(
            rank(ds, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False)))
        thread.start()
        deadline = time.monotonic() + 120
        while not list((tmp_path / "out").glob("part-*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.02)
        victim = next(iter(pids.values()))
        assert thread.is_alive()  # the kill lands mid-run: partitions are still being planned
        os.kill(victim, signal.SIGKILL)
        thread.join(timeout=300)
        assert done, "rank did not finish"
        left = len(list((tmp_path / "out").glob("part-*.parquet")))
        assert left == len(ds.partitions())
        assert victim not in client.run(os.getpid).values()  # the worker really died (the nanny restarted one)
    finally:
        client.close()
        cluster.close()
    _assert_results_equal_plan_batch(tmp_path / "out", ds)


@pytest.mark.long
def test_rank_on_a_cluster_started_with_dasks_own_commands(tmp_path):
    """`dask scheduler` and `dask worker` as separate processes on localhost, then `graspopt rank
    --scheduler FILE`: the same results."""
    dask = shutil.which("dask") or str(Path(sys.executable).parent / "dask")
    ds = _dataset(tmp_path / "d", rows=300)
    file = tmp_path / "scheduler.json"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    scheduler = subprocess.Popen([dask, "scheduler", "--scheduler-file", str(file), "--port", "0", "--host",
                                  "127.0.0.1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        worker = subprocess.Popen([dask, "worker", "--scheduler-file", str(file), "--nworkers", "1", "--nthreads",
                                   "1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        from dask.distributed import Client

        with Client(scheduler_file=str(file), timeout="60s") as client:
            client.wait_for_workers(1, timeout=60)
        assert main(["rank", str(tmp_path / "d"), "--out", str(tmp_path / "out"), "--scheduler", str(file),
                     "--json"]) == 0
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)
    _assert_results_equal_plan_batch(tmp_path / "out", ds)


def test_cli_rank_errors_are_one_line_with_their_status(tmp_path, capsys):
    assert main(["rank", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a grasp dataset" in err
    _dataset(tmp_path / "d", rows=50)
    assert main(["rank", str(tmp_path / "d"), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    assert "workers=0: must be an int >= 1" in capsys.readouterr().err
