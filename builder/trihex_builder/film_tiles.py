"""Projective film tiles: the film positions of the ``trihex`` sampler's film mode.

A tile is a T x T block of cells (pixels) that wraps around, with n points in every cell,
such that in every cell each 1D projection holds exactly one point per 1/n stratum (as
Mitsuba's ``multijitter``), and the whole tile is blue noise across the cell borders. The
sampler repeats one tile over the film, shifted by a uniform random vector and turned by a
random symmetry of the square per render (``trihex.runtime.film_tiles``).

Why: axis-aligned edges (walls, lights, windows) want stratified projections at pixel
scale, slanted edges and textures want 2D blue noise across pixel borders. The trihex film
set has the second and not the first, per-pixel multi-jittered sets the first and not the
second; moving a blue-noise set's points to their strata after the fact biases or unpairs
them (docs/results.md, film mode). The tile is optimized with both properties as
constraints and objective:

1. **Start:** every cell a correlated multi-jittered set of n points
   (``trihex.runtime.cmj``), held as x strata 0..n-1, the y stratum of each, and the offset
   of each coordinate inside its stratum.
2. **Swaps:** a swap exchanges the y strata of two points of a cell, which keeps both
   projections of the cell stratified. Cells are processed in the four classes of a 2 x 2
   colouring (two cells of a class never share a neighbour's points); at each step, for one
   stratum distance o <= 2 sqrt(n), the disjoint pairs (k, k + o) of every cell of the class
   are swapped where the Gaussian energy sum exp(-d^2 / 2 sigma^2) of the two points
   against the cell's 3 x 3 neighbourhood falls (sigma = ``SIGMA`` / sqrt(n) pixels,
   distances around the tile).
3. **Relaxation:** every point moves inside its two strata along the Gaussian force.

Probe (docs/results.md, "Film tiles"): on synthetic step edges under Mitsuba's Gaussian
filter at 16 spp, the film set's MSE / multijitter is 1.25 on axis-aligned and 0.70 on
slanted edges; the tile's 0.68 and 0.72.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from trihex.runtime.cmj import cmj_points
from trihex.runtime.film_tiles import FILM_TILES_VERSION, tile_side

#: Gaussian energy width in units of the point spacing 1 / sqrt(n) pixels.
SIGMA = 0.55
#: Swap sweeps (each stratum distance step proposes n / 2 swaps per cell; 2 steps a sweep).
SWEEPS = 40
#: Relaxation steps after the swaps, and their step length (in units of sigma^2 force).
RELAX_STEPS = 10
RELAX_STEP = 0.05
#: Tiles per sample count in the default table.
TILES = 4


def _neighbours(t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell columns, rows, the (T^2, 9) indices of each cell's 3 x 3 neighbourhood (around
    the tile) and the (9, 2) offsets of those neighbours."""
    cells = np.arange(t * t)
    cx, cy = cells % t, cells // t
    off = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    nb = ((cy[:, None] + off[:, 1]) % t) * t + (cx[:, None] + off[:, 0]) % t
    return cx, cy, nb, off


def _positions(ys: np.ndarray, jx: np.ndarray, jy: np.ndarray, n: int) -> np.ndarray:
    """(cells, n, 2) positions inside each cell: x stratum k holds the point k, whose y
    stratum is ys[c, k]; jx / jy are the offsets inside the x / y strata (jy indexed by the
    y stratum)."""
    x = (np.arange(n)[None, :] + jx) / n
    y = (ys + np.take_along_axis(jy, ys, 1)) / n
    return np.stack([x, y], -1)


def _around(local: np.ndarray, nb: np.ndarray, off: np.ndarray, cells: np.ndarray
            ) -> np.ndarray:
    """(len(cells), 9 n, 2): the points of each cell's 3 x 3 neighbourhood in the cell's
    frame (the cell's own points in block 4)."""
    around = local[nb[cells]] + off[None, :, None, :]
    return around.reshape(len(cells), -1, 2)


def _kernel(p: np.ndarray, around: np.ndarray, s2: float) -> np.ndarray:
    """exp(-|p - a|^2 / 2 s2) of every point p (c, m, 2) against its cell's neighbourhood
    (c, 9 n, 2): (c, m, 9 n)."""
    d = p[:, :, None, :] - around[:, None, :, :]
    return np.exp(-(d * d).sum(-1) / (2.0 * s2))


def _swap_step(ys, local, n, cells, nb, off, s2, o, start):
    """One swap step over the cells of a class: pairs (k, k + o) of x strata."""
    k = (np.arange(n) + start) % n
    a = k[(np.arange(n) % (2 * o)) < o]
    b = (a + o) % n
    hits = np.bincount(np.concatenate([a, b]), minlength=n)
    keep = (hits[a] == 1) & (hits[b] == 1)             # disjoint pairs only (the wrap)
    a, b = a[keep], b[keep]
    around = _around(local, nb, off, cells)
    pa, pb = local[cells][:, a], local[cells][:, b]
    qa, qb = pa.copy(), pb.copy()
    qa[..., 1], qb[..., 1] = pb[..., 1], pa[..., 1]
    own = np.arange(len(a))
    delta = np.zeros((len(cells), len(a)))
    for p, sign in ((pa, -1.0), (pb, -1.0), (qa, 1.0), (qb, 1.0)):
        w = _kernel(p, around, s2)
        w[:, own, 4 * n + a] = 0.0                     # the pair itself (its distance is
        w[:, own, 4 * n + b] = 0.0                     # the same before and after)
        delta += sign * w.sum(-1)
    ci, pi = np.nonzero(delta < 0.0)
    c, ka, kb = cells[ci], a[pi], b[pi]
    ys[c, ka], ys[c, kb] = ys[c, kb].copy(), ys[c, ka].copy()
    la, lb = local[c, ka, 1].copy(), local[c, kb, 1].copy()
    local[c, ka, 1], local[c, kb, 1] = lb, la


