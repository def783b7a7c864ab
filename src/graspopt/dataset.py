"""Datasets of candidate grasps and their results, as Parquet (pyarrow): what :func:`graspopt.rank` reads and writes.

A dataset is a directory of two Parquet files (SI units, world frame, docs/conventions.md):

``layouts.parquet``
    one row per contact of each contact layout: ``layout_id`` (int32), ``contact`` (int16, 0..k-1),
    ``name`` (string, null), ``model`` (``"soft"`` / ``"point"``), ``mu``, ``torsion`` (m; null for a
    point contact), ``f_nom``, ``f_crush``, ``f_min`` (N), ``alpha`` (1/N), ``beta`` (N), ``active`` (bool).
``grasps.parquet``
    one row per candidate grasp: ``grasp_id`` (int64, unique), ``layout_id`` (int32), ``positions`` and
    ``normals`` (list<float64> of 3k numbers: the (k, 3) contact points, m, and inward normals, row by
    row), ``wrench`` (6 float64: force N, moment N*m about the origin), ``origin`` (3 float64, m),
    ``hand`` (string, null: the hand's name) and ``q`` (list<float64>, null: its joint configuration, rad).

The writer sorts the grasps by layout and cuts them into row groups of one layout each: a row group is
a *partition*, the unit of work a worker plans with one :func:`graspopt.plan_batch` call.
:func:`read_dataset` checks every column, and every value when a partition is read; a bad value is a
ValueError naming the file, the row, its ``grasp_id``, the column, the value and the rule.

Results (``write_results`` / ``read_results``) are a directory with one Parquet file per partition,
``part-00042.parquet``, written atomically (a temporary file renamed), so a partition's results are
either complete or absent: a re-run skips the partitions already there.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import MAX_MAGNITUDE, float_array, shown
from graspopt.contact import Contact
from graspopt.grasp import Grasp

if TYPE_CHECKING:
    import pyarrow as pa

    from graspopt.batch import BatchPlan

__all__ = ["GRASP_COLUMNS", "LAYOUT_COLUMNS", "GraspDataset", "Partition", "PartitionRows", "read_dataset",
           "read_results", "result_path", "write_dataset", "write_results"]

LAYOUTS_FILE = "layouts.parquet"
GRASPS_FILE = "grasps.parquet"
#: layouts.parquet: column -> what it holds
LAYOUT_COLUMNS: dict[str, str] = {
    "layout_id": "int32", "contact": "int16", "name": "string (null)", "model": "string: soft | point",
    "mu": "float64", "torsion": "float64 (m; null for a point contact)", "f_nom": "float64 (N)",
    "f_crush": "float64 (N)", "f_min": "float64 (N)", "alpha": "float64 (1/N)", "beta": "float64 (N)",
    "active": "bool",
}
#: grasps.parquet: column -> what it holds
GRASP_COLUMNS: dict[str, str] = {
    "grasp_id": "int64, unique", "layout_id": "int32, a layout of layouts.parquet",
    "positions": "list<float64>: 3k numbers (m)", "normals": "list<float64>: 3k numbers (inward, non-zero)",
    "wrench": "6 float64 (N, N*m)", "origin": "3 float64 (m)", "hand": "string (null)",
    "q": "list<float64> (null; rad)",
}
_PARAMETERS = ("mu", "torsion", "f_nom", "f_crush", "f_min", "alpha", "beta")


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - the extra is part of [test]
        raise ImportError("graspopt.dataset needs pyarrow: pip install 'graspopt[rank]'") from exc
    return pa, pq


@dataclass(frozen=True)
class Partition:
    """One row group of ``grasps.parquet``: ``n_rows`` grasps of one layout."""

    index: int
    layout_id: int
    row_group: int
    n_rows: int


@dataclass(frozen=True)
class PartitionRows:
    """The grasps of one partition as arrays (B grasps of k contacts; SI units, world frame)."""

    grasp_id: NDArray[np.int64]
    layout_id: int
    positions: NDArray[np.float64]  # (B, k, 3), m
    normals: NDArray[np.float64]  # (B, k, 3), inward
    wrenches: NDArray[np.float64]  # (B, 6), N and N*m
    origins: NDArray[np.float64]  # (B, 3), m
    hand: list[str | None]
    q: list[NDArray[np.float64] | None]


@dataclass(frozen=True)
class GraspDataset:
    """A dataset on disk (:func:`read_dataset`): its layouts and the partitions of its grasps.

    ``layouts`` maps a layout id to a template :class:`~graspopt.Grasp` holding the contacts'
    parameters; its positions and normals are placeholders (each grasp row has its own).
    """

    path: Path
    layouts: dict[int, Grasp]
    n_rows: int
    _partitions: tuple[Partition, ...]

    def partitions(self) -> list[Partition]:
        """The partitions, in file order (one layout each)."""
        return list(self._partitions)

    def read_partition(self, partition: Partition) -> PartitionRows:
        """The grasps of ``partition``, every value checked (ValueError naming row, column and value)."""
        _, pq = _pyarrow()
        table = pq.ParquetFile(self.path / GRASPS_FILE).read_row_group(partition.row_group)
        first_row = sum(p.n_rows for p in self._partitions[: partition.index])
        return _partition_rows(table, len(self.layouts[partition.layout_id]), self.path / GRASPS_FILE, first_row)


# --------------------------------------------------------------------------- writing


def _template(layout_id: int, contacts: Grasp | Sequence[Contact]) -> tuple[Contact, ...]:
    cs = tuple(contacts.contacts) if isinstance(contacts, Grasp) else tuple(contacts)
    if not cs or not all(isinstance(c, Contact) for c in cs):
        raise ValueError(f"layouts[{layout_id}]: must be a Grasp or a non-empty sequence of graspopt.Contact")
    return cs


def _rows_of(name: str, value: Any, n: int, width: int | None) -> list[NDArray[np.float64]]:
    """``value`` as n float arrays (one a grasp): a (n, ...) array or a sequence of n arrays."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf" and value.ndim >= 2:
        if len(value) != n:
            raise ValueError(f"{name}: {len(value)} rows for {n} layout_ids")
        rows = list(np.asarray(value, dtype=float))
    else:
        rows = [float_array(f"{name}[{i}]", v) for i, v in enumerate(value)]
        if len(rows) != n:
            raise ValueError(f"{name}: {len(rows)} rows for {n} layout_ids")
    if width is not None:
        for i, r in enumerate(rows):
            if r.size != width:
                raise ValueError(f"{name}[{i}]={shown(r)}: must be {width} numbers")
    return rows


