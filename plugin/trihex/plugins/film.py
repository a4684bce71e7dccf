"""Film-space trihex sets for the ``trihex`` sampler's film mode.

One trihex point set of exactly N = W H spw points over the film's sample grid W x H
(pixel units), sorted by the pixel each point falls in (row-major); the sampler hands
point l to lane l (see ``trihex.plugins.sampler``, Film mode).

The set (:func:`film_set`) is the runtime's uniform construction (``trihex.runtime.uniform``:
the tiling scaled for c = 35.5 children per parent, every level-(L-1) parent keeps its
slots < s0 and slot s0 when its dither key frac = slot/37 + parent slot/37^2 is small
enough, offsets read in the column of its kept count), with three changes:

* **Rectangle, no distortion.** Pixel coordinates are unit-square coordinates times
  S = max(W, H): the tiling is placed (random rotation and translation, as the runtime)
  over the unit square at the density N S^2 / (W H), and the descent keeps the rectangle
  [0, W/S) x [0, H/S) only. Both axes scale alike, so a 16:9 film gets the same stationary
  process as a square one, at the cost of its own area.
* **Exact count, no position bias.** Which parents keep the slot-s0 child is decided by
  the key (frac, u), u a random 32-bit tie-break per parent (the runtime breaks the ties of
  its 37^2 frac values by descent order, which is spatially clustered): the threshold picks
  whole parents whatever their position. Interior parents (every candidate child inside
  the film) count exactly; boundary parents count the children that land inside. Where the
  sorted order jumps over N (a boundary parent whose extra child moves others across the
  edge) the next items are taken greedily; the last resorts (tiny films) are the runtime's:
  another s0, or a denser placement.
* **Compact, in bands.** Parents are kept in about 20 bytes each (anchor, LUT row, key;
  the last descent step runs on a few threads, each block of grandparents with its own
  tie-break stream); their children are built band of rows by band (at most
  ``BAND_POINTS`` points at a time, on the threads), as one 32-bit word a point (pixel in
  the band, then the position), grouped by pixel (a stable radix sort of the pixel: a
  pixel's points keep the parents' order), and leave as 2 bytes a point into one aligned output (``FilmSet.words``): the
  position inside its pixel in 1/256 (the sampler adds a uniform jitter inside the 1/256
  cell, so the quantization moves no density); ``start`` (the first point of every pixel)
  and ``hint`` (the pixel of every lane pixel's first lane) locate them. Parents are sorted
  by their anchor's y, so only those within their reach of a band's edge test their
  children's rows. The LUT is read column by column (``Lut.packed``), never as the full
  36 x 36 position table; its pages and the descent's freed heap are handed back before
  the output is allocated.

Unbiasedness: every lane's film position is a point of the set and every point is some
lane's, so the image sees exactly this point process (with any filter but the box, the
splat goes where the ray went; which lane traced it does not matter). The process is the
runtime's uniform one cut to the rectangle: random rigid placement, count fixed by
position-independent keys; the root sits ``ROOT_LEVELS`` levels above the runtime's, so
its random translation spans many of its children and the tiling's coarse structure does
not sit at the same place on the film in every render (with the runtime's root, the mean
of 64 renders of a checkerboard at 64 spp showed a per-pixel bias at 4 sigma).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from trihex.memory import trim_heap
from trihex.runtime import hexlattice as hx
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.tiling import TILE_REACH, Placement, place
from trihex.runtime.uniform import UNIFORM_C, _NEED, _levels

#: Subdivision levels added above the runtime's root (see film_set).
ROOT_LEVELS = 1
#: Points per band of rows in the final assembly (its sort words: 4 bytes a point).
BAND_POINTS = 1 << 20
#: Interior parents turned into words at once within a band (bounds the float transients).
_CHUNK_PARENTS = 1 << 12
#: Threads assembling bands (numpy releases the GIL in the per-point work).
_THREADS = max(1, min(4, os.cpu_count() or 1))
#: Grandparents subdivided at once in the last descent step (bounds the transient memory).
_CHUNK = 1 << 13
_LAM = hx.LAMBDA
_FRACS = _LAM * _LAM
_BELOW_ONE = 1.0 - 2.0 ** -24


@dataclass
class FilmSet:
    """N = width * height * spw film points, sorted by pixel (row-major), lane l = point l.

    ``start`` (W H + 1,) uint32: pixel q holds points start[q] .. start[q+1] - 1;
    ``hint`` (W H,) uint32: the pixel holding point P spw (lane pixel P's first lane);
    ``frac`` (N, 2) uint8: each point's position in its pixel in 1/256, x then y (the
    sampler adds a uniform jitter within the 1/256 cell, so the quantization moves no
    density); ``words`` the same bytes as ceil(N / 2) uint32 (point 2k in the low half of
    word k, a zero pad after an odd N), 64-byte aligned."""
    width: int
    height: int
    spw: int
    count: int
    start: np.ndarray
    hint: np.ndarray
    frac: np.ndarray | None = None
    words: np.ndarray | None = None

    def counts(self) -> np.ndarray:
        return np.diff(self.start.astype(np.int64))

    def pixels_of_points(self) -> np.ndarray:
        """(N,) int64 pixel of every point (lane order)."""
        c = self.counts()
        return np.repeat(np.arange(len(c)), c)

    def lane_points(self, jitter: float | np.ndarray = 0.5) -> np.ndarray:
        """(N, 2) float64 film point of every lane, with ``jitter`` in [0, 1) (scalar or
        (N, 2)) inside the 1/256 cell (the sampler uses a hash)."""
        q = self.pixels_of_points()
        base = np.stack([q % self.width, q // self.width], axis=1).astype(np.float64)
        return base + (self.frac.astype(np.float64) + jitter) / 256.0


# ------------------------------------------------------------------------------ descent
def _cull(u: np.ndarray, wx: float, wy: float, margin: float) -> np.ndarray:
    return ((u.real > -margin) & (u.real < wx + margin) &
            (u.imag > -margin) & (u.imag < wy + margin))


def _subdivide(rules, pl: Placement, trans, tiles, lev: int, wx: float, wy: float):
    """One subdivision step of (anchors, types, states, slot) to level ``lev``, culled
    against the rectangle as ``trihex.runtime.tiling.descend`` culls against the square;
    also returns each child's parent slot."""
    anchors, types, states, slot = tiles
    pslot = np.repeat(slot, _LAM)
    slot = np.tile(np.arange(_LAM, dtype=np.int64), len(types))
    parent_states = np.repeat(states, _LAM)
    anchors, types = rules.subdivide(anchors, types)
    states = trans[parent_states, slot].astype(np.int64) if trans is not None else types
    u = pl.to_unit(rules.centroids(anchors, types), lev)
    reach = TILE_REACH * abs(pl.scale) * 37.0 ** ((pl.level - lev) / 2)
    k = _cull(u, wx, wy, reach)
    return (anchors[k], types[k], states[k], slot[k]), pslot[k]


