"""Correlated multi-jittered sets (Kensler 2013) of any size, for the sampler's later dimensions.

``cmj_grid(n)`` is the grid of an exactly n-point CMJ set (m columns by n / m rows, the
most square exact factorization), ``cmj_points`` one pattern of it on the host, and
``strata_bank`` a bank of sets of exactly n points whose two projections each hold exactly
one point per 1/n stratum, as integer strata: the sampler's film mode randomizes them per
pixel and dimension by cyclic stratum shifts and a fresh jitter (``trihex.plugins.sampler``).

Why a bank and not Kensler's formula in the render kernel: in film mode every pixel holds
its own count n_q, and Mitsuba's ``permute_kensler`` takes one size per call. A bank set of
n points is CMJ on the exact grid when n has a factorization with rows <= 2 columns, else
CMJ on the nearest square grid m x k >= n with a random subset of n cells, latinized by rank
(x and y strata by the order of the coordinates), which keeps its 2D arrangement.
"""
from __future__ import annotations

import numpy as np

#: Largest rows / columns ratio of an exact grid before the near-square grid is used.
MAX_ASPECT = 2


def cmj_grid(n: int) -> tuple[int, int]:
    """(columns m, rows n / m) of the most square exact factorization of n (m <= rows)."""
    m = int(np.sqrt(n))
    while n % m:
        m -= 1
    return m, n // m


def _grid_points(rng: np.random.Generator, sets: int, cols: int, rows: int) -> np.ndarray:
    """(sets, cols * rows, 2) CMJ patterns on a cols x rows grid (Kensler 2013): cell
    (i, j) holds x = (i + (pi_r(j) + u) / rows) / cols, y = (j + (pi_c(i) + v) / cols) / rows,
    pi_r, pi_c one random permutation each per set (correlated across the cells)."""
    i = np.tile(np.arange(cols), rows)
    j = np.repeat(np.arange(rows), cols)
    pr = np.argsort(rng.random((sets, rows)), axis=1)
    pc = np.argsort(rng.random((sets, cols)), axis=1)
    jit = rng.random((sets, cols * rows, 2))
    x = (i + (pr[:, j] + jit[..., 0]) / rows) / cols
    y = (j + (pc[:, i] + jit[..., 1]) / cols) / rows
    return np.stack([x, y], axis=-1)


def cmj_points(n: int, sets: int, rng: np.random.Generator) -> np.ndarray:
    """(sets, n, 2) float64 CMJ sets of exactly n points in [0, 1)^2, each set's points in a
    random order (see the module docs for sizes without a square-ish factorization)."""
    cols, rows = cmj_grid(n)
    if rows <= MAX_ASPECT * cols:
        pts = _grid_points(rng, sets, cols, rows)
    else:
        cols = int(np.sqrt(n))
        rows = -(-n // cols)
        full = _grid_points(rng, sets, cols, rows)
        keep = np.argsort(rng.random((sets, cols * rows)), axis=1)[:, :n]
        pts = np.take_along_axis(full, keep[..., None], axis=1)
    order = np.argsort(rng.random((sets, n)), axis=1)
    return np.take_along_axis(pts, order[..., None], axis=1)


def strata_bank(n: int, sets: int, seed: int) -> np.ndarray:
    """(sets, n, 2) float32 integer strata 0 .. n - 1: every set's x strata and its y strata
    are each a permutation of 0 .. n - 1 (its CMJ points latinized by rank)."""
    rng = np.random.default_rng([int(seed), int(n), 0xC3A1])
    pts = cmj_points(n, sets, rng)
    ranks = np.argsort(np.argsort(pts, axis=1), axis=1)
    return ranks.astype(np.float32)