def write_dataset(
    path: str | os.PathLike[str],
    layouts: Mapping[int, Grasp | Sequence[Contact]],
    *,
    layout_ids: ArrayLike,
    positions: Any,
    normals: Any,
    wrenches: ArrayLike,
    origins: ArrayLike | None = None,
    grasp_ids: ArrayLike | None = None,
    hand: str | Sequence[str | None] | None = None,
    q: Any = None,
    rows_per_group: int = 50_000,
    overwrite: bool = False,
) -> GraspDataset:
    """Write B candidate grasps (and their layouts) as a dataset directory; returns it, read back.

    Parameters
    ----------
    path : path of the directory (created; must not hold a dataset unless ``overwrite``).
    layouts : layout id -> a Grasp or its k contacts (their parameters; positions are not used).
    layout_ids : (B,) ints, the layout of each grasp.
    positions, normals : (B, k, 3) array, or a sequence of B (k_i, 3) arrays (layouts of different k).
    wrenches : (B, 6), N and N*m.
    origins : (B, 3), m; default: each layout Grasp's origin (0 for a sequence of contacts).
    grasp_ids : (B,) unique ints; default 0..B-1.
    hand : one name for every grasp, or one per grasp (None: no hand).
    q : (B, nq) array or a sequence of B arrays / None: joint configurations, rad.
    rows_per_group : the largest partition (rows of one layout per row group).
    overwrite : replace a dataset already at ``path``.

    Returns
    -------
    GraspDataset
        The dataset as :func:`read_dataset` reads it back; every row group was checked, before it
        was written, as reading a partition checks it.

    Raises
    ------
    ValueError
        A value that breaks the schema (named).
    FileExistsError
        A dataset at ``path`` without ``overwrite``.
    """
    pa, pq = _pyarrow()
    out = Path(path)
    if (out / GRASPS_FILE).exists() and not overwrite:
        raise FileExistsError(f"{out}: holds a dataset already (overwrite=True replaces it)")
    if not isinstance(rows_per_group, int) or isinstance(rows_per_group, bool) or rows_per_group < 1:
        raise ValueError(f"rows_per_group={shown(rows_per_group)}: must be an int >= 1")
    templates = {int(lid): _template(int(lid), cs) for lid, cs in layouts.items()}
    ids = np.asarray(layout_ids)
    if ids.ndim != 1 or ids.dtype.kind not in "iu":
        raise ValueError(f"layout_ids={shown(layout_ids)}: must be a 1-d array of ints")
    n = len(ids)
    unknown = sorted(set(ids.tolist()) - set(templates))
    if unknown:
        raise ValueError(f"layout_ids: {shown(unknown)} are not layouts (known: {sorted(templates)})")
    k_of = {lid: len(cs) for lid, cs in templates.items()}
    pos = _rows_of("positions", positions, n, None)
    nrm = _rows_of("normals", normals, n, None)
    for name, rows in (("positions", pos), ("normals", nrm)):
        for i, r in enumerate(rows):
            if r.size != 3 * k_of[int(ids[i])]:
                raise ValueError(f"{name}[{i}]: {r.size} numbers; layout {int(ids[i])} has "
                                 f"{k_of[int(ids[i])]} contacts (3 each)")
    w = float_array("wrenches", wrenches)
    if w.shape != (n, 6):
        raise ValueError(f"wrenches: shape {w.shape}, expected ({n}, 6)")
    if origins is None:  # plan_batch's default: a layout Grasp's own origin, else 0
        layout_origin = {lid: np.asarray(cs.origin if isinstance(cs, Grasp) else np.zeros(3), dtype=float)
                         for lid, cs in layouts.items()}
        o = np.array([layout_origin[int(i)] for i in ids]).reshape(n, 3)
    else:
        o = float_array("origins", origins)
        if o.shape != (n, 3):
            raise ValueError(f"origins: shape {o.shape}, expected ({n}, 3)")
    gid = np.arange(n, dtype=np.int64) if grasp_ids is None else np.asarray(grasp_ids)
    if gid.shape != (n,) or gid.dtype.kind not in "iu":
        raise ValueError(f"grasp_ids={shown(grasp_ids)}: must be {n} ints")
    if len(np.unique(gid)) != n:
        raise ValueError("grasp_ids: must be unique")
    hands: list[str | None] = [hand] * n if hand is None or isinstance(hand, str) else list(hand)
    if len(hands) != n:
        raise ValueError(f"hand: {len(hands)} names for {n} grasps")
    for i, h in enumerate(hands):
        if h is not None and not isinstance(h, str):
            raise ValueError(f"hand[{i}]={shown(h)}: must be a name (str) or None")
    qs: list[NDArray[np.float64] | None] = [None] * n if q is None else [
        None if v is None else float_array(f"q[{i}]", v).reshape(-1) for i, v in enumerate(q)]
    if len(qs) != n:
        raise ValueError(f"q: {len(qs)} configurations for {n} grasps")

    order = np.argsort(ids, kind="stable")
    out.mkdir(parents=True, exist_ok=True)
    layout_rows: dict[str, list[Any]] = {c: [] for c in LAYOUT_COLUMNS}
    for lid in sorted(templates):
        for j, c in enumerate(templates[lid]):
            for key, value in (("layout_id", lid), ("contact", j), ("name", c.name), ("model", c.model),
                               ("mu", c.mu), ("torsion", c.torsion if c.model == "soft" else None),
                               ("f_nom", c.f_nom), ("f_crush", c.f_crush), ("f_min", c.f_min),
                               ("alpha", c.alpha), ("beta", c.beta), ("active", bool(c.active))):
                layout_rows[key].append(value)
    layout_tmp, grasps_tmp = out / f".{LAYOUTS_FILE}.tmp", out / f".{GRASPS_FILE}.tmp"
    pq.write_table(pa.table(layout_rows, schema=_layout_schema(pa)), layout_tmp)
    schema = _grasp_schema(pa)
    try:
        with pq.ParquetWriter(grasps_tmp, schema) as writer:
            start = 0
            while start < n:
                lid = ids[order[start]]
                stop = start
                while stop < n and ids[order[stop]] == lid and stop - start < rows_per_group:
                    stop += 1
                sel = order[start:stop]
                table = pa.table({
                    "grasp_id": gid[sel].astype(np.int64),
                    "layout_id": np.full(len(sel), lid, dtype=np.int32),
                    "positions": [pos[i].reshape(-1) for i in sel],
                    "normals": [nrm[i].reshape(-1) for i in sel],
                    "wrench": [w[i] for i in sel],
                    "origin": [o[i] for i in sel],
                    "hand": [hands[i] for i in sel],
                    "q": [qs[i] for i in sel],
                }, schema=schema)
                _partition_rows(table, k_of[int(lid)], out / GRASPS_FILE, start)  # read_dataset's checks
                writer.write_table(table, row_group_size=len(sel))
                start = stop
    except BaseException:
        layout_tmp.unlink(missing_ok=True)
        grasps_tmp.unlink(missing_ok=True)
        raise
    os.replace(layout_tmp, out / LAYOUTS_FILE)  # a dataset is complete or absent
    os.replace(grasps_tmp, out / GRASPS_FILE)
    return read_dataset(out)


