"""Public sampling API: ``trihex.sample``."""
from __future__ import annotations

import os

import numpy as np

from trihex.errors import TrihexError

from trihex.runtime.adaptive import sample_adaptive
from trihex.runtime.density import as_density
from trihex.runtime.lut import Lut, load_lut
from trihex.runtime.uniform import sample_uniform


def sample(n: int, seed: int | None = 0, table: str | os.PathLike | Lut | None = None,
           density=None) -> np.ndarray:
    """Trihex point set in [0,1)^2, float64 (n, 2).

    Parameter ``n`` (int >= 1): number of points (exact for uniform sampling).
    Parameter ``seed``: random rigid placement of the tiling.
    Parameter ``table``: LUT name or path (default 'blue'; 'raw' = tile centroids).
    Parameter ``density``: None for uniform sampling; else a callable on (M, 2) arrays,
    an (H, W) array or an image path (EXR, PNG, .npy luminance): adaptive sampling with
    expected count n (the count itself varies).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise TrihexError(f"n must be a positive integer, got {n!r}")
    lut = table if isinstance(table, Lut) else load_lut(table)
    if density is not None:
        if lut.fixed_orientation:
            raise TrihexError("an anisotropic table supports uniform sampling only (each "
                             "subdivision level turns the lattice frame by arg(alpha)); use an "
                             "isotropic table for adaptive sampling")
        return sample_adaptive(int(n), as_density(density), lut, seed)
    # anisotropic tables keep the lattice frame's orientation (translation stays random)
    return sample_uniform(int(n), lut, seed, rotation=0.0 if lut.fixed_orientation else None)