@dataclass
class _Parents:
    """Level-(L-1) parents near the film: interior ones (all candidates inside, compact)
    and boundary ones (candidates may fall outside)."""
    i_base: np.ndarray     # (M,) complex64 anchor position, pixel units
    i_row: np.ndarray      # (M,) int32 table row
    i_frac: np.ndarray     # (M,) uint16 dither key index slot * 37 + parent slot
    i_u: np.ndarray        # (M,) uint32 random tie-break
    b_base: np.ndarray     # (B,) complex128
    b_row: np.ndarray      # (B,) int64
    b_frac: np.ndarray
    b_u: np.ndarray


def _parents(lut: Lut, pl: Placement, rows_of, reach_px: float, w: int, h: int, side: int,
             rng: np.random.Generator) -> _Parents:
    rules = lut.tiling.irregular
    trans = lut.state_trans
    wx, wy = w / side, h / side
    root_state = None
    if trans is not None:
        root_state = int(lut.root_state[np.searchsorted(rules.root_types, pl.root_type)])
    tiles = (rules.root_anchor(pl.root_type), np.array([pl.root_type], np.int64),
             np.array([pl.root_type if root_state is None else root_state], np.int64),
             np.zeros(1, np.int64))
    lev_p = pl.level - 1                                        # parents' level
    for lev in range(1, lev_p):                                 # down to the grandparents
        tiles = _subdivide(rules, pl, trans, tiles, lev, wx, wy)[0]
    a_px = pl.scale * side
    shift_px = pl.shift * side
    n_gp = len(tiles[1])
    tie_seed = int(rng.integers(0, 1 << 62))          # per chunk: [tie_seed, chunk index]

    def chunk_parents(start: int) -> tuple:
        """The parents of grandparents start .. start + _CHUNK - 1: (interior, boundary)
        (anchor, row, dither key, tie-break) tuples."""
        chunk = tuple(t[start:start + _CHUNK] for t in tiles)
        if lev_p >= 1:
            (anchors, types, states, slot), pslot = _subdivide(rules, pl, trans, chunk,
                                                               lev_p, wx, wy)
        else:                                                   # the root is the parent
            anchors, types, states, slot = chunk
            pslot = np.zeros_like(slot)
        base = a_px * hx.to_complex(hx.mul_alpha(anchors)) + shift_px
        rows = rows_of(states, types)
        frac = (slot * _LAM + pslot).astype(np.uint16)
        tie = np.random.default_rng([tie_seed, start]).integers(
            0, 1 << 32, len(types), dtype=np.uint64).astype(np.uint32)
        x, y = base.real, base.imag
        interior = (x > reach_px) & (x < w - reach_px) & (y > reach_px) & (y < h - reach_px)
        near = ((x > -reach_px) & (x < w + reach_px) & (y > -reach_px) & (y < h + reach_px))
        boundary = near & ~interior
        return (base[interior].astype(np.complex64), rows[interior].astype(np.int32),
                frac[interior], tie[interior],
                base[boundary], rows[boundary].astype(np.int64), frac[boundary],
                tie[boundary])

    starts = range(0, max(n_gp, 1), _CHUNK)
    if len(starts) > 1:                                # numpy releases the GIL
        with ThreadPoolExecutor(max_workers=_THREADS) as pool:
            chunks = list(pool.map(chunk_parents, starts))
    else:
        chunks = [chunk_parents(0)]
    out = dict(zip(("ib", "ir", "if", "iu", "bb", "br", "bf", "bu"), zip(*chunks)))
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}
    return _Parents(cat["ib"], cat["ir"], cat["if"], cat["iu"],
                    cat["bb"], cat["br"], cat["bf"], cat["bu"])


