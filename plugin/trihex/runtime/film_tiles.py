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

    def words(self) -> np.ndarray:
        """(tiles * T * T * n,) uint32: x | y << 16 of every point, cells row-major."""
        p = self.points.astype(np.uint32)
        return np.ascontiguousarray((p[..., 0] | (p[..., 1] << 16)).reshape(-1))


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


def quadrants(points: np.ndarray, shift: tuple[float, float]) -> tuple[np.ndarray, np.ndarray,
                                                                        np.ndarray]:
    """For (cells, n, 2) uint16 points moved by ``shift``: the quadrant of every point (bit
    0: it lies in the next pixel column, bit 1: the next row), its rank among its cell's
    points of that quadrant, and the (cells, 4) counts of every cell's quadrants."""
    thr = (1.0 - np.asarray(shift, np.float64)) * 65536.0 - 0.5
    quad = (points[..., 0] >= thr[0]).astype(np.int64) + 2 * (points[..., 1] >= thr[1])
    cells, n = quad.shape
    key = np.arange(cells)[:, None] * 4 + quad                   # (cell, quadrant)
    order = np.argsort(key, axis=None, kind="stable")
    flat = key.reshape(-1)[order]
    first = np.searchsorted(flat, flat, side="left")
    rank = np.empty(cells * n, np.int64)
    rank[order] = np.arange(cells * n) - first
    counts = np.bincount(key.reshape(-1), minlength=cells * 4).reshape(cells, 4)
    return quad, rank.reshape(cells, n), counts


def tile_cell(i: np.ndarray, j: np.ndarray, d: Draw, side: int) -> np.ndarray:
    """Tile cell (row-major) of film cell (i, j)."""
    return ((j + d.offset[1]) % side) * side + (i + d.offset[0]) % side


def pixel_counts(counts: np.ndarray, d: Draw, side: int, width: int, height: int,
                 xs: np.ndarray | None = None, ys: np.ndarray | None = None) -> np.ndarray:
    """(H, W) points in every pixel (or in pixels ``ys`` x ``xs``): pixel (x, y) holds
    quadrant 3 of cell (x-1, y-1), 2 of (x, y-1), 1 of (x-1, y) and 0 of (x, y), around
    the film."""
    xs = np.arange(width) if xs is None else xs
    ys = np.arange(height) if ys is None else ys
    y, x = np.meshgrid(ys, xs, indexing="ij")
    xl, yu = (x - 1) % width, (y - 1) % height
    return (counts[tile_cell(xl, yu, d, side), 3] + counts[tile_cell(x, yu, d, side), 2]
            + counts[tile_cell(xl, y, d, side), 1] + counts[tile_cell(x, y, d, side), 0])


def count_range(counts: np.ndarray, d: Draw, side: int, width: int, height: int
                ) -> tuple[int, int]:
    """The least and largest pixel count over the film, from the pixels 0 .. T of each axis
    (pixel 0 reads the film's last cell; pixels 1 .. T every residue of the tile)."""
    c = pixel_counts(counts, d, side, width, height, np.arange(min(width, side + 1)),
                     np.arange(min(height, side + 1)))
    return int(c.min()), int(c.max())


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
