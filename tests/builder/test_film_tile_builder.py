"""The film tile builder (trihex_builder.film_tiles): stratified cells, blue noise across them."""
from __future__ import annotations

import numpy as np

from trihex_builder.film_tiles import SIGMA, build_tile, quantize


def _energy(local: np.ndarray, side: int, n: int) -> float:
    """Gaussian energy of the tile (around it), the optimizer's objective."""
    cells = np.arange(side * side)
    pts = (local + np.stack([cells % side, cells // side], -1)[:, None, :]).reshape(-1, 2)
    d = pts[:, None, :] - pts[None, :, :]
    d -= side * np.round(d / side)
    r2 = (d * d).sum(-1)
    np.fill_diagonal(r2, np.inf)
    return float(np.exp(-r2 / (2 * (SIGMA / np.sqrt(n)) ** 2)).sum())


def test01_every_cell_stratified_in_both_projections():
    for n, side in ((1, 4), (2, 4), (5, 4), (16, 4)):
        local = build_tile(n, seed=3, side=side, sweeps=4, relax_steps=3)
        assert local.shape == (side * side, n, 2)
        assert local.min() >= 0 and local.max() < 1
        for c in range(2):
            strata = np.sort(np.floor(local[..., c] * n).astype(int), axis=1)
            assert np.array_equal(strata, np.tile(np.arange(n), (side * side, 1)))
        q = quantize(local)
        assert q.dtype == np.uint16
        if n & (n - 1) == 0:              # strata on the 1/65536 steps: quantization keeps them
                assert np.array_equal(np.sort(q[..., 0].astype(int) * n >> 16, axis=1),
                                  np.tile(np.arange(n), (side * side, 1)))


def test02_deterministic_and_optimized():
    """A seed gives one tile; the swaps and the relaxation lower the Gaussian energy of the
    multi-jittered start across the cell borders."""
    a = build_tile(16, seed=1, side=4, sweeps=6, relax_steps=4)
    assert np.array_equal(a, build_tile(16, seed=1, side=4, sweeps=6, relax_steps=4))
    assert not np.array_equal(a, build_tile(16, seed=2, side=4, sweeps=6, relax_steps=4))
    start = build_tile(16, seed=1, side=4, sweeps=0, relax_steps=0)
    assert _energy(a, 4, 16) < 0.95 * _energy(start, 4, 16)
