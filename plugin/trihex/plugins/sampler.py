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
     configuration and cached; the default configurations ship with the tables), rounded
     down to a power of two and to at most 2^22 points in all (a warning names the value
     used). (Default: 256)
 * - projections
   - |string|
   - ``stratified``: both 1D projections of every set stratified, its 2D order kept;
     ``trihex``: the raw sets. (Default: ``stratified``)
 * - emitter_slots
   - |string|
   - Comma-separated sample dimensions (every ``next_1d``/``next_2d`` call of a sample,
     from 0) that hand ``trihex_envmap`` slot codes; ``"1"`` for ``direct`` with a pinhole
     camera in RGB. (Default: none)
 * - mode
   - |string|
   - ``auto``: ``film`` where it is valid (JIT variant, sensor found, non-box filter,
     camera-ray integrator), else ``pixel``; ``pixel``: a set per pixel for the film
     position (``pixel_points``); ``film``: the film positions (dimension 0) from one set
     over the whole film (``film_points``), the other dimensions from per-pixel sets sized
     to each pixel's share of it (see Film mode). (Default: ``auto``)
 * - dims
   - |string|
   - The dimensions after the film position: ``cmj``, correlated multi-jittered sets of
     the pixel's count (``trihex.runtime.cmj``); ``trihex``, trihex sets. (Default: ``cmj``)
 * - film_points
   - |string|
   - Film mode's film positions: ``tiles``, a projective film tile (both projections of
     every pixel-sized cell stratified, blue noise across the cells) where the table
     ``tables/film_tiles.npz`` has the pass's samples per pixel (powers of two to 256),
     else the trihex film set; ``trihex``, always the trihex film set. (Default: ``tiles``)
 * - pixel_points
   - |string|
   - Per-pixel mode's film positions: ``cmj``, a correlated multi-jittered set of spp
     points per pixel (Kensler's, as ``multijitter``'s); ``trihex``, a trihex bank set
     (``table``, ``sets``, ``projections``), toroidally shifted. (Default: ``cmj``)
 * - film_width, film_height
   - |int|
   - The film's sample grid (crop size, plus twice the filter border with
     ``sample_border``; the full film size for ``ptracer``), both or neither; JIT variants
     only. Overrides the search for the
     sensor (see Passes); needed for multi-pass renders, and for film mode, when the
     sampler cannot find its sensor; in film mode they must match the sensor's grid when
     it is found. (Default: found from the calling Python frames)

