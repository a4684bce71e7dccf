"""Uniform sampling: exactly n points in [0,1)^2 from the tiling and a LUT (paper Sec. 4).

Count control: with L the final level, every level-(L-1) parent keeps the children whose
dither key  slot + parent_slot/37 + grandparent_slot/37^2  is below c (a three-digit
generalization of the reference's two-level rank dither). Exactly n points come from
keeping the n smallest keys among the candidates that land in the square (the final
threshold c* is the n-th key). Offsets are read in column r = ceil(c* - digits) - 1, the
parent's kept count minus one.

Since the placement may scale the tiling freely, uniform sets fix c = UNIFORM_C = 35.5
children per parent (rank columns 34-35, the best measured: band power 0.03 vs 0.05-0.18
for c = 1.5..24 at n = 4096) and scale the tiling to n; with ``c=None`` the root's scale is
fixed instead and c follows from n (the reference's way). c stays below 36 so that the
exact-n truncation never needs the 37th child, which has no offsets. Each parent reads
the column of its final kept count (iterated until the selection is stable).
"""
from __future__ import annotations

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.tiling import Placement, descend, place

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
                   c: float | None = UNIFORM_C, entries: bool = False):
    """Exactly n points in [0,1)^2 (float64 (n, 2)) for a random rigid placement.

    ``entries=True`` returns (points, entry, scale): each point's offset-table entry (flat
    index row * 37 * 36 + slot * 36 + column into ``lut.offsets``) and the complex factor
    that maps an offset change to the point's displacement (the builder's d_min repair).
    """
    rules = lut.tiling.irregular
    rng = np.random.default_rng(seed)
    target = float(n)
    for _ in range(40):
        level, cc, spacing = _levels(target, rules.root_radius, c)
        pl = place(rules, spacing, rng, rotation, need=_NEED, level=level)
        root_state = None
        if lut.state_trans is not None:
            root_state = int(lut.root_state[np.searchsorted(rules.root_types, pl.root_type)])
        pts = _select(rules, lut, pl, level, cc, n, root_state, entries)
        if pts is not None:
            return (*pts, pl.scale) if entries else pts
        target *= 1.25               # rare (tiny n): a denser placement, then truncation
    raise RuntimeError(f"could not place {n} points")


def _select(rules, lut: Lut, pl: Placement, level: int, c: float, n: int,
            root_state: int | None, entries: bool = False):
    """The n points of smallest dither key, each parent's offsets read in the column of
    its final kept count; None when even 36 children per parent give fewer than n.

    With threshold t in [s0, s0 + 1), every parent keeps its slots < s0 and its slot s0
    when s0 + frac < t: the n smallest keys are all kept children of slots < s0 plus the
    slot-s0 children of the parents with the smallest frac. The last subdivision is one
    complex broadcast per parent: alpha * anchor + (child position + LUT offset)[column].
    """
    d = descend(rules, pl, level - 1, trans=lut.state_trans, root_state=root_state)
    frac = d.slot / _LAM + d.parent_slot / _LAM ** 2                       # (P,)
    table, folded = lut.position_table(rules)                              # (K, 36, 36)
    rows = lut.key_of_state[d.states]
    a = pl.scale                                                           # level-L map
    base = (a * hx.to_complex(hx.mul_alpha(d.anchors)) + pl.shift)[:, None]

    def place_rows(r: np.ndarray | slice, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zz = table[rows[r], col]
        if not folded:
            zz += rules.child_position[d.types[r], :COLUMNS]
        zz *= a
        zz += base[r]
        v = zz.view(np.float64)                  # contiguous (re, im) pairs
        ok = v >= 0
        ok &= v < 1
        ok = ok.reshape(zz.shape + (2,))
        return zz, ok[..., 0] & ok[..., 1]

    thr = c
    column = np.clip(np.ceil(thr - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
    z, inside = place_rows(slice(None), column)
    for _ in range(12):
        s0 = min(int(np.floor(thr)), COLUMNS - 1)
        fixed = inside[:, :s0]
        need = n - int(np.count_nonzero(fixed))
        var = np.flatnonzero(inside[:, s0])
        if need < 0 or need > len(var):
            # jump to the slot where the n-th key falls (counts of inside children per slot)
            before = np.concatenate([[0], np.cumsum(np.count_nonzero(inside, axis=0))])
            s_new = int(np.searchsorted(before, n, side="right")) - 1      # before[s] <= n
            if s_new >= COLUMNS:
                return None                                                # fewer than n in all
            thr = s_new + 0.5
            new_col = np.clip(np.ceil(thr - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
            changed = np.flatnonzero(new_col != column)
            column = new_col
            if len(changed):
                z[changed], inside[changed] = place_rows(changed, column[changed])
            continue
        chosen = var[np.argsort(frac[var], kind="stable")[:need]]
        c_star = (s0 + frac[chosen].max() + 1e-12) if need else float(s0)  # final threshold
        new_col = np.clip(np.ceil(c_star - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
        changed = np.flatnonzero(new_col != column)
        if len(changed) == 0:
            inside[:, s0:] = False                                         # keep slots < s0 ...
            inside[chosen, s0] = True                                      # ... and the chosen
            pts = z[inside].view(np.float64).reshape(-1, 2)                # (re, im) pairs
            if not entries:
                return pts
            p, j = np.nonzero(inside)
            return pts, (rows[p] * _LAM + j) * COLUMNS + column[p]
        column = new_col
        z[changed], inside[changed] = place_rows(changed, column[changed])
        thr = c_star
    return None
