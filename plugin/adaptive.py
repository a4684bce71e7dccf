"""Adaptive sampling of a density on [0,1)^2 (paper Sec. 4.3), expected total count n.

Level by level from the root, each active tile T looks at its 37 children: rho_i is the
density averaged over child i's footprint (a box of the child's area at its centroid;
images answer from a mean pyramid), and an upper bound of the density over that box
(images: a max pyramid) decides refinement. With A_T its area, T becomes a
final parent once that bound times A_T is <= 36 (fewer than 36 of its 37 children would
be kept at the densest child), or at the depth guard. Child i of a final parent is kept when its dither key
rank_i + slot_T/37 + parentslot_T/37^2 (uniform in [0, 37)) is below c_i = rho_i * A_T:
for a constant density this keeps a rank prefix of c_T children (the paper's rule), and
in general E[keep_i] = c_i / 37 exactly, so the expected total is the midpoint rule of
n * density. Offsets come from column r = (kept count) - 1. A point whose final position
has zero density is dropped: zero-density regions get no points.
"""
from __future__ import annotations

import numpy as np

from trihex import hexlattice as hx
from trihex.density import Density
from trihex.lut import COLUMNS, Lut
from trihex.tiling import TILE_REACH, _in_window, place
from trihex.uniform import _NEED, _SLACK

_LAM = hx.LAMBDA
MAX_LEVEL = 14


def sample_adaptive(n: float, density: Density, lut: Lut, seed: int | None = 0,
                    max_level: int = MAX_LEVEL) -> np.ndarray:
    """Points in [0,1)^2 with density proportional to ``density`` and expected count n."""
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
    out = []
    for level in range(max_level + 1):
        if len(types) == 0:
            break
        # children's complex centroids straight from the parents' anchors (integer anchors
        # only for the tiles that are refined further)
        kz = (hx.ALPHA_C * hx.to_complex(anchors))[:, None] + rules.child_position[types]
        ku = pl.to_unit(kz, level + 1)
        xy = np.empty(ku.shape + (2,))
        np.clip(ku.real, 0, np.nextafter(1, 0), out=xy[..., 0])
        np.clip(ku.imag, 0, np.nextafter(1, 0), out=xy[..., 1])
        xy = xy.reshape(-1, 2)
        area = area0 / _LAM ** level
        half = 0.5 * np.sqrt(area / _LAM)                                   # child footprint
        mean, upper = density.box_stats(xy, half)
        rho = (rho_scale * area) * mean.reshape(-1, _LAM)
        cmax = (rho_scale * area) * upper.reshape(-1, _LAM).max(axis=1)
        final = (cmax <= COLUMNS) | (level == max_level)
        if final.any():
            f = np.nonzero(final & (cmax > 0))[0]
            frac = slot[f] / _LAM + pslot[f] / _LAM ** 2
            keep = np.arange(_LAM)[None, :] + frac[:, None] < np.minimum(rho[f], COLUMNS)
            kept = keep.sum(axis=1)
            column = np.clip(kept - 1, 0, COLUMNS - 1)
            ti, si = np.nonzero(keep)
            z = kz[f[ti], si] + lut.lookup(states[f[ti]], si, column[ti])
            out.append(pl.to_unit(z, level + 1))
        go = np.nonzero(~final)[0]
        if len(go) == 0:
            break
        kids, ktypes = rules.subdivide(anchors[go], types[go])
        kid_state = (lut.state_trans[np.repeat(states[go], _LAM), np.tile(np.arange(_LAM), len(go))]
                     if lut.state_trans is not None else ktypes)
        reach = TILE_REACH * s0 / 37.0 ** ((level + 1) / 2)
        alive = _in_window(ku[go].ravel(), reach)
        anchors, types, states = kids[alive], ktypes[alive], kid_state[alive]
        pslot = np.repeat(slot[go], _LAM)[alive]
        slot = np.tile(np.arange(_LAM), len(go))[alive]
    u = np.concatenate(out) if out else np.zeros(0, complex)
    inside = (u.real >= 0) & (u.real < 1) & (u.imag >= 0) & (u.imag < 1)
    pts = np.stack([u.real[inside], u.imag[inside]], axis=-1)
    return pts[density.evaluate(pts) > 0]
