"""The Mitsuba 3 emitter plugin ``trihex_envmap``: adaptive trihex light samples (method (b)).

Design:

* Radiance, file loading, ``scale``, ``to_world`` and the Y-up lat-long convention are those
  of Mitsuba's ``envmap``: an inner ``envmap`` built from the same properties answers
  ``eval`` / ``eval_direction``.
* Sampling density on the map's (u, v) square: p(u, v) = luminance(texel) sin(theta_row) /
  mean, piecewise constant on the map's texels (u = phi / 2 pi, v = theta / pi).
* A **pool** of ``sets`` light-sample sets (built once per configuration, cached in the
  process): each is one random placement of the exact-intensity adaptive trihex sampler
  (``adaptive_exact``) with expected count S = ``sample_count`` and intensity exactly
  S p(u, v), its points in random order. A set with n > S points keeps the first S and
  scales their weights by n / S (a uniformly random S-subset, unbiased); one with n < S
  leaves S - n slots empty.
* The 2D sample addresses the pool: set q = floor(y Q), slot j = floor(x S). The trihex
  sampler with ``emitter_slots`` (the 2D dimension indices of the emitter samples) hands
  every pixel one random set and each of its S = spp x K emitter calls a distinct slot, so
  a pixel sees the whole set. Any other sampler gives random (set, slot) pairs: still
  unbiased, without the set's structure.
* A filled slot returns direction(u, v) with ``ds.pdf`` = p(u, v) / (2 pi^2 sin theta) and
  weight L (n/S when the set overflowed) / ds.pdf; an empty slot returns pdf 0 and weight
  0. With S calls per pixel the integrator's mean of the weights is the Campbell estimator
  sum_i L(x_i) f(x_i) / intensity(x_i): unbiased for any placement-averaged set whose
  intensity is known, which is what ``adaptive_exact`` guarantees. ``pdf_direction``
  returns the same p / (2 pi^2 sin theta), so MIS with BSDF samples stays consistent.
* An all-black map gives an empty pool: every call returns weight 0 (a black image).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

PLUGIN = "trihex_envmap"
FAR = 1.0e5                         # distance of the light points (no scene bounding sphere)
_MAX_POOL_POINTS = 1 << 23          # cap on sets * sample_count
_PROPS = ("filename", "scale", "to_world", "sample_count", "sets", "seed", "table")


def _error(message: str) -> RuntimeError:
    return RuntimeError(f"[{PLUGIN}] {message}")


@dataclass(frozen=True)
class LightPool:
    """Light-sample sets in the map's (u, v) square, flattened."""
    points: np.ndarray      # (T, 2) float32 (u, v) of every kept point, set after set
    start: np.ndarray       # (Q,) uint32 first point of each set
    used: np.ndarray        # (Q,) uint32 points of each set that have a slot (<= S)
    weight: np.ndarray      # (Q,) float32 n / S for sets with n > S, else 1
    pdf_uv: np.ndarray      # (H, W) float32 texel values of the (u, v) density (bilinear)
    counts: np.ndarray      # (Q,) int64 points each placement produced

    @property
    def black(self) -> bool:
        return len(self.points) == 0


def map_density(rgb: np.ndarray) -> np.ndarray:
    """Texel values D = luminance * sin(theta_y) of an (H, W, C) map on envmap's grid
    (texel y at theta = pi y / (H - 1)); negative channels clamp to zero."""
    from trihex.density import LUMINANCE
    rgb = np.maximum(np.asarray(rgb, np.float64), 0.0)
    rgb = rgb[..., :3] if rgb.shape[-1] >= 3 else np.repeat(rgb[..., :1], 3, axis=-1)
    h = rgb.shape[0]
    return (rgb @ LUMINANCE) * np.sin(np.arange(h) / max(h - 1, 1) * np.pi)[:, None]


