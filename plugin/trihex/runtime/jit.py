"""Dr.Jit backends of the runtime: uniform sets whose points are built on the JIT side.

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
