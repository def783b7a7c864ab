"""pytest fixtures shared by the tests (helpers: tests/helpers.py; random cases: graspopt.testing)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
