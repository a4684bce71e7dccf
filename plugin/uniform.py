"""Uniform sampling: exactly n points in [0,1)^2 from the tiling and a LUT (paper Sec. 4).

Count control: with L the final level, every level-(L-1) parent keeps the children whose
dither key  slot + parent_slot/37 + grandparent_slot/37^2  is below c (a three-digit
generalization of the reference's two-level rank dither). Exactly n points come from
keeping the n smallest keys among the candidates that land in the square. Offsets are
read in column r = floor(c - digits), the parent's kept count minus one.

Since the placement may scale the tiling freely, uniform sets fix c = UNIFORM_C children
per parent (rank column 35, the best column measured: band power 0.032 vs 0.05-0.18 for
c = 1.5..24 with the type-keyed blue table at n = 4096) and scale the tiling to n; with
``c=None`` the root's scale is fixed instead and c follows from n (the reference's way).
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
UNIFORM_C = 36.0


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
        c_hi = min(cc * (1.04 + 3.0 / np.sqrt(n)) + 0.05, float(_LAM))
        pts, keys = _candidates(rules, lut, pl, level, cc, c_hi, root_state)
        if len(pts) >= n:
            break
        target *= 1.1 + 2.0 / n      # rare (tiny n): a denser placement, then truncation
    else:
        raise RuntimeError(f"could not place {n} points")
    return pts[_smallest(keys, n)]


def _smallest(keys: np.ndarray, n: int) -> np.ndarray:
    """Boolean mask of the n smallest keys, ties broken by position (order preserved)."""
    if len(keys) == n:
        return np.ones(n, dtype=bool)
    kth = np.partition(keys, n - 1)[n - 1]
    mask = keys < kth
    ties = np.flatnonzero(keys == kth)[: n - int(mask.sum())]
    mask[ties] = True
    return mask


def _candidates(rules, lut: Lut, pl: Placement, level: int, c: float, c_hi: float,
                root_state: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Points (inside the square) of children with dither key < c_hi, and their keys.

    The last subdivision is done in one broadcast per parent: child position =
    alpha * parent anchor + (child offset + child centroid) + LUT offset, all complex.
    """
    d = descend(rules, pl, level - 1, trans=lut.state_trans, root_state=root_state)
    keep = int(np.ceil(c_hi))
    frac = d.slot / _LAM + d.parent_slot / _LAM ** 2                       # (P,)
    column = np.clip(np.floor(c - frac), 0, COLUMNS - 1).astype(np.int64)
    a = pl.scale                                                           # level-L map
    base = a * hx.to_complex(hx.mul_alpha(d.anchors)) + pl.shift           # (P,)
    z = rules.child_position[d.types, :keep]                               # (P, keep)
    z += lut.offsets[lut.key_of_state[d.states], :keep, column]
    z *= a
    z += base[:, None]
    x, y = z.real, z.imag
    ok = (x >= 0) & (x < 1) & (y >= 0) & (y < 1)
    if keep - 1 + 1.0 > c_hi:                                             # last slot partly kept
        ok[:, keep - 1] &= (keep - 1 + frac) < c_hi
    idx = np.flatnonzero(ok)
    key = idx % keep + frac[idx // keep]
    pts = z.ravel()[idx].view(np.float64).reshape(-1, 2)                  # (re, im) pairs
    return pts, key