# ---------------------------------------------------------------------------- selection
def _boundary_points(par: _Parents, pos: _Positions, a_px: complex, k: np.ndarray, w: int,
                     h: int):
    """Children (complex, pixel units) of boundary parents keeping ``k`` children each,
    the inside mask (B, 36) and the inside count per parent."""
    if len(par.b_row) == 0:
        return np.zeros((0, COLUMNS), complex), np.zeros((0, COLUMNS), bool), np.zeros(0, int)
    col = np.clip(k - 1, 0, COLUMNS - 1)
    z = np.empty((len(col), COLUMNS), np.complex128)
    for c in np.unique(col):
        m = col == c
        z[m] = pos.column(int(c))[par.b_row[m]]
    z *= a_px
    z += par.b_base[:, None]
    ok = (z.real >= 0) & (z.real < w) & (z.imag >= 0) & (z.imag < h)
    ok &= np.arange(COLUMNS)[None, :] < k[:, None]
    return z, ok, ok.sum(axis=1)


def _select(par: _Parents, pos: _Positions, a_px: complex, s0: int, n: int, w: int, h: int):
    """(interior selected mask, boundary kept counts) giving exactly n points at s0, or
    'low'/'high' when n is below / above what s0 reaches."""
    m_int = len(par.i_row)
    nb = len(par.b_row)
    in0 = _boundary_points(par, pos, a_px, np.full(nb, s0), w, h)[2]
    in1 = _boundary_points(par, pos, a_px, np.full(nb, s0 + 1), w, h)[2]
    need = n - (s0 * m_int + int(in0.sum()))
    if need < 0:
        return "low"
    if need > m_int + int(np.maximum(in1 - in0, 0).sum()):
        return "high"
    delta_b = (in1 - in0).astype(np.int64)
    hist = np.bincount(par.i_frac, minlength=_FRACS).astype(np.int64)
    if nb:
        hist += np.bincount(par.b_frac, weights=delta_b, minlength=_FRACS).astype(np.int64)
    cum = np.concatenate([[0], np.cumsum(hist)])
    sel_i = np.zeros(m_int, bool)
    sel_b = np.zeros(nb, bool)
    if need == 0:
        return sel_i, np.where(sel_b, s0 + 1, s0)
    hit = np.flatnonzero(cum[1:] >= need)
    first = int(hit[0]) if len(hit) else _FRACS - 1
    sel_i = par.i_frac < first
    sel_b = par.b_frac < first
    total = int(cum[first])
    for b in range(first, _FRACS):                             # usually one bin
        ii = np.flatnonzero(par.i_frac == b)
        bb = np.flatnonzero(par.b_frac == b)
        keys = np.concatenate([par.i_u[ii], par.b_u[bb]]).astype(np.uint64)
        idx = np.concatenate([ii, bb])
        is_b = np.concatenate([np.zeros(len(ii), bool), np.ones(len(bb), bool)])
        step = np.concatenate([np.ones(len(ii), np.int64), delta_b[bb]])
        order = np.lexsort((np.arange(len(keys)), keys))
        run = total + np.cumsum(step[order])
        exact = np.flatnonzero(run == need)
        if len(exact):                                         # a prefix of the bin
            take = order[:exact[0] + 1]
            sel_i[idx[take[~is_b[take]]]] = True
            sel_b[idx[take[is_b[take]]]] = True
            return sel_i, np.where(sel_b, s0 + 1, s0)
        for o in order:                                        # greedy: rare jumps
            if 0 < step[o] <= need - total:
                total += int(step[o])
                (sel_b if is_b[o] else sel_i)[idx[o]] = True
                if total == need:
                    return sel_i, np.where(sel_b, s0 + 1, s0)
    return "high"


