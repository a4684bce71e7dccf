"""Light pools of ``trihex_envmap``: a map's sampling density, its exact warp, and the sets.

Everything here is numpy on the CPU; ``trihex.plugins.envmap`` uploads the result.

* The **density** lives on the equal-area square (s, t) = (phi / 2 pi, (1 - cos theta) / 2),
  where the uniform measure on the sphere is the uniform measure on the square: it is
  piecewise constant on an R x C grid of cells (the texels, at least 128 x 256), each holding the mean of envmap's bilinear
  luminance over the cell (with a floor where the mean vanishes but the interpolant does
  not, so every direction with radiance keeps a positive density). ``p(s, t)`` is it
  divided by its mean; the solid-angle pdf is p / 4 pi.
* The **warp** T maps the uniform square onto p exactly (rows by their marginal CDF, then
  the column within the row; linear inside a cell), and T^-1 is exact too. For a point set
  with intensity S p, x -> T(T^-1(x) + delta mod 1) keeps the intensity S p for every shift
  delta: the emitter shifts each pool set by a fresh delta per pixel and render, so a
  finite pool still converges to the true integral.
* A **pool** holds ``sets`` placements of the exact-intensity adaptive sampler
  (``trihex.runtime.adaptive_exact``) with expected count S on that density. Averaged over
  shifts, a set with n points estimates n / S times the integral; its weights are scaled by
  S / (the pool's mean n), so over uniformly chosen sets the finite pool is unbiased.
"""
from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass, fields

import numpy as np

from trihex.errors import TrihexError
from trihex.runtime.density import LUMINANCE

COUNTS = ("exact", "fixed")
#: Floor of a cell's density, relative to the largest texel it reads, where its sampled mean
#: vanishes although the interpolant does not (support is kept; the weight stays bounded).
SUPPORT_FLOOR = 1e-3
#: Fewest cells (rows, columns) of the density: small maps get finer cells than texels, so
#: that the piecewise-constant density follows their bilinear radiance closely.
MIN_GRID = (128, 256)
_CACHE: dict[tuple, "LightPool"] = {}
_CACHE_SIZE = 32
#: Version of the pool a configuration gives (part of its disk-cache key): bump it whenever
#: the pools change.
POOL_VERSION = 1


