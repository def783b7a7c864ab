"""pytest fixtures shared by the tests (helpers: tests/helpers.py; random cases: graspopt.testing).

``python -m pytest`` runs the quick suite; ``python -m pytest --full`` adds the long batteries: the
tests marked ``long`` (near-limit loads, fuzzing, soaks, MuJoCo physics, the notebooks, the
benchmark, the documentation build, the code shapes).  ``python -m pytest --full -m long`` runs
those alone.
"""

from __future__ import annotations

import numpy as np
import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--full", action="store_true", default=False,
                     help="also run the long batteries (tests marked 'long'); the default is the quick suite")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--full"):
        return
    long = [item for item in items if item.get_closest_marker("long") is not None]
    if long:
        items[:] = [item for item in items if item.get_closest_marker("long") is None]
        config.hook.pytest_deselected(items=long)


def pytest_report_header(config: pytest.Config) -> str:
    if config.getoption("--full"):
        return "graspopt: the full suite (quick tests and the long batteries)"
    return "graspopt: the quick suite; `python -m pytest --full` adds the long batteries (tests marked 'long')"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
