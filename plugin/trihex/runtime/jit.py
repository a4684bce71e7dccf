"""Dr.Jit backends of the runtime: uniform sets whose points are built on the JIT side
(``kept_points``), and the per-candidate work of adaptive sampling (``AdaptiveKernels``)
and of exact-intensity adaptive sampling (``ExactKernels``).

``sample_uniform(..., backend='llvm' | 'cuda')`` makes every decision on the host as the
numpy path does (placement, descent to the parents, the exact-n threshold) and leaves the
per-point work to one Dr.Jit kernel: the kept children are compacted from the parents'
inside masks (``dr.compress``) and each gathers its position from the placement's scaled
two-column position table and adds its parent's anchor position. The products are the
host's (the table is scaled there, as the numpy path scales it), the kernel only gathers
and adds, so the points are the numpy path's bits on any backend.
"""
from __future__ import annotations

import os

import numpy as np

from trihex.errors import TrihexError

#: Backends a sampler may name.
BACKENDS = ("llvm", "cuda")


def jit_module(backend: str):
    """The ``drjit.llvm`` or ``drjit.cuda`` array module, once the backend is usable; a
    TrihexError naming the fix otherwise."""
    if backend not in BACKENDS:
        raise TrihexError(f"unknown backend '{backend}'; choose one of {', '.join(BACKENDS)} "
                          "(or none for numpy)")
    if backend == "llvm" and not os.environ.get("DRJIT_LIBLLVM_PATH"):
        from trihex.llvm import find_libllvm
        lib = find_libllvm()             # read when drjit first starts its LLVM backend
        if lib is not None:
            os.environ["DRJIT_LIBLLVM_PATH"] = lib
    import drjit as dr
    kind = dr.JitBackend.LLVM if backend == "llvm" else dr.JitBackend.CUDA
    if not dr.has_backend(kind):
        fix = ("install LLVM >= 19 (libllvm19) or set DRJIT_LIBLLVM_PATH" if backend == "llvm"
               else "use a machine with a CUDA GPU and driver, or backend='llvm'")
        raise TrihexError(f"drjit's {backend} backend is not available here; {fix}")
    if backend == "llvm":
        import drjit.llvm as mod
    else:
        import drjit.cuda as mod
    return mod


def kept_points(backend: str, table: np.ndarray, entry: np.ndarray, base: np.ndarray,
                inside: np.ndarray, count: int):
    """The ``count`` kept children as a Dr.Jit ``Array2f64``, in the numpy path's order
    (parent by parent, slot by slot).

    ``table`` (E, 36) complex: the scaled position table (every child's position relative
    to its parent's anchor, unit-square units); ``entry`` (P,) each parent's row in it;
    ``base`` (P,) complex its anchor's unit-square position; ``inside`` (P, 36) bool which
    children are kept.
    """
    m = jit_module(backend)
    import drjit as dr
    slots = table.shape[1]
    tab = np.ascontiguousarray(table).view(np.float64).reshape(-1, 2)
    tab_x, tab_y = m.Float64(tab[:, 0]), m.Float64(tab[:, 1])
    bas = np.ascontiguousarray(base).view(np.float64).reshape(-1, 2)
    base_x, base_y = m.Float64(bas[:, 0]), m.Float64(bas[:, 1])
    row = m.UInt32(entry.astype(np.uint32))
    keep = m.Bool(np.ascontiguousarray(inside).reshape(-1))
    child = dr.compress(keep)                       # kept (parent, slot) indices, in order
    if dr.width(child) != count:
        raise AssertionError(f"{dr.width(child)} kept children, expected {count}")
    parent = child // slots
    at = dr.gather(m.UInt32, row, parent) * slots + (child - parent * slots)
    x = dr.gather(m.Float64, tab_x, at) + dr.gather(m.Float64, base_x, parent)
    y = dr.gather(m.Float64, tab_y, at) + dr.gather(m.Float64, base_y, parent)
    out = m.Array2f64(x, y)
    dr.eval(out)
    return out


def table_arrays(backend: str, lut, child_pos: np.ndarray) -> tuple:
    """(child x, child y, offset x, offset y) of the table on the JIT side, uploaded once per
    table and backend (cached on the table): ``child_pos`` (T * 37,) complex child positions;
    the offsets packed (float16, slot <= column) or full (float64, (K, 37, 36))."""
    cache = lut.__dict__.setdefault("_jit_cache", {})
    if backend not in cache:
        m = jit_module(backend)
        cp = np.ascontiguousarray(child_pos).view(np.float64).reshape(-1, 2)
        if lut._lazy:                        # (K, 666, 2) float16 entries slot <= column
            p = np.asarray(lut.packed)
            off = (m.Float16(np.ascontiguousarray(p[..., 0]).ravel()),
                   m.Float16(np.ascontiguousarray(p[..., 1]).ravel()))
        else:                                # (K, 37, 36) complex
            o = np.ascontiguousarray(lut.offsets).reshape(-1)
            off = m.Float64(o.real.copy()), m.Float64(o.imag.copy())
        cache[backend] = (m.Float64(cp[:, 0].copy()), m.Float64(cp[:, 1].copy())) + off
    return cache[backend]


