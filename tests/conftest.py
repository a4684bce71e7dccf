"""Shared fixtures: the committed tiling table, a seeded generator, Mitsuba variants."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import HAS_LLVM, VARIANTS, use_variant
from trihex.runtime.tiling import load_tiling


@pytest.fixture(scope="session")
def tiling():
    return load_tiling()


@pytest.fixture
def np_rng():
    return np.random.default_rng(12345)


@pytest.fixture(params=VARIANTS)
def variant(request) -> str:
    """Each Mitsuba variant of the suite (scalar_rgb, llvm_ad_rgb), plugins registered."""
    pytest.importorskip("mitsuba")
    use_variant(request.param)
    return request.param


@pytest.fixture
def llvm():
    """``mi`` with llvm_ad_rgb active and the trihex plugins registered."""
    pytest.importorskip("mitsuba")
    if not HAS_LLVM:
        pytest.skip("needs LLVM 19: run through `make test`")
    return use_variant("llvm_ad_rgb")


@pytest.fixture
def scalar():
    """``mi`` with scalar_rgb active and the trihex plugins registered."""
    pytest.importorskip("mitsuba")
    return use_variant("scalar_rgb")
