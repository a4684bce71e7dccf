"""Shared fixtures: the committed tiling table and a seeded generator."""
from __future__ import annotations

import numpy as np
import pytest

from trihex.tiling import load_tiling


@pytest.fixture(scope="session")
def tiling():
    return load_tiling()


@pytest.fixture
def np_rng():
    return np.random.default_rng(12345)
