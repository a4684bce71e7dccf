"""Strata sets of any size for the sampler's later dimensions in film mode.

Every pixel of film mode holds its own count n_q, and Mitsuba's ``permute_kensler`` takes
one size per call, so the sets come from a bank: ``strata_bank(n)`` holds sets of exactly n
points as integer strata, every set one point per 1/n stratum of each projection. The
sampler randomizes a set per pixel and dimension by three uniform cyclic shifts, of the
point that each rank reads and of the x and y sub-strata inside the grid of ``shift_grid``,
and a fresh jitter (``trihex.plugins.sampler``): the set keeps its structure, and every
point is uniform (to the shifts' 24 bits: within n / 2^24).

* n with a square-ish factorization m x k (k <= 2 m, ``cmj_grid``): correlated
  multi-jittered sets (Kensler 2013) with Kensler's hashed permutations, as Mitsuba's
  ``multijitter``. On power-of-two sides the hash reaches only a few, well-spread
  permutations (2 of the 6 cyclic classes of 4), which give 0.82x the variance of
  uniformly random ones on smooth 2D integrands at n = 16 (0.94x at 64). The shifts keep
  that family: a shift of the sub-strata is one of the hash's own, while shifting the
  columns (or a plain toroidal shift, which also splits cells at the square's edge) would
  leave it.
* Other n (primes, 2 x 7, 4 x 17, ...): CMJ (Kensler's permutations too) on the
  near-square grid m x ceil(n / m) with a random subset of n cells, latinized by rank (x and y strata by the order of the
  coordinates), which keeps its 2D arrangement; its grid is (1, n): the shifts move it
  cyclically in x only. Rank-1
  lattices do better on smooth and edge test integrands (``trihex study stratasets``)
  but worse in renders, and are not used (docs/results.md).

``cmj_points`` is one CMJ pattern on the host (also the film tile builder's start).
"""
from __future__ import annotations

import numpy as np

#: Largest rows / columns ratio of an exact grid before the near-square grid is used.
MAX_ASPECT = 2
#: Sets per size in film mode's banks: the bank's sets sample Kensler's family of
#: permutations, and with 64 of them the variance on smooth integrands missed
#: multijitter's by 1.9 % at n = 64 (0.994 with 256, 1.001 with 1024; docs/results.md).
#: At most 256: the kernel picks the set by a hash's low 8 bits, a shift by its top 24.
BANK_SETS = 256
#: TEA rounds of the samplers' hashes keyed by counters (pixel, dimension, rank, sample
#: index; ``trihex.plugins.sampler``, ``trihex.plugins.strata``). With Mitsuba's default of
#: 4, neighbouring pixels' hashes correlate (0.44 for the first word of (pixel + key,
#: dimension)) and so do a pixel's jitters (0.09-0.46); from 5 rounds on none is above
#: the test's noise (results, "Box filter (per-pixel mode)").
TEA_ROUNDS = 5


def cmj_grid(n: int) -> tuple[int, int]:
    """(columns m, rows n / m) of the most square exact factorization of n (m <= rows)."""
    m = int(np.sqrt(n))
    while n % m:
        m -= 1
    return m, n // m


def has_grid(n: int) -> bool:
    """Whether n points make CMJ on an exact grid (rows <= MAX_ASPECT columns), else on the
    near-square grid ``near_square(n)`` with n of its cells."""
    cols, rows = cmj_grid(n)
    return rows <= MAX_ASPECT * cols


