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

import threading

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.parallel import run_shares
from trihex.runtime.tiling import Placement, descend, descend_many, place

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
                   c: float | None = UNIFORM_C, entries: bool = False,
                   backend: str | None = None):
    """Exactly n points in [0,1)^2 (float64 (n, 2)) for a random rigid placement.

    ``entries=True`` returns (points, entry, scale): each point's offset-table entry (flat
    index row * 37 * 36 + slot * 36 + column into ``lut.offsets``) and the complex factor
    that maps an offset change to the point's displacement (the builder's d_min repair).
    ``backend`` 'llvm' or 'cuda' returns the same points as a Dr.Jit ``Array2f64`` of that
    backend, built there (``trihex.runtime.jit``).
    """
    if entries and backend is not None:
        raise ValueError("entries are numpy-only (backend=None)")
    rules = lut.tiling.irregular
    rng = np.random.default_rng(seed)
    target = float(n)
    for _ in range(40):
        level, cc, spacing = _levels(target, rules.root_radius, c)
        pl = place(rules, spacing, rng, rotation, need=_NEED, level=level)
        root_state = None
        if lut.state_trans is not None:
            root_state = int(lut.root_state[np.searchsorted(rules.root_types, pl.root_type)])
        pts = _select(rules, lut, pl, level, cc, n, root_state, entries, backend)
        if pts is not None:
            return (*pts, pl.scale) if entries else pts
        target *= 1.25               # rare (tiny n): a denser placement, then truncation
    raise RuntimeError(f"could not place {n} points")


