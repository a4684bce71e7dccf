"""The Mitsuba 3 emitter plugin ``trihex_envmap``: adaptive trihex light samples (method (b)).

.. pluginparameters::

 * - filename
   - |string|
   - Latitude-longitude environment map (as ``envmap``). (Required)
 * - scale
   - |float|
   - Radiance scale (as ``envmap``). (Default: 1.0)
 * - to_world
   - |transform|
   - Emitter orientation (as ``envmap``). (Default: identity)
 * - sample_count
   - |int|
   - Light samples per pixel S (spp x emitter samples per pixel sample). (Default: 64)
 * - sets
   - |int|
   - Light-sample sets in the pool, rounded down to a power of two and to at most 2^23
     points in all (a warning names the value used). (Default: 1024)
 * - seed
   - |int|
   - Seed of the pool's placements. (Default: 0)
 * - table
   - |string|
   - Offset table name or ``.npz`` path. (Default: ``blue``)
 * - count
   - |string|
   - ``exact``: exactly known intensity, random count per set (unbiased); ``fixed``: S
     points per set, intensity exact up to O(1/S). (Default: ``exact``)

Design:

* Radiance, file loading, ``scale``, ``to_world`` and the Y-up lat-long convention are those
  of Mitsuba's ``envmap``: an inner ``envmap`` built from the same properties answers
  ``eval`` / ``eval_direction``.
* Light samples live on the **equal-area square** (s, t) = (phi / 2 pi, (1 - cos theta) / 2),
  where the uniform measure on the sphere is the uniform measure on the square, at density
  D(s, t) / mean with D the map's luminance interpolated like ``envmap`` interpolates
  radiance (no sin(theta) factor; the solid-angle pdf is D / mean / 4 pi).
* A **pool** of ``sets`` light-sample sets (built once per configuration, cached in the
  process): each is one random placement of the exact-intensity adaptive trihex sampler
  (``adaptive_exact``) with expected count S = ``sample_count``, its points in random order.
  ``count='exact'`` (default): intensity exactly S D / mean, random count; a set with n > S
  keeps the first S and scales their weights by n / S (a uniformly random S-subset,
  unbiased), one with n < S leaves S - n slots empty. ``count='fixed'``: S points per set
  (the S smallest scores; fewer only if too few candidates score below T_MAX), lower
  variance, intensity exact only up to O(1/S) (chi^2 rejects it at S <= 4, passes at 64).
* The 2D sample addresses the pool: set q = floor(y Q), slot j = floor(x S). The trihex
  sampler with ``emitter_slots`` (the sample dimensions of the emitter samples, counting
  every next_1d / next_2d call of a sample from 0) hands
  every pixel one random set and each of its S = spp x K emitter calls a distinct slot, so
  a pixel sees the whole set. Any other sampler gives random (set, slot) pairs: still
  unbiased, without the set's structure. The trihex sampler's codes are unbiased only when
  they visit every slot equally: S must equal spp x K and the listed dimensions must be the
  emitter's (``direct`` with a pinhole camera in RGB: "1"; ``render.load_scene`` sets both).
* A filled slot returns its direction with ``ds.pdf`` = D / mean / 4 pi and weight L (x n/S
  on overflow) / ds.pdf; an empty slot returns pdf 0 and weight 0. With S calls per pixel
  the integrator's mean is the Campbell estimator sum_i L(x_i) f(x_i) / intensity(x_i):
  unbiased whenever the intensity is known, which ``adaptive_exact`` guarantees.
  ``pdf_direction`` returns the same value, so MIS with BSDF samples stays consistent.
* An all-black map gives an empty pool: every call returns weight 0 (a black image).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from trihex.plugins.registry import PluginError, check_properties, power_of_two_sets

PLUGIN = "trihex_envmap"
FAR = 1.0e5                         # distance of the light points (no scene bounding sphere)
_MAX_POOL_POINTS = 1 << 23          # cap on sets * sample_count
_PROPS = ("filename", "scale", "to_world", "sample_count", "sets", "seed", "table", "count")
COUNTS = ("exact", "fixed")


def _error(message: str) -> PluginError:
    return PluginError(f"[{PLUGIN}] {message}")


@dataclass(frozen=True)
class LightPool:
    """Light-sample sets in the map's (u, v) square, flattened."""
    points: np.ndarray      # (T, 2) float32 equal-area (s, t) of every kept point, by set
    start: np.ndarray       # (Q,) uint32 first point of each set
    used: np.ndarray        # (Q,) uint32 points of each set that have a slot (<= S)
    weight: np.ndarray      # (Q,) float32 n / S for sets with n > S, else 1
    pdf_uv: np.ndarray      # (H, W) float32 luminance texels / mean: D(s, t) / mean, bilinear
    counts: np.ndarray      # (Q,) int64 points each placement produced

    @property
    def black(self) -> bool:
        return len(self.points) == 0


