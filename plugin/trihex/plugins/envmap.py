"""The Mitsuba 3 emitter plugin ``trihex_envmap``: adaptive trihex light samples (method (b)).

.. pluginparameters::

 * - filename
   - |string|
   - Latitude-longitude environment map (as ``envmap``; any channel count). (Required
     unless ``bitmap`` is given)
 * - bitmap
   - |bitmap|
   - An in-memory ``mi.Bitmap`` instead of ``filename`` (as ``envmap``).
 * - scale
   - |float|
   - Radiance scale (as ``envmap``). (Default: 1.0)
 * - to_world
   - |transform|
   - Emitter orientation (as ``envmap``). (Default: identity)
 * - mis_compensation
   - |bool|
   - Sample max(luminance - mean, 0) instead of the luminance, for MIS with BSDF sampling
     (as ``envmap``, Karlik et al. 2019). (Default: false)
 * - data
   - |tensor|
   - The radiance texels with envmap's halo columns (H, W + 2, 3), exposed through
     ``mi.traverse`` like envmap's; an update rebuilds the pool. (|exposed|)
 * - scale
   - exposed through ``mi.traverse`` as well (|exposed|)
 * - sample_count
   - |int|
   - Light samples per pixel S (spp x emitter samples per pixel sample), at most
     2^16. (Default: 64)
 * - sets
   - |int|
   - Light-sample sets in the pool, rounded down to a power of two and to at most 2^23
     points in all (a warning names the value used); at most 2^14. (Default: 1024)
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

* Radiance is Mitsuba's ``envmap``'s: an inner ``envmap`` built from the same bitmap,
  ``scale`` and ``to_world`` answers ``eval``, ``eval_direction`` and ``sample_ray``.
* The sampling density, its exact warp T and the pool are built by
  ``trihex.plugins.lightpool``: a piecewise-constant density p on the equal-area square
  (s, t) = (phi / 2 pi, (1 - cos theta) / 2) (solid-angle pdf p / 4 pi), and ``sets``
  placements of the exact-intensity adaptive trihex sampler with expected count
  S = ``sample_count``. ``count='exact'`` (default): intensity exactly S p, random count; a
  set with n > S keeps a random S-subset with weights x n / S, one with n < S leaves slots
  empty; all weights are scaled by S / (the pool's mean count), which makes the finite pool
  unbiased over uniformly chosen sets and shifts. ``count='fixed'``: S points per set, intensity exact only up to O(1/S).
* The 2D sample addresses the pool: set q = floor(y Q), slot j = floor(x S), and a shift
  delta hashed from all bits of y. The set's points are moved by x -> T(T^-1(x) + delta mod
  1), which keeps the intensity S p exactly, so every pixel and render seed sees a new
  randomisation of the set and renders converge to the true image, not to the pool's. The
  trihex sampler with ``emitter_slots`` hands every pixel one y (one set, one delta) and
  each of its S = spp x K emitter calls a distinct slot; any other sampler gives random
  (set, slot, delta) triples: still unbiased, without the set's structure.
* A filled slot returns pdf p / 4 pi and weight L (x n / S on overflow) / pdf; an empty
  slot returns pdf 0 and weight 0, with a direction drawn through T from the sample (so
  directions follow the pdf even there). Over a pixel's S calls this is the Campbell
  estimator sum_i L f / intensity: unbiased because the intensity is known exactly.
  ``pdf_direction`` returns the same p / 4 pi, so MIS with BSDF samples stays consistent.
* Scalar variants are refused: the pool and the warp are JIT arrays read by gathers and
  binary searches over whole wavefronts; a per-sample Python path would be 40-50x slower
  than envmap (use ``envmap`` or a JIT variant).
"""
from __future__ import annotations

import os

import numpy as np

from trihex.plugins.lightpool import COUNTS, LightPool, light_pool, map_luminance
from trihex.plugins.registry import (PluginError, check_properties, prop_float, prop_int,
                                     prop_str)
from trihex.runtime.bank import power_of_two_sets

PLUGIN = "trihex_envmap"
FAR = 1.0e5                         # distance of the light points (no scene bounding sphere)
MAX_SAMPLE_COUNT = 1 << 16
MAX_SETS = 1 << 14
_MAX_POOL_POINTS = 1 << 23          # cap on sets * sample_count
_PROPS = ("filename", "bitmap", "scale", "to_world", "mis_compensation", "sample_count", "sets",
          "seed", "table", "count")