# ------------------------------------------------------------------------------- tables
class _Positions:
    """Child positions + LUT offsets per (table row, column): ``column(c)`` is (R, 36)
    complex (level-L units, relative to the parent's alpha * anchor; slots > c unused),
    ``rows_of(states, types)`` a parent's row. Read from the packed entries of a
    state-keyed table (``Lut.packed``, slot <= column) when it has them, column by column,
    so the full (K, 36, 36) position table is never built; else from the LUT's position
    table, per row (folded) or per (row, type) pair (e.g. 'raw')."""

    def __init__(self, lut: Lut, rules):
        self.lut, self.rules = lut, rules
        self.packed = getattr(lut, "packed", None)
        self._cols: dict[int, np.ndarray] = {}
        self._reach: dict[int, float] = {}
        cp = rules.child_position[:, :COLUMNS]
        if self.packed is not None and lut.row_type is not None:
            self.rows_of = lambda states, types: lut.key_of_state[states]
            return
        self.packed = None
        table, folded = lut.position_table(rules)
        if folded:
            self.table = table
            self.rows_of = lambda states, types: lut.key_of_state[states]
        else:                                # few rows (type-keyed): every (row, type) pair
            pair_row, pair_type = np.meshgrid(np.unique(lut.key_of_state),
                                              np.arange(rules.n_types), indexing="ij")
            pair_row, pair_type = pair_row.ravel(), pair_type.ravel()
            lookup = np.full((table.shape[0], rules.n_types), -1, np.int64)
            lookup[pair_row, pair_type] = np.arange(len(pair_row))
            self.table = table[pair_row] + cp[pair_type][:, None, :]
            self.rows_of = lambda states, types: lookup[lut.key_of_state[states], types]

    def column(self, c: int) -> np.ndarray:
        """(R, 36) positions of column ``c`` (cached: a set reads two or three columns)."""
        if c not in self._cols:
            self._cols[c] = self._column(c)
        return self._cols[c]

    def reach(self, lo: int, hi: int) -> float:
        """The largest |position| over columns lo..hi (level-L units; cached per column):
        how far a parent's children in those columns lie from its anchor."""
        for c in range(lo, hi + 1):
            if c not in self._reach:
                self._reach[c] = float(np.abs(self.column(c)).max())
        return max(self._reach[c] for c in range(lo, hi + 1))

    def _column(self, c: int) -> np.ndarray:
        if self.packed is None:
            return np.ascontiguousarray(self.table[:, c])
        start = c * (c + 1) // 2
        off = self.packed[:, start:start + c + 1].astype(np.float64)
        col = np.zeros((len(self.packed), COLUMNS), np.complex128)
        col[:, :c + 1] = off[..., 0] + 1j * off[..., 1]
        col[:, :c + 1] += self.rules.child_position[self.lut.row_type, :c + 1]
        return col


