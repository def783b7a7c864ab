"""Rank a dataset of candidate grasps on a Dask cluster: each partition (one layout) is one plan_batch call.

:func:`rank` reads a dataset (:mod:`graspopt.dataset`), sends each partition not yet planned to a
worker, and each worker writes that partition's results (``part-NNNNN.parquet``) when it is done:

- nothing to set up: by default a ``dask.distributed.LocalCluster`` of one worker process a core,
  one thread each, with numba's threads set to 1 inside each worker (the cores are used by the
  processes, not by ``plan_batch``'s parallel loop); ``scheduler="tcp://host:8786"`` (or a
  scheduler file) uses an existing cluster instead;
- a re-run resumes: a partition whose complete results are on disk is skipped (the results
  directory records the run's options, ``rank.json``: a re-run with others is refused);
- a worker that dies mid-run loses nothing: Dask re-runs its partitions on another worker, and
  as a partition's file is written atomically and named by the partition, every grasp appears
  exactly once in the results however often its partition ran.

The plans are plan_batch's, bit for bit: a worker runs the same compiled code on the same rows.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from graspopt._validate import shown
from graspopt.dataset import GraspDataset, Partition, read_dataset, read_results, result_path, write_results

__all__ = ["RankResult", "plan_partition", "rank"]

#: what a worker's environment sets: one numba thread (the cores are the worker processes)
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "GRASPOPT_COMPILE_NOTICE": "0"}


@dataclass(frozen=True)
class RankResult:
    """What :func:`rank` did: where the results are and how fast they came.

    ``planned`` grasps in ``partitions - skipped`` partitions took ``seconds`` (wall, from the
    first partition sent to the last result); ``skipped`` partitions had their results already."""

    out: Path
    rows: int
    partitions: int
    skipped: int
    planned: int
    seconds: float
    workers: int

    @property
    def plans_per_second(self) -> float:
        """Grasps planned per second of wall time (0 when nothing was planned)."""
        return self.planned / self.seconds if self.planned and self.seconds > 0 else 0.0

    def table(self) -> Any:
        """All results, sorted by grasp_id (a pyarrow Table: :func:`graspopt.dataset.read_results`)."""
        return read_results(self.out)


def _complete(out: Path, partition: Partition) -> bool:
    """Whether ``partition``'s results are on disk, whole (the right number of rows)."""
    path = result_path(out, partition)
    if not path.is_file():
        return False
    import pyarrow.parquet as pq

    try:
        return int(pq.ParquetFile(path).metadata.num_rows) == partition.n_rows
    except Exception:  # noqa: BLE001 - an unreadable file is not a result: plan the partition again
        return False


def plan_partition(dataset_path: str, partition: Partition, out: str, objective: str = "minmax",
                   metrics: bool = False, capacity: bool = False) -> int:
    """Plan one partition with :func:`graspopt.plan_batch` and write its results; returns its row count.

    What each worker runs (a plain function of picklable arguments)."""
    from graspopt.batch import plan_batch

    dataset = read_dataset(dataset_path)
    rows = dataset.read_partition(partition)
    template = dataset.layouts[rows.layout_id]
    batch = plan_batch(rows.positions, rows.normals, rows.wrenches, template, origins=rows.origins,
                       objective=objective)
    extra: dict[str, Any] = {}
    if metrics or capacity:
        from graspopt import metrics as quality

        geometry = (template, rows.positions, rows.normals, rows.origins)
        if metrics:
            extra = dict(quality.metrics_table(*geometry, capacity=capacity))
        else:
            extra = dict(zip(("capacity_gravity", "capacity_status", "capacity_limit"),
                             quality.load_capacity_along_gravity(*geometry), strict=True))
    write_results(out, partition, rows.grasp_id, batch, extra)
    return len(rows.grasp_id)