How it samples (the design, with its measurements, is in docs/design.md, "The trihex
sampler"):

* **The film position** (the first ``next_2d`` after ``seed()``/``advance()``: Mitsuba's
  camera sample). Film mode: per render seed and pass, either one projective film tile
  repeated over the sample grid, moved by a uniform shift and turned by a random symmetry
  (``trihex.runtime.film_tiles``), or one exact-count trihex set of W H spw points
  (``trihex.plugins.film``); lanes follow the pixel each point lies in (with tiles at 8 to
  32 samples per pass, each lane block holds its own pixel's points first). The
  point is returned relative to the lane's pixel, so it may lie outside [0, 1)^2 (only a
  non-box filter splats it where it went). Per-pixel
  mode: point ``permute_kensler(s)`` of the pixel's CMJ set of spp points
  (``pixel_points='cmj'``: a box filter integrates each pixel alone, where CMJ beats the
  trihex sets on edges), or of a bank set, chosen and toroidally shifted per pixel and
  dimension.
* **The later dimensions** are drawn per pixel: in film mode per the pixel that the film
  point lies in, for that pixel's count n_q. ``dims='cmj'``: correlated multi-jittered sets
  (Kensler's formula per pixel; in film mode a bank of exactly-n_q-point CMJ sets with
  Kensler's permutations, ``trihex.runtime.cmj``, whose points and sub-strata are shifted
  cyclically, jittered); ``dims='trihex'``: trihex bank sets. ``next_1d`` is a permuted
  stratified set. Every sample is exactly uniform, so estimators are unbiased.
* **Passes** (JIT variants). Lane l is pixel l // spw, spw = wavefront / (W H) with the
  film found from the sensor among the calling frames (or ``film_width``/``film_height``);
  in pixel mode the passes of a pixel visit one set, in film mode each pass draws its own
  film set. A layout the sampler cannot honour raises a PluginError, never a wrong image.
* **Caller-placed film points** (``seed_points``, used by ``trihex_adaptive``): lane l is a
  point in pixel q of rank r among the pixel's n_q; every ``next_*`` draws the pixel's
  stratified set of n_q (``trihex.plugins.strata``).
* **Cost.** All heavy work is in ``seed()``/``set_sample_count()``/``advance()``;
  ``next_*`` are hashes and gathers, seeds are opaque (no recompiles), ``clone()`` shares
  the immutable banks. Scalar variants render per pixel (the sample index is the advance
  counter).
"""
from __future__ import annotations

import numpy as np

import warnings
import weakref

from trihex.memory import trim_heap
from trihex.runtime.bank import (MAX_BANK_POINTS, film_count_range, film_sets, point_bank,
                                 power_of_two_sets)
from trihex.runtime.cmj import BANK_SETS as CMJ_BANK_SETS
from trihex.runtime.cmj import TEA_ROUNDS as ROUNDS
from trihex.runtime.cmj import cmj_grid, shift_grid, strata_bank
from trihex.plugins.filmsize import find_sensor_film
from trihex.plugins.registry import (PluginError, check_properties,
                                     prop_int, prop_str)

PLUGIN = "trihex"
PROJECTIONS = ("stratified", "trihex")
_PROPS = ("sample_count", "seed", "table", "sets", "projections", "emitter_slots",
          "film_width", "film_height", "mode", "dims", "film_points", "pixel_points")
MODES = ("auto", "pixel", "film")
#: What draws the dimensions after the film position: correlated multi-jittered sets of the
#: pixel's count, or trihex sets (module docs).
DIMS = ("cmj", "trihex")
#: Film mode's film positions: projective film tiles where the table has the pass's
#: samples per pixel (else the trihex film set), or always the trihex film set.
FILM_POINTS = ("tiles", "trihex")
#: Per-pixel mode's film positions: a correlated multi-jittered set, or a trihex bank set.
PIXEL_POINTS = ("cmj", "trihex")
MAX_SAMPLE_COUNT = 1 << 20
#: Film tiles' samples per wavefront whose lanes keep their own pixel's points first
#: (``_aligned_lanes``): a lane block is then one or two whole packets of the LLVM
#: backend's lanes (16 on the machine that measured it, 8 with AVX2), which Mitsuba's
#: splat takes in one piece; other counts keep pixel order (results, "Lane order and
#: Mitsuba's splat").
ALIGNED_SPW = (8, 32)
MAX_SETS = 1 << 14                  # a bank's build time grows with its sets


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

    def _find(prefix, q, target, active):
        """(q, prefix[q], prefix[q + 1]) per lane: from the hint q, the entry whose range
        [prefix[q], prefix[q + 1]) of a prefix sum holds ``target`` (the film's lane
        searches; ``active`` lanes only)."""
        a = dr.gather(mi.UInt32, prefix, q, active)
        b = dr.gather(mi.UInt32, prefix, q + 1, active)

        def step(q, a, b):
            return q + 1, b, dr.gather(mi.UInt32, prefix, q + 2)

        return dr.while_loop((q, a, b), lambda q, a, b: active & (b <= target), step,
                             labels=("q", "a", "b"), label="trihex_film_find")

    def _cyclic(v, period, bits):
        """(v + floor(period u)) mod period for an integer-valued Float v < period, u the top
        24 bits of the UInt32 ``bits``: a cyclic shift, uniform to within period / 2^24."""
        v = v + dr.floor(period * (mi.Float(bits >> 8) * to_unit))
        return dr.select(v >= period, v - period, v)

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
            self.mode = prop_str(props, "mode", "auto", _error, MODES)
            self.dims = prop_str(props, "dims", "cmj", _error, DIMS)
            self.film_points = prop_str(props, "film_points", "tiles", _error, FILM_POINTS)
            self.pixel_points = prop_str(props, "pixel_points", "cmj", _error, PIXEL_POINTS)
            self.film_source = ""            # what placed the last film set's points
            self.grid = cmj_grid(self.sample_count())
            self._check_table()
            self._bank_key = None
            self.bank = mi.Float(0) if jit else None
            self.n_sets = power_of_two_sets(self.requested_sets, self.sample_count(),
                                            MAX_BANK_POINTS, f"{PLUGIN} sampler")
            self.film: tuple[int, int] | None = None
            self.spw: int | None = None
            self.layout: tuple[tuple[int, int] | None, int] | None = None
            self.pass_known = True
            self.key = self._opaque(0)
            self.dim = self._opaque(0)
            self.epoch = self._opaque(0)
            # film mode (module docs, Film mode): host-side state, and the film set of the
            # current pass as JIT arrays (placeholders while inactive)
            self.film_active = False         # this wavefront's first next_2d is the film's
            self.film_note = ""              # why film mode is off for this wavefront
            self.origin = None               # weakref to the sampler this one was cloned from
            self._calls = 0                  # next_* calls since seed()/advance() (Python)
            self._pass = 0                   # passes since seed() (Python)
            self._render_seed = 0
            self._fs = None                  # the FilmSet (host metadata)
            self.fl_offset = self.fl_q = self.fl_r = self.fl_n = self.fl_boff = None
            self.fbank = self.fperm = self.fbank_off = self.fgrid = None  # banks in use
            self.fbank_mask = self._opaque(0)
            self._fbank_key = None
            self.points = None               # (pixel, rank, count) of caller-placed lanes

        # -- configuration -------------------------------------------------------------
        def _check_table(self) -> None:
            """The table exists and is a LUT table (its metadata: the members are read only
            when a bank or a film set is built). ``mode='film'`` with ``film_points='trihex'``
            needs them for every film set: they are loaded here, while Mitsuba loads the rest
            of the scene; otherwise they are loaded at the first film set (film tiles, and a
            render that falls back, never read them)."""
            from trihex.tablefile import TableError
            from trihex.runtime.lut import load_lut, lut_identity
            try:
                lut_identity(self.table)
                if self.mode == "film" and jit and self.film_points == "trihex":
                    load_lut(self.table)
            except TableError as exc:
                raise _error(f"property 'table': {exc}") from None

        @staticmethod
        def _table_call(fn, *args):
            """fn(*args), a TableError (a table read only now) as a one-line PluginError."""
            from trihex.tablefile import TableError
            try:
                return fn(*args)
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
            self.n_sets = power_of_two_sets(self.requested_sets, spp, MAX_BANK_POINTS,
                                            f"{PLUGIN} sampler")
            if "trihex" in (self.pixel_points, self.dims):   # the sets _trihex_2d reads
                arr = self._table_call(point_bank, self.table, spp, self.n_sets,
                                       self.base_seed, self.projections)
                self.bank = mi.Float(np.ascontiguousarray(arr.ravel())) if jit else arr
            self._bank_key = key

        def _bind(self, wavefront: int) -> None:
            """The film and the lanes per pixel of this wavefront (module docs, Passes), and
            whether film mode is on for it (module docs, Film mode)."""
            spp = self.sample_count()
            found = find_sensor_film(self)
            if (self.mode != "pixel" and wavefront > 1 and found is not None
                    and self.film_prop is not None and not found.adjoint
                    and found.grid != self.film_prop):
                raise _error(f"mode '{self.mode}': the properties film_width x film_height = "
                             f"{self.film_prop[0]}x{self.film_prop[1]} do not match the "
                             f"sensor's sample grid {found.grid[0]}x{found.grid[1]} (crop "
                             "size, plus twice the filter border with sample_border)")
            film = self.film_prop if self.film_prop is not None else (
                found.grid if found is not None else None)
            self.spw = samples_per_wavefront(wavefront, spp, film)
            self.film = film
            self.pass_known = film is not None or wavefront < spp
            if wavefront > 1:
                self.layout = film, self.spw
            self.film_active = False
            if self.mode == "pixel" or wavefront == 1:
                return                               # film_note: the last render's
            self.film_note = ""
            if film is None and self.mode == "auto":
                self.film_note = "film unknown"
                return
            if film is None:
                raise _error(f"mode 'film' on a wavefront of {wavefront} lanes whose film is "
                             "unknown: set the properties 'film_width' and 'film_height' "
                             "(the film's sample grid: crop size, plus twice the filter "
                             "border with sample_border)")
            if found is not None and found.adjoint:
                self.film_note = "adjoint integrator"
            elif found is not None and found.box_filter:
                self.film_note = "box filter"
            elif found is None:
                self.film_note = "filter unchecked"
            if self.film_note in FALLBACK:
                if self.mode == "film":
                    warnings.warn(f"[{PLUGIN} sampler] mode 'film' falls back to per-pixel "
                                  f"sets for this render: {FALLBACK[self.film_note]}",
                                  stacklevel=4)
                return
            if self.film_note and self.mode == "auto":  # the filter may be a box: per-pixel
                return
            self.film_active = True

        def set_sample_count(self, spp: int) -> None:
            super().set_sample_count(check_sample_count(spp))
            self.grid = cmj_grid(spp)
            self._ensure_bank()

        def seed(self, seed=0, wavefront_size: int = 0xFFFFFFFF) -> None:
            super().seed(seed, wavefront_size)
            self._ensure_bank()
            if jit:
                self._bind(self.wavefront_size())
            self._calls, self._pass = 0, 0
            self.points = None
            s = mi.UInt32(seed) if jit else int(seed)
            self.key = mi.sample_tea_32(mi.UInt32(self.base_seed) if jit else self.base_seed,
                                        s)[0]
            if jit:
                dr.make_opaque(self.key)
            self.dim = self._opaque(0)
            self.epoch = self._opaque(0)
            # a film set's per-lane state belongs to its wavefront only: drop it (the
            # sampler's attributes are loop state of the integrators' symbolic loops)
            self._fs = None
            self.fl_offset = self.fl_q = self.fl_r = self.fl_n = self.fl_boff = None
            if jit and self.film_active:
                self._render_seed = int(seed) if isinstance(seed, int) else \
                    int(mi.UInt32(seed)[0])
                self._make_film_set()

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
            self._calls = 0
            self._pass += 1
            if jit and self.film_active:
                self._make_film_set()

        def seed_points(self, seed: int, pixel, rank, count, epoch: int = 0) -> None:
            """Seed a wavefront whose lanes are film points placed by the caller
            (``trihex_adaptive``): lane l lies in pixel ``pixel[l]`` and is point ``rank[l]``
            of that pixel's ``count[l]`` (UInt32 arrays). Every later ``next_1d`` /
            ``next_2d`` draws the pixel's stratified set of that count
            (``trihex.plugins.strata``), keyed by (seed, pixel, ``epoch``, dimension), so
            passes with distinct epochs (an int, or one per lane) are independent. JIT variants
            only."""
            from trihex.plugins.camera import jit_array
            self.seed(seed, 1)       # the key, dimension 0, no film set: the caller places
            if not np.isscalar(epoch):                     # the points
                self.epoch = jit_array(mi.UInt32, epoch, np.uint32)
            elif epoch:
                self.epoch = self._opaque(epoch)
            self.points = tuple(a if isinstance(a, mi.UInt32) else
                                jit_array(mi.UInt32, a, np.uint32) for a in (pixel, rank, count))

        def _points_next(self, dims: int):
            from trihex.plugins import strata
            pixel, rank, count = self.points
            d = self.dim
            self.dim = d + 1
            key = mi.sample_tea_32(pixel + self.key, d + self.epoch * 0x10000, ROUNDS)[0]
            if dims == 1:
                return strata.sample_1d(rank, count, key)
            return strata.sample_2d(rank, count, key)

        def schedule_state(self) -> None:
            if jit:
                dr.schedule(self.key, self.dim, self.epoch)

        # -- film mode -----------------------------------------------------------------
        def _make_film_set(self) -> None:
            """This pass's film points: a projective film tile where the table has the
            pass's samples per pixel, else the trihex film set (module docs, Film mode)."""
            from trihex.runtime.film_tiles import load_film_tiles
            tiles = load_film_tiles().get(self.spw) if self.film_points == "tiles" else None
            if tiles is not None:
                self._tile_lanes(tiles)
            else:
                self._film_set_lanes()

        def _tile_lanes(self, tiles) -> None:
            """Every lane's film offset, pixel, rank and count from one tile of this pass
            (``trihex.runtime.film_tiles``; its host twin ``film_points``). A lane's point
            is point r of the pixel q it lies in: pixel q holds, in this order, quadrant 3
            of cell (x-1, y-1), 2 of (x, y-1), 1 of (x-1, y) and 0 of (x, y). Lanes hold
            (q, r) so that a packet of lanes splats into few pixels, as multijitter's: in
            pixel order, or, for ``ALIGNED_SPW``, each lane's own pixel first
            (``_lane_tables``). The host computes the tile's quadrant tables (T^2 n points)
            and prefix sums of the pixel counts, the kernel the rest."""
            from trihex.runtime import film_tiles as ft
            from trihex.plugins.camera import jit_array
            w, h = self.film
            n, t = self.spw, tiles.side
            d = ft.draw(tiles, [self.base_seed, self._render_seed, self._pass, 0x711E])
            pts = ft.transformed(tiles, d)
            quad, counts = ft.quadrants(pts, d.shift)
            order = np.argsort(quad, axis=1, kind="stable")          # a cell's quadrants
            pts = np.take_along_axis(pts, order[..., None], axis=1)  # one after the other
            qstart = np.cumsum(counts, axis=1) - counts
            nq = ft.pixel_counts(counts, d, t, w, h).reshape(-1)
            self._film_banks(int(nq.min()), int(nq.max()))
            self.film_source = f"tiles {t}x{t}"
            lanes = self._lane_tables(nq.astype(np.uint32))
            del nq
            p32 = pts.astype(np.uint32)
            # aligned copies: Dr.Jit reads numpy in place, and the alignment enters the kernel
            words = jit_array(mi.UInt32, (p32[..., 0] | (p32[..., 1] << 16)).reshape(-1),
                              np.uint32)
            cnt = jit_array(mi.UInt32, np.concatenate([counts, qstart], 1).reshape(-1),
                            np.uint32)
            lanes = [jit_array(mi.UInt32, a, np.uint32) for a in lanes]
            ox, oy = self._opaque(d.offset[0]), self._opaque(d.offset[1])
            idx = dr.arange(mi.UInt32, w * h * n)
            if self._aligned():
                q, r, count = self._aligned_lanes(idx, *lanes)
            else:
                q, a, b = self._lane_pixels(idx, *lanes)
                r, count = idx - a, b - a
            py = q // w
            px = q - py * w
            fw, fh = self._opaque(w), self._opaque(h)
            xl = dr.select(px == 0, fw - 1, px - 1)                 # around the film
            yu = dr.select(py == 0, fh - 1, py - 1)

            def tile_cell(i, j):                   # T a constant: no division in the kernel
                return ((j + oy) % t) * t + (i + ox) % t

            c3 = dr.gather(mi.UInt32, cnt, tile_cell(xl, yu) * 8 + 3)
            c2 = dr.gather(mi.UInt32, cnt, tile_cell(px, yu) * 8 + 2)
            c1 = dr.gather(mi.UInt32, cnt, tile_cell(xl, py) * 8 + 1)
            g3, g2, g1 = r < c3, r < c3 + c2, r < c3 + c2 + c1
            cx = dr.select(g3 | (~g2 & g1), xl, px)                  # the point's cell
            cy = dr.select(g2, yu, py)
            quadrant = dr.select(g3, 3, dr.select(g2, 2, dr.select(g1, 1, 0)))
            within = r - dr.select(g3, 0, dr.select(g2, c3, dr.select(g1, c3 + c2,
                                                                      c3 + c2 + c1)))
            tc = tile_cell(cx, cy)
            k = dr.gather(mi.UInt32, cnt, tc * 8 + 4 + quadrant) + within
            word = dr.gather(mi.UInt32, words, tc * self._opaque(n) + k)
            j0, j1 = mi.sample_tea_32(idx, self.key + 0x6A09E667, ROUNDS)
            u = (mi.Float(word & 0xFFFF) + mi.Float(j0 >> 8) * to_unit) * (1.0 / 65536)
            v = (mi.Float(word >> 16) + mi.Float(j1 >> 8) * to_unit) * (1.0 / 65536)
            sx, sy = (dr.opaque(mi.Float, c) for c in d.shift)
            fx = sx + dr.minimum(u, _BELOW_ONE)                     # in [0, 2)
            fy = sy + dr.minimum(v, _BELOW_ONE)
            lane = idx // n
            ly = lane // w
            lx = lane - ly * w
            wf, hf = mi.Float(fw), mi.Float(fh)
            fx = dr.select(mi.Float(cx) + fx >= wf, fx - wf, fx)
            fy = dr.select(mi.Float(cy) + fy >= hf, fy - hf, fy)
            self.fl_offset = mi.Point2f(mi.Float(mi.Int32(cx) - mi.Int32(lx)) + fx,
                                        mi.Float(mi.Int32(cy) - mi.Int32(ly)) + fy)
            self.fl_q, self.fl_r, self.fl_n = q, r, count
            self.fl_boff = dr.gather(mi.UInt32, self.fbank_off, self.fl_n)

        def _aligned(self) -> bool:
            """Whether this pass's film tile lanes keep their own pixel's points first."""
            return ALIGNED_SPW[0] <= self.spw <= ALIGNED_SPW[1]

        def _lane_tables(self, nq: np.ndarray) -> tuple[np.ndarray, ...]:
            """The host's tables of the lane layout for the pixel counts ``nq`` (uint32):
            where ``_aligned``, (counts, excess prefix, shortfall prefix, hint) for
            ``_aligned_lanes``; else pixel order, (start, hint) for ``_lane_pixels``
            (module docs, Film mode)."""
            n = self.spw
            wh = len(nq)
            if self._aligned():
                over, under = np.maximum(nq, n) - n, np.maximum(nq, n) - nq
                excess = np.zeros(wh + 1, np.uint32)        # lanes < 2^32: 4 bytes a pixel
                np.cumsum(over, dtype=np.uint32, out=excess[1:])
                short = np.cumsum(under, dtype=np.uint32) - under  # missing before block P
                hint = np.searchsorted(excess, short, "right") - 1
                return nq, excess, short, hint
            start = np.zeros(wh + 1, np.uint32)
            np.cumsum(nq, dtype=np.uint32, out=start[1:])
            hint = np.searchsorted(start, np.arange(wh, dtype=np.uint32) * np.uint32(n),
                                   "right") - 1
            return start, hint

        def _aligned_lanes(self, idx, npix, excess, short, hint):
            """(q, r, n_q) per lane: lane i of block P holds point i of pixel P while i <
            n_P; the rest of a block short of spw holds the excess points (ranks spw ..
            n_q - 1) of the pixels with more, the g-th excess point for the g-th missing
            lane (``excess``, ``short``: their prefix sums; ``hint``: the pixel holding
            excess point short[P])."""
            n = self.spw
            block = idx // n
            i = idx - block * n
            n_p = dr.gather(mi.UInt32, npix, block)
            own = i < n_p
            g = dr.gather(mi.UInt32, short, block, ~own) + i - n_p
            q, first, _ = _find(excess, dr.gather(mi.UInt32, hint, block, ~own), g, ~own)
            r = dr.select(own, i, n + g - first)
            q = dr.select(own, block, q)
            return q, r, dr.select(own, n_p, dr.gather(mi.UInt32, npix, q, ~own))

        def _lane_pixels(self, idx, start, hint):
            """(q, a, b) per lane: the pixel q holding lane idx in pixel order, and its
            lanes a .. b - 1 (``start``: the first lane of every pixel; ``hint``: the pixel
            holding lane P spw, the first lane of lane pixel P)."""
            return _find(start, dr.gather(mi.UInt32, hint, idx // self.spw), idx, True)

        def _film_set_lanes(self) -> None:
            """This pass's film set (a fresh one per render seed and pass) as 2 bytes a lane,
            the banks of the per-pixel sets its pixel counts need, and every lane's film
            offset, pixel, rank and count (module docs, Film mode)."""
            from trihex.runtime.lut import load_lut
            from trihex.plugins.film import film_set
            self.film_source = "trihex film set"
            w, h = self.film
            n = w * h * self.spw
            fs = film_set(w, h, self.spw, [self.base_seed, self._render_seed, self._pass,
                                           0xF11A], self._table_call(load_lut, self.table))
            words = mi.UInt32(fs.words)        # read in place (LLVM; CUDA copies it)
            fs.frac = fs.words = None
            counts = fs.counts()
            lo, hi = int(counts.min()), int(counts.max())
            self._fs = fs
            self._film_banks(lo, hi)
            self._table_call(load_lut, self.table).release_pages()   # before the render runs
            trim_heap()
            start, hint = mi.UInt32(fs.start), mi.UInt32(fs.hint)
            fs.start = fs.hint = None                     # on the JIT side now
            # per lane, once (symbolic: these expressions enter the render kernel)
            idx = dr.arange(mi.UInt32, n)
            pixel = idx // self.spw
            q, a, b = self._lane_pixels(idx, start, hint)
            word = dr.gather(mi.UInt32, words, idx >> 1)
            word = word >> ((idx & 1) << 4)
            j0, j1 = mi.sample_tea_32(idx, self.key + 0x6A09E667, ROUNDS)
            fx = (mi.Float(word & 0xFF) + mi.Float(j0 >> 8) * to_unit) * (1.0 / 256)
            fy = (mi.Float((word >> 8) & 0xFF) + mi.Float(j1 >> 8) * to_unit) * (1.0 / 256)
            qy = q // w
            py = pixel // w
            dx = mi.Int32(q - qy * w) - mi.Int32(pixel - py * w)
            dy = mi.Int32(qy) - mi.Int32(py)
            self.fl_offset = mi.Point2f(mi.Float(dx) + dr.minimum(fx, _BELOW_ONE),
                                        mi.Float(dy) + dr.minimum(fy, _BELOW_ONE))
            self.fl_q, self.fl_r, self.fl_n = q, idx - a, b - a
            self.fl_boff = dr.gather(mi.UInt32, self.fbank_off, self.fl_n)

        def _film_banks(self, lo: int, hi: int) -> None:
            """Banks of every size lo..hi (the pixel counts of a film set), ``BANK_SETS`` CMJ
            sets each (``dims='cmj'``) or ``film_sets(sets)`` trihex sets, flat, with the
            offset of each size's bank and its grid (``shift_grid``). The range is at least
            ``film_count_range(spw)``, which holds the counts of nearly every film set, so
            that renders of one configuration keep one bank (built at the first render); a
            film set past it adds only the sizes it lacks. Shared by the process's samplers
            of the configuration."""
            if self._fbank_key is not None and self._fbank_key[0] <= lo and \
                    hi <= self._fbank_key[1] and self._fbank_key[2:] == self._bank_key:
                return
            a, b = film_count_range(self.spw)
            lo, hi = max(1, min(lo, a)), min(MAX_SAMPLE_COUNT, max(hi, b))
            sets = (power_of_two_sets(CMJ_BANK_SETS, hi, MAX_BANK_POINTS) if self.dims == "cmj"
                    else film_sets(self.requested_sets, hi))
            cfg = (mi.variant(), sets, self.dims) + self._bank_key
            if _FILM_BANKS.get("cfg") != cfg:
                _FILM_BANKS.clear()                   # one configuration at a time
                _FILM_BANKS.update(cfg=cfg, sizes={}, flat={})
            sizes = _FILM_BANKS["sizes"]
            for n in range(lo, hi + 1):
                if n not in sizes and self.dims == "cmj":
                    sizes[n] = film_bank(strata_bank(n, sets, self.base_seed), self.base_seed)
                elif n not in sizes:
                    sizes[n] = film_bank(self._table_call(point_bank, self.table, n, sets,
                                                          self.base_seed, self.projections),
                                         self.base_seed)
            if (lo, hi) not in _FILM_BANKS["flat"]:
                offs = np.zeros(hi + 1, np.uint32)              # in points (x, y pairs)
                offs[lo:] = np.cumsum([0] + [sets * n for n in range(lo, hi)])
                span = range(lo, hi + 1)
                grid = np.ones((hi + 1, 2), np.float32)         # (columns, rows) by size
                grid[lo:] = [shift_grid(n) for n in span]
                _FILM_BANKS["flat"] = {(lo, hi): (
                    mi.Float(np.concatenate([sizes[n][0] for n in span])),
                    mi.UInt32(np.concatenate([sizes[n][1] for n in span])),
                    mi.UInt32(offs), mi.Float(grid.ravel()))}
            self.fbank, self.fperm, self.fbank_off, self.fgrid = _FILM_BANKS["flat"][(lo, hi)]
            self.fbank_mask = self._opaque(sets - 1)
            self._fbank_key = (lo, hi) + self._bank_key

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
            h0, h1 = mi.sample_tea_32(pixel + self.key, d + epoch * 0x10000, ROUNDS)
            return h0, h1, s, pixel, d, epoch

        def _slot_code(self, point, j, pixel, d, epoch, spp):
            """The slot code of the listed emitter dimensions (module docs), else ``point``;
            ``spp`` the size of the pixel's sets (the pixel's film count in film mode)."""
            total = len(self.slots) * spp
            g = mi.sample_tea_32(pixel + self.key, 0x5107 + epoch * 0x10000, ROUNDS)[0]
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
            inv = 1.0 / total if isinstance(total, int) else dr.rcp(mi.Float(total))
            code = mi.Point2f((mi.Float(k * spp + j) + 0.5) * inv,
                              mi.Float(g >> 8) * to_unit)
            return dr.select(hit, code, point)

        def next_2d(self, active=True):
            spp = self.sample_count()
            if self.points is not None:
                return self._points_next(2)
            if self.film_active:
                return self._film_next_2d(active)
            film_dim = self._calls == 0 and self.pixel_points != self.dims
            self._calls += 1
            h0, h1, s, pixel, d, epoch = self._lane()
            j = mi.permute_kensler(s, spp, h1, active) if jit else mi.permute_kensler(s, spp, h1)

            def draw(kind):
                return self._cmj_2d(j, h0, h1) if kind == "cmj" else \
                    self._trihex_2d(h0, h1, j, active)

            point = draw(self.dims)
            if film_dim and jit:                   # dimension 0: pixel_points' set
                point = dr.select(d == 0, draw(self.pixel_points), point)
            elif film_dim and d == 0:
                point = draw(self.pixel_points)
            if self.slots:
                point = self._slot_code(point, j, pixel, d, epoch, spp)
            return point

        def _cmj_2d(self, p, h0, h1):
            """Point p of the pixel's correlated multi-jittered set of spp = m x n points
            (Kensler 2013; ``cmj_grid``): cell (p mod m, p div m), sub-strata from two
            permutations shared by the set's columns and rows, a uniform jitter."""
            m, n = self.grid
            col, row = p % m, p // m
            seed = h0 ^ 0x68BC21EB
            if jit:
                sx = mi.permute_kensler(col, m, seed * 0x51633E2D)
                sy = mi.permute_kensler(row, n, seed * 0x02E5BE93)
                # both jitters from one hash, its random word first
                j0, j1 = mi.sample_tea_32(h1 ^ 0xA399D265, p, ROUNDS)
                jx, jy = mi.Float(j0 >> 8) * to_unit, mi.Float(j1 >> 8) * to_unit
                x = (mi.Float(col) + (mi.Float(sy) + jx) * (1.0 / n)) * (1.0 / m)
                y = (mi.Float(row) + (mi.Float(sx) + jy) * (1.0 / m)) * (1.0 / n)
                return mi.Point2f(dr.minimum(x, _BELOW_ONE), dr.minimum(y, _BELOW_ONE))
            sx = mi.permute_kensler(col, m, (seed * 0x51633E2D) & 0xFFFFFFFF)
            sy = mi.permute_kensler(row, n, (seed * 0x02E5BE93) & 0xFFFFFFFF)
            j0, j1 = mi.sample_tea_32(h1 ^ 0xA399D265, p, ROUNDS)
            jx, jy = (j0 >> 8) * to_unit, (j1 >> 8) * to_unit
            x = (col + (sy + jx) / n) / m
            y = (row + (sx + jy) / m) / n
            return mi.Point2f(min(x, _BELOW_ONE), min(y, _BELOW_ONE))

        def _trihex_2d(self, h0, h1, j, active):
            """Point j of the pixel's trihex bank set, toroidally shifted (module docs)."""
            spp = self.sample_count()
            g0, g1 = mi.sample_tea_32(h1, h0)
            shift_x = mi.Float(g0 >> 8) * to_unit if jit else (g0 >> 8) * to_unit
            shift_y = mi.Float(g1 >> 8) * to_unit if jit else (g1 >> 8) * to_unit
            set_id = h0 & (self.n_sets - 1)
            if jit:
                p = dr.gather(mi.Point2f, self.bank, set_id * spp + j, active)
                x, y = p.x + shift_x, p.y + shift_y
                x = dr.select(x >= 1, x - 1, x)
                y = dr.select(y >= 1, y - 1, y)
                return mi.Point2f(x, y)
            px, py = self.bank[set_id, j]
            x = (float(px) + shift_x) % 1.0
            y = (float(py) + shift_y) % 1.0
            return mi.Point2f(min(x, _BELOW_ONE), min(y, _BELOW_ONE))

        def next_1d(self, active=True):
            spp = self.sample_count()
            if self.points is not None:
                return self._points_next(1)
            if self.film_active:
                return self._film_next_1d(active)
            self._calls += 1
            h0, h1, s = self._lane()[:3]
            j = mi.permute_kensler(s, spp, h1, active) if jit else mi.permute_kensler(s, spp, h1)
            jitter = mi.sample_tea_float32(h0, s + 0x51ED27, ROUNDS)
            u = (mi.Float(j) + jitter) * (1.0 / spp) if jit else (j + jitter) / spp
            return dr.minimum(u, _BELOW_ONE) if jit else min(u, _BELOW_ONE)

        # -- film mode sampling (JIT) --------------------------------------------------
        def _film_lane(self):
            """(hashes of (render key, pixel, pass, dimension), rank r of the lane's film
            point in its pixel q, the pixel's count n, q, dimension) per lane (module docs,
            Film mode)."""
            d = self.dim
            self.dim = d + 1
            h0, h1 = mi.sample_tea_32(self.fl_q + self.key, d + self.epoch * 0x10000, ROUNDS)
            return h0, h1, self.fl_r, self.fl_n, self.fl_q, d

        def _film_next_2d(self, active):
            film_dim = self._calls == 0
            self._calls += 1
            h0, h1, r, n, q, d = self._film_lane()
            g0, g1 = mi.sample_tea_32(h1, h0)    # a shift (top bits), the jitters' key
            nf = mi.Float(n)
            k = mi.UInt32(_cyclic(mi.Float(r), nf, h1))           # the set's point r + c
            at = self.fl_boff + (h0 & self.fbank_mask) * n + k
            b = dr.gather(mi.Point2f, self.fbank, at, active)
            if self.dims == "cmj":      # sub-strata shifted (keeps the CMJ), jittered
                grid = dr.gather(mi.Point2f, self.fgrid, n)       # (columns, rows)
                col = dr.floor(b.x / grid.y)                      # x = column * rows + sub
                row = dr.floor(b.y / grid.x)                      # y = row * columns + sub
                # h0's top 24 bits: the set index takes at most its low 8 (BANK_SETS)
                x = col * grid.y + _cyclic(b.x - col * grid.y, grid.y, h0)
                y = row * grid.x + _cyclic(b.y - row * grid.x, grid.x, g0)
                j0, j1 = mi.sample_tea_32(g1, r, ROUNDS)          # both jitters, one hash
                x = (x + mi.Float(j0 >> 8) * to_unit) / nf
                y = (y + mi.Float(j1 >> 8) * to_unit) / nf
                point = mi.Point2f(dr.minimum(x, _BELOW_ONE), dr.minimum(y, _BELOW_ONE))
            else:
                x = b.x + mi.Float(g0 >> 8) * to_unit
                y = b.y + mi.Float(g1 >> 8) * to_unit
                point = mi.Point2f(dr.select(x >= 1, x - 1, x), dr.select(y >= 1, y - 1, y))
            if self.slots:
                j = dr.gather(mi.UInt32, self.fperm, at, active)
                point = self._slot_code(point, j, q, d, self.epoch, n)
            if film_dim:
                point = dr.select(d == 0, self.fl_offset, point)
            return point

        def _film_next_1d(self, active):
            self._calls += 1
            h0, h1, r, n = self._film_lane()[:4]
            j = dr.gather(mi.UInt32, self.fperm, self.fl_boff + (h0 & self.fbank_mask) * n + r,
                          active)                                   # stratum of rank r
            j = _cyclic(mi.Float(j), mi.Float(n), h1)        # a uniform shift: every rank uniform
            jitter = mi.sample_tea_float32(h0, r + 0x51ED27, ROUNDS)
            return dr.minimum((j + jitter) / mi.Float(n), _BELOW_ONE)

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
            if self.mode != "auto":
                p["mode"] = self.mode
            if self.dims != "cmj":
                p["dims"] = self.dims
            if self.film_points != "tiles":
                p["film_points"] = self.film_points
            if self.pixel_points != "cmj":
                p["pixel_points"] = self.pixel_points
            return p

        def fork(self):
            return TrihexSampler(self._props())

        def clone(self):
            c = TrihexSampler(self._props())
            c.bank, c.n_sets, c._bank_key = self.bank, self.n_sets, self._bank_key
            c.origin = weakref.ref(self)            # find_sensor_film finds the original's
            if not jit:
                c.key, c.dim, c.epoch = self.key, self.dim, self.epoch
                c._calls, c._pass = self._calls, self._pass
            if jit and self.wavefront_size() > 0:
                c.film_prop = self.film              # the same layout, not searched again
                mode, c.mode = c.mode, "pixel"       # the film set is shared, not rebuilt
                c.seed(0, self.wavefront_size())     # stores the wavefront size
                c.film_prop, c.mode = self.film_prop, mode
                c.key, c.dim, c.epoch = (mi.UInt32(v) for v in (self.key, self.dim, self.epoch))
                c.layout = self.layout
                for name in ("film_active", "film_note", "_calls", "_pass", "_render_seed",
                             "_fs", "fl_offset", "fl_q", "fl_r", "fl_n", "fl_boff",
                             "fbank", "fperm", "fbank_off", "fgrid", "fbank_mask", "_fbank_key",
                             "points", "film_source"):
                    setattr(c, name, getattr(self, name))
            return c

        def to_string(self) -> str:
            """The configuration; the film and samples per wavefront of the last seeding with
            more than one lane (``mi.render`` re-seeds with one lane after rendering)."""
            film, spw = self.layout if self.layout is not None else (self.film_prop, None)
            extra = (f", film={film[0]}x{film[1]}" if film is not None else "") + \
                (f", samples_per_wavefront={spw}" if spw is not None else "")
            mode = self.mode
            if mode != "pixel" and not jit:
                mode += " (scalar: per-pixel)"
            elif mode == "film" and self.film_note in FALLBACK:
                mode += " (per-pixel: " + self.film_note + ")"
            elif mode == "film" and (self.film_note or self.film_source):
                mode += " (" + "; ".join(t for t in (self.film_source, self.film_note) if t) + ")"
            elif mode == "auto" and self.layout is not None:
                mode += " (per-pixel: " + self.film_note + ")" if self.film_note else \
                    f" (film: {self.film_source})" if self.film_source else " (film)"
            return (f"TrihexSampler[sample_count={self.sample_count()}, mode='{mode}', "
                    f"dims='{self.dims}', film_points='{self.film_points}', "
                    f"pixel_points='{self.pixel_points}', "
                    f"table='{self.table}', sets={self.n_sets}, "
                    f"projections='{self.projections}', "
                    f"emitter_slots='{self.slots_text}', seed={self.base_seed}{extra}]")

    return TrihexSampler


_BELOW_ONE = float(np.float32(1.0) - np.float32(2.0 ** -24))

#: Film-mode banks of the process, of one configuration (variant, sets, bank key): "cfg",
#: "sizes" (size -> flat (sets * size * 2) bank) and "flat" ((lo, hi) -> the JIT arrays).
_FILM_BANKS: dict = {}


def film_bank(bank: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A film-mode bank of (sets, n, 2) sets: the points of every set in a random order,
    flat float32, and for every set a random permutation of 0 .. n - 1, flat uint32. A
    pixel's lane of rank r reads point r of its set (2D) or stratum r of its permutation
    (1D): the random orders stand in for a per-lane permutation."""
    sets, n = bank.shape[:2]
    rng = np.random.default_rng([int(seed), n, 0xF11B])
    order = np.argsort(rng.random((sets, n)), axis=1)
    perm = np.argsort(rng.random((sets, n)), axis=1).astype(np.uint32)
    points = np.take_along_axis(bank, order[..., None], axis=1)
    return np.ascontiguousarray(points.reshape(-1)), perm.reshape(-1)


#: Why film mode falls back to the per-pixel sets for a render (module docs, Film mode).
FALLBACK = {
    "box filter": "the film's box filter credits every sample to its lane's own pixel, so "
                  "film positions outside the pixel would bias the image (use e.g. "
                  "<rfilter type=\"gaussian\"/>, Mitsuba's default)",
    "adjoint integrator": "an adjoint integrator (ptracer) does not trace camera rays from "
                          "the film position dimension",
}


def register(variant: str | None = None) -> None:
    """Register ``trihex`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("sampler", PLUGIN, make_sampler_class, variant)
