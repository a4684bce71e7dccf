"""Uniform sets built on a Dr.Jit backend (trihex.runtime.jit): the numpy path's bits."""
import numpy as np
import pytest

from helpers import llvm_only
from trihex.errors import TrihexError
from trihex.runtime.lut import load_lut
from trihex.runtime.uniform import sample_uniform
from trihex.sampling import sample

pytestmark = llvm_only


def _np(points) -> np.ndarray:
    return np.stack([np.array(points[0]), np.array(points[1])], axis=-1)


@pytest.mark.parametrize("table", ["blue", "blue-type", "step"])
def test01_same_bits_as_numpy(table):
    """Every size regime (tiny: unscaled table; large: scaled), two seeds, three tables."""
    lut = load_lut(table)
    for n in (1, 5, 37, 600, 5000, 200_000):
        for seed in (0, 11):
            a = sample_uniform(n, lut, seed)
            b = _np(sample_uniform(n, lut, seed, backend="llvm"))
            assert b.dtype == np.float64 and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def test02_without_the_small_table_the_host_gathers(monkeypatch):
    """Parents that read columns outside the two-column table (here: no such table) are
    gathered on the host and copied over: the same points; the kernel runs otherwise."""
    from trihex.runtime import jit
    from trihex.runtime.lut import Lut
    kernel = []
    real = jit.kept_points
    monkeypatch.setattr(jit, "kept_points", lambda *a: kernel.append(1) or real(*a))
    lut = load_lut("blue")
    sample_uniform(40_000, lut, 4, backend="llvm")
    assert kernel == [1]
    monkeypatch.setattr(Lut, "column_table", lambda self, rules, lo, hi: None)
    for n in (300, 40_000):
        a = sample_uniform(n, lut, 4)
        b = _np(sample_uniform(n, lut, 4, backend="llvm"))
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
    assert kernel == [1]


def test03_public_api():
    import drjit as dr
    pts = sample(1000, seed=2, backend="llvm")
    assert type(pts).__module__.startswith("drjit.llvm") and dr.width(pts) == 1000
    assert np.array_equal(_np(pts), sample(1000, seed=2))
    ada = sample(2000, seed=3, density=lambda xy: 0.1 + xy[:, 0], backend="llvm")
    assert np.array_equal(_np(ada), sample(2000, seed=3, density=lambda xy: 0.1 + xy[:, 0]))
    with pytest.raises(TrihexError, match="unknown backend 'vulkan'"):
        sample(10, backend="vulkan")
    with pytest.raises(ValueError, match="numpy-only"):
        sample_uniform(10, load_lut("blue"), 0, entries=True, backend="llvm")
