"""Stratified samples of a per-lane set size (``trihex.plugins.strata``): the permutation,
exact 1D strata, (0, m, 2)-nets at powers of two, for any per-lane count."""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

from helpers import llvm_only  # noqa: E402

COUNTS = np.array([1, 2, 3, 5, 7, 16, 33, 64, 100, 257])


def _lanes():
    pix = np.repeat(np.arange(len(COUNTS)), COUNTS)
    start = np.concatenate([[0], np.cumsum(COUNTS)])
    return pix, np.arange(len(pix)) - start[pix], COUNTS[pix], start


@llvm_only
def test01_per_lane_permutation_and_strata(llvm):
    from trihex.plugins import strata
    pix, rank, n, start = _lanes()
    key = llvm.sample_tea_32(llvm.UInt32(pix), llvm.UInt32(7))[0]
    r, c = llvm.UInt32(rank), llvm.UInt32(n)
    j = strata.permute(r, c, key).numpy()
    u = strata.sample_1d(r, c, key).numpy()
    p = strata.sample_2d(r, c, key)
    x, y = p.x.numpy(), p.y.numpy()
    for q, m in enumerate(COUNTS):
        sl = slice(start[q], start[q + 1])
        assert sorted(j[sl]) == list(range(m))                  # a bijection of 0 .. m - 1
        assert sorted(np.floor(u[sl] * m).astype(int)) == list(range(m))   # one per stratum
        if m in (16, 64):                                       # (0, log2 m, 2)-nets
            for cols in (1, 2, 4, 8, 16, 64):
                rows = m // cols
                if rows == 0:
                    continue
                cell = np.floor(x[sl] * cols).astype(int) * rows + np.floor(y[sl] * rows).astype(int)
                assert len(set(cell)) == m, (m, cols)
    assert (0 <= x).all() and (x < 1).all() and (0 <= y).all() and (y < 1).all()


@llvm_only
def test02_samples_are_uniform_over_keys(llvm):
    """Every point is uniform: the mean of a pixel's 5-point set over many keys is 1/2."""
    from trihex.plugins import strata
    k = 20000
    rank = np.tile(np.arange(5), k)
    key = llvm.sample_tea_32(llvm.UInt32(np.repeat(np.arange(k), 5)), llvm.UInt32(3))[0]
    p = strata.sample_2d(llvm.UInt32(rank), llvm.UInt32(np.full(5 * k, 5)), key)
    for v in (p.x.numpy(), p.y.numpy()):
        per_rank = v.reshape(k, 5).mean(axis=0)
        assert np.abs(per_rank - 0.5).max() < 4 * np.sqrt(1 / 12 / k)


@llvm_only
def test03_unaffected_by_an_earlier_scalar_variant(llvm, scalar):
    """Mitsuba's ``mi`` alias keeps the variant a function was first looked up in: strata
    uses Dr.Jit operations only."""
    from helpers import use_variant
    from trihex.plugins import strata
    scalar.radical_inverse_2(3, 0)
    mi_llvm = use_variant("llvm_ad_rgb")
    p = strata.sample_2d(mi_llvm.UInt32([0, 1]), mi_llvm.UInt32([2, 2]), mi_llvm.UInt32([5, 5]))
    assert sorted(np.floor(p.x.numpy() * 2).astype(int)) == [0, 1]