_SHIFT_KEY = 0x7E15                 # TEA key of the per-pixel shift
_EDGE = 2.0e-6                      # margin of drawn points from cell edges, in (s, t)


def _error(message: str) -> PluginError:
    return PluginError(f"[{PLUGIN}] {message}")


def read_bitmap(mi, props):
    """(bitmap as linear RGB float32, its source for messages) from ``filename`` or ``bitmap``."""
    if ("filename" in props) == ("bitmap" in props):
        raise _error("give exactly one of the properties 'filename' (the environment map) "
                     "and 'bitmap'")
    if "bitmap" in props:
        bitmap, source = props["bitmap"], "property 'bitmap'"
        if not isinstance(bitmap, mi.Bitmap):
            raise _error(f"property 'bitmap' must be an mi.Bitmap (got {type(bitmap).__name__})")
    else:
        name = prop_str(props, "filename", "", _error)
        source = str(mi.file_resolver().resolve(name))
        if not os.path.isfile(source):
            raise _error(f"environment map '{name}' not found")
        try:
            bitmap = mi.Bitmap(source)
        except RuntimeError as exc:
            raise _error(f"environment map {source} cannot be read "
                         f"({str(exc).splitlines()[-1]})") from None
    values = np.array(bitmap, dtype=np.float64)
    values = values.reshape(values.shape[0], values.shape[1], -1)
    bad = {"NaN": int(np.isnan(values).any(-1).sum()),
           "infinite": int(np.isinf(values).any(-1).sum())}
    if any(bad.values()):
        what = ", ".join(f"{n} {k}" for k, n in bad.items() if n)
        raise _error(f"environment map {source} has {what} texels; radiance must be finite "
                     "(fix or clamp the map)")
    rgb = bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False)
    return rgb, source


