"""The Mitsuba 3 sampler plugin ``trihex``: trihex point sets in every 2D decision.

.. pluginparameters::

 * - sample_count
   - |int|
   - Samples per pixel, at most 2^20; every pixel gets one full set of this many points in
     every 2D dimension. (Default: 4)
 * - seed
   - |int|
   - Key of every hash (set choice, permutation, shift); ``mi.render(seed=...)`` is
     combined with it. (Default: 0)
 * - table
   - |string|
   - Offset table: a name in the installed tables (``blue``, ``blue-type``, ``step``,
     ``ramp``, ``raw`` = tile centroids) or a path to a ``.npz`` file. (Default: ``blue``)
 * - sets
   - |int|
   - Distinct point sets in the bank, at most 2^14 (the bank is built once per
     configuration in a Python loop over the sets), rounded down to a power of two and to
     at most 2^22 points in all (a warning names the value used). (Default: 256)
 * - projections
   - |string|
   - ``stratified``: both 1D projections of every set stratified, its 2D order kept;
     ``trihex``: the raw sets. (Default: ``stratified``)
 * - emitter_slots
   - |string|
   - Comma-separated sample dimensions (every ``next_1d``/``next_2d`` call of a sample,
     from 0) that hand ``trihex_envmap`` slot codes; ``"1"`` for ``direct`` with a pinhole
     camera in RGB. (Default: none)
 * - film_width, film_height
   - |int|
   - The film's sample grid (crop size, plus twice the filter border with
     ``sample_border``; the full film size for ``ptracer``), both or neither; JIT variants
     only. Overrides the search for the
     sensor (see Passes); needed for multi-pass renders when the sampler cannot find its
     sensor. (Default: found from the calling Python frames)

Design (padded-sampler style, like Mitsuba's ``stratified``/``ldsampler``):

* A **bank** of ``sets`` trihex point sets of exactly ``sample_count`` points each (distinct
  random placements of the tiling, built once per configuration in ``seed()`` and cached
  in the process) is uploaded as one flat JIT array. By default (``projections =
  'stratified'``) each set's coordinates are replaced by their rank midpoints, so both 1D
  projections are stratified like multijitter's while the 2D arrangement is kept; sets are
  picked among several placements for a low toroidal edge energy (see ``point_bank``).
* ``next_2d`` for sample s of a pixel (lane l = pixel * spp + s in a single pass; see
  Passes) and dimension d hashes (render key, pixel, set epoch, d) with TEA into a set
  index, a sample permutation seed and a Cranley-Patterson shift, and returns point
  ``permute_kensler(s)`` of that set shifted modulo 1. Every pixel thus
  sees a full set in every dimension, decorrelated across pixels and dimensions; the
  uniform toroidal shift makes every individual sample exactly uniform (unbiased
  estimators) whatever the set.
* ``next_1d`` is a stratified 1D set in the same spirit: (permuted stratum + jitter) / spp.
* ``emitter_slots`` (e.g. "1": the sample dimensions that feed ``trihex_envmap``, counting
  every next_1d and next_2d call of a sample from 0; ``direct`` with a pinhole camera in RGB:
  0 = film position, 1 = emitter): there ``next_2d`` returns a slot code, x = (k spp
  + permuted sample index + 1/2) / (K spp) for the k-th of K listed dimensions and y one
  uniform value per pixel and pass, so the emitter gives the pixel's K spp calls distinct
  slots of one light-sample set (see ``trihex.plugins.envmap``).
* All heavy work is in ``seed()`` / ``set_sample_count()``; ``next_*`` are pure gathers and
  hashes (no evaluation), seeds are opaque (re-seeding does not recompile), ``clone()``
  copies the counters and shares the immutable bank.

Passes (JIT variants). Mitsuba seeds once with a wavefront of W H spw lanes (spw samples per
pixel and pass; ``set_samples_per_wavefront`` is not visible from Python) and calls
``advance()`` between the spp / spw passes (the integrator's ``samples_per_pass``, or
automatically beyond 2^32 lanes); lane l is pixel l // spw. The sampler takes the film's
sample grid W x H from ``film_width``/``film_height`` or from the sensor that owns it among
the calling Python frames' locals (``trihex.plugins.filmsize``; the full film for an adjoint
integrator such as ``ptracer``), so spw = wavefront / (W H);
without a film, spw = wavefront if wavefront < spp (one pixel per wavefront, as in Mitsuba's
sampler tests), else spp. With chunks = spp / spw, pass p gives lane l sample index
(p mod chunks) spw + l mod spw of set epoch p div chunks: the passes of a pixel together
visit one full set, the samples of a single-pass render. A one-lane wavefront (``mi.render``
re-seeds so after rendering) is one sample. Layouts that cannot be honoured raise a
PluginError instead of rendering a wrong image: a wavefront that is not a multiple of the
film's pixel count, spp not a multiple of spw, and ``advance()`` after seeding a wavefront
>= spp whose film is unknown (a multi-pass render whose pass size cannot be told).

In scalar variants the renderer seeds once per pixel and calls ``advance()`` per sample, so
the sample index is the advance counter instead of the lane.
"""
from __future__ import annotations