def map_luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W) luminance of an (H, W), (H, W, 1) or (H, W, C >= 3) map (negative values clamp
    to zero); a one-row map is repeated so that rows reach both poles."""
    a = np.maximum(np.asarray(rgb, np.float64), 0.0)
    if a.ndim == 3:
        a = a[..., :3] @ LUMINANCE if a.shape[-1] >= 3 else a[..., 0]
    if a.ndim != 2 or a.size == 0:
        raise TrihexError(f"environment map has shape {np.shape(rgb)}; expected (H, W) or "
                          "(H, W, channels)")
    return np.repeat(a, 2, axis=0) if a.shape[0] < 2 else a


def mis_compensate(lum: np.ndarray) -> np.ndarray:
    """envmap's ``mis_compensation`` (Karlik et al. 2019): luminance minus its mean texel
    value, clamped at zero; off for near-constant maps (mean - min <= 1 % of the mean)."""
    offset = float(lum.mean())
    if offset - float(lum.min()) <= 0.01 * offset:
        return lum
    return np.maximum(lum - offset, 0.0)


def bilinear(values: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """envmap's interpolation of texel values (H, W) at (M, 2) lat-long points (u periodic,
    texel x centred at u = (x + 1/2) / W; v = y / (H - 1), rows align with the poles)."""
    h, w = values.shape
    x0, x1, tx = _axis_weights(uv[:, 0] * w - 0.5, w, periodic=True)
    y0, y1, ty = _axis_weights(uv[:, 1] * (h - 1), h, periodic=False)
    top = values[y0, x0] * (1 - tx) + values[y0, x1] * tx
    bot = values[y1, x0] * (1 - tx) + values[y1, x1] * tx
    return top * (1 - ty) + bot * ty


def _axis_weights(coord: np.ndarray, size: int, periodic: bool) -> tuple[np.ndarray, ...]:
    """``bilinear``'s weights along one axis at texel coordinates ``coord`` (any shape): the
    lower texel index, the upper one and the upper weight."""
    if periodic:
        lo = np.floor(coord)
        t = coord - lo
        lo = lo.astype(np.int64) % size
        return lo, (lo + 1) % size, t
    coord = np.clip(coord, 0, size - 1)
    lo = np.minimum(np.floor(coord), size - 2)
    return lo.astype(np.int64), lo.astype(np.int64) + 1, coord - lo


def polar_v(t: np.ndarray) -> np.ndarray:
    """Equal-area t = (1 - cos theta) / 2 -> lat-long v = theta / pi."""
    return np.arccos(np.clip(1 - 2 * t, -1, 1)) / np.pi


def latlong(st: np.ndarray) -> np.ndarray:
    """Equal-area (s, t) = (phi / 2 pi, (1 - cos theta) / 2) -> lat-long (u, v)."""
    return np.stack([st[:, 0], polar_v(st[:, 1])], axis=-1)


def _span_max(values: np.ndarray, lo: np.ndarray, hi: np.ndarray, wrap: bool) -> np.ndarray:
    """Max of values[lo[i]..hi[i]] along axis 0 for every i (indices modulo the length if
    ``wrap``); one pass per distinct span length (a few), not one per index."""
    n = len(values)
    out = np.empty((len(lo),) + values.shape[1:])
    for span in np.unique(hi - lo):
        sel = (hi - lo) == span
        acc = values[lo[sel] % n if wrap else lo[sel]]
        for k in range(1, span + 1):
            acc = np.maximum(acc, values[(lo[sel] + k) % n if wrap else lo[sel] + k])
        out[sel] = acc
    return out


def _cell_bound(lum: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """(rows, cols): the largest texel envmap's interpolant reads inside each cell."""
    h, w = lum.shape
    edges = np.arccos(np.clip(1 - 2 * np.arange(rows + 1) / rows, -1, 1)) / np.pi * (h - 1)
    lo = np.floor(edges[:-1]).astype(np.int64)
    hi = np.minimum(np.floor(edges[1:]).astype(np.int64) + 1, h - 1)
    by_row = _span_max(lum, lo, hi, wrap=False)                        # (rows, W)
    x = np.arange(cols + 1) / cols * w - 0.5                            # texel coordinates
    lo = np.floor(x[:-1]).astype(np.int64)
    hi = np.floor(x[1:]).astype(np.int64) + 1
    return _span_max(by_row.T, lo, hi, wrap=True).T


def grid_shape(lum: np.ndarray) -> tuple[int, int]:
    """Cells of the sampling density: the map's texels, at least MIN_GRID."""
    h, w = lum.shape
    return max(h, MIN_GRID[0]), max(w, MIN_GRID[1])


def _axis_mean(values: np.ndarray, lo: np.ndarray, hi: np.ndarray, t: np.ndarray,
               axis: int) -> np.ndarray:
    """Mean over k sub-samples of the linear interpolation of ``values`` along ``axis`` at
    (M, k) weights (``_axis_weights``): that axis of ``values`` becomes M long."""
    out = 0.0
    for a in range(lo.shape[1]):
        tw = np.expand_dims(t[:, a], 1 - axis)
        out = out + (np.take(values, lo[:, a], axis=axis) * (1 - tw)
                     + np.take(values, hi[:, a], axis=axis) * tw)
    return out / lo.shape[1]