def bilinear(values: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """envmap's interpolation of texel values (H, W) at (M, 2) points (u periodic, texel
    x centred at u = (x + 1/2) / W; v = y / (H - 1), rows align with the edges)."""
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


def bilinear_density(values: np.ndarray):
    """A Density on (u, v) equal to ``bilinear(values)``: its mean is the exact integral
    (periodic u; trapezoid rows in v) and its max pyramid bounds the interpolant (cell
    (r, c) of an (H - 1) x W grid holds the max of texel rows r, r + 1 and columns c - 1..c + 1)."""
    import dataclasses
    from trihex.density import from_image
    if values.shape[0] < 2:
        values = np.repeat(values, 2, axis=0)
    h = values.shape[0]
    rows = np.maximum(values[:-1], values[1:])
    cover = np.maximum(rows, np.maximum(np.roll(rows, 1, axis=1), np.roll(rows, -1, axis=1)))
    trap = np.full(h, 1.0 / (h - 1))
    trap[[0, -1]] *= 0.5
    mean = float(trap @ values.mean(axis=1))
    base = from_image(cover, name="envmap density bound")
    return dataclasses.replace(base, evaluate=lambda uv: bilinear(values, uv), mean=mean,
                               name="envmap density", positive=False)


def pool_sets(requested: int, sample_count: int) -> int:
    """Largest power of two <= requested within the pool's memory cap."""
    n = 1 << max(0, int(requested).bit_length() - 1)
    while n > 1 and n * sample_count > _MAX_POOL_POINTS:
        n //= 2
    return n


@lru_cache(maxsize=8)
def light_pool(path: str, mtime: float, sample_count: int, sets: int, seed: int,
               table: str) -> LightPool:
    """The pool for one map file (``mtime`` keys the cache), S, Q, seed and offset table."""
    import mitsuba as mi
    from trihex.adaptive_exact import ExactSampler
    from trihex.lut import load_lut
    dens = map_density(np.array(mi.Bitmap(path), dtype=np.float64))
    q = pool_sets(sets, sample_count)
    if not (dens > 0).any():
        return LightPool(np.zeros((0, 2), np.float32), np.zeros(q, np.uint32),
                         np.zeros(q, np.uint32), np.ones(q, np.float32),
                         np.zeros(dens.shape, np.float32), np.zeros(q, np.int64))
    density = bilinear_density(dens)
    plan = ExactSampler(float(sample_count), density, load_lut(table))
    if sample_count * dens.max() / density.mean > plan.intensity_cap:
        raise _error(f"{path}: peak/mean {dens.max() / density.mean:.3g} exceeds the depth "
                     "guard's density at this sample_count")
    pdf_uv = dens / density.mean
    rng = np.random.default_rng(np.random.SeedSequence([seed, sample_count, 0xE4E4]))
    pts, owner = plan.sample_sets(q, rng, fixed=True)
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
            for name in props.keys():
                if name not in _PROPS:
                    raise _error(f"unknown property '{name}' (valid: {', '.join(_PROPS)})")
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
            seed = int(props.get("seed", 0))
            inner = {"type": "envmap", "filename": self.filename,
                     "scale": float(props.get("scale", 1.0))}
            if "to_world" in props:
                inner["to_world"] = props["to_world"]
            self.inner = mi.load_dict(inner)
            to_world = mi.ScalarTransform4f(props.get("to_world", mi.ScalarTransform4f()))
            self.to_world = mi.Transform4f(to_world)
            self.to_local = mi.Transform4f(to_world.inverse())
            pool = light_pool(self.filename, os.path.getmtime(self.filename), self.S, requested,
                              seed, self.table)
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
        def _pdf_uv_solid(self, uv, sin_theta, active):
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
            return dr.select(active & (sin_theta > 0),
                             p / (2 * dr.pi * dr.pi * dr.maximum(sin_theta, 1e-12)), 0.0)

        # -- emitter interface ---------------------------------------------------------
        def sample_direction(self, it, sample, active=True):
            q = mi.UInt32(dr.minimum(sample.y * self.Q, self.Q - 1))
            j = mi.UInt32(dr.minimum(sample.x * self.S, self.S - 1))
            valid = mi.Bool(active) & (j < dr.gather(mi.UInt32, self.used, q, active))
            idx = dr.gather(mi.UInt32, self.start, q, valid) + j
            uv = dr.gather(mi.Point2f, self.points, idx, valid)
            theta, phi = uv.y * dr.pi, uv.x * (2 * dr.pi)
            st, ct = dr.sincos(theta)
            sp, cp = dr.sincos(phi)
            d = self.to_world @ mi.Vector3f(sp * st, ct, -cp * st)
            ds = dr.zeros(mi.DirectionSample3f)
            ds.p = it.p + d * FAR
            ds.n = -d
            ds.uv = uv
            ds.time = it.time
            ds.pdf = self._pdf_uv_solid(uv, st, valid)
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
            v = self.to_local @ ds.d
            u = dr.atan2(v.x, -v.z) * (0.5 / dr.pi)
            u = dr.select(u < 0, u + 1, u)
            vv = dr.safe_acos(v.y) * (1 / dr.pi)
            sin_theta = dr.safe_sqrt(1 - v.y * v.y)
            return self._pdf_uv_solid(mi.Point2f(u, vv), sin_theta, mi.Bool(active))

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


_registered: set[str] = set()


def register() -> None:
    """Register ``trihex_envmap`` with Mitsuba for the active variant."""
    import drjit as dr
    import mitsuba as mi
    active = mi.variant()
    if active is None:
        raise RuntimeError("no Mitsuba variant is active: call mi.set_variant(...) first")
    if active in _registered:
        return
    cls = make_emitter_class(mi, dr)
    mi.register_emitter(PLUGIN, lambda props: cls(props))
    _registered.add(active)
