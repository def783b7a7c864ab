"""benchmarks/code_shapes.py (the C++ measurement made before any switch away from numba): every code
shape of the kernel's block linear algebra computes the same bits as the numba loops it stands for,
so its timings compare like with like."""

from __future__ import annotations

import shutil

import pytest
from helpers import load_benchmark

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long


@pytest.fixture(scope="module")
def shapes():
    return load_benchmark("code_shapes")


def test_every_code_shape_gives_the_numba_loops_bits(shapes) -> None:
    result = shapes.measure(reps=50, rounds=1)
    names = set(result["same_bits_as_numba_loops"])
    if shutil.which("g++"):  # CI's machine has it; elsewhere only the numba shape runs
        assert {"C loops -O2, sizes fixed", "straight-line C -O2"} <= names, names
    assert all(result["same_bits_as_numba_loops"].values()), result["same_bits_as_numba_loops"]
    assert all(us > 0.0 for us in result["us"].values())


def test_straight_line_source_keeps_the_loops_order(shapes) -> None:
    """The generated code is the loops unrolled: the first pivot is K[0], the dot products start at 0.0."""
    src = shapes.straight_line("python")
    assert "D[0] = K[0]\n" in src
    assert "S[0] -= 0.0 + V[0] * VD[0] + V[1] * VD[1]" in src
    assert src.count("def ") == 2


def test_bad_repetitions_exit_with_an_error(shapes, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        shapes.main(["--reps", "0"])
    assert exc.value.code == 2
    assert "--reps 0" in capsys.readouterr().err