class AdaptiveKernels:
    """The final tiles' children of adaptive sampling on a Dr.Jit backend (the per-child
    work of ``trihex.runtime.adaptive``; the descent and the tiles' refinement bounds stay
    on the host).

    One lane per candidate child (slot < the tile's bound count, as the numpy path's
    ``candidates``), for an image density (its mean pyramid on the JIT side). Per level,
    three kernels: the box mean of each candidate's footprint, its keep decision and the
    kept count per tile (a prefix sum); the offset from the count's column and the
    in-square and non-zero density tests; the kept points' positions, compacted in (tile,
    slot) order, the numpy path's order. The arithmetic is the numpy path's, term by term,
    but numpy's SIMD loops may round a complex product differently (fused multiply-adds): a
    point can move by rounding, and a candidate on a pyramid cell's edge can change its
    keep decision, so the sets are the same process, not always the same bits.
    """

    def __init__(self, backend: str, lut, density, child_pos: np.ndarray):
        if density.means is None:
            raise ValueError("AdaptiveKernels needs an image density (its mean pyramid)")
        import drjit as dr
        self.dr, self.m = dr, jit_module(backend)
        m = self.m
        self.packed = lut._lazy
        self.cpx, self.cpy, self.offx, self.offy = table_arrays(backend, lut, child_pos)
        self.density = density
        self.means = [m.Float64(np.ascontiguousarray(a).ravel()) for a in density.means]
        self.shapes = [a.shape for a in density.means]

    def _mean(self, ux, uy, half: float, active):
        """Box means of the footprints at unit positions (ux, uy) (in [0, 1)), from the
        image's mean pyramid as ``Density.box_mean`` reads it."""
        from trihex.runtime.density import mean_level
        dr, m = self.dr, self.m
        h, w = self.shapes[0]
        lv = mean_level(half, w, h, len(self.means) - 1)
        lh, lw = self.shapes[lv]
        col = dr.minimum(m.UInt32(ux * (w / 2 ** lv)), lw - 1)
        row = dr.minimum(m.UInt32(uy * (h / 2 ** lv)), lh - 1)
        return dr.gather(m.Float64, self.means[lv], row * lw + col, active)

    def level_points(self, anchor: np.ndarray, types: np.ndarray, key: np.ndarray,
                     frac: np.ndarray, need: np.ndarray, to_unit: complex, shift: complex,
                     rho_factor: float, half: float):
        """(x, y) Float64 of the kept children of M final tiles (None if none is kept):
        ``anchor`` (M,) complex alpha * anchor (level+1 units), ``types``, ``key`` (offset
        rows), ``frac`` (dither key of the tile), ``need`` (candidate count, <= 37);
        ``to_unit`` and ``shift`` map level+1 positions to the unit square; ``rho_factor``
        turns a box mean into an expected child count; ``half`` is the child footprint's
        half-size."""
        dr, m = self.dr, self.m
        lam, cols = 37, 36
        anc = np.ascontiguousarray(anchor).view(np.float64).reshape(-1, 2)
        ax, ay = m.Float64(anc[:, 0].copy()), m.Float64(anc[:, 1].copy())
        tp = m.UInt32(types.astype(np.uint32))
        kb = m.UInt32(key.astype(np.uint32))
        fr = m.Float64(np.ascontiguousarray(frac, np.float64))
        # Python floats: a numpy scalar on the left would turn a Dr.Jit product into numpy
        cr, ci = float(np.real(to_unit)), float(np.imag(to_unit))
        sr, si = float(np.real(shift)), float(np.imag(shift))
        rho_factor = float(rho_factor)
        below = float(np.nextafter(1.0, 0.0))

        need = need.astype(np.int64)                          # candidates per tile
        first = np.zeros(len(need) + 1, np.int64)
        np.cumsum(need, out=first[1:])
        tile = m.UInt32(np.repeat(np.arange(len(need), dtype=np.uint32), need))
        start = m.UInt32(first[:-1].astype(np.uint32))

        def child(lane):
            t = dr.gather(m.UInt32, tile, lane)
            s = lane - dr.gather(m.UInt32, start, t)
            at = dr.gather(m.UInt32, tp, t) * lam + s
            kx = dr.gather(m.Float64, ax, t) + dr.gather(m.Float64, self.cpx, at)
            ky = dr.gather(m.Float64, ay, t) + dr.gather(m.Float64, self.cpy, at)
            return t, s, kx, ky

        def unit(x, y):
            return cr * x - ci * y + sr, cr * y + ci * x + si

        lanes = dr.arange(m.UInt32, int(first[-1]))
        t, s, kx, ky = child(lanes)
        ux, uy = unit(kx, ky)
        ux, uy = dr.clip(ux, 0.0, below), dr.clip(uy, 0.0, below)
        mean = self._mean(ux, uy, half, True)
        rho = rho_factor * mean
        keep = m.Float64(s) + dr.gather(m.Float64, fr, t) < dr.minimum(rho, cols)
        # kept count per tile from a prefix sum over the lanes (a tile's lanes are
        # contiguous; an atomic add per lane was 3x slower)
        kept = dr.cumsum(m.UInt32(keep))
        dr.eval(keep, kept)
        last = m.UInt32((first[1:] - 1).astype(np.uint32))
        count = dr.gather(m.UInt32, kept, last) - \
            dr.gather(m.UInt32, kept, start - 1, start > 0)
        dr.eval(count)

        def point(t, s, kx, ky, active):
            """The position of a kept child: its offset read in the column of its tile's
            kept count (none for a slot past the column, as ``Lut.lookup``)."""
            col = m.UInt32(dr.clip(m.Int32(dr.gather(m.UInt32, count, t)) - 1, 0, cols - 1))
            ok = active & (s <= col)
            if self.packed:
                at = dr.gather(m.UInt32, kb, t) * (cols * (cols + 1) // 2) + \
                    col * (col + 1) // 2 + s
            else:
                at = (dr.gather(m.UInt32, kb, t) * lam + s) * cols + col
            ox = dr.select(ok, m.Float64(dr.gather(type(self.offx), self.offx, at, ok)), 0.0)
            oy = dr.select(ok, m.Float64(dr.gather(type(self.offy), self.offy, at, ok)), 0.0)
            return unit(kx + ox, ky + oy)

        # the offsets and the in-square (and non-zero density) test
        px, py = point(t, s, kx, ky, keep)
        inside = keep & (px >= 0) & (px < 1) & (py >= 0) & (py < 1)
        if not self.density.positive:                       # zero-density pixels: none
            h, w = self.shapes[0]
            c0 = dr.minimum(m.UInt32(px * w), w - 1)
            r0 = dr.minimum(m.UInt32(py * h), h - 1)
            inside &= dr.gather(m.Float64, self.means[0], r0 * w + c0, inside) > 0
        sel = dr.compress(inside)
        if dr.width(sel) == 0:
            return None
        # the kept points, recomputed on the compacted lanes
        t, s, kx, ky = child(sel)
        px, py = point(t, s, kx, ky, True)
        dr.eval(px, py)
        return px, py


class ExactKernels:
    """The candidate children of exact-intensity adaptive sampling on a Dr.Jit backend (the
    per-candidate work of ``trihex.runtime.adaptive_exact``; the descent and the tiles'
    bounds stay on the host).

    One lane per candidate (slot < the tile's bound count): its final position (anchor, child
    position and the table's full-column offset, mapped to the unit square), the density
    there, its key and band test, in one kernel; the kept lanes are compacted in (tile, slot)
    order, the numpy path's, and recomputed from their lane index (the key's uniform comes
    from a PCG32 stream per lane, so the recomputation draws it again). The arithmetic is
    the numpy path's up to rounding: every decision is made at the position returned, so
    the intensity stays exactly the density there.
    """

    def __init__(self, backend: str, lut, density, child_pos: np.ndarray):
        if density.means is None:
            raise ValueError("ExactKernels needs an image density")
        import drjit as dr
        self.dr, self.m = dr, jit_module(backend)
        m = self.m
        self.packed = lut._lazy
        self.cpx, self.cpy, self.offx, self.offy = table_arrays(backend, lut, child_pos)
        img = density.means[0]
        self.h, self.w = img.shape
        self.img = m.Float64(np.ascontiguousarray(img, np.float64).ravel())

    def level(self, base: np.ndarray, types: np.ndarray, rows: np.ndarray,
              scale: np.ndarray, shift: np.ndarray, slot: np.ndarray, pslot: np.ndarray,
              need: np.ndarray, rho_factor: float, low: float, last: bool, t_max: float,
              seed: int, detail: bool = True
              ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(xy (K, 2), score (K,), tile (K,)) of the kept candidates of F tiles (score and
        tile None unless ``detail``: a single set in no particular order needs neither): ``base``
        (F,) complex alpha * anchor, ``types``, ``rows`` (their state's table row), ``scale``
        and ``shift`` (complex: child-level positions to the unit square), ``slot`` and
        ``pslot`` (the tile's and its parent's rank), ``need`` (candidates, <= 36);
        ``rho_factor`` turns the density into a tile's expected kept count; a candidate is
        kept iff rho is in (low, 36] (``last``: > low) and key / min(rho, 36) < ``t_max``."""
        dr, m = self.dr, self.m
        lam, cols = 37, 36
        need = need.astype(np.int64)
        first = np.zeros(len(need) + 1, np.int64)
        np.cumsum(need, out=first[1:])
        total = int(first[-1])
        empty = (np.zeros((0, 2)), np.zeros(0) if detail else None,
                 np.zeros(0, np.int64) if detail else None)
        if total == 0:
            return empty

        def col(a):
            return np.ascontiguousarray(a, np.float64)

        bx, by = m.Float64(col(base.real)), m.Float64(col(base.imag))
        cr, ci = m.Float64(col(scale.real)), m.Float64(col(scale.imag))
        sr, si = m.Float64(col(shift.real)), m.Float64(col(shift.imag))
        tp = m.UInt32(types.astype(np.uint32))
        row = m.UInt32(rows.astype(np.uint32))
        ts = m.Float64(slot.astype(np.float64))
        tq = m.Float64(pslot.astype(np.float64))
        tile = m.UInt32(np.repeat(np.arange(len(need), dtype=np.uint32), need))
        start = m.UInt32(first[:-1].astype(np.uint32))
        below = float(np.nextafter(1.0, 0.0))
        full = cols - 1
        # opaque: literals would be compiled into the kernel, a new kernel per level and seed
        seed = dr.opaque(m.UInt64, int(seed) & 0xFFFFFFFFFFFFFFFF)
        rho_factor, low, t_max = (dr.opaque(m.Float64, float(v)) for v in (rho_factor, low, t_max))

        def candidate(lane):
            t = dr.gather(m.UInt32, tile, lane)
            s = lane - dr.gather(m.UInt32, start, t)
            at = dr.gather(m.UInt32, tp, t) * lam + s
            if self.packed:
                o = dr.gather(m.UInt32, row, t) * (cols * (cols + 1) // 2) + \
                    full * (full + 1) // 2 + s
            else:
                o = (dr.gather(m.UInt32, row, t) * lam + s) * cols + full
            kx = dr.gather(m.Float64, bx, t) + dr.gather(m.Float64, self.cpx, at) + \
                m.Float64(dr.gather(type(self.offx), self.offx, o))
            ky = dr.gather(m.Float64, by, t) + dr.gather(m.Float64, self.cpy, at) + \
                m.Float64(dr.gather(type(self.offy), self.offy, o))
            a, b = dr.gather(m.Float64, cr, t), dr.gather(m.Float64, ci, t)
            ux = a * kx - b * ky + dr.gather(m.Float64, sr, t)
            uy = a * ky + b * kx + dr.gather(m.Float64, si, t)
            inside = (ux >= 0) & (ux < 1) & (uy >= 0) & (uy < 1)
            ux, uy = dr.clip(ux, 0.0, below), dr.clip(uy, 0.0, below)
            c = dr.minimum(m.UInt32(ux * self.w), self.w - 1)
            r = dr.minimum(m.UInt32(uy * self.h), self.h - 1)
            rho = rho_factor * dr.gather(m.Float64, self.img, r * self.w + c)
            rng = m.PCG32(dr.width(lane), seed, m.UInt64(lane))
            key = m.Float64(s) + (dr.gather(m.Float64, ts, t) + (dr.gather(m.Float64, tq, t)
                                                                  + rng.next_float64()) / lam) / lam
            band = (rho > low) if last else (rho > low) & (rho <= cols)
            score = key / dr.minimum(rho, cols)
            return t, ux, uy, score, inside & band & (score < t_max)

        *_, keep = candidate(dr.arange(m.UInt32, total))
        sel = dr.compress(keep)
        if dr.width(sel) == 0:
            return empty
        t, ux, uy, score, _ = candidate(sel)
        dr.eval(t, ux, uy, score) if detail else dr.eval(ux, uy)
        xy = np.empty((dr.width(sel), 2))
        xy[:, 0], xy[:, 1] = ux.numpy(), uy.numpy()
        if not detail:
            return xy, None, None
        return xy, score.numpy(), t.numpy().astype(np.int64)