def _positions(lut: Lut, rules) -> _Positions:
    cache = lut.__dict__.setdefault("_film_cache", {})
    if "positions" not in cache:
        cache["positions"] = _Positions(lut, rules)
    return cache["positions"]


# --------------------------------------------------------------------------------- main
def film_set(width: int, height: int, spw: int, seed, lut: Lut) -> FilmSet:
    """The film set of ``width * height * spw`` points for ``seed`` (an int or a sequence
    of ints for ``numpy.random.SeedSequence``); see the module docs."""
    w, h = int(width), int(height)
    n = w * h * int(spw)
    if n < 1 or n >= 1 << 32:
        raise ValueError(f"a film set needs 1 <= W H spw < 2^32 points (got {n})")
    rules = lut.tiling.irregular
    pos = _positions(lut, rules)
    side = max(w, h)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    rotation = 0.0 if lut.fixed_orientation else None
    target = n * side * side / (w * h)                        # points per unit square
    for _ in range(40):
        level, _c, spacing = _levels(target, rules.root_radius, UNIFORM_C)
        level = max(level, 1)
        # one level more than the runtime's: the root is sqrt(37) times larger, so its
        # random translation moves the film over many of the root's children (the
        # runtime's root covers the square with 10 % slack: the tiling's coarse structure
        # would sit at nearly the same place on the film in every render)
        pl = place(rules, spacing, rng, rotation, need=_NEED, level=level + ROOT_LEVELS)
        a_px = pl.scale * side
        par, par_reach = None, 0.0
        s0 = min(int(np.floor(UNIFORM_C)), COLUMNS - 1)
        tried = set()
        while 0 <= s0 <= COLUMNS - 1 and s0 not in tried:
            tried.add(s0)
            # the parents' margin: the reach of the columns this s0 reads (s0 - 1, s0)
            reach_px = (pos.reach(max(s0 - 1, 0), s0) * 1.0001 + 1e-9) * abs(a_px)
            if reach_px > par_reach:
                par, par_reach = _parents(lut, pl, pos.rows_of, reach_px, w, h, side,
                                          rng), reach_px
            res = _select(par, pos, a_px, s0, n, w, h)
            if isinstance(res, tuple):
                # the columns in use are cached: the table's pages are not read again
                lut.release_pages()
                return _assemble(par, pos, a_px, par_reach, s0, res, w, h, int(spw), n)
            s0 += -1 if res == "low" else 1
        target *= 1.25                                        # as the runtime: denser
    raise RuntimeError(f"could not place {n} film points")


