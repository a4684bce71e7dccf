"""Public sampling API: ``trihex.sample``."""
from __future__ import annotations

import os

import numpy as np

from trihex.errors import TrihexError

from trihex.runtime.adaptive import sample_adaptive
from trihex.runtime.density import as_density
from trihex.runtime.jit import jit_module
from trihex.runtime.lut import Lut, load_lut
from trihex.runtime.tiling import MAX_POINTS, check_count
from trihex.runtime.uniform import sample_uniform

__all__ = ["MAX_POINTS", "sample"]


def sample(n: int, seed: int | None = 0, table: str | os.PathLike | Lut | None = None,
           density=None, backend: str | None = None):
    """Trihex point set in [0,1)^2, float64 (n, 2).

    Parameter ``n`` (int, 1 <= n <= MAX_POINTS = 2**28): number of points (exact for uniform
    sampling, expected for adaptive); a larger n is refused before any work.
    Parameter ``seed``: random rigid placement of the tiling.
    Parameter ``table``: LUT name or path (default 'blue'; 'raw' = tile centroids).
    Parameter ``density``: None for uniform sampling; else a callable on (M, 2) arrays,
    an (H, W) array or an image path (EXR, PNG, .npy luminance): adaptive sampling with
    expected count n (the count itself varies).
    Parameter ``backend``: None for a numpy array; 'llvm' or 'cuda' for a Dr.Jit
    ``Array2f64`` of that backend: uniform sets are built there from the host's decisions
    (the numpy path's bits); adaptive sets of an image density build their final tiles'
    children there (the same process, the numpy path's points up to floating-point
    rounding), those of a callable with numpy (copied over).
    """
    n = check_count(n)
    mod = None if backend is None else jit_module(backend)     # before any work
    dens = None if density is None else as_density(density)   # before the (larger) table
    lut = table if isinstance(table, Lut) else load_lut(table)
    if dens is not None:
        if lut.fixed_orientation:
            raise TrihexError("an anisotropic table supports uniform sampling only (each "
                             "subdivision level turns the lattice frame by arg(alpha)); use an "
                             "isotropic table for adaptive sampling")
        if mod is not None and dens.means is None:
            # a callable is evaluated by numpy on the host: the numpy path, copied over
            pts = sample_adaptive(n, dens, lut, seed)
            return mod.Array2f64(pts[:, 0], pts[:, 1])
        return sample_adaptive(n, dens, lut, seed, backend=backend)
    # anisotropic tables keep the lattice frame's orientation (translation stays random)
    return sample_uniform(n, lut, seed, rotation=0.0 if lut.fixed_orientation else None,
                          backend=backend)
