"""Adaptive sampling of a density on [0,1)^2 (paper Sec. 4.3), expected total count n.

Level by level from the root: rho_i is the density averaged over child i's footprint (a
box of the child's area at its centroid: images answer from a mean pyramid, callables
with their value at the centroid), and an upper
bound of the density over the tile decides refinement (the max pyramid over a box holding
the tile's limit region and its children's boxes, one query per tile; for callables the
pyramid of their tabulation, see ``Density``). With A_T its area, T becomes a final parent once that bound
times A_T is <= 36 (fewer than 36 of its 37 children would be kept at the densest child),
or at the depth guard. Only children with slot < bound * A_T can be kept, so only those
are evaluated. Child i of a final parent is kept when its dither key
rank_i + slot_T/37 + parentslot_T/37^2 (uniform in [0, 37)) is below c_i = rho_i * A_T:
for a constant density this keeps a rank prefix of c_T children (the paper's rule), and
in general E[keep_i] = c_i / 37 exactly, so the expected total is the midpoint rule of
n * density. Offsets come from column r = (kept count) - 1. A point whose final position
has zero density is dropped: zero-density regions get no points.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.runtime.density import Density
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.parallel import concatenate, map_items, pipeline
from trihex.runtime.tiling import TILE_REACH, _in_window, place
from trihex.runtime.uniform import _NEED, _SLACK

_LAM = hx.LAMBDA
MAX_LEVEL = 14
CHUNK = 1 << 15                 # final tiles per block (their children stay in cache)
KID_CHUNK = 1 << 11             # parents per part of the next level (parts spread on threads)


_BELOW_ONE = np.nextafter(1, 0)


def _unit_xy(u: np.ndarray) -> np.ndarray:
    """Complex unit-square positions -> (..., 2) clipped into [0, 1) (two passes over the
    contiguous (re, im) pairs)."""
    v = np.ascontiguousarray(u).view(np.float64).reshape(u.shape + (2,))
    xy = np.maximum(v, 0.0)
    return np.minimum(xy, _BELOW_ONE, out=xy)


def _as_slice(idx: np.ndarray) -> np.ndarray | slice:
    """Sorted distinct indices as a slice when they are a contiguous run (views instead of
    gathers: the final tiles of a level are often all of its tiles)."""
    if len(idx) and idx[-1] - idx[0] + 1 == len(idx):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _in_square(u: np.ndarray) -> np.ndarray:
    """(M, 2) float64 points of the complex unit positions ``u`` that lie in [0,1)^2."""
    v = u.view(np.float64)                           # (re, im) pairs: no copy
    ok = v >= 0
    ok &= v < 1
    ok = ok.reshape(-1, 2)
    return u.take(np.flatnonzero(ok[:, 0] & ok[:, 1])).view(np.float64).reshape(-1, 2)


def _positive(pts: np.ndarray, density: Density) -> np.ndarray:
    """The points where the density is > 0 (all, when it is positive everywhere)."""
    if density.positive:
        return pts
    keep = density.evaluate(pts) > 0
    # row selection by index: a boolean mask over (M, 2) rows is several times slower
    return pts if keep.all() else pts.take(np.flatnonzero(keep), axis=0)


def sample_adaptive(n: float, density: Density, lut: Lut, seed: int | None = 0,
                    max_level: int = MAX_LEVEL, backend: str | None = None):
    """Points in [0,1)^2 with density proportional to ``density`` and expected count n.

    With ``backend`` ('llvm', 'cuda') the final tiles' children are built on that Dr.Jit
    backend and the points come back as its ``Array2f64`` (``trihex.runtime.jit.
    AdaptiveKernels``: the same process; the host keeps the descent and the bounds).

    A level's tiles are kept in parts (the children of one block of the level above, never
    concatenated); each part is worked on by one thread from its tile bounds to its final
    tiles' points and its children (``trihex.runtime.parallel``; results joined in part
    order, so the points do not depend on the thread count). A density callable is always
    called from the calling thread only, between the threaded steps.
    """
    rules = lut.tiling.irregular
    rng = np.random.default_rng(seed)
    s0 = _SLACK * _NEED / rules.root_radius
    pl = place(rules, s0, rng, None, need=_NEED, level=0)
    rho_scale = n / density.mean                      # points per unit area per unit density
    area0 = 3 * hx.CELL_AREA * s0 ** 2
    types = np.array([pl.root_type])
    states = (np.array([lut.root_state[np.searchsorted(rules.root_types, pl.root_type)]])
              if lut.state_trans is not None else types.copy())
    # a part: (anchors, types, states, parent slots, slots); ranks 0..36 take one byte
    parts = [_Part(rules.root_anchor(pl.root_type), types, states, np.zeros(1, np.int8),
                   np.zeros(1, np.int8))]
    child_pos = rules.child_position.reshape(-1)                            # (T * 37,)
    ranks = np.arange(_LAM, dtype=np.int8)
    kernels = None
    if backend is not None:
        from trihex.runtime.jit import AdaptiveKernels
        kernels = AdaptiveKernels(backend, lut, density, child_pos)
    out = []
    for level in range(max_level + 1):
        if not parts:
            break
        area = area0 / _LAM ** level
        half = 0.5 * np.sqrt(area / _LAM)                                   # child footprint
        reach_l = TILE_REACH * s0 / 37.0 ** (level / 2) + half
        reach = TILE_REACH * s0 / 37.0 ** ((level + 1) / 2)

        def split(part: _Part) -> tuple:
            """One max-pyramid bound per tile (its limit region plus a child box) decides
            refinement: (part, the bounds, the final tiles, the other tiles' children in
            parts)."""
            pu = pl.to_unit(hx.to_complex(part.anchors) + rules.centroid[part.types], level)
            cmax = (rho_scale * area) * density.box_max(_unit_xy(pu), reach_l)
            final = (cmax <= COLUMNS) | (level == max_level)
            f_all = np.flatnonzero(final & (cmax > 0))
            go = np.flatnonzero(~final)
            kids = [children(part, go[b:b + KID_CHUNK]) for b in range(0, len(go), KID_CHUNK)]
            return part, cmax, f_all, kids

        def split_candidates(part: _Part) -> tuple:
            """(part, the final tiles' candidate children in chunks, the children parts)."""
            part, cmax, f_all, kids = split(part)
            return part, [candidates(part, cmax, f_all[b:b + CHUNK])
                          for b in range(0, len(f_all), CHUNK)], kids

        def candidates(part: _Part, cmax: np.ndarray, idx: np.ndarray) -> tuple:
            """Children of the final tiles idx that can be kept (child i only if
            i < rho_i <= cmax), with their unit positions."""
            m, f = len(idx), _as_slice(idx)
            need = np.minimum(np.ceil(cmax[f]), _LAM).astype(np.int64)
            ti = np.repeat(np.arange(m), need)
            si = np.arange(len(ti)) - np.repeat(np.cumsum(need) - need, need)
            tf = part.types[f]
            # array x scalar, written out: numpy rounds scalar x array differently, and
            # turns one into the other for large temporaries (the block size would show)
            kz = (np.multiply(hx.to_complex(part.anchors[f]), hx.ALPHA_C)[ti]
                  + child_pos.take(tf[ti] * _LAM + si))
            return f, m, ti, si, kz, _unit_xy(pl.to_unit(kz, level + 1))

        def kept_points(part: _Part, cand: tuple, mean: np.ndarray) -> np.ndarray:
            """The kept children (box means ``mean`` of the density), offset, in the square."""
            f, m, ti, si, kz, _ = cand
            rho = (rho_scale * area) * mean
            frac = part.slot[f] / _LAM + part.pslot[f] / _LAM ** 2
            keep = si + frac[ti] < np.minimum(rho, COLUMNS)
            kept = np.flatnonzero(keep)
            tk, sk = ti.take(kept), si.take(kept)
            column = np.clip(np.bincount(tk, minlength=m) - 1, 0, COLUMNS - 1)
            return _in_square(pl.to_unit(kz.take(kept) + lut.lookup_children(part.states[f],
                                                                             column, tk, sk),
                                         level + 1))

        def children(part: _Part, g: np.ndarray) -> _Part:
            kids, ktypes = rules.subdivide(part.anchors[g], part.types[g])
            kid_state = (lut.state_trans[part.states[g]].ravel() if lut.state_trans is not None
                         else ktypes)
            alive = np.flatnonzero(_in_window(
                pl.to_unit(hx.to_complex(kids) + rules.centroid[ktypes], level + 1), reach))
            return _Part(kids[alive], ktypes.take(alive), kid_state.take(alive),
                         np.repeat(part.slot[g], _LAM).take(alive),
                         np.tile(ranks, len(g)).take(alive))

        if kernels is not None:
            done = map_items(lambda part: _with_final_tiles(split(part), lut), parts)
            pts = _final_tiles_on_jit(kernels, done, pl, level, rho_scale * area, half)
            if pts is not None:
                out.append(pts)
            parts = _merged([k for _, kids in done for k in kids])
            continue
        if density.thread_safe:
            def whole(part: _Part) -> tuple:
                part, cands, kids = split_candidates(part)
                return [_positive(kept_points(part, c, density.box_mean(c[-1], half)), density)
                        for c in cands], kids

            done = map_items(whole, parts)
        else:
            # a user's callable runs on the calling thread only, beside the threaded steps
            done = pipeline(parts, [
                (split_candidates, True),
                (lambda r: (r[0], [(c, density.box_mean(c[-1], half)) for c in r[1]], r[2]),
                 False),
                (lambda r: ([kept_points(r[0], c, mean) for c, mean in r[1]], r[2]), True),
                (lambda r: ([_positive(pts, density) for pts in r[0]], r[1]), False)])
        for pts, _ in done:
            out.extend(pts)
        parts = _merged([k for _, kids in done for k in kids])
    if kernels is not None:
        import drjit as dr
        m = kernels.m
        if not out:
            return m.Array2f64(m.Float64(), m.Float64())
        return m.Array2f64(dr.concat([x for x, _ in out]), dr.concat([y for _, y in out]))
    return concatenate(out) if out else np.zeros((0, 2))


def _with_final_tiles(split: tuple, lut: Lut) -> tuple:
    """A part's split with its final tiles' data for the kernels (on the part's thread):
    (alpha * anchor, types, offset rows, dither keys, candidate counts) or None."""
    part, cmax, f, kids = split
    if not len(f):
        return None, kids
    return (np.multiply(hx.to_complex(part.anchors[f]), hx.ALPHA_C), part.types[f],
            lut.key_of_state[part.states[f]], part.slot[f] / _LAM + part.pslot[f] / _LAM ** 2,
            np.minimum(np.ceil(cmax[f]), _LAM)), kids


def _final_tiles_on_jit(kernels, done: list, pl, level: int, rho_factor: float,
                        half: float):
    """The kept children of a level's final tiles (all parts at once) on the JIT side, or
    None when the level keeps none."""
    tiles = [t for t, _ in done if t is not None]
    if not tiles:
        return None
    return kernels.level_points(*(np.concatenate(a) for a in zip(*tiles)),
                                pl.scale * hx.ALPHA_C ** (pl.level - level - 1), pl.shift,
                                rho_factor, half)


class _Part(NamedTuple):
    """Tiles of one level: lattice anchors, types, keys (states), parent slots, slots."""
    anchors: np.ndarray
    types: np.ndarray
    states: np.ndarray
    pslot: np.ndarray
    slot: np.ndarray


def _merged(parts: list[_Part]) -> list[_Part]:
    """The non-empty parts, runs of small ones joined (at most CHUNK tiles a join)."""
    out: list[_Part] = []
    run: list[_Part] = []
    size = 0

    def flush():
        if len(run) == 1:
            out.append(run[0])
        elif run:
            out.append(_Part(*(np.concatenate(a) for a in zip(*run))))

    for p in parts:
        k = len(p.types)
        if k == 0:
            continue
        if size + k > CHUNK:
            flush()
            run, size = [], 0
        run.append(p)
        size += k
    flush()
    return out