def cell_density(lum: np.ndarray, supersample: int | None = None,
                 shape: tuple[int, int] | None = None) -> np.ndarray:
    """(R, C) piecewise-constant sampling density on the equal-area square (default shape:
    ``grid_shape``): the mean of the bilinear luminance over each cell (``supersample``^2
    midpoints), floored where the mean vanishes but the interpolant does not.

    The midpoints form a product grid and ``latlong`` maps s and t separately, so the mean
    is separable: interpolated and averaged along u (columns), then along v (rows) with
    ``bilinear``'s weights (``_axis_weights``): the same values as ``bilinear`` at every
    midpoint, summed in another order.
    """
    h, w = lum.shape
    rows, cols = shape or grid_shape(lum)
    k = supersample or (4 if rows * cols <= 1 << 20 else 2)
    g = (np.arange(k) + 0.5) / k
    s = (np.arange(cols)[:, None] + g[None, :]) / cols                      # (C, k)
    t = (np.arange(rows)[:, None] + g[None, :]) / rows                      # (R, k)
    v = polar_v(t)
    x_lo, x_hi, tx = _axis_weights(s * w - 0.5, w, periodic=True)
    y_lo, y_hi, ty = _axis_weights(v * (h - 1), h, periodic=False)
    by_col = _axis_mean(lum, x_lo, x_hi, tx, axis=1)                        # (H, C)
    out = _axis_mean(by_col, y_lo, y_hi, ty, axis=0)                        # (R, C)
    bound = _cell_bound(lum, rows, cols)
    return np.where((out <= 0) & (bound > 0), SUPPORT_FLOOR * bound, np.maximum(out, 0.0))


@dataclass(frozen=True)
class LightPool:
    """A map's sampling density, its warp tables and the light-sample sets."""
    points: np.ndarray      # (T, 2) float32 equal-area (s, t) of every kept point, by set
    start: np.ndarray       # (Q,) uint32 first point of each set
    used: np.ndarray        # (Q,) uint32 points of each set that have a slot (<= S)
    weight: np.ndarray      # (Q,) float32 max(n / S, 1) x S / mean n (see _build_pool)
    density: np.ndarray     # (R, C) float32 p = cell density / its mean (0 for a black map)
    row_cdf: np.ndarray     # (R + 1,) float32 marginal CDF of the rows
    col_cdf: np.ndarray     # (R, C + 1) float32 CDF of the columns within each row
    counts: np.ndarray      # (Q,) int64 points each placement produced

    @property
    def black(self) -> bool:
        return len(self.points) == 0