def _layout_schema(pa: Any) -> pa.Schema:
    f64 = pa.float64()
    return pa.schema([("layout_id", pa.int32()), ("contact", pa.int16()), ("name", pa.string()),
                      ("model", pa.string()), ("mu", f64), ("torsion", f64), ("f_nom", f64), ("f_crush", f64),
                      ("f_min", f64), ("alpha", f64), ("beta", f64), ("active", pa.bool_())])


def _grasp_schema(pa: Any) -> pa.Schema:
    f64 = pa.float64()
    return pa.schema([("grasp_id", pa.int64()), ("layout_id", pa.int32()), ("positions", pa.list_(f64)),
                      ("normals", pa.list_(f64)), ("wrench", pa.list_(f64, 6)), ("origin", pa.list_(f64, 3)),
                      ("hand", pa.string()), ("q", pa.list_(f64))])


# --------------------------------------------------------------------------- reading


def _check_schema(file: Path, schema: pa.Schema, expected: pa.Schema) -> None:
    for fld in expected:
        if fld.name not in schema.names:
            raise ValueError(f"{file}: no column {fld.name!r} (the schema: docs/dataset.md)")
        got = schema.field(fld.name).type
        if not got.equals(fld.type):
            raise ValueError(f"{file}: column {fld.name!r} is {got}; it must be {fld.type}")


