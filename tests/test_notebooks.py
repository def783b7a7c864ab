"""The notebooks in notebooks/: committed without outputs, each runs top to bottom, every axis labelled.

Each notebook is executed with nbclient in a fresh ``python3`` kernel whose working
directory is notebooks/ (as when a reader opens it there); files a notebook writes go
to ``$GRASPOPT_NOTEBOOK_OUT``, a temporary folder per test.  A cell that raises fails
the test with the cell's traceback.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))
CELL_TIMEOUT_S = 300


def test_there_are_notebooks():
    assert {f"0{i}" for i in range(1, 8)} <= {p.name[:2] for p in PATHS}


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebook_is_stripped(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{path.name}: cell {i} has outputs; commit notebooks stripped"
            assert cell.execution_count is None, f"{path.name}: cell {i} has an execution count"
    assert any(c.cell_type == "markdown" for c in nb.cells), f"{path.name}: no prose"


# Run first in every notebook's kernel: each plt.show() checks the figures it shows.  Every axis
# needs a label (or one on an axis it shares); a numeric axis needs its unit in brackets ("[N]",
# "[-]" for a dimensionless one); categorical axes (fixed tick labels) need a label only.
LABEL_CHECK = """
import matplotlib.pyplot as _plt

_graspopt_label_problems = []


def _graspopt_categorical(axis):
    def number(text):
        try:
            float(text.replace("\u2212", "-").replace("$", ""))
        except ValueError:
            return False
        return True
    return any(t.get_text() and not number(t.get_text()) for t in axis.get_ticklabels())

_graspopt_show = _plt.show


def _graspopt_checked_show(*args, **kwargs):
    for num in _plt.get_fignums():
        fig = _plt.figure(num)
        for ax in fig.axes:
            if not (ax._axis3don if ax.name == "3d" else ax.axison):  # 3-D axes keep their 2-D frame off
                continue
            axes = [("x", ax.xaxis, ax.get_shared_x_axes()), ("y", ax.yaxis, ax.get_shared_y_axes())]
            if ax.name == "3d":
                axes.append(("z", ax.zaxis, None))
            if getattr(ax, "_colorbar", None) is not None:  # only the colour scale's own axis
                axes = [a for a in axes if a[1].get_label_text() or a[1].get_ticklabels()]
                axes = [a for a in axes if a[1].get_label_text()] or axes[:1]
            for which, axis, shared in axes:
                texts = [axis.get_label_text()]
                if shared is not None:
                    get = "get_xlabel" if which == "x" else "get_ylabel"
                    texts += [getattr(s, get)() for s in shared.get_siblings(ax)]
                texts = [t for t in texts if t]
                where = f"{fig.get_suptitle() or ''} / {ax.get_title()!r}: {which} axis"
                if not texts:
                    _graspopt_label_problems.append(f"{where} has no label")
                elif not _graspopt_categorical(axis) and not any("[" in t for t in texts):
                    _graspopt_label_problems.append(f"{where} label {texts[0]!r} has no [unit]")
    return _graspopt_show(*args, **kwargs)


_plt.show = _graspopt_checked_show
"""
LABEL_REPORT = "assert not _graspopt_label_problems, _graspopt_label_problems"


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPOPT_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell(LABEL_CHECK))
    nb.cells.append(nbformat.v4.new_code_cell(LABEL_REPORT))
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    start = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        pytest.fail(f"{path.name} failed:\n{exc}", pytrace=False)
    print(f"{path.name}: {time.perf_counter() - start:.1f} s")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    # the notebooks draw: every one of them shows at least one figure
    assert any("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs), (
        f"{path.name}: no figure was shown"
    )