def warp_tables(density: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row CDF (R + 1,) and per-row column CDFs (R, C + 1) of a non-negative (R, C) grid."""
    mass = density.sum(axis=1)
    row_cdf = np.concatenate([[0.0], np.cumsum(mass)]) / max(mass.sum(), 1e-300)
    col = np.concatenate([np.zeros((len(density), 1)), np.cumsum(density, axis=1)], axis=1)
    linear = np.linspace(0.0, 1.0, density.shape[1] + 1)[None, :]
    col_cdf = np.where(mass[:, None] > 0, col / np.where(mass > 0, mass, 1.0)[:, None], linear)
    row_cdf[-1], col_cdf[:, -1] = 1.0, 1.0
    return row_cdf.astype(np.float32), col_cdf.astype(np.float32)


def light_pool(lum: np.ndarray, sample_count: int, sets: int, seed: int, table: str,
               count: str = "exact", mis_compensation: bool = False, table_key: float = 0.0,
               plugin: str = "trihex_envmap", store: bool = True) -> LightPool:
    """The pool for luminance texels (H, W), S, Q (a power of two), seed, offset table (its
    ``table_key`` keys the cache too) and count rule; cached on the luminance's bytes in the
    process, and on disk unless ``store`` is False (a stored pool is read either way)."""
    lum = np.ascontiguousarray(lum, np.float64)
    digest = hashlib.sha1(lum.tobytes()).hexdigest()
    key = (digest, lum.shape, sample_count, sets, seed, table, count, mis_compensation,
           table_key)
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _stored_pool(digest, lum, sample_count, sets, seed, table, count,
                                   mis_compensation, plugin, store)
    return _CACHE[key]


def _stored_pool(digest: str, lum: np.ndarray, sample_count: int, sets: int, seed: int,
                 table: str, count: str, mis_compensation: bool, plugin: str,
                 store: bool) -> LightPool:
    """The pool from the per-user disk cache (``trihex.cache``; keyed by the luminance's
    SHA-1, the table's content and every parameter), else built and stored there: a later
    process rendering the same map skips the build. An entry that does not read back as
    a pool is rebuilt."""
    from trihex.cache import cache_load, cache_store
    from trihex.runtime.lut import lut_identity
    table_sum, tiling_sum = lut_identity(table)
    disk_key = {"luminance_sha1": digest, "shape": list(lum.shape),
                "sample_count": int(sample_count), "sets": int(sets), "seed": int(seed),
                "table_checksum": table_sum, "tiling_checksum": tiling_sum, "count": count,
                "mis_compensation": bool(mis_compensation), "pool_version": POOL_VERSION}
    blob = cache_load("lightpool", disk_key)
    if blob is not None:
        pool = _unpack(blob)
        if pool is not None:
            return pool
    pool = _build_pool(lum, sample_count, sets, seed, table, count, mis_compensation, plugin)
    if store:
        cache_store("lightpool", disk_key, _pack(pool))
    return pool


def _pack(pool: LightPool) -> np.ndarray:
    """A pool's arrays as one uint8 blob (an uncompressed .npz)."""
    buf = io.BytesIO()
    np.savez(buf, **{f.name: getattr(pool, f.name) for f in fields(LightPool)})
    return np.frombuffer(buf.getvalue(), np.uint8)


def _unpack(blob: np.ndarray) -> LightPool | None:
    """The pool of a :func:`_pack` blob, or None if it is not one."""
    try:
        with np.load(io.BytesIO(blob.tobytes()), allow_pickle=False) as z:
            arrays = {f.name: z[f.name] for f in fields(LightPool)}
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return LightPool(**arrays)


def _build_pool(lum: np.ndarray, sample_count: int, sets: int, seed: int, table: str,
                count: str, mis_compensation: bool, plugin: str) -> LightPool:
    from trihex.runtime.adaptive_exact import ExactSampler
    from trihex.runtime.density import from_image
    from trihex.runtime.lut import load_lut
    q = sets
    dens = cell_density(mis_compensate(lum) if mis_compensation else lum)
    row_cdf, col_cdf = warp_tables(dens)
    if not (dens > 0).any():
        return LightPool(np.zeros((0, 2), np.float32), np.zeros(q, np.uint32),
                         np.zeros(q, np.uint32), np.ones(q, np.float32),
                         np.zeros(dens.shape, np.float32), row_cdf, col_cdf,
                         np.zeros(q, np.int64))
    density = from_image(dens, name="environment-map density")
    plan = ExactSampler(float(sample_count), density, load_lut(table))
    peak = float(dens.max() / density.mean)
    if sample_count * peak > plan.intensity_cap:
        raise TrihexError(f"[{plugin}] peak/mean density {peak:.3g} of this map exceeds what "
                          f"the sampler resolves at sample_count = {sample_count} (largest "
                          f"{plan.intensity_cap / sample_count:.3g}); lower sample_count or "
                          "clamp the map's brightest texels")
    rng = np.random.default_rng(np.random.SeedSequence([seed, sample_count, 0xE4E4]))
    pts, owner = plan.sample_sets(q, rng, fixed=count == "fixed")
    counts = np.bincount(owner, minlength=q)
    # random order within each set; a set with n > S keeps its first S (a random subset)
    order = np.lexsort((rng.random(len(owner)), owner))
    pts, owner = pts[order], owner[order]
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    used = np.minimum(counts, sample_count).astype(np.uint32)
    keep = np.arange(len(owner)) - first[owner] < sample_count
    flat = pts[keep].astype(np.float32)
    np.minimum(flat, np.float32(1.0) - np.float32(2.0 ** -24), out=flat)
    start = np.concatenate([[0], np.cumsum(used)[:-1]]).astype(np.uint32)
    # n > S: S kept points stand for n (x n / S); then every set is scaled by S / mean count,
    # so that over uniform (set, shift) pairs the pool's own count error cancels exactly
    weight = (np.maximum(counts / sample_count, 1.0) * sample_count / counts.mean()
              ).astype(np.float32)
    return LightPool(flat, start, used, weight, (dens / density.mean).astype(np.float32),
                     row_cdf, col_cdf, counts)