def _assemble(par: _Parents, pos: _Positions, a_px: complex, reach_px: float, s0: int, sel,
              w: int, h: int, spw: int, n: int) -> FilmSet:
    """The selected parents' children, band of rows by band, sorted by pixel."""
    sel_i, k_b = sel
    # per kept count k (s0, s0 + 1) its column's positions of slots < k, rotated and scaled
    # to pixel units, times 256 (the fixed point of ``words``: a power of two, so
    # (offset + anchor) * 256 rounds as before in float32), x and y
    tabs = []
    for k, c in ((s0, max(s0 - 1, 0)), (s0 + 1, s0)):
        t = pos.column(c)[:, :k] * a_px
        tabs.append(((t.real.astype(np.float32) * np.float32(256)),
                     (t.imag.astype(np.float32) * np.float32(256))))
    z, ok, _ = _boundary_points(par, pos, a_px, k_b, w, h)
    bpts = z[ok]                                      # boundary parents' inside points
    k_i = s0 + sel_i.astype(np.int8)
    n_int = int(k_i[k_i > 0].sum(dtype=np.int64))
    if n_int + len(bpts) != n:
        raise AssertionError(f"film set: {n_int + len(bpts)} points, expected {n}")
    # interior parents per kept count, by anchor y (their children lie within reach_px of
    # the anchor): (table rows, 256 x, 256 y) sorted by y, stably (a pixel's points keep
    # the parents' order, so it is the same on every machine).
    groups = []
    for j in (0, 1):
        keep = np.flatnonzero(sel_i == bool(j)) if s0 + j > 0 else np.zeros(0, np.int64)
        ay = par.i_base.imag[keep].astype(np.float32)
        ay *= np.float32(256)
        order = np.argsort(ay, kind="stable")
        keep = keep[order]
        groups.append((par.i_row[keep],
                       (par.i_base.real[keep].astype(np.float32) * np.float32(256))[:, None],
                       ay[order][:, None]))
        del keep, order, ay
    par.i_base = par.i_row = par.i_frac = par.i_u = None     # sorted copies from here on
    # boundary points in float32 and by the row their fixed point gives (as ``words``)
    b_y = bpts.imag.astype(np.float32)
    b_x = bpts.real.astype(np.float32)
    del bpts
    b_y *= np.float32(256)
    b_x *= np.float32(256)
    b_rows = np.minimum(b_y.astype(np.int32), 256 * h - 1) >> 8
    border = np.argsort(b_rows, kind="stable")
    b_y, b_x, b_rows = b_y[border], b_x[border], b_rows[border]
    # a parent whose anchor lies within ``margin`` of a band's edge may have children on
    # both sides (1/64 pixel more than its reach: four fixed-point steps against float32
    # rounding); the others' children all lie in the band of their anchor
    margin = reach_px + 1.0 / 64
    reach_rows = int(np.ceil(margin)) + 1
    # bands of at most 2^16 pixels (32-bit sort words) and about BAND_POINTS points, and
    # two a thread when that leaves them four margins tall (the rows scanned twice)
    band = max(1, min(h, (1 << 16) // w, BAND_POINTS // (w * spw),
                      max(4 * reach_rows, -(-h // (2 * _THREADS)))))
    counts = np.zeros(w * h, np.uint32)
    # the output, two points a 32-bit word, allocated once the descent's memory is handed
    # back (its peak and the output's do not add up)
    trim_heap()
    words_all = _aligned_words((n + 1) // 2)
    words_all[-1] = 0                                    # the pad of an odd count
    frac_all = words_all.view(np.uint8)[:2 * n].reshape(n, 2)
    frac_u16 = frac_all.view("<u2").reshape(-1)        # a point's (x, y) bytes as one value
    ymax, xmax = np.int32(256 * h - 1), np.int32(256 * w - 1)

    def words(y: np.ndarray, x: np.ndarray, y0: int, y1: int, dtype, edge: bool
              ) -> np.ndarray:
        """The points of (y, x) (float32, 256 x pixel units) in rows y0 .. y1 - 1, one word
        each: pixel in the band (high bits), then the position in it in fixed point (y byte,
        x byte; 1/256 pixel). Every point lies on the film (interior parents' children by
        their margin, boundary points by test): values past its edges are float32
        rounding, and the truncation and the clamps put them on the edge pixels. ``edge``:
        some points may lie outside the band's rows (they are dropped); else all lie in it."""
        fy = y.astype(np.int32)
        fx = x.astype(np.int32)
        np.clip(fx, 0, xmax, out=fx)
        if edge:
            np.minimum(fy, ymax, out=fy)
            mine = ((fy >> 8) - y0).view(np.uint32) < np.uint32(y1 - y0)
            fy, fx = fy[mine], fx[mine]
        # in place where it can be (each temporary costs as much as the arithmetic)
        word = np.right_shift(fy, 8)
        word -= y0
        word *= w
        word += np.right_shift(fx, 8)                 # the pixel in the band
        word = word.view(np.uint32) if dtype == np.uint32 else word.astype(dtype)
        word <<= 16
        np.bitwise_and(fy, 0xFF, out=fy)
        fy <<= 8
        np.bitwise_and(fx, 0xFF, out=fx)
        fx |= fy
        word |= fx.view(np.uint32) if dtype == np.uint32 else fx.astype(dtype)
        return word

    def one_band(y0: int) -> np.ndarray:
        """The sort words of the points of rows y0 .. y0 + band - 1 (their low 16 bits: the
        in-pixel position), grouped by pixel (one stable radix sort of the 16-bit pixel in
        the band; a 64-bit sort of the words when a band holds more pixels); fills their
        pixels' counts. The interior parents
        near the band go through ``words`` in chunks, so only 4 bytes a point stay; those
        whose children all lie in the band skip its row test."""
        y1 = min(h, y0 + band)
        npix = (y1 - y0) * w
        dtype = np.uint64 if npix > 1 << 16 else np.uint32
        blo, bhi = np.searchsorted(b_rows, np.array([y0, y1], np.int32))
        parts = [words(b_y[blo:bhi], b_x[blo:bhi], y0, y1, dtype, True)]
        for (rows_s, bx_s, by_s), (tx, ty) in zip(groups, tabs):
            lo, clo, chi, hi = np.searchsorted(by_s[:, 0], np.array(
                [y0 - margin, y0 + margin, y1 - margin, y1 + margin], np.float32) * 256)
            chi = max(chi, clo)
            for a, b, edge in ((lo, clo, True), (clo, chi, False), (chi, hi, True)):
                for c in range(a, b, _CHUNK_PARENTS):
                    sl = slice(c, min(c + _CHUNK_PARENTS, b))
                    r = rows_s[sl]
                    y = ty.take(r, axis=0)                    # (m, k) float32
                    y += by_s[sl]
                    x = tx.take(r, axis=0)
                    x += bx_s[sl]
                    parts.append(words(y.ravel(), x.ravel(), y0, y1, dtype, edge))
        word = np.concatenate(parts)
        del parts
        if dtype == np.uint32:          # pixels in 16 bits: a radix sort by pixel alone
            pix = (word >> 16).astype(np.uint16)
            word = word[np.argsort(pix, kind="stable")]
            counts[y0 * w:y1 * w] = np.bincount(pix, minlength=npix)
        else:
            word.sort()
            first = np.searchsorted(word, np.arange(npix, dtype=dtype) << 16)
            counts[y0 * w:y1 * w] = np.diff(np.append(first, len(word)))
        return word

    lanes = 0
    starts = list(range(0, h, band))
    with ThreadPoolExecutor(max_workers=_THREADS) as pool:   # numpy releases the GIL
        pending = [pool.submit(one_band, y0) for y0 in starts[:_THREADS]]
        for i in range(len(starts)):
            frac = pending[i].result()
            pending[i] = None
            if i + _THREADS < len(starts):
                pending.append(pool.submit(one_band, starts[i + _THREADS]))
            # the words' low 16 bits (the position) straight into the output
            np.copyto(frac_u16[lanes:lanes + len(frac)], frac, casting="unsafe")
            lanes += len(frac)
    if lanes != n:
        raise AssertionError(f"film set: {lanes} points in the bands, expected {n}")
    start = np.zeros(w * h + 1, np.uint32)                 # n < 2^32
    np.cumsum(counts, out=start[1:])
    del counts
    hint = np.searchsorted(start[1:], np.arange(w * h, dtype=np.uint32) * np.uint32(spw),
                           side="right").astype(np.uint32)
    return FilmSet(width=w, height=h, spw=spw, count=n, start=start, hint=hint,
                   frac=frac_all, words=words_all)


def _aligned_words(count: int) -> np.ndarray:
    """An uninitialized (count,) uint32 array at a 64-byte aligned address: the sampler's
    JIT array reads it in place, and the alignment Dr.Jit finds is part of its kernel (an
    unaligned buffer would recompile it)."""
    raw = np.empty(4 * count + 64, np.uint8)
    skip = (-raw.ctypes.data) % 64
    return raw[skip:skip + 4 * count].view(np.uint32)