def map_luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W) luminance of an (H, W, C) map; negative channels clamp to zero."""
    from trihex.runtime.density import LUMINANCE
    rgb = np.maximum(np.asarray(rgb, np.float64), 0.0)
    rgb = rgb[..., :3] if rgb.shape[-1] >= 3 else np.repeat(rgb[..., :1], 3, axis=-1)
    lum = rgb @ LUMINANCE
    return np.repeat(lum, 2, axis=0) if lum.shape[0] < 2 else lum


def bilinear(values: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """envmap's interpolation of texel values (H, W) at (M, 2) lat-long points (u periodic,
    texel x centred at u = (x + 1/2) / W; v = y / (H - 1), rows align with the poles)."""
    h, w = values.shape
    fx = uv[:, 0] * w - 0.5
    fy = np.clip(uv[:, 1] * (h - 1), 0, h - 1)
    x0 = np.floor(fx)
    y0 = np.minimum(np.floor(fy), h - 2)
    tx, ty = fx - x0, fy - y0
    x0 = x0.astype(np.int64) % w
    x1 = (x0 + 1) % w
    y0 = y0.astype(np.int64)
    top = values[y0, x0] * (1 - tx) + values[y0, x1] * tx
    bot = values[y0 + 1, x0] * (1 - tx) + values[y0 + 1, x1] * tx
    return top * (1 - ty) + bot * ty


def latlong(st: np.ndarray) -> np.ndarray:
    """Equal-area (s, t) = (phi / 2 pi, (1 - cos theta) / 2) -> lat-long (u, v)."""
    return np.stack([st[:, 0], np.arccos(np.clip(1 - 2 * st[:, 1], -1, 1)) / np.pi], axis=-1)


def equal_area_density(lum: np.ndarray, rows: int | None = None):
    """A Density on the equal-area square: D(s, t) = bilinear luminance at the direction.

    Uniform on the sphere is uniform in (s, t) (Archimedes), so D carries no sin(theta)
    factor. Its max pyramid holds, for cell (r, c) of a rows x W grid, the max of the
    texels the interpolant reads there (texel rows spanning the cell's theta range plus
    one, columns c - 1..c + 1); its mean is a fine midpoint quadrature (any constant
    works: the emitter reports D / mean, the density the points follow).
    """
    import dataclasses
    from trihex.runtime.density import from_image
    h, w = lum.shape
    rows = rows or h
    edges = np.arccos(np.clip(1 - 2 * np.arange(rows + 1) / rows, -1, 1)) / np.pi * (h - 1)
    lo = np.floor(edges[:-1]).astype(np.int64)
    hi = np.minimum(np.floor(edges[1:]).astype(np.int64) + 1, h - 1)
    cols = np.maximum(lum, np.maximum(np.roll(lum, 1, axis=1), np.roll(lum, -1, axis=1)))
    # max over texel rows lo..hi for every cell row (one pass per row, at build time)
    bound = np.stack([cols[a:b + 1].max(axis=0) for a, b in zip(lo, hi)])
    g = (np.arange(4 * rows) + 0.5) / (4 * rows)
    gs = (np.arange(2 * w) + 0.5) / (2 * w)
    grid = np.stack(np.meshgrid(gs, g), -1).reshape(-1, 2)
    mean = float(bilinear(lum, latlong(grid)).mean())
    base = from_image(bound, name="envmap density bound")

    def evaluate(st: np.ndarray) -> np.ndarray:
        return bilinear(lum, latlong(st))
    return dataclasses.replace(base, evaluate=evaluate, mean=mean, name="envmap density",
                               positive=False, box_mean=lambda st, half: evaluate(st))


@lru_cache(maxsize=32)
def light_pool(path: str, mtime: float, sample_count: int, sets: int, seed: int,
               table: str, count: str = "exact", table_mtime: float = 0.0) -> LightPool:
    """The pool for one map file (``mtime`` keys the cache), S, Q, seed, offset table (its
    ``table_mtime`` keys the cache too) and count rule ('exact': exact intensity, random
    count; 'fixed': S points per set)."""
    import mitsuba as mi
    from trihex.runtime.adaptive_exact import ExactSampler
    from trihex.runtime.lut import load_lut
    rgb = np.array(mi.Bitmap(path), dtype=np.float64)
    bad = {"NaN": int(np.isnan(rgb).any(-1).sum()), "infinite": int(np.isinf(rgb).any(-1).sum())}
    if any(bad.values()):
        what = ", ".join(f"{n} {k}" for k, n in bad.items() if n)
        raise _error(f"environment map {path} has {what} texels; radiance must be finite "
                     "(fix or clamp the map)")
    dens = map_luminance(rgb)
    q = power_of_two_sets(sets, sample_count, _MAX_POOL_POINTS, PLUGIN)
    if not (dens > 0).any():
        return LightPool(np.zeros((0, 2), np.float32), np.zeros(q, np.uint32),
                         np.zeros(q, np.uint32), np.ones(q, np.float32),
                         np.zeros(dens.shape, np.float32), np.zeros(q, np.int64))
    density = equal_area_density(dens)
    plan = ExactSampler(float(sample_count), density, load_lut(table))
    if sample_count * dens.max() / density.mean > plan.intensity_cap:
        raise _error(f"{path}: peak/mean {dens.max() / density.mean:.3g} exceeds the depth "
                     "guard's density at this sample_count")
    pdf_uv = dens / density.mean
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
    weight = np.maximum(counts / sample_count, 1.0).astype(np.float32)
    return LightPool(flat, start, used, weight, pdf_uv.astype(np.float32), counts)


def make_emitter_class(mi, dr):
    """The emitter class for the active variant of ``mi``."""

    class TrihexEnvmap(mi.Emitter):
        """Environment map lit by adaptive trihex light-sample sets (see module docs)."""

        def __init__(self, props: "mi.Properties"):
            super().__init__(props)
            if not dr.is_jit_v(mi.Float):
                raise _error(f"needs a JIT variant such as llvm_ad_rgb (the active variant is "
                             f"{mi.variant()}; the pool lives in JIT arrays)")
            check_properties(props, _PROPS, _error)
            if "filename" not in props:
                raise _error("property 'filename' (the environment map) is required")
            self.filename = str(mi.file_resolver().resolve(props["filename"]))
            if not os.path.isfile(self.filename):
                raise _error(f"environment map '{props['filename']}' not found")
            self.S = int(props.get("sample_count", 64))
            if self.S < 1:
                raise _error(f"property 'sample_count' must be >= 1 (got {self.S})")
            requested = int(props.get("sets", 1024))
            if requested < 1:
                raise _error(f"property 'sets' must be >= 1 (got {requested})")
            self.table = str(props.get("table", "blue"))
            self.count = str(props.get("count", "exact"))
            if self.count not in COUNTS:
                raise _error(f"property 'count' must be one of {', '.join(COUNTS)} "
                             f"(got '{self.count}')")
            seed = int(props.get("seed", 0))
            inner = {"type": "envmap", "filename": self.filename,
                     "scale": float(props.get("scale", 1.0))}
            if "to_world" in props:
                inner["to_world"] = props["to_world"]
            self.inner = mi.load_dict(inner)
            matrix = (np.array(props["to_world"].matrix, np.float32) if "to_world" in props
                      else np.eye(4, dtype=np.float32))       # Properties hold float64 maps
            to_world = mi.ScalarTransform4f(matrix)
            self.to_world = mi.Transform4f(to_world)
            self.to_local = mi.Transform4f(to_world.inverse())
            from trihex.resources import resolve_table
            table_path = resolve_table(self.table)
            pool = light_pool(self.filename, os.path.getmtime(self.filename), self.S, requested,
                              seed, self.table, self.count,
                              os.path.getmtime(table_path) if table_path.is_file() else 0.0)
            self.stats = {"sets": len(pool.used), "mean_count": float(pool.counts.mean()),
                          "overflow_sets": int((pool.counts > self.S).sum())}
            self.Q = len(pool.used)
            self.black = pool.black
            self.H, self.W = pool.pdf_uv.shape
            self.points = mi.Float(np.ascontiguousarray(pool.points.ravel()) if not self.black
                                   else np.zeros(2, np.float32))
            self.start = mi.UInt32(pool.start)
            self.used = mi.UInt32(pool.used)
            self.set_weight = mi.Float(pool.weight)
            self.pdf_table = mi.Float(np.ascontiguousarray(pool.pdf_uv.ravel()))
            self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying

        # -- helpers -------------------------------------------------------------------
        def _pdf_solid(self, u, cos_theta, active):
            """D(s, t) / mean / (4 pi) at lat-long u and cos(theta): the solid-angle pdf."""
            uv = mi.Point2f(u, dr.safe_acos(cos_theta) * (1 / dr.pi))
            fx = uv.x * self.W - 0.5
            fy = dr.clip(uv.y * (self.H - 1), 0, self.H - 1)
            x0f = dr.floor(fx)
            y0f = dr.minimum(dr.floor(fy), self.H - 2)
            tx, ty = fx - x0f, fy - y0f
            x0 = mi.UInt32(dr.select(x0f < 0, x0f + self.W, x0f))
            x1 = dr.select(x0 + 1 >= self.W, x0 + 1 - self.W, x0 + 1)
            r0 = mi.UInt32(y0f) * self.W
            r1 = r0 + self.W
            t = self.pdf_table
            top = dr.lerp(dr.gather(mi.Float, t, r0 + x0, active),
                          dr.gather(mi.Float, t, r0 + x1, active), tx)
            bot = dr.lerp(dr.gather(mi.Float, t, r1 + x0, active),
                          dr.gather(mi.Float, t, r1 + x1, active), tx)
            p = dr.lerp(top, bot, ty)
            return dr.select(active, p * (0.25 / dr.pi), 0.0)

        # -- emitter interface ---------------------------------------------------------
        def sample_direction(self, it, sample, active=True):
            q = mi.UInt32(dr.minimum(sample.y * self.Q, self.Q - 1))
            j = mi.UInt32(dr.minimum(sample.x * self.S, self.S - 1))
            valid = mi.Bool(active) & (j < dr.gather(mi.UInt32, self.used, q, active))
            idx = dr.gather(mi.UInt32, self.start, q, valid) + j
            st_ = dr.gather(mi.Point2f, self.points, idx, valid)     # equal-area (s, t)
            ct = 1 - 2 * st_.y
            st = dr.safe_sqrt(1 - ct * ct)
            sp, cp = dr.sincos(st_.x * (2 * dr.pi))
            d = dr.normalize(self.to_world @ mi.Vector3f(sp * st, ct, -cp * st))
            ds = dr.zeros(mi.DirectionSample3f)
            ds.p = it.p + d * FAR
            ds.n = -d
            ds.uv = mi.Point2f(st_.x, dr.safe_acos(ct) * (1 / dr.pi))
            ds.time = it.time
            ds.pdf = self._pdf_solid(st_.x, ct, valid)
            ds.delta = mi.Bool(False)
            ds.d = d
            ds.dist = mi.Float(FAR)
            ds.emitter = mi.EmitterPtr(self)
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.wi = -d
            si.wavelengths = it.wavelengths
            live = valid & (ds.pdf > 0)
            radiance = self.inner.eval(si, live)
            scale = dr.gather(mi.Float, self.set_weight, q, live)
            weight = dr.select(live, radiance * scale / dr.select(live, ds.pdf, 1.0), 0.0)
            return ds, mi.Color3f(weight)

        def pdf_direction(self, it, ds, active=True):
            v = dr.normalize(self.to_local @ ds.d)
            u = dr.atan2(v.x, -v.z) * (0.5 / dr.pi)
            u = dr.select(u < 0, u + 1, u)
            return self._pdf_solid(u, dr.clip(v.y, -1, 1), mi.Bool(active))

        def eval(self, si, active=True):
            return self.inner.eval(si, active)

        def eval_direction(self, it, ds, active=True):
            return self.inner.eval_direction(it, ds, active)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            return self.inner.sample_ray(time, sample1, sample2, sample3, active)

        def sample_wavelengths(self, si, sample, active=True):
            return self.inner.sample_wavelengths(si, sample, active)

        def sample_position(self, ref, ds, active=True):
            return self.inner.sample_position(ref, ds, active)

        def pdf_position(self, ps, active=True):
            return self.inner.pdf_position(ps, active)

        def bbox(self):
            return self.inner.bbox()

        def traverse(self, cb):
            pass

        def to_string(self) -> str:
            return (f"TrihexEnvmap[filename='{self.filename}', sample_count={self.S}, "
                    f"sets={self.Q}, table='{self.table}']")

    return TrihexEnvmap


def register(variant: str | None = None) -> None:
    """Register ``trihex_envmap`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("emitter", PLUGIN, make_emitter_class, variant)
