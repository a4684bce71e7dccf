"""Uniform sampling: exactly n points in [0,1)^2 from the tiling and a LUT (paper Sec. 4).

Count control: with L the final level, every level-(L-1) parent keeps the children whose
dither key  slot + parent_slot/37 + grandparent_slot/37^2  is below c (a three-digit
generalization of the reference's two-level rank dither). Exactly n points come from
keeping the n smallest keys among the candidates that land in the square. Offsets are
read in column r = floor(c - digits), the parent's kept count minus one.

Since the placement may scale the tiling freely, uniform sets fix c = UNIFORM_C = 35.5
children per parent (rank columns 34-35, the best measured: band power 0.03 vs 0.05-0.18
for c = 1.5..24 at n = 4096) and scale the tiling to n; with ``c=None`` the root's scale is
fixed instead and c follows from n (the reference's way). c stays below 36 so that the
exact-n truncation never needs the 37th child, which has no offsets. Each parent reads
the column of its final kept count (iterated until the selection is stable).
"""
from __future__ import annotations

import numpy as np

from trihex import hexlattice as hx
from trihex.lut import COLUMNS, Lut
from trihex.tiling import Placement, descend, place

#: Radius (unit-square units) the root's safe disc must reach: the square's circumradius.
_NEED = np.sqrt(0.5) * 1.02
#: Root cell spacing: root safe disc = 1.1 x need (the rest is random translation).
_SLACK = 1.1
_LAM = hx.LAMBDA
UNIFORM_C = 35.5


def _levels(n: int, root_radius: float, c: float | None = None) -> tuple[int, float, float]:
    """(final level L, children per parent c, level-L cell spacing) for n points per unit area.

    With ``c`` None the root's scale is fixed and c follows from n; otherwise the tiling is
    scaled so that every parent keeps c children on average.
    """
    s_min = _SLACK * _NEED / root_radius             # smallest root cell spacing that covers
    if c is None:
        x = n * 3 * hx.CELL_AREA * s_min ** 2        # expected points per level-0 tile
        lp = 0
        while x / _LAM ** lp > COLUMNS:
            lp += 1
        return lp + 1, x / _LAM ** lp, s_min / _LAM ** ((lp + 1) / 2)
    lp = 0
    while np.sqrt(c * _LAM ** lp / (3 * hx.CELL_AREA * n)) < s_min:
        lp += 1
    s0 = np.sqrt(c * _LAM ** lp / (3 * hx.CELL_AREA * n))
    return lp + 1, c, s0 / _LAM ** ((lp + 1) / 2)


def sample_uniform(n: int, lut: Lut, seed: int | None = 0, rotation: float | None = None,
                   c: float | None = UNIFORM_C) -> np.ndarray:
    """Exactly n points in [0,1)^2 (float64 (n, 2)) for a random rigid placement."""
    rules = lut.tiling.irregular
    rng = np.random.default_rng(seed)
    target = float(n)
    for _ in range(40):
        level, cc, spacing = _levels(target, rules.root_radius, c)
        pl = place(rules, spacing, rng, rotation, need=_NEED, level=level)
        root_state = None
        if lut.state_trans is not None:
            root_state = int(lut.root_state[np.searchsorted(rules.root_types, pl.root_type)])
        pts = _select(rules, lut, pl, level, cc, n, root_state)
        if pts is not None:
            return pts
        target *= 1.1 + 2.0 / n      # rare (tiny n): a denser placement, then truncation
    raise RuntimeError(f"could not place {n} points")


def _select(rules, lut: Lut, pl: Placement, level: int, c: float, n: int,
            root_state: int | None) -> np.ndarray | None:
    """The n points of smallest dither key, each parent's offsets read in the column of
    its final kept count; None when even 36 children per parent give fewer than n.

    The last subdivision is one complex broadcast per parent: child position =
    alpha * parent anchor + (child offset + child centroid) + LUT offset.
    """
    d = descend(rules, pl, level - 1, trans=lut.state_trans, root_state=root_state)
    keep = COLUMNS                                                          # slots 0..35
    frac = d.slot / _LAM + d.parent_slot / _LAM ** 2                       # (P,)
    rows = lut.key_of_state[d.states]
    a = pl.scale                                                           # level-L map
    z_raw = rules.child_position[d.types, :keep] * a
    z_raw += (a * hx.to_complex(hx.mul_alpha(d.anchors)) + pl.shift)[:, None]
    slots = np.arange(keep)
    thr = c
    z = None
    for _ in range(6):
        column = np.clip(np.ceil(thr - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
        del z                                                              # bound peak memory
        z = lut.offsets[rows, :keep, column]
        z *= a
        z += z_raw
        x, y = z.real, z.imag
        ok = slots[None, :] < (thr - frac)[:, None]                       # key < threshold
        ok &= x >= 0
        ok &= x < 1
        ok &= y >= 0
        ok &= y < 1
        idx = np.flatnonzero(ok)
        del ok, x, y
        if len(idx) < n:
            if thr >= COLUMNS:
                return None
            thr = min(thr + 0.25, float(COLUMNS))
            continue
        mask = _smallest(_keys(idx, frac, keep), n)
        sel = idx[mask]
        del idx, mask
        new_thr = float(_keys(sel, frac, keep).max()) + 1e-9               # final threshold c*
        if new_thr >= thr - 1e-9 or np.array_equal(
                np.clip(np.ceil(new_thr - frac) - 1, 0, COLUMNS - 1), column):
            # every selected child has slot <= its parent's column (key <= threshold)
            del z_raw
            return z.ravel()[sel].view(np.float64).reshape(-1, 2)         # (re, im) pairs
        thr = new_thr
    return None


def _keys(flat: np.ndarray, frac: np.ndarray, keep: int) -> np.ndarray:
    """Dither keys slot + frac[parent] of flat (parent, slot) indices, few temporaries."""
    parent = flat // keep
    key = frac[parent]
    del parent
    key += flat % keep
    return key


def _smallest(keys: np.ndarray, n: int) -> np.ndarray:
    """Boolean mask of the n smallest keys, ties broken by position (order preserved)."""
    if len(keys) == n:
        return np.ones(n, dtype=bool)
    kth = np.partition(keys, n - 1)[n - 1]
    mask = keys < kth
    ties = np.flatnonzero(keys == kth)[: n - int(mask.sum())]
    mask[ties] = True
    return mask
