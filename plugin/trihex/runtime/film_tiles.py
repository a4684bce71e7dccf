"""Projective film tiles (``tables/film_tiles.npz``): the film positions of film mode.

A tile of n points a cell is T x T cells (T = :func:`tile_side`) that wrap around; in every
cell both projections hold one point per 1/n stratum, and the tile is blue noise across the
cell borders (built by ``trihex_builder.film_tiles``). A film of W x H pixels takes one tile
per render: cell (i, j) of the film is tile cell ((i + o_x) mod T, (j + o_y) mod T) under a
random symmetry g of the square, and its points are moved by a uniform shift s in [0, 1)^2
and wrapped around the film. Because s is uniform, every point is exactly uniform over the
film, whatever the tile; each cell (a pixel shifted by s) keeps exactly n points.

=========  ============================================================================
Member     Contents
=========  ============================================================================
version    :data:`FILM_TILES_VERSION`
n{n}       (tiles, T * T, n, 2) uint16: the points of every cell (row-major), x then y,
           in 1/65536 of the cell (the sampler adds a uniform jitter inside that step)
=========  ============================================================================
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trihex.resources import tables_dir

FILM_TILES_VERSION = 1
#: The table's file in the tables directory.
FILE = "film_tiles.npz"


def tile_side(n: int) -> int:
    """T, even, with T^2 n near 4096 points a tile."""
    return max(2, 2 * int(round(32.0 / np.sqrt(n))))


@dataclass(frozen=True)
class Tiles:
    """The tiles of one count n: ``points`` (tiles, T * T, n, 2) uint16."""
    n: int
    side: int
    points: np.ndarray

    @property
    def count(self) -> int:
        return len(self.points)


@functools.lru_cache(maxsize=4)
def load_film_tiles(path: str | None = None) -> dict[int, Tiles]:
    """The tiles of every count in the table (default: the installed one); {} without it."""
    file = Path(path) if path is not None else tables_dir() / FILE
    if not file.exists():
        return {}
    with np.load(file) as z:
        if int(z["version"]) != FILM_TILES_VERSION:
            raise ValueError(f"{file}: film tile format {int(z['version'])}, expected "
                             f"{FILM_TILES_VERSION} (rebuild: trihex build film-tiles)")
        out = {}
        for key in z.files:
            if key.startswith("n"):
                pts = z[key]
                n = int(key[1:])
                out[n] = Tiles(n, int(round(np.sqrt(pts.shape[1]))), pts)
        return out


@dataclass(frozen=True)
class Draw:
    """One render's use of a tile: tile index, symmetry g (bit 0 transpose, bit 1 flip x,
    bit 2 flip y), cell offset and shift."""
    tile: int
    symmetry: int
    offset: tuple[int, int]
    shift: tuple[float, float]


def draw(tiles: Tiles, seed) -> Draw:
    """A render's draw for ``seed`` (an int or a sequence for ``numpy.random.SeedSequence``)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    t = int(rng.integers(tiles.count))
    g = int(rng.integers(8))
    o = rng.integers(tiles.side, size=2)
    s = rng.random(2)
    return Draw(t, g, (int(o[0]), int(o[1])), (float(s[0]), float(s[1])))


def transformed(tiles: Tiles, d: Draw) -> np.ndarray:
    """(T * T, n, 2) uint16: the draw's tile under its symmetry (cell (a, b) of the result
    is cell g^-1 (a, b) of the tile; a flip maps a coordinate q to 65535 - q, which with the
    sampler's uniform jitter inside the step is exactly 1 - u)."""
    t = tiles.side
    p = tiles.points[d.tile].reshape(t, t, tiles.n, 2)          # [row b, column a]
    if d.symmetry & 2:
        p = p[:, ::-1].copy()
        p[..., 0] = 65535 - p[..., 0]
    if d.symmetry & 4:
        p = p[::-1].copy()
        p[..., 1] = 65535 - p[..., 1]
    if d.symmetry & 1:
        p = p.transpose(1, 0, 2, 3)[..., ::-1]
    return np.ascontiguousarray(p.reshape(t * t, tiles.n, 2))


def quadrants(points: np.ndarray, shift: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """For (cells, n, 2) uint16 points moved by ``shift``: the quadrant of every point (bit
    0: it lies in the next pixel column, bit 1: the next row) and the (cells, 4) counts of
    every cell's quadrants."""
    thr = (1.0 - np.asarray(shift, np.float64)) * 65536.0 - 0.5
    quad = (points[..., 0] >= thr[0]).astype(np.int64) + 2 * (points[..., 1] >= thr[1])
    cells = quad.shape[0]
    key = np.arange(cells)[:, None] * 4 + quad                   # (cell, quadrant)
    counts = np.bincount(key.reshape(-1), minlength=cells * 4).reshape(cells, 4)
    return quad, counts


def tile_cell(i: np.ndarray, j: np.ndarray, d: Draw, side: int) -> np.ndarray:
    """Tile cell (row-major) of film cell (i, j)."""
    return ((j + d.offset[1]) % side) * side + (i + d.offset[0]) % side


def pixel_counts(counts: np.ndarray, d: Draw, side: int, width: int, height: int
                 ) -> np.ndarray:
    """(H, W) int32 points in every pixel: pixel (x, y) holds quadrant 3 of cell (x-1,
    y-1), 2 of (x, y-1), 1 of (x-1, y) and 0 of (x, y), around the film. Built from the
    tile's rows and columns (4 bytes a pixel a term, no per-pixel index arrays)."""
    c = counts.astype(np.int32).reshape(side, side, 4)          # [tile row, column, q]
    x, y = np.arange(width), np.arange(height)
    col, col_l = (x + d.offset[0]) % side, ((x - 1) % width + d.offset[0]) % side
    row, row_u = (y + d.offset[1]) % side, ((y - 1) % height + d.offset[1]) % side
    out = c[row_u][:, col_l, 3]
    out += c[row_u][:, col, 2]
    out += c[row][:, col_l, 1]
    out += c[row][:, col, 0]
    return out


def film_points(tiles: Tiles, d: Draw, width: int, height: int,
                jitter: np.ndarray | float = 0.5) -> np.ndarray:
    """(W H n, 2) float64 film points, lane order (cell row-major, then the cell's points),
    with ``jitter`` (scalar or (W H, n, 2)) inside the 1/65536 step. The host twin of the
    sampler's kernel."""
    t = tiles.side
    cell = np.arange(width * height)
    cx, cy = cell % width, cell // width
    p = transformed(tiles, d)[tile_cell(cx, cy, d, t)].astype(np.float64)
    uv = (p + jitter) / 65536.0
    x = (cx[:, None] + d.shift[0] + uv[..., 0]) % width
    y = (cy[:, None] + d.shift[1] + uv[..., 1]) % height
    return np.stack([x, y], -1).reshape(-1, 2)