def _client(scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """A Dask client (and the local cluster it owns, or None)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the extra is part of [test]
        raise ImportError("graspopt.rank needs Dask: pip install 'graspopt[rank]'") from exc
    if scheduler is not None:
        if scheduler.endswith(".json") and Path(scheduler).is_file():
            return Client(scheduler_file=scheduler, timeout="20s"), None
        return Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           env=dict(WORKER_ENV))
    return Client(cluster), cluster


def rank(
    dataset: str | os.PathLike[str] | GraspDataset,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    objective: str = "minmax",
    metrics: bool = False,
    capacity: bool = False,
    progress: bool = True,
) -> RankResult:
    """Plan every grasp of ``dataset`` (on Dask) and write the results into the directory ``out``.

    Parameters
    ----------
    dataset : a dataset directory or a :class:`~graspopt.dataset.GraspDataset`.
    out : the results directory (created); partitions whose results are there already are skipped.
    scheduler : address (``tcp://host:port``) or scheduler file (``*.json``) of an existing Dask
        cluster; default: a local cluster of ``workers`` processes (default: one a core).
    objective : as :func:`graspopt.plan_batch`.
    metrics : also the grasp-quality metrics of every grasp (:func:`graspopt.metrics.metrics_table`:
        force closure, the Ferrari-Canny epsilon (L1), the singular values of G; a few ms a grasp).
    capacity : also each grasp's load capacity along gravity (:func:`graspopt.load_capacity`, one
        cone program a grasp: tens of ms each).
    progress : a progress bar on stderr (tqdm), one step a partition.

    Returns
    -------
    RankResult
        counts and timing; ``.table()`` reads the results (one row a grasp, sorted by grasp_id).

    Raises
    ------
    ValueError
        A bad dataset (the file, row and column named), a bad argument, a results directory that
        holds another run's results (another dataset, objective, metrics or capacity: a resume
        must be the same run; its options are in ``out/rank.json``).
    OSError
        A results directory that cannot be written, a scheduler that cannot be reached.
    """
    from graspopt.status import OBJECTIVES

    if objective not in OBJECTIVES:
        raise ValueError(f"objective={shown(objective)}: must be one of {', '.join(OBJECTIVES)}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise ValueError(f"workers={shown(workers)}: must be an int >= 1")
    ds = dataset if isinstance(dataset, GraspDataset) else read_dataset(dataset)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    _same_run(root, {"dataset": str(ds.path.resolve()), "objective": objective, "metrics": metrics,
                     "capacity": capacity})
    todo = [p for p in ds.partitions() if not _complete(root, p)]
    skipped = len(ds.partitions()) - len(todo)
    if not todo:
        return RankResult(root, ds.n_rows, len(ds.partitions()), skipped, 0, 0.0, 0)
    _compile_here(ds, todo[0])
    client, cluster = _client(scheduler, workers)
    try:
        from dask.distributed import as_completed
        from tqdm import tqdm

        n_workers = len(client.scheduler_info()["workers"])
        start = time.perf_counter()
        futures = [client.submit(plan_partition, str(ds.path.resolve()), p, str(root.resolve()), objective,
                                 metrics, capacity, key=f"graspopt-partition-{p.index}-{time.time_ns()}", pure=False)
                   for p in todo]
        planned = 0
        with tqdm(total=len(todo), unit="partition", disable=not progress, desc="rank") as bar:
            for future in as_completed(futures):
                planned += int(future.result())
                bar.update(1)
        seconds = time.perf_counter() - start
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return RankResult(root, ds.n_rows, len(ds.partitions()), skipped, planned, seconds, n_workers)


#: what a results directory records of the run that wrote it: a resume must be the same run
RUN_FILE = "rank.json"


def _same_run(root: Path, options: dict[str, Any]) -> None:
    """Record ``options`` in ``root`` or, when it holds results already, check they are the same:
    resuming with another objective, metrics or dataset would mix results of two runs."""
    import json

    path = root / RUN_FILE
    if path.is_file():
        try:
            before = json.loads(path.read_text())
        except (OSError, ValueError):
            before = None
        if before != options:
            changed = sorted(k for k in options if not isinstance(before, dict) or before.get(k) != options[k])
            raise ValueError(f"{root}: holds the results of another run ({', '.join(changed) or RUN_FILE} "
                             f"differ: {shown(before)}); give another results directory")
        return
    if any(root.glob("part-*.parquet")):
        raise ValueError(f"{root}: holds results without a {RUN_FILE}; give another results directory")
    path.write_text(json.dumps(options, indent=2))


def _compile_here(ds: GraspDataset, partition: Partition) -> None:
    """Compile (or load from numba's cache) plan_batch's kernels in this process before the workers
    start, so that on a first use they load the cache instead of each compiling the same code."""
    from graspopt.batch import plan_batch

    rows = ds.read_partition(partition)
    plan_batch(rows.positions[:1], rows.normals[:1], rows.wrenches[:1], ds.layouts[rows.layout_id],
               origins=rows.origins[:1])
