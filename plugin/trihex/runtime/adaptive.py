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

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.runtime.density import Density
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.parallel import map_blocks
from trihex.runtime.tiling import TILE_REACH, _in_window, place
from trihex.runtime.uniform import _NEED, _SLACK

_LAM = hx.LAMBDA
MAX_LEVEL = 14
CHUNK = 1 << 15                 # final tiles per block (their children stay in cache)


def _unit_xy(u: np.ndarray) -> np.ndarray:
    """Complex unit-square positions -> (..., 2) clipped into [0, 1)."""
    xy = np.empty(u.shape + (2,))
    np.clip(u.real, 0, np.nextafter(1, 0), out=xy[..., 0])
    np.clip(u.imag, 0, np.nextafter(1, 0), out=xy[..., 1])
    return xy


def _inside(u: np.ndarray, density: Density) -> np.ndarray:
    """(M, 2) float64 points of complex unit positions ``u`` that lie in [0,1)^2 and (unless
    the density is positive everywhere) where the density is > 0."""
    v = u.view(np.float64)                           # (re, im) pairs: no copy
    ok = v >= 0
    ok &= v < 1
    ok = ok.reshape(-1, 2)
    pts = u.take(np.flatnonzero(ok[:, 0] & ok[:, 1])).view(np.float64).reshape(-1, 2)
    return pts if density.positive else pts[density.evaluate(pts) > 0]


def sample_adaptive(n: float, density: Density, lut: Lut, seed: int | None = 0,
                    max_level: int = MAX_LEVEL) -> np.ndarray:
    """Points in [0,1)^2 with density proportional to ``density`` and expected count n.

    Per-tile work runs in blocks on threads (``trihex.runtime.parallel``; results joined in
    block order, so the points do not depend on the thread count); a density callable is
    always called from the calling thread only.
    """
    rules = lut.tiling.irregular
    rng = np.random.default_rng(seed)
    s0 = _SLACK * _NEED / rules.root_radius
    pl = place(rules, s0, rng, None, need=_NEED, level=0)
    rho_scale = n / density.mean                      # points per unit area per unit density
    area0 = 3 * hx.CELL_AREA * s0 ** 2
    anchors = rules.root_anchor(pl.root_type)
    types = np.array([pl.root_type])
    states = (np.array([lut.root_state[np.searchsorted(rules.root_types, pl.root_type)]])
              if lut.state_trans is not None else types.copy())
    slot = np.zeros(1, np.int64)
    pslot = np.zeros(1, np.int64)
    child_pos = rules.child_position.reshape(-1)                            # (T * 37,)
    out = []
    for level in range(max_level + 1):
        if len(types) == 0:
            break
        area = area0 / _LAM ** level
        half = 0.5 * np.sqrt(area / _LAM)                                   # child footprint
        reach_l = TILE_REACH * s0 / 37.0 ** (level / 2) + half

        # one max-pyramid bound per tile (its limit region plus a child box) decides
        # refinement; children are only looked at in final tiles, in chunks
        def tile_bound(sl: slice) -> np.ndarray:
            pu = pl.to_unit(hx.to_complex(anchors[sl]) + rules.centroid[types[sl]], level)
            return (rho_scale * area) * density.box_max(_unit_xy(pu), reach_l)

        serial = not density.thread_safe         # a user's callable: one thread
        cmax = np.concatenate(map_blocks(tile_bound, len(types), CHUNK, serial=serial))
        final = (cmax <= COLUMNS) | (level == max_level)
        f_all = np.nonzero(final & (cmax > 0))[0]

        def final_tiles(sl: slice) -> np.ndarray:
            f = f_all[sl]
            # child i can be kept only if i < rho_i <= cmax: look at those children only
            need = np.minimum(np.ceil(cmax[f]), _LAM).astype(np.int64)
            ti = np.repeat(np.arange(len(f)), need)
            si = np.arange(len(ti)) - np.repeat(np.cumsum(need) - need, need)
            tf = types[f]
            kz = ((hx.ALPHA_C * hx.to_complex(anchors[f]))[ti]
                  + child_pos.take(tf[ti] * _LAM + si))
            rho = (rho_scale * area) * density.box_mean(_unit_xy(pl.to_unit(kz, level + 1)),
                                                        half)
            frac = slot[f] / _LAM + pslot[f] / _LAM ** 2
            keep = si + frac[ti] < np.minimum(rho, COLUMNS)
            kept = np.flatnonzero(keep)
            tk, sk = ti.take(kept), si.take(kept)
            column = np.clip(np.bincount(tk, minlength=len(f)) - 1, 0, COLUMNS - 1)
            return _inside(pl.to_unit(kz.take(kept) + lut.lookup(states[f].take(tk), sk,
                                                                 column.take(tk)), level + 1),
                           density)

        out.extend(map_blocks(final_tiles, len(f_all), CHUNK, serial=serial))
        go = np.nonzero(~final)[0]
        if len(go) == 0:
            break
        reach = TILE_REACH * s0 / 37.0 ** ((level + 1) / 2)

        def children(sl: slice) -> tuple:
            g = go[sl]
            kids, ktypes = rules.subdivide(anchors[g], types[g])
            kid_state = (lut.state_trans[states[g]].ravel() if lut.state_trans is not None
                         else ktypes)
            alive = np.flatnonzero(_in_window(
                pl.to_unit(hx.to_complex(kids) + rules.centroid[ktypes], level + 1), reach))
            return (kids[alive], ktypes.take(alive), kid_state.take(alive),
                    np.repeat(slot[g], _LAM).take(alive),
                    np.tile(np.arange(_LAM), len(g)).take(alive))

        parts = map_blocks(children, len(go), CHUNK // 4, serial=serial)
        anchors, types, states, pslot, slot = (np.concatenate([p[i] for p in parts])
                                               for i in range(5))
    return np.concatenate(out) if out else np.zeros((0, 2))
