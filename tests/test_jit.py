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