def read_dataset(path: str | os.PathLike[str]) -> GraspDataset:
    """Open a dataset directory: its layouts (each contact's parameters checked by
    :class:`~graspopt.Contact`) and the partitions of its grasps (schema and row groups checked;
    each value is checked when its partition is read).  ValueError naming the file, row, column."""
    pa, pq = _pyarrow()
    root = Path(path)
    for name in (LAYOUTS_FILE, GRASPS_FILE):
        if not (root / name).is_file():
            raise ValueError(f"{root}: not a grasp dataset (no {name}; see docs/dataset.md)")
    lay = pq.read_table(root / LAYOUTS_FILE)
    _check_schema(root / LAYOUTS_FILE, lay.schema, _layout_schema(pa))
    rows = lay.to_pylist()
    by_layout: dict[int, list[tuple[int, dict[str, Any]]]] = {}
    for i, r in enumerate(rows):
        if r["layout_id"] is None or r["contact"] is None:
            raise ValueError(f"{root / LAYOUTS_FILE}: row {i}: layout_id and contact must not be null")
        by_layout.setdefault(r["layout_id"], []).append((i, r))
    layouts: dict[int, Grasp] = {}
    for lid, entries in by_layout.items():
        entries.sort(key=lambda e: e[1]["contact"])
        if [e[1]["contact"] for e in entries] != list(range(len(entries))):
            raise ValueError(f"{root / LAYOUTS_FILE}: layout {lid}: contacts must be numbered 0..k-1, got "
                             f"{[e[1]['contact'] for e in entries]}")
        contacts = []
        for i, r in entries:
            params = {key: r[key] for key in _PARAMETERS if r[key] is not None}
            try:
                contacts.append(Contact(position=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], model=r["model"],
                                        active=bool(r["active"]), name=r["name"], **params))
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{root / LAYOUTS_FILE}: row {i} (layout {lid}, contact {r['contact']}): {exc}") \
                    from None
        layouts[lid] = Grasp(contacts)

    meta = pq.ParquetFile(root / GRASPS_FILE)
    _check_schema(root / GRASPS_FILE, meta.schema_arrow, _grasp_schema(pa))
    col = meta.schema_arrow.names.index("layout_id")
    partitions: list[Partition] = []
    n_rows = 0
    for g in range(meta.metadata.num_row_groups):
        group = meta.metadata.row_group(g)
        stats = group.column(col).statistics
        if stats is None or not stats.has_min_max or stats.min != stats.max:
            ids = meta.read_row_group(g, columns=["layout_id"]).column(0).to_numpy()
            if len(ids) and (ids.min() != ids.max()):
                raise ValueError(f"{root / GRASPS_FILE}: row group {g} mixes layouts {sorted(set(ids.tolist()))}; "
                                 "each row group must hold one layout (write_dataset writes them so)")
            lid = int(ids[0]) if len(ids) else -1
        else:
            lid = int(stats.min)
        if group.num_rows and lid not in layouts:
            raise ValueError(f"{root / GRASPS_FILE}: row group {g}: layout_id {lid} is not in {LAYOUTS_FILE} "
                             f"(known: {sorted(layouts)})")
        if group.num_rows:
            partitions.append(Partition(len(partitions), lid, g, group.num_rows))
        n_rows += group.num_rows
    return GraspDataset(root, layouts, n_rows, tuple(partitions))