#: Parents per block in :func:`_select`: a block's (P, 36) complex positions stay in cache.
BLOCK = 2048
def _select(rules, lut: Lut, pl: Placement, level: int, c: float, n: int,
            root_state: int | None, entries: bool = False, backend: str | None = None):
    """The n points of smallest dither key, each parent's offsets read in the column of
    its final kept count; None when even 36 children per parent give fewer than n.

    With threshold t in [s0, s0 + 1), every parent keeps its slots < s0 and its slot s0
    when s0 + frac < t: the n smallest keys are all kept children of slots < s0 plus the
    slot-s0 children of the parents with the smallest frac. The last subdivision is one
    complex broadcast per parent: alpha * anchor + (child position + LUT offset)[column].

    Positions are computed in blocks of :data:`BLOCK` parents that stay in cache, shared
    out to threads (``trihex.runtime.parallel``): a first pass keeps only which children
    land in the square, and the final pass recomputes the kept ones (the same operations
    per element, so the same bits) straight into the output. The first pass skips the
    parents whose children all land inside whatever their column (``Lut.position_bound``
    from the square's edges).
    """
    d = descend(rules, pl, level - 1, trans=lut.state_trans, root_state=root_state)
    frac = d.slot / _LAM + d.parent_slot / _LAM ** 2                       # (P,)
    rows = lut.key_of_state[d.states]
    a = pl.scale                                                           # level-L map
    base = (a * hx.to_complex(hx.mul_alpha(d.anchors)) + pl.shift)[:, None]
    p_count = len(rows)
    # the columns a fixed c can give (+-1 around it) from a small table, others from the full
    lo = max(0, min(int(np.ceil(c - 1)) - 1, COLUMNS - 2))
    sub = lut.column_table(rules, lo, lo + 2)                              # (K, 2, 36)
    sub_flat = sub.reshape(-1, COLUMNS) if sub is not None else None
    # many parents per table row: scale the small table once instead of every gathered
    # row (the same product per element, so the same bits)
    scaled = sub_flat is not None and p_count > 2 * len(sub_flat)
    if scaled:
        sub_flat = sub_flat * a
    rows2 = rows * 2 - lo
    full: list = []
    full_lock = threading.Lock()

    def positions(r: np.ndarray | slice, col: np.ndarray, zbuf: np.ndarray) -> np.ndarray:
        """Unit-square positions (m, 36) of the parents ``r`` (m <= BLOCK), in ``zbuf``: one
        row gather from the position table (contiguous 36-vectors), then the affine map."""
        out = zbuf[:len(col)]
        if sub_flat is not None and (len(col) == 0 or (col.min() >= lo and col.max() <= lo + 1)):
            zz = np.take(sub_flat, rows2[r] + col, axis=0, out=out, mode="clip")
            if not scaled:
                zz *= a
        else:
            with full_lock:                                  # blocks may run on threads
                if not full:
                    full.append(lut.position_table(rules))                 # (K, 36, 36)
            table, folded = full[0]
            zz = np.take(table.reshape(-1, COLUMNS), rows[r] * COLUMNS + col, axis=0,
                         out=out, mode="clip")
            if not folded:
                zz += rules.child_position[d.types[r], :COLUMNS]
            zz *= a
        zz += base[r]
        return zz

    def place_rows(idx: np.ndarray | None, column: np.ndarray, inside: np.ndarray,
                   start: int, stop: int) -> None:
        """``inside`` (which children land in [0, 1)^2) of parents idx[start:stop] (None:
        parents start:stop) at ``column``."""
        m = min(BLOCK, stop - start)
        zbuf = np.empty((m, COLUMNS), np.complex128)
        ge0, lt1 = np.empty((m, 2 * COLUMNS), bool), np.empty((m, 2 * COLUMNS), bool)
        out = np.empty((m, COLUMNS), bool)
        for b in range(start, stop, BLOCK):
            r = slice(b, min(b + BLOCK, stop))
            if idx is not None:
                r = idx[r]
            k = len(column[r])
            v = positions(r, column[r], zbuf).view(np.float64)    # contiguous (re, im) pairs
            ok = np.greater_equal(v, 0, out=ge0[:k])
            ok &= np.less(v, 1, out=lt1[:k])
            ok = ok.reshape(k, COLUMNS, 2)
            if idx is None:
                np.logical_and(ok[..., 0], ok[..., 1], out=inside[r])
            else:
                inside[r] = np.logical_and(ok[..., 0], ok[..., 1], out=out[:k])

    def place_all(idx: np.ndarray | None, column: np.ndarray, inside: np.ndarray) -> None:
        run_shares(p_count if idx is None else len(idx), BLOCK,
                   lambda start, stop: place_rows(idx, column, inside, start, stop))

    def gather_kept(inside: np.ndarray, column: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """(n, 2) float64: the kept children's positions in the order of z[inside]
        (``counts``: kept children per parent)."""
        out = np.empty((n, 2), np.float64)
        oc = out.view(np.complex128)[:, 0]
        ends = np.cumsum(counts)

        def work(start: int, stop: int) -> None:
            zbuf = np.empty((min(BLOCK, stop - start), COLUMNS), np.complex128)
            o = int(ends[start - 1]) if start else 0
            for b in range(start, stop, BLOCK):
                sl = slice(b, min(b + BLOCK, stop))
                e = int(ends[sl.stop - 1])
                if e > o:
                    keep = np.flatnonzero(inside[sl])
                    np.take(positions(sl, column[sl], zbuf).reshape(-1), keep, out=oc[o:e],
                            mode="clip")
                o = e

        run_shares(p_count, BLOCK, work)
        return out

    def jit_points(inside: np.ndarray, column: np.ndarray, counts: np.ndarray):
        """:func:`gather_kept` on the Dr.Jit backend: the same positions (the scaled
        two-column table and the anchors from here, gathered and added there); columns
        outside that table are gathered here and copied over."""
        from trihex.runtime.jit import jit_module, kept_points
        if sub_flat is not None and (column.min() >= lo and column.max() <= lo + 1):
            table = sub_flat if scaled else np.multiply(sub_flat, a)
            return kept_points(backend, table, rows2 + column, base[:, 0], inside, n)
        pts = gather_kept(inside, column, counts)
        return jit_module(backend).Array2f64(pts[:, 0], pts[:, 1])

    # parents whose every child position (any column) lies well inside the square keep all
    # children inside: only the others are placed in the first pass
    reach = lut.position_bound(rules) * abs(a) * (1 + 1e-9) + 1e-12
    b0 = base[:, 0]
    interior = (b0.real > reach) & (b0.real < 1 - reach)
    interior &= b0.imag > reach
    interior &= b0.imag < 1 - reach
    border = np.flatnonzero(~interior)

    def place_changed(changed: np.ndarray, column: np.ndarray, inside: np.ndarray) -> None:
        changed = changed[~interior[changed]]
        if len(changed):
            place_all(changed, column, inside)

    thr = c
    column = np.clip(np.ceil(thr - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
    inside = np.empty((p_count, COLUMNS), bool)
    inside[interior] = True
    if len(border):
        place_all(border, column, inside)
    # frac is ordered like the integer key slot * 37 + parent slot (steps of 1/37^2, far
    # above rounding, equal keys give equal frac): a stable sort by it is a radix sort
    frac_key = (d.slot * _LAM + d.parent_slot).astype(np.int16)
    for _ in range(12):
        s0 = min(int(np.floor(thr)), COLUMNS - 1)
        need = n - (int(np.count_nonzero(inside)) - int(np.count_nonzero(inside[:, s0:])))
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
            place_changed(changed, column, inside)
            continue
        chosen = var[np.argsort(frac_key[var], kind="stable")[:need]]
        c_star = (s0 + frac[chosen].max() + 1e-12) if need else float(s0)  # final threshold
        new_col = np.clip(np.ceil(c_star - frac) - 1, 0, COLUMNS - 1).astype(np.int64)
        changed = np.flatnonzero(new_col != column)
        if len(changed) == 0:
            inside[:, s0:] = False                                         # keep slots < s0 ...
            inside[chosen, s0] = True                                      # ... and the chosen
            counts = np.full(p_count, s0, np.int64)                       # interior parents:
            counts[chosen] += 1                                            # slots < s0 + chosen
            counts[border] = np.count_nonzero(inside[border], axis=1)
            if backend is not None:
                return jit_points(inside, column, counts)
            pts = gather_kept(inside, column, counts)
            if not entries:
                return pts
            p, j = np.nonzero(inside)
            return pts, (rows[p] * _LAM + j) * COLUMNS + column[p]
        column = new_col
        place_changed(changed, column, inside)
        thr = c_star
    return None


def sample_uniform_sets(n: int, lut: Lut, seeds, c: float | None = UNIFORM_C) -> np.ndarray:
    """``sample_uniform(n, lut, seed)`` for every seed of ``seeds``, as one (S, n, 2) array.

    The same sets, bit for bit, as one call per seed (each seed's generator draws its
    placements in the same order), but every step runs on all sets at once: the placements
    of one attempt share their level and scale, so one descent and one selection (with
    per-set thresholds) serve them all. Used for the sampler's bank of many small sets.
    """
    rules = lut.tiling.irregular
    rngs = [np.random.default_rng(s) for s in seeds]
    out = np.empty((len(rngs), n, 2), np.float64)
    pending = np.arange(len(rngs))
    target = float(n)
    for _ in range(40):
        if len(pending) == 0:
            return out
        level, cc, spacing = _levels(target, rules.root_radius, c)
        pls = [place(rules, spacing, rngs[i], None, need=_NEED, level=level) for i in pending]
        root_states = None
        if lut.state_trans is not None:
            roots = np.array([p.root_type for p in pls])
            root_states = lut.root_state[np.searchsorted(rules.root_types, roots)]
        pts, ok = _select_many(rules, lut, pls, level, cc, n, root_states)
        out[pending[ok]] = pts
        pending = pending[~ok]
        target *= 1.25
    raise RuntimeError(f"could not place {n} points")


def _select_many(rules, lut: Lut, pls: list[Placement], level: int, c: float, n: int,
                 root_states) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_select` for many placements: (points (S_ok, n, 2) of the sets that succeeded,
    ok (S,) bool). Each set runs :func:`_select`'s iteration with its own threshold, in
    lockstep with the others; the arithmetic per element is the same."""
    s = len(pls)
    d, owner = descend_many(rules, pls, level - 1, trans=lut.state_trans,
                            root_states=root_states)
    p_count = len(owner)
    frac = d.slot / _LAM + d.parent_slot / _LAM ** 2                       # (P,)
    rows = lut.key_of_state[d.states]
    a = np.array([p.scale for p in pls], dtype=np.complex128)[owner]
    za = hx.to_complex(hx.mul_alpha(d.anchors))
    base = np.empty((p_count, 1), np.complex128)
    cut = np.searchsorted(owner, np.arange(s + 1))
    for i, p in enumerate(pls):                  # array x scalar per set, as in _select
        base[cut[i]:cut[i + 1], 0] = p.scale * za[cut[i]:cut[i + 1]] + p.shift
    slots = np.arange(COLUMNS)
    cell = (owner[:, None] * COLUMNS + slots).ravel()                      # (set, slot) bins
    pidx = np.arange(p_count)

    def place_rows(r: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zz = lut.positions(rules, rows[r], col, d.types[r])
        zz *= a[r, None]
        zz += base[r]
        v = zz.view(np.float64)
        ok = v >= 0
        ok &= v < 1
        ok = ok.reshape(zz.shape + (2,))
        return zz, ok[..., 0] & ok[..., 1]

    def columns(t: np.ndarray) -> np.ndarray:
        return np.clip(np.ceil(t - frac) - 1, 0, COLUMNS - 1).astype(np.int64)

    thr = np.full(s, float(c))
    column = columns(thr[owner])
    z, inside = place_rows(pidx, column)
    state = np.zeros(s, np.int8)                 # 0 running, 1 done, 2 failed
    s0_done = np.zeros(s, np.int64)
    chosen_mask = np.zeros(p_count, bool)
    for _ in range(12):
        run = state == 0
        if not run.any():
            break
        s0 = np.minimum(np.floor(thr).astype(np.int64), COLUMNS - 1)
        s0p = s0[owner]
        counts = np.bincount(cell, weights=inside.ravel(), minlength=s * COLUMNS)
        counts = counts.reshape(s, COLUMNS).astype(np.int64)             # inside per slot
        before = np.cumsum(counts, axis=1)
        fixed = np.where(s0 > 0, before[np.arange(s), np.maximum(s0 - 1, 0)], 0)
        need = n - fixed
        var_p = inside[pidx, s0p]
        nvar = counts[np.arange(s), s0]
        jump = run & ((need < 0) | (need > nvar))
        sel = run & ~jump
        new_thr = thr.copy()
        if jump.any():
            s_new = (before <= n).sum(axis=1)                # before = [0, cumsum] <= n, - 1
            state[jump & (s_new >= COLUMNS)] = 2
            jj = jump & (s_new < COLUMNS)
            new_thr[jj] = s_new[jj] + 0.5
        if sel.any():
            vp = np.flatnonzero(var_p & sel[owner])
            vp = vp[np.lexsort((frac[vp], owner[vp]))]                     # stable per set
            grp = owner[vp]
            start = np.searchsorted(grp, grp, side="left")
            take = vp[(np.arange(len(vp)) - start) < need[grp]]
            fmax = np.full(s, -np.inf)
            np.maximum.at(fmax, owner[take], frac[take])
            c_star = np.where(need > 0, s0 + fmax + 1e-12, s0.astype(np.float64))
            new_thr[sel] = c_star[sel]
        moving = (jump & (state == 0)) | sel
        new_col = columns(new_thr[owner])
        changed = (new_col != column) & moving[owner]
        settled = sel & (np.bincount(owner, weights=changed, minlength=s) == 0)
        if settled.any():
            state[settled] = 1
            s0_done[settled] = s0[settled]
            chosen_mask[take[settled[owner[take]]]] = True
        ch = np.flatnonzero(changed)
        column[ch] = new_col[ch]
        if len(ch):
            z[ch], inside[ch] = place_rows(ch, column[ch])
        thr = np.where(moving & ~settled, new_thr, thr)
    ok = state == 1
    s0p = s0_done[owner]
    keep = inside & (slots < s0p[:, None])
    keep[pidx, s0p] |= chosen_mask
    keep &= ok[owner][:, None]
    return z[keep].view(np.float64).reshape(-1, n, 2), ok