import numpy as np

from trihex.plugins.bank import point_bank
from trihex.plugins.filmsize import find_film
from trihex.plugins.registry import (PluginError, check_properties, power_of_two_sets,
                                     prop_int, prop_str)

PLUGIN = "trihex"
PROJECTIONS = ("stratified", "trihex")
_PROPS = ("sample_count", "seed", "table", "sets", "projections", "emitter_slots",
          "film_width", "film_height")
_MAX_BANK_POINTS = 1 << 22          # cap on sets * spp (32 MiB of float32 pairs)
MAX_SAMPLE_COUNT = 1 << 20
MAX_SETS = 1 << 14                  # the bank is built in a Python loop over sets


def _error(message: str) -> PluginError:
    return PluginError(f"[{PLUGIN} sampler] {message}")


def check_sample_count(spp) -> int:
    """``spp`` if it is an integer in [1, MAX_SAMPLE_COUNT], else a PluginError."""
    if isinstance(spp, bool) or not isinstance(spp, int) or not 1 <= spp <= MAX_SAMPLE_COUNT:
        raise _error(f"property 'sample_count' must be in [1, {MAX_SAMPLE_COUNT}] (got {spp!r})")
    return spp


def read_film(props) -> tuple[int, int] | None:
    """The ``film_width`` / ``film_height`` properties (both or neither), or None."""
    w = prop_int(props, "film_width", 0, _error, low=1)
    h = prop_int(props, "film_height", 0, _error, low=1)
    if bool(w) != bool(h):
        raise _error("properties 'film_width' and 'film_height' go together: give both or "
                     "neither")
    return (w, h) if w else None


def read_slots(text: str) -> tuple[int, ...]:
    """The ``emitter_slots`` list: distinct dimension indices >= 0."""
    try:
        slots = tuple(int(t) for t in text.replace(" ", "").split(",") if t)
    except ValueError:
        raise _error(f"property 'emitter_slots' must list dimension indices, e.g. '1' or "
                     f"'1,2' (got '{text}')") from None
    if any(d < 0 for d in slots) or len(set(slots)) != len(slots):
        raise _error(f"property 'emitter_slots': indices must be distinct and >= 0 "
                     f"(got '{text}')")
    return slots


def samples_per_wavefront(wavefront: int, spp: int, film: tuple[int, int] | None) -> int:
    """Lanes per pixel (spw) of a JIT wavefront of ``wavefront`` lanes (module docs, Passes);
    a PluginError for every layout the sampler cannot honour."""
    if wavefront == 1:
        return 1
    if film is not None:
        pixels = film[0] * film[1]
        if wavefront % pixels:
            raise _error(f"wavefront of {wavefront} lanes is not a multiple of the "
                         f"{film[0]}x{film[1]} film's {pixels} pixels")
        spw = wavefront // pixels
    else:
        spw = wavefront if wavefront < spp else spp
        if wavefront % spw:
            raise _error(f"wavefront of {wavefront} lanes is not a multiple of sample_count = "
                         f"{spp} and the film is unknown: set the properties 'film_width' "
                         "and 'film_height'")
    if spp % spw:
        raise _error(f"sample_count = {spp} is not a multiple of the {spw} samples per pixel "
                     "and pass of this wavefront (integrator 'samples_per_pass')")
    return spw