def _bad(file: Path, row: int, grasp_id: Any, column: str, value: Any, rule: str) -> ValueError:
    return ValueError(f"{file}: row {row} (grasp_id {grasp_id}), column {column!r} = {shown(value)}: must be {rule}")


def _partition_rows(table: pa.Table, k: int, file: Path, first_row: int) -> PartitionRows:
    """Arrays of one row group (one layout of ``k`` contacts), every value checked (vectorised: the
    first bad row is named by its row in ``file``, ``first_row`` + its index here)."""
    gid = table.column("grasp_id").to_numpy()
    lids = table.column("layout_id").to_numpy()
    b = len(gid)
    lid = int(lids[0])

    def rows(column: str, width: int) -> NDArray[np.float64]:
        chunked = table.column(column).combine_chunks()
        if chunked.null_count:
            i = int(np.flatnonzero(chunked.is_null().to_numpy(zero_copy_only=False))[0])
            raise _bad(file, first_row + i, gid[i], column, None, f"{width} numbers, not null")
        lengths = chunked.value_lengths().to_numpy(zero_copy_only=False) if hasattr(chunked, "value_lengths") \
            else np.full(b, width)
        wrong = np.flatnonzero(lengths != width)
        if wrong.size:
            i = int(wrong[0])
            raise _bad(file, first_row + i, gid[i], column, chunked[i].as_py(),
                       f"{width} numbers (layout {lid}: {k} contacts)" if column in ("positions", "normals")
                       else f"{width} numbers")
        values = chunked.flatten().to_numpy(zero_copy_only=False).astype(float).reshape(b, width)
        bad = ~np.isfinite(values).all(axis=1) | (np.abs(values) > MAX_MAGNITUDE).any(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise _bad(file, first_row + i, gid[i], column, values[i].tolist(),
                       f"finite numbers within +-{MAX_MAGNITUDE:g}")
        return values

    positions = rows("positions", 3 * k).reshape(b, k, 3)
    normals = rows("normals", 3 * k).reshape(b, k, 3)
    norms = np.linalg.norm(normals, axis=2)
    zero = np.flatnonzero((norms < 1e-12).any(axis=1))
    if zero.size:
        i = int(zero[0])
        raise _bad(file, first_row + i, gid[i], "normals", normals[i].tolist(), "non-zero directions (k of them)")
    wrenches = rows("wrench", 6)
    origins = rows("origin", 3)
    hand = table.column("hand").to_pylist()
    q = [None if v is None else np.asarray(v, dtype=float) for v in table.column("q").to_pylist()]
    for i, v in enumerate(q):
        if v is not None and not np.all(np.isfinite(v)):
            raise _bad(file, first_row + i, gid[i], "q", v.tolist(), "finite numbers (rad)")
    return PartitionRows(gid.astype(np.int64), lid, positions, normals / norms[:, :, None], wrenches, origins,
                         hand, q)


# --------------------------------------------------------------------------- results

#: results: column -> what it holds (one row a grasp; k-vectors per contact)
RESULT_COLUMNS: dict[str, str] = {
    "grasp_id": "int64", "layout_id": "int32", "status": "string: 'optimal' or why not",
    "reason": "string: '' or why no optimal plan (graspopt.batch.REASONS)",
    "objective": "float64: max eps (inf without a plan)", "normal_forces": "list<float64>: k (N)",
    "margins": "list<float64>: k slip margins (N)", "epsilon": "list<float64>: k error figures",
    "forces": "list<float64>: 3k world forces on the object (N)",
}


def result_path(out: str | os.PathLike[str], partition: Partition | int) -> Path:
    """The file of one partition's results in the results directory ``out``."""
    index = partition.index if isinstance(partition, Partition) else int(partition)
    return Path(out) / f"part-{index:05d}.parquet"


def write_results(out: str | os.PathLike[str], partition: Partition, grasp_ids: NDArray[np.int64],
                  batch: BatchPlan, extra: Mapping[str, NDArray[Any]] | None = None) -> Path:
    """Write one partition's plans (and ``extra`` per-grasp columns, e.g. metrics) atomically."""
    pa, pq = _pyarrow()
    b = len(grasp_ids)
    columns: dict[str, Any] = {
        "grasp_id": np.asarray(grasp_ids, dtype=np.int64),
        "layout_id": np.full(b, partition.layout_id, dtype=np.int32),
        "status": [str(s) for s in batch.status], "reason": [str(s) for s in batch.reason],
        "objective": np.asarray(batch.objective, dtype=float),
        "normal_forces": list(np.asarray(batch.normal_forces, dtype=float)),
        "margins": list(np.asarray(batch.margins, dtype=float)),
        "epsilon": list(np.asarray(batch.epsilon, dtype=float)),
        "forces": list(np.asarray(batch.forces_world, dtype=float).reshape(b, -1)),
    }
    for name, values in (extra or {}).items():
        if name in columns:
            raise ValueError(f"extra: {name!r} is a result column already")
        arr = np.asarray(values)
        if len(arr) != b:
            raise ValueError(f"extra[{name!r}]: {len(arr)} values for {b} grasps")
        columns[name] = list(arr) if arr.ndim > 1 else arr
    path = result_path(out, partition)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp-{os.getpid()}")
    pq.write_table(pa.table(columns), tmp)
    os.replace(tmp, path)  # atomic: a reader sees all of the partition or none of it
    return path


def read_results(out: str | os.PathLike[str]) -> pa.Table:
    """All partitions' results in ``out`` as one pyarrow Table, sorted by grasp_id; ValueError if a
    grasp appears twice."""
    pa, pq = _pyarrow()
    files = sorted(Path(out).glob("part-*.parquet"))
    if not files:
        raise ValueError(f"{out}: no results (part-*.parquet)")
    table = pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    ids = table.column("grasp_id").to_numpy()
    if len(np.unique(ids)) != len(ids):
        raise ValueError(f"{out}: a grasp_id appears in more than one row")
    return table.take(np.argsort(ids, kind="stable"))
