"""Exact limit centroids of the self-similar tiles (fixed point of the subdivision)."""
from __future__ import annotations

import numpy as np

from trihex.runtime import hexlattice as hx


def hextile_centroids(shapes: np.ndarray) -> np.ndarray:
    """Limit-region centroid offsets h_c (complex, own-level units) of the 37 hextiles.

    A cell x of class c covers, in the limit, a region of centroid x + h_c, where
    h_c = (1/alpha) * mean_{s in S_c} (s + h_class(s)). Solved as a 37x37 linear system.
    """
    lam = hx.LAMBDA
    mean_s = hx.to_complex(shapes).mean(axis=1)
    mix = np.zeros((lam, lam))
    np.add.at(mix, (np.repeat(np.arange(lam), lam), hx.cell_class(shapes).ravel()), 1.0 / lam)
    return np.linalg.solve(hx.ALPHA_C * np.eye(lam) - mix, mean_s)


def subdivide_cells(cells: np.ndarray, shapes: np.ndarray, depth: int) -> np.ndarray:
    """Explicit hextile subdivision of cells, ``depth`` levels down."""
    for _ in range(depth):
        cells = (hx.mul_alpha(cells)[:, None, :] + shapes[hx.cell_class(cells)]).reshape(-1, 2)
    return cells


def explicit_centroid(cell: np.ndarray, shapes: np.ndarray, depth: int) -> complex:
    """Centroid of a cell's depth-``depth`` descendants, in the cell's own units."""
    fine = subdivide_cells(np.asarray(cell).reshape(1, 2), shapes, depth)
    return complex(hx.to_complex(fine).mean() / hx.ALPHA_C ** depth)