def make_sampler_class(mi, dr):
    """The sampler class for the active variant of ``mi``."""
    jit = dr.is_jit_v(mi.Float)
    to_unit = 2.0 ** -24

    class TrihexSampler(mi.Sampler):
        """Trihex blue-noise point sets per pixel and dimension (see module docs)."""

        def __init__(self, props: "mi.Properties"):
            check_properties(props, _PROPS, _error)
            check_sample_count(prop_int(props, "sample_count", 4, _error))
            base_seed = prop_int(props, "seed", 0, _error, low=0, high=0xFFFFFFFF)
            super().__init__(props)
            self.base_seed = base_seed
            self.table = prop_str(props, "table", "blue", _error)
            self.requested_sets = prop_int(props, "sets", 256, _error, low=1, high=MAX_SETS)
            self.projections = prop_str(props, "projections", "stratified", _error,
                                        PROJECTIONS)
            self.slots_text = prop_str(props, "emitter_slots", "", _error)
            self.slots = read_slots(self.slots_text)
            self.film_prop = read_film(props)
            self._check_table()
            self._bank_key = None
            self.bank = mi.Float(0) if jit else None
            self.n_sets = power_of_two_sets(self.requested_sets, self.sample_count(),
                                            _MAX_BANK_POINTS, f"{PLUGIN} sampler")
            self.film: tuple[int, int] | None = None
            self.spw: int | None = None
            self.layout: tuple[tuple[int, int] | None, int] | None = None
            self.pass_known = True
            self.key = self._opaque(0)
            self.dim = self._opaque(0)
            self.epoch = self._opaque(0)

        # -- configuration -------------------------------------------------------------
        def _check_table(self) -> None:
            from trihex.tablefile import TableError
            from trihex.runtime.lut import load_lut
            try:
                load_lut(self.table)
            except TableError as exc:
                raise _error(f"property 'table': {exc}") from None

        @staticmethod
        def _opaque(value):
            if not jit:
                return int(value)
            v = mi.UInt32(value)
            dr.make_opaque(v)
            return v

        def _ensure_bank(self) -> None:
            spp = self.sample_count()
            key = (self.table, spp, self.requested_sets, self.base_seed, self.projections)
            if key == self._bank_key:
                return
            self.n_sets = power_of_two_sets(self.requested_sets, spp, _MAX_BANK_POINTS,
                                            f"{PLUGIN} sampler")
            arr = point_bank(self.table, spp, self.n_sets, self.base_seed, self.projections)
            self.bank = mi.Float(np.ascontiguousarray(arr.ravel())) if jit else arr
            self._bank_key = key

        def _bind(self, wavefront: int) -> None:
            """The film and the lanes per pixel of this wavefront (module docs, Passes)."""
            spp = self.sample_count()
            film = self.film_prop if self.film_prop is not None else find_film(self)
            self.spw = samples_per_wavefront(wavefront, spp, film)
            self.film = film
            self.pass_known = film is not None or wavefront < spp
            if wavefront > 1:
                self.layout = film, self.spw

        def set_sample_count(self, spp: int) -> None:
            super().set_sample_count(check_sample_count(spp))
            self._ensure_bank()

        def seed(self, seed=0, wavefront_size: int = 0xFFFFFFFF) -> None:
            super().seed(seed, wavefront_size)
            self._ensure_bank()
            if jit:
                self._bind(self.wavefront_size())
            s = mi.UInt32(seed) if jit else int(seed)
            self.key = mi.sample_tea_32(mi.UInt32(self.base_seed) if jit else self.base_seed,
                                        s)[0]
            if jit:
                dr.make_opaque(self.key)
            self.dim = self._opaque(0)
            self.epoch = self._opaque(0)

        def advance(self) -> None:
            if jit and not self.pass_known:
                raise _error(f"advance() on a wavefront of {self.wavefront_size()} lanes "
                             "whose film is unknown: a multi-pass render (integrator "
                             "'samples_per_pass', or over 2^32 lanes) needs the sampler "
                             "properties 'film_width' and 'film_height' (the film's sample "
                             "grid)")
            self.dim = self._opaque(0)
            self.epoch = self.epoch + 1
            if jit:
                dr.make_opaque(self.epoch)

        def schedule_state(self) -> None:
            if jit:
                dr.schedule(self.key, self.dim, self.epoch)

        # -- sampling ------------------------------------------------------------------
        def _lane(self):
            """(two hashes of (render key, pixel, set epoch, dimension), sample index, pixel,
            dimension, set epoch) per lane (module docs, Passes)."""
            spp = self.sample_count()
            if jit:
                if self.spw is None:
                    raise _error("seed() the sampler before drawing samples")
                idx = dr.arange(mi.UInt32, self.wavefront_size())
                spw, chunks = self.spw, spp // self.spw
                pixel = idx // spw
                s = (self.epoch % chunks) * spw + idx % spw
                epoch = self.epoch // chunks
            else:
                s, pixel, epoch = self.epoch % spp, 0, (self.epoch // spp) & 0xFFFF
            d = self.dim
            self.dim = d + 1
            h0, h1 = mi.sample_tea_32(pixel + self.key, d + epoch * 0x10000)
            return h0, h1, s, pixel, d, epoch

        def _slot_code(self, point, j, pixel, d, epoch):
            """The slot code of the listed emitter dimensions (module docs), else ``point``."""
            spp, total = self.sample_count(), len(self.slots) * self.sample_count()
            g = mi.sample_tea_32(pixel + self.key, 0x5107 + epoch * 0x10000)[0]
            if not jit:
                if d not in self.slots:
                    return point
                x = (self.slots.index(d) * spp + j + 0.5) / total
                return mi.Point2f(x, (g >> 8) * to_unit)
            k = mi.UInt32(0)
            hit = mi.Bool(False)
            for i, sd in enumerate(self.slots):
                m = d == sd
                hit |= m
                k = dr.select(m, i, k)
            code = mi.Point2f((mi.Float(k * spp + j) + 0.5) * (1.0 / total),
                              mi.Float(g >> 8) * to_unit)
            return dr.select(hit, code, point)

        def next_2d(self, active=True):
            spp = self.sample_count()
            h0, h1, s, pixel, d, epoch = self._lane()
            j = mi.permute_kensler(s, spp, h1, active) if jit else mi.permute_kensler(s, spp, h1)
            g0, g1 = mi.sample_tea_32(h1, h0)
            shift_x = mi.Float(g0 >> 8) * to_unit if jit else (g0 >> 8) * to_unit
            shift_y = mi.Float(g1 >> 8) * to_unit if jit else (g1 >> 8) * to_unit
            set_id = h0 & (self.n_sets - 1)
            if jit:
                p = dr.gather(mi.Point2f, self.bank, set_id * spp + j, active)
                x, y = p.x + shift_x, p.y + shift_y
                x = dr.select(x >= 1, x - 1, x)
                y = dr.select(y >= 1, y - 1, y)
                point = mi.Point2f(x, y)
            else:
                px, py = self.bank[set_id, j]
                x = (float(px) + shift_x) % 1.0
                y = (float(py) + shift_y) % 1.0
                point = mi.Point2f(min(x, _BELOW_ONE), min(y, _BELOW_ONE))
            return self._slot_code(point, j, pixel, d, epoch) if self.slots else point

        def next_1d(self, active=True):
            spp = self.sample_count()
            h0, h1, s = self._lane()[:3]
            j = mi.permute_kensler(s, spp, h1, active) if jit else mi.permute_kensler(s, spp, h1)
            jitter = mi.sample_tea_float32(h0, s + 0x51ED27)
            u = (mi.Float(j) + jitter) * (1.0 / spp) if jit else (j + jitter) / spp
            return dr.minimum(u, _BELOW_ONE) if jit else min(u, _BELOW_ONE)

        # -- copies --------------------------------------------------------------------
        def _props(self) -> "mi.Properties":
            p = mi.Properties(PLUGIN)
            p["sample_count"] = self.sample_count()
            p["seed"] = self.base_seed
            p["table"] = self.table
            p["sets"] = self.requested_sets
            p["projections"] = self.projections
            if self.slots:
                p["emitter_slots"] = self.slots_text
            if self.film_prop is not None:
                p["film_width"], p["film_height"] = self.film_prop
            return p

        def fork(self):
            return TrihexSampler(self._props())

        def clone(self):
            c = TrihexSampler(self._props())
            c.bank, c.n_sets, c._bank_key = self.bank, self.n_sets, self._bank_key
            if not jit:
                c.key, c.dim, c.epoch = self.key, self.dim, self.epoch
            if jit and self.wavefront_size() > 0:
                c.film_prop = self.film              # the same layout, not searched again
                c.seed(0, self.wavefront_size())     # stores the wavefront size
                c.film_prop = self.film_prop
                c.key, c.dim, c.epoch = (mi.UInt32(v) for v in (self.key, self.dim, self.epoch))
            return c

        def to_string(self) -> str:
            """The configuration; the film and samples per wavefront of the last seeding with
            more than one lane (``mi.render`` re-seeds with one lane after rendering)."""
            film, spw = self.layout if self.layout is not None else (self.film_prop, None)
            extra = (f", film={film[0]}x{film[1]}" if film is not None else "") + \
                (f", samples_per_wavefront={spw}" if spw is not None else "")
            return (f"TrihexSampler[sample_count={self.sample_count()}, table='{self.table}', "
                    f"sets={self.n_sets}, projections='{self.projections}', "
                    f"emitter_slots='{self.slots_text}', seed={self.base_seed}{extra}]")

    return TrihexSampler


_BELOW_ONE = float(np.float32(1.0) - np.float32(2.0 ** -24))


def register(variant: str | None = None) -> None:
    """Register ``trihex`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("sampler", PLUGIN, make_sampler_class, variant)
