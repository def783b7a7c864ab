"""The notice while numba compiles graspopt's kernels (graspopt._jit): a log record and one stderr line."""

from __future__ import annotations

import logging

import numba
import pytest

from graspopt._jit import COMPILE_NOTICE, watch_compilation


def _compile(module: str, *names: str) -> None:
    """Compile (and call) fresh functions that numba sees as defined in ``module``."""
    scope: dict = {"__name__": module}
    exec("".join(f"def {n}(x):\n    return x + 1\n" for n in names), scope)  # noqa: S102 - test source
    for n in names:
        numba.njit(scope[n])(1)


@pytest.mark.parametrize("quiet", [False, True], ids=["notice", "GRASPOPT_COMPILE_NOTICE=0"])
def test_a_first_compile_is_logged_and_announced_once(capsys, caplog, monkeypatch, quiet):
    """Compiling someone else's code logs and prints nothing; the first compile of graspopt's code logs
    COMPILE_NOTICE (INFO, logger 'graspopt') and prints it once on stderr, however many follow."""
    if quiet:
        monkeypatch.setenv("GRASPOPT_COMPILE_NOTICE", "0")
    watch = watch_compilation()
    assert watch_compilation() is watch  # one listener a process
    monkeypatch.setattr(watch, "announced", False)  # whatever compiled before this test in this process
    caplog.set_level(logging.DEBUG, logger="graspopt")
    _compile("not_graspopt", "f")
    assert COMPILE_NOTICE not in capsys.readouterr().err and not caplog.records
    _compile("graspopt._compile_probe", "g", "h")
    assert capsys.readouterr().err.count(COMPILE_NOTICE) == (0 if quiet else 1)
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert infos == [COMPILE_NOTICE]
    debug = [r.getMessage() for r in caplog.records if r.levelno == logging.DEBUG]
    assert any("graspopt._compile_probe.g" in m for m in debug) and any(".h in " in m for m in debug)


# --------------------------------------------------------------------------- compile_kernels (graspopt compile)


def test_compile_kernels_reports_what_numba_compiled(monkeypatch, capsys):
    """Each step's report comes from numba's compile events of graspopt's functions: a step that compiles
    two fresh functions of a graspopt module reports them, one that compiles someone else's or nothing
    reports none; one progress line a step on stderr; the compile notice stays quiet meanwhile."""
    import graspopt.compile as compile_module

    steps = (("two graspopt functions", lambda: _compile("graspopt._compile_count", "a", "b"), None),
             ("someone else's", lambda: _compile("not_graspopt", "c"), None),
             ("nothing", lambda: None, "numpy"),
             ("not here", lambda: None, "graspopt_no_such_package"))
    monkeypatch.setattr(compile_module, "STEPS", steps)
    watch = watch_compilation()
    monkeypatch.setattr(watch, "announced", False)
    result = compile_module.compile_kernels()
    assert [s["name"] for s in result["steps"]] == [s[0] for s in steps]
    assert [s["functions"] for s in result["steps"]] == [2, 0, 0, 0]
    assert [s["compiled"] for s in result["steps"]] == [True, False, False, False]
    assert [s["skipped"] is None for s in result["steps"]] == [True, True, True, False]
    assert result["compiled"] is True and not watch.announced  # (restored: a later compile is announced)
    assert all(s["seconds"] >= 0 for s in result["steps"]) and result["seconds"] >= 0
    err = capsys.readouterr().err
    assert COMPILE_NOTICE not in err
    lines = err.splitlines()
    assert len(lines) == len(steps) and all(line.startswith("graspopt compile: ") for line in lines)
    assert "compiled 2 functions" in lines[0] and "nothing compiled" in lines[2]
    assert lines[3].endswith("skipped (graspopt_no_such_package is not installed)")
    compile_module.compile_kernels(progress=False)
    assert capsys.readouterr().err == ""


_AFTER_COMPILE_SCRIPT = r"""
import sys
import numpy as np
from numba.core import event
from numba.core.registry import CPUDispatcher
import graspopt
from graspopt._jit import _is_graspopt


def loaded():
    return {f"{name}.{key}": len(value.overloads) for name, module in list(sys.modules.items())
            if name.startswith("graspopt") for key, value in vars(module).items() if isinstance(value, CPUDispatcher)}


graspopt.compile_kernels(progress=False)
before = loaded()
with event.install_recorder("numba:compile") as recorder:
    from graspopt import ForcePlanner, GraspController, Hand, Sphere, plan_batch
    from graspopt.testing import random_grasp, random_wrench

    rng = np.random.default_rng(7)
    grasp = random_grasp(rng, 4)
    w = random_wrench(rng, force=0.5, moment=0.005)
    for deadline in (None, "auto"):
        plan = ForcePlanner(grasp, deadline=deadline).solve(w)
        assert plan.status != "error", plan.info
    P = np.broadcast_to(grasp.positions, (3, 4, 3)) + 1e-4 * rng.standard_normal((3, 4, 3))
    batch = plan_batch(P, np.broadcast_to(grasp.normals, P.shape), np.tile(w, (3, 1)), grasp)
    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    hgrasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    planner = ForcePlanner(hgrasp, hand=hand, q=q, deadline="auto")
    controller = GraspController(hand, planner)
    command = controller.tick(q, np.tile([0.0, 0.0, -0.5], (hand.n_fingers, 1)), np.zeros((hand.n_fingers, 3)))
after = loaded()
compiled = sorted({_is_graspopt(ev) for _, ev in recorder.buffer} - {""})
print(compiled)
print(sorted(k for k in after if after[k] != before.get(k, 0)))
"""


def test_compile_kernels_leaves_nothing_for_a_first_solve(tmp_path):
    """After compile_kernels, a fresh process's first ForcePlanner solves (with and without a deadline), its
    first plan_batch and a hand's first control tick fire no numba compile event of graspopt's and load no
    compiled function numba had not loaded already: the steps cover what they call, with the same types.
    A fresh process: in this one earlier tests have loaded everything already."""
    import subprocess
    import sys

    script = tmp_path / "after_compile.py"
    script.write_text(_AFTER_COMPILE_SCRIPT)
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    compiled, newly_loaded = run.stdout.strip().splitlines()[-2:]
    assert compiled == "[]", run.stdout
    assert newly_loaded == "[]", run.stdout
