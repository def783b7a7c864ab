"""numba's ``njit`` and ``prange`` for graspopt's compiled kernels, and a notice while numba compiles them.

The first use of a compiled kernel after an install compiles it (the native solver and
``plan_batch``: about 100 s on a 2-core machine, ``python benchmarks/compile_time.py --clean``;
numba caches the result next to the sources, so later processes load it in well under a second).
So that a first call does not sit silent, graspopt watches numba's compile events
(``numba.core.event``, "numba:compile"; loading from the cache fires none) and, the first time
numba starts compiling one of graspopt's functions in a process:

- logs one ``INFO`` record on the ``graspopt`` logger (:data:`COMPILE_NOTICE`), and
- prints the same line once on stderr, unless the environment sets ``GRASPOPT_COMPILE_NOTICE=0``.

Each finished compile of a graspopt function is logged at ``DEBUG`` with its duration (s).
Every module that defines kernels imports ``njit`` from here, so the watch is in place before the
first of them can compile.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import Any

from numba import njit, prange
from numba.core import event

__all__ = ["COMPILE_NOTICE", "CompileWatch", "njit", "prange", "watch_compilation"]

logger = logging.getLogger("graspopt")

#: What graspopt logs (and prints once on stderr) when numba starts compiling its kernels.
COMPILE_NOTICE = ("graspopt: numba is compiling graspopt's kernels on their first use "
                  "(once per installation, cached afterwards; about 100 s on a 2-core machine; "
                  "run `graspopt compile` once after installing to do this up front)...")


def _is_graspopt(ev: Any) -> str:
    """The qualified name of the function an event compiles if it is graspopt's, else ''."""
    func = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
    module = str(getattr(func, "__module__", "") or "")
    if module.split(".")[0] != "graspopt":
        return ""
    return f"{module}.{getattr(func, '__qualname__', '?')}"


class CompileWatch(event.Listener):
    """numba compile-event listener: the notice once a process, a DEBUG record per compiled function."""

    def __init__(self) -> None:
        self.announced = False
        self._started: dict[str, float] = {}

    def on_start(self, ev: Any) -> None:
        name = _is_graspopt(ev)
        if not name:
            return
        self._started[name] = time.perf_counter()
        if not self.announced:
            self.announced = True
            logger.info(COMPILE_NOTICE)
            if os.environ.get("GRASPOPT_COMPILE_NOTICE", "1") != "0":
                print(COMPILE_NOTICE, file=sys.stderr, flush=True)

    def on_end(self, ev: Any) -> None:
        name = _is_graspopt(ev)
        if name and name in self._started:
            logger.debug("numba compiled %s in %.1f s", name, time.perf_counter() - self._started.pop(name))


_watch: CompileWatch | None = None


def watch_compilation() -> CompileWatch:
    """Register graspopt's :class:`CompileWatch` with numba (once a process; returns it)."""
    global _watch
    if _watch is None:
        _watch = CompileWatch()
        event.register("numba:compile", _watch)
    return _watch


watch_compilation()
