"""Exact Voronoi cell centroids (numpy + scipy Delaunay) and Lloyd relaxation.

Each Delaunay triangle t = (a, b, c) (oriented counter-clockwise) with circumcentre C adds
to the cell of each corner i (neighbours j, k) the signed triangles (x_i, m_ij, C) and
(x_i, C, m_ik), m the edge midpoints; summed areas and first moments give every bounded
cell's centroid exactly (obtuse triangles included). Used by the builder's offset
optimizer and, on the torus, as the direct-optimization reference of the studies.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay


def _tri_moments(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed area and first moment (area x centroid) of triangles (p, q, r), complex coords."""
    area = 0.5 * ((q - p).conjugate() * (r - p)).imag
    return area, area * (p + q + r) / 3.0


def delaunay(z: np.ndarray) -> np.ndarray:
    """Delaunay triangles (T, 3) of complex points z, each oriented counter-clockwise."""
    tri = Delaunay(np.stack([z.real, z.imag], axis=-1)).simplices.copy()
    a, b, c = z[tri[:, 0]], z[tri[:, 1]], z[tri[:, 2]]
    cw = ((b - a).conjugate() * (c - a)).imag < 0
    tri[cw, 1], tri[cw, 2] = tri[cw, 2], tri[cw, 1].copy()
    return tri


def cell_centroids(z: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Voronoi cell centroids of z from CCW triangles ``tri`` (a Delaunay triangulation of
    z, or of nearby positions when the points moved a little)."""
    a, b, c = z[tri[:, 0]], z[tri[:, 1]], z[tri[:, 2]]
    bb, cc = b - a, c - a
    d = 2.0 * (bb.conjugate() * cc).imag
    cen = a - 1j * (cc * abs(bb) ** 2 - bb * abs(cc) ** 2) / d
    n = len(z)
    area = np.zeros(n)
    mom = np.zeros(n, dtype=np.complex128)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        xi, xj, xk = z[tri[:, i]], z[tri[:, j]], z[tri[:, k]]
        ar = np.zeros(len(tri))
        mo = np.zeros(len(tri), dtype=np.complex128)
        for p1, p2 in (((xi + xj) / 2, cen), (cen, (xi + xk) / 2)):
            a_, m_ = _tri_moments(xi, p1, p2)
            ar += a_
            mo += m_
        area += np.bincount(tri[:, i], weights=ar, minlength=n)
        mom += (np.bincount(tri[:, i], weights=mo.real, minlength=n)
                + 1j * np.bincount(tri[:, i], weights=mo.imag, minlength=n))
    with np.errstate(invalid="ignore", divide="ignore"):
        return mom / area


def voronoi_centroids(z: np.ndarray) -> np.ndarray:
    """Centroids of the Voronoi cells of complex points z (meaningless for unbounded cells)."""
    return cell_centroids(z, delaunay(z))


def lloyd(z: np.ndarray, fixed: np.ndarray, iterations: int = 15) -> np.ndarray:
    """Relax the free points of z (complex) toward their Voronoi centroids."""
    z = z.copy()
    free = ~fixed
    for _ in range(iterations):
        c = voronoi_centroids(z)
        ok = free & np.isfinite(c)
        z[ok] = c[ok]
    return z


def lloyd_torus(points: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Lloyd's method on the unit torus (8 ghost copies), points (N, 2) in [0,1)^2."""
    z = points[:, 0] + 1j * points[:, 1]
    shifts = np.array([dx + 1j * dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)])
    for _ in range(iterations):
        c = voronoi_centroids((z[None, :] + shifts[:, None]).ravel())[4 * len(z):5 * len(z)]
        z = (c.real % 1.0) + 1j * (c.imag % 1.0)
    return np.stack([z.real, z.imag], axis=-1)