def make_emitter_class(mi, dr):
    """The emitter class for the active variant of ``mi``."""
    to_unit = 2.0 ** -24
    below_one = 1.0 - 2.0 ** -24

    class TrihexEnvmap(mi.Emitter):
        """Environment map lit by adaptive trihex light-sample sets (see module docs)."""

        def __init__(self, props: "mi.Properties"):
            super().__init__(props)
            if not dr.is_jit_v(mi.Float):
                raise _error(f"needs a JIT variant such as llvm_ad_rgb (the active variant is "
                             f"{mi.variant()}): its pool and warp are JIT arrays; use envmap "
                             "in scalar variants")
            check_properties(props, _PROPS, _error)
            bitmap, self.source = read_bitmap(mi, props)
            self.S = prop_int(props, "sample_count", 64, _error, 1, MAX_SAMPLE_COUNT)
            self.requested_sets = prop_int(props, "sets", 1024, _error, 1, MAX_SETS)
            self.seed = prop_int(props, "seed", 0, _error)
            self.table = prop_str(props, "table", "blue", _error)
            self.count = prop_str(props, "count", "exact", _error, COUNTS)
            self.mis_compensation = bool(props.get("mis_compensation", False))
            self._check_table()
            inner = {"type": "envmap", "bitmap": bitmap,
                     "scale": prop_float(props, "scale", 1.0, _error)}
            if "to_world" in props:
                inner["to_world"] = props["to_world"]
            self.inner = mi.load_dict(inner)
            params = mi.traverse(self.inner)
            self.data = mi.TensorXf(params["data"])
            self.scale = mi.Float(params["scale"])
            self.to_world = mi.Transform4f(params["to_world"])
            self.to_local = self.to_world.inverse()
            self.Q = power_of_two_sets(self.requested_sets, self.S, _MAX_POOL_POINTS, PLUGIN)
            self._upload(self._pool())
            self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying

        # -- pool ----------------------------------------------------------------------
        def _check_table(self) -> None:
            from trihex.resources import resolve_table
            from trihex.runtime.lut import load_lut
            from trihex.tablefile import TableError
            try:
                load_lut(self.table)
                path = resolve_table(self.table)
            except TableError as exc:
                raise _error(f"property 'table': {exc}") from None
            self.table_key = os.path.getmtime(path) if path.is_file() else 0.0

        def _luminance(self) -> np.ndarray:
            """Luminance of the inner envmap's texels (its halo columns dropped)."""
            return map_luminance(np.array(self.data, dtype=np.float64)[:, 1:-1, :3])

        def _pool(self, store: bool = True) -> LightPool:
            try:
                return light_pool(self._luminance(), self.S, self.Q, self.seed, self.table,
                                  self.count, self.mis_compensation, self.table_key, PLUGIN,
                                  store=store)
            except PluginError:
                raise
            except ValueError as exc:       # TrihexError from the density or the sampler
                raise _error(f"{self.source}: {exc}") from None

        def _upload(self, pool: LightPool) -> None:
            self.stats = {"sets": len(pool.used), "mean_count": float(pool.counts.mean()),
                          "counts": pool.counts,
                          "overflow_sets": int((pool.counts > self.S).sum())}
            self.black = pool.black
            self.R, self.C = pool.density.shape
            self.points = mi.Float(np.ascontiguousarray(pool.points.ravel()) if not self.black
                                   else np.zeros(2, np.float32))
            self.start = mi.UInt32(pool.start)
            self.used = mi.UInt32(pool.used)
            self.set_weight = mi.Float(pool.weight)
            self.density = mi.Float(np.ascontiguousarray(pool.density.ravel()))
            self.row_cdf = mi.Float(pool.row_cdf)
            self.col_cdf = mi.Float(np.ascontiguousarray(pool.col_cdf.ravel()))

        # -- the exact warp T (uniform square -> density) and its inverse ----------------
        def _cell(self, st):
            r = mi.UInt32(dr.clip(st.y * self.R, 0, self.R - 1))
            c = mi.UInt32(dr.clip(st.x * self.C, 0, self.C - 1))
            return r, c

        def _unwarp(self, st, active):
            """T^-1: a point of the density's square -> the uniform square."""
            r, c = self._cell(st)
            a = dr.gather(mi.Float, self.row_cdf, r, active)
            b = dr.gather(mi.Float, self.row_cdf, r + 1, active)
            k = r * (self.C + 1) + c
            ca = dr.gather(mi.Float, self.col_cdf, k, active)
            cb = dr.gather(mi.Float, self.col_cdf, k + 1, active)
            return mi.Point2f(ca + (st.x * self.C - mi.Float(c)) * (cb - ca),
                              a + (st.y * self.R - mi.Float(r)) * (b - a))

        def _warp(self, u, active):
            """T: the uniform square -> a point following the density (exact inverse CDFs)."""
            cdf, ccdf, n_cols = self.row_cdf, self.col_cdf, self.C + 1
            r = dr.binary_search(1, self.R, lambda i: dr.gather(mi.Float, cdf, i, active)
                                 <= u.y) - 1
            a = dr.gather(mi.Float, cdf, r, active)
            b = dr.gather(mi.Float, cdf, r + 1, active)
            base = r * n_cols
            c = dr.binary_search(1, self.C, lambda i: dr.gather(mi.Float, ccdf, base + i, active)
                                 <= u.x) - 1
            ca = dr.gather(mi.Float, ccdf, base + c, active)
            cb = dr.gather(mi.Float, ccdf, base + c + 1, active)
            # inside the cell by a margin of _EDGE, so that the direction maps back to this
            # cell (float32 trigonometry moves s, t by ~1e-7): its density is the pdf
            ms, mt = _EDGE * self.C, _EDGE * self.R
            ft = dr.clip((u.y - a) / dr.maximum(b - a, 1e-30), mt, 1 - mt)
            fs = dr.clip((u.x - ca) / dr.maximum(cb - ca, 1e-30), ms, 1 - ms)
            st = mi.Point2f(dr.minimum((mi.Float(c) + fs) / self.C, below_one),
                            dr.minimum((mi.Float(r) + ft) / self.R, below_one))
            return st, r * self.C + c

        def _pdf_st(self, st, active):
            """Solid-angle pdf p(s, t) / 4 pi."""
            r, c = self._cell(st)
            p = dr.gather(mi.Float, self.density, r * self.C + c, active)
            return dr.select(active, p * (0.25 / dr.pi), 0.0)

        def _pdf_direction(self, d, active):
            """Solid-angle pdf of a world direction (the cell it falls in)."""
            v = dr.normalize(self.to_local @ d)
            s = dr.atan2(v.x, -v.z) * (0.5 / dr.pi)
            s = dr.select(s < 0, s + 1, s)
            st = mi.Point2f(s, (1 - dr.clip(v.y, -1, 1)) * 0.5)
            return self._pdf_st(st, active & ~mi.Bool(self.black))

        def _direction(self, st):
            ct = 1 - 2 * st.y
            sin_t = dr.safe_sqrt(1 - ct * ct)
            sp, cp = dr.sincos(st.x * (2 * dr.pi))
            return dr.normalize(self.to_world @ mi.Vector3f(sp * sin_t, ct, -cp * sin_t))

        # -- emitter interface ---------------------------------------------------------
        def sample_direction(self, it, sample, active=True):
            active = mi.Bool(active)
            q = mi.UInt32(dr.minimum(sample.y * self.Q, self.Q - 1))
            xs = sample.x * self.S
            j = mi.UInt32(dr.minimum(xs, self.S - 1))
            h0, h1 = mi.sample_tea_32(mi.UInt32(sample.y * 16777216.0), mi.UInt32(_SHIFT_KEY), 8)
            shift = mi.Point2f(mi.Float(h0 >> 8) * to_unit, mi.Float(h1 >> 8) * to_unit)
            valid = active & (j < dr.gather(mi.UInt32, self.used, q, active))
            idx = dr.gather(mi.UInt32, self.start, q, valid) + j
            u = self._unwarp(dr.gather(mi.Point2f, self.points, idx, valid), valid)
            # an empty slot still returns a direction that follows the pdf (weight 0)
            u = dr.select(valid, u, mi.Point2f(xs - mi.Float(j), 0.0))
            u = u + shift
            u = mi.Point2f(dr.select(u.x >= 1, u.x - 1, u.x), dr.select(u.y >= 1, u.y - 1, u.y))
            live_map = active & ~mi.Bool(self.black)
            st, cell = self._warp(u, live_map)
            d = self._direction(st)
            ds = dr.zeros(mi.DirectionSample3f)
            ds.p = it.p + d * FAR
            ds.n = -d
            ds.uv = mi.Point2f(st.x, dr.safe_acos(1 - 2 * st.y) * (1 / dr.pi))
            ds.time = it.time
            # the density of the cell the point was drawn in (pdf_direction finds the same
            # cell from the direction, the margin of _warp keeps rounding from crossing it)
            ds.pdf = dr.select(valid, dr.gather(mi.Float, self.density, cell, valid)
                               * (0.25 / dr.pi), 0.0)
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
            return self._pdf_direction(ds.d, mi.Bool(active))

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

        # -- parameters (as envmap: data, scale, to_world) -------------------------------
        def traverse(self, cb):
            super().traverse(cb)
            cb.put("scale", self.scale, mi.ParamFlags.Differentiable)
            cb.put("data", self.data, mi.ParamFlags.Differentiable | mi.ParamFlags.Discontinuous)
            cb.put("to_world", self.to_world, mi.ParamFlags.NonDifferentiable)

        def parameters_changed(self, keys=None):
            keys = list(keys or [])
            params = mi.traverse(self.inner)
            params["scale"] = self.scale
            params["data"] = self.data
            params["to_world"] = self.to_world
            params.update()                 # envmap checks the shape and refreshes its halo
            # self.data stays the object mi.traverse handed out (later writes land there);
            # the pool reads its interior columns, envmap keeps the halo
            self.to_local = self.to_world.inverse()
            if not keys or "data" in keys:
                # an updated map (an optimisation loop writes one per step) is not stored
                # on disk: the cache would grow by a pool per step
                self._upload(self._pool(store=False))

        def to_string(self) -> str:
            return (f"TrihexEnvmap[source='{self.source}', sample_count={self.S}, "
                    f"sets={self.Q}, table='{self.table}', count='{self.count}', "
                    f"mis_compensation={self.mis_compensation}]")

    return TrihexEnvmap


def register(variant: str | None = None) -> None:
    """Register ``trihex_envmap`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("emitter", PLUGIN, make_emitter_class, variant)