def near_square(n: int) -> tuple[int, int]:
    """(columns, rows) of the near-square grid with at least n cells."""
    cols = int(np.sqrt(n))
    return cols, -(-n // cols)


def shift_grid(n: int) -> tuple[int, int]:
    """(columns, rows) of the grid that film mode's shifts keep in a bank set of n points:
    ``cmj_grid(n)`` where the set is CMJ on it, else (1, n), where the same arithmetic is a
    cyclic shift in x."""
    return cmj_grid(n) if has_grid(n) else (1, n)


def kensler_permute(i: np.ndarray, n: int, key: np.ndarray) -> np.ndarray:
    """Kensler's hashed permutation of 0 .. n - 1 (2013, Sec. 3, the function of Mitsuba's
    ``permute_kensler``), element-wise on uint32 arrays ``i`` < n and ``key``: the hash on
    the next power of two, repeated while the value is >= n, then a cyclic shift by key."""
    m32 = np.uint64(0xFFFFFFFF)
    key = np.asarray(key, np.uint64) & m32
    w = n - 1
    for s in (1, 2, 4, 8, 16):
        w |= w >> s
    w = np.uint64(w)

    def mul(v, c):
        return (v * np.uint64(c)) & m32

    def body(v):
        v = mul(v ^ key, 0xE170893D) ^ (key >> np.uint64(16))
        v ^= (v & w) >> np.uint64(4)
        v = mul(v ^ (key >> np.uint64(8)), 0x0929EB3F) ^ (key >> np.uint64(23))
        v ^= (v & w) >> np.uint64(1)
        v = mul((v * (np.uint64(1) | key >> np.uint64(27))) & m32, 0x6935FA69)
        v ^= (v & w) >> np.uint64(11)
        v = mul(v, 0x74DCB303)
        v ^= (v & w) >> np.uint64(2)
        v = mul(v, 0x9E501CC3)
        v ^= (v & w) >> np.uint64(2)
        v = mul(v, 0xC860A3DF) & w
        return v ^ (v >> np.uint64(5))

    v = body(np.asarray(i, np.uint64) & m32)
    while (v >= n).any():
        v = np.where(v >= n, body(v), v)
    return ((v + key) % np.uint64(n)).astype(np.int64)


def _grid_points(rng: np.random.Generator, sets: int, cols: int, rows: int) -> np.ndarray:
    """(sets, cols * rows, 2) CMJ patterns on a cols x rows grid (Kensler 2013): cell
    (i, j) holds x = (i + (pi_r(j) + u) / rows) / cols, y = (j + (pi_c(i) + v) / cols) / rows,
    pi_r, pi_c one uniformly random permutation each per set (correlated across the
    cells)."""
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
    random order, with uniformly random permutations (see the module docs for sizes
    without a square-ish factorization)."""
    if has_grid(n):
        pts = _grid_points(rng, sets, *cmj_grid(n))
    else:
        cols, rows = near_square(n)
        full = _grid_points(rng, sets, cols, rows)
        keep = np.argsort(rng.random((sets, cols * rows)), axis=1)[:, :n]
        pts = np.take_along_axis(full, keep[..., None], axis=1)
    order = np.argsort(rng.random((sets, n)), axis=1)
    return np.take_along_axis(pts, order[..., None], axis=1)


def strata_bank(n: int, sets: int, seed: int) -> np.ndarray:
    """(sets, n, 2) float32 integer strata 0 .. n - 1: every set's x strata and its y strata
    are each a permutation of 0 .. n - 1 (its CMJ points latinized by rank; module docs)."""
    rng = np.random.default_rng([int(seed), int(n), 0xC3A1])
    exact = has_grid(n)
    cols, rows = cmj_grid(n) if exact else near_square(n)
    keys = rng.integers(0, 1 << 32, size=(sets, 2), dtype=np.uint64)
    pr = kensler_permute(np.arange(rows)[None], rows, keys[:, :1])       # x sub-strata by row
    pc = kensler_permute(np.arange(cols)[None], cols, keys[:, 1:])       # y sub-strata by column
    i, j = np.tile(np.arange(cols), rows), np.repeat(np.arange(rows), cols)
    xs, ys = i * rows + pr[:, j], j * cols + pc[:, i]          # strata of the full grid
    if exact:
        return np.stack([xs, ys], axis=-1).astype(np.float32)
    keep = np.argsort(rng.random((sets, cols * rows)), axis=1)[:, :n]  # n random cells
    out = []
    for full in (xs, ys):                  # latinize: a kept cell's rank among the kept
        s = np.take_along_axis(full, keep, axis=1)
        hit = np.zeros_like(full)
        np.put_along_axis(hit, s, 1, axis=1)
        out.append(np.take_along_axis(np.cumsum(hit, axis=1) - 1, s, axis=1))
    return np.stack(out, axis=-1).astype(np.float32)