def _relax(ys, jx, jy, n, nb, off, s2, steps: int, step: float):
    """Move every point inside its x and y strata along the Gaussian force."""
    cells = np.arange(len(ys))
    for _ in range(steps):
        local = _positions(ys, jx, jy, n)
        around = _around(local, nb, off, cells)
        d = local[:, :, None, :] - around[:, None, :, :]
        r2 = (d * d).sum(-1)
        w = np.exp(-r2 / (2.0 * s2))
        w[r2 == 0.0] = 0.0                             # the point itself
        force = (w[..., None] * d).sum(2) * (step / (n * s2))   # spacing^2 = 1 / n
        jx = np.clip(jx + force[..., 0] * n, 0.0, 1.0 - 1e-9)
        fy = np.zeros_like(jy)
        np.put_along_axis(fy, ys, force[..., 1] * n, 1)
        jy = np.clip(jy + fy, 0.0, 1.0 - 1e-9)
    return jx, jy


def build_tile(n: int, seed: int, side: int | None = None, sweeps: int = SWEEPS,
               relax_steps: int = RELAX_STEPS) -> np.ndarray:
    """(T * T, n, 2) float64 positions inside each cell (row-major cells) of one tile of
    ``side`` T cells (default ``tile_side(n)``) and n points a cell; see the module docs."""
    t = tile_side(n) if side is None else int(side)
    if t < 2 or t % 2:
        raise ValueError(f"a film tile needs an even side >= 2 (got {t})")
    rng = np.random.default_rng([int(seed), int(n), t, 0xF117])
    cells = t * t
    pts = cmj_points(n, cells, rng)                       # (cells, n, 2) in [0, 1)^2
    rx = np.argsort(np.argsort(pts[..., 0], 1), 1)
    ry = np.argsort(np.argsort(pts[..., 1], 1), 1)
    ys = np.empty((cells, n), np.int64)
    np.put_along_axis(ys, rx, ry, 1)
    jx = np.empty((cells, n))
    jy = np.empty((cells, n))
    np.put_along_axis(jx, rx, pts[..., 0] * n - rx, 1)
    np.put_along_axis(jy, ry, pts[..., 1] * n - ry, 1)
    jx, jy = np.clip(jx, 0.0, 1.0 - 1e-9), np.clip(jy, 0.0, 1.0 - 1e-9)
    cx, cy, nb, off = _neighbours(t)
    s2 = (SIGMA / np.sqrt(n)) ** 2
    classes = [np.flatnonzero((cx % 2 == i) & (cy % 2 == j)) for i in (0, 1) for j in (0, 1)]
    win = max(2, int(2 * np.sqrt(n)))
    local = _positions(ys, jx, jy, n)
    if n > 1:
        for _ in range(2 * sweeps):
            for cl in classes:
                o = int(rng.integers(1, min(win, n - 1) + 1))
                _swap_step(ys, local, n, cl, nb, off, s2, o,
                           int(rng.integers(2 * o)))
    jx, jy = _relax(ys, jx, jy, n, nb, off, s2, relax_steps, RELAX_STEP)
    return _positions(ys, jx, jy, n)


def quantize(local: np.ndarray) -> np.ndarray:
    """(..., n, 2) positions in [0, 1) -> uint16 in 1/65536 of the cell."""
    return np.minimum(np.floor(local * 65536.0), 65535).astype(np.uint16)


def build_film_tiles(counts: Iterable[int], tiles: int = TILES, seed: int = 0,
                     progress: Callable[[int], None] | None = None) -> dict[str, np.ndarray]:
    """The table's arrays: ``n{n}`` (tiles, T * T, n, 2) uint16 for every count, and the
    format version."""
    out: dict[str, np.ndarray] = {"version": np.array(FILM_TILES_VERSION)}
    for n in counts:
        out[f"n{int(n)}"] = np.stack([quantize(build_tile(int(n), seed + k))
                                      for k in range(tiles)])
        if progress is not None:
            progress(int(n))
    return out


#: Counts of the default table: film mode's powers of two (other counts use the trihex
#: film set).
DEFAULT_COUNTS = (1, 2, 4, 8, 16, 32, 64, 128, 256)


def write_film_tiles(out, counts: Iterable[int] = DEFAULT_COUNTS, tiles: int = TILES,
                     seed: int = 0, progress: bool = True) -> dict:
    """Build the table and write it to ``out`` (through a temp file); a short report."""
    import time

    from tqdm import tqdm

    from trihex.fileio import write_with
    counts = [int(n) for n in counts]
    t0 = time.perf_counter()
    bar = tqdm(total=len(counts), desc="film tiles", unit="count", disable=not progress)
    arrays = build_film_tiles(counts, tiles, seed, lambda n: bar.update(1))
    bar.close()
    write_with(out, lambda tmp: np.savez(tmp, **arrays))
    return {"counts": counts, "tiles": tiles, "seed": seed,
            "sides": {n: tile_side(n) for n in counts},
            "seconds": round(time.perf_counter() - t0, 1)}
