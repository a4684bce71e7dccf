"""Exact Voronoi centroids and Lloyd relaxation."""
import numpy as np
from scipy.spatial import Voronoi

from trihex.runtime import hexlattice as hx
from trihex.studies.points import _halfplane_area
from trihex.analysis.voronoi import lloyd_torus, voronoi_centroids


def test01_lattice_is_a_fixed_point():
    c = hx.hexagon(8)
    z = hx.to_complex(c).astype(complex)
    v = voronoi_centroids(z)
    inner = hx.hex_distance(c) < 7
    assert np.abs(v[inner] - z[inner]).max() < 1e-12


def test02_matches_polygon_centroids(np_rng):
    z = np_rng.random(800) + 1j * np_rng.random(800)
    v = voronoi_centroids(z)
    vo = Voronoi(np.stack([z.real, z.imag], -1))
    checked = 0
    for i in range(len(z)):
        reg = vo.regions[vo.point_region[i]]
        if -1 in reg or not reg or abs(z[i] - 0.5 - 0.5j) > 0.35:
            continue
        p = vo.vertices[reg]
        x, y = p[:, 0], p[:, 1]
        x2, y2 = np.roll(x, -1), np.roll(y, -1)
        cr = x * y2 - x2 * y
        a = cr.sum() / 2
        cen = ((x + x2) * cr).sum() / (6 * a) + 1j * ((y + y2) * cr).sum() / (6 * a)
        assert abs(v[i] - cen) < 1e-10
        checked += 1
    assert checked > 200


def test03_lloyd_torus_spreads_points(np_rng):
    p = lloyd_torus(np_rng.random((256, 2)), 20)
    assert ((p >= 0) & (p < 1)).all()
    d = np.abs(p[:, None, :] - p[None, :, :])
    d = np.minimum(d, 1 - d)
    dist = np.sqrt((d ** 2).sum(-1)) + np.eye(len(p))
    assert dist.min() > 0.5 * np.sqrt(2 / (np.sqrt(3) * 256))


def test04_halfplane_area():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert abs(_halfplane_area(sq, np.array([1.0, 0.0]), 0.3) - 0.3) < 1e-12
    assert abs(_halfplane_area(sq, np.array([1.0, 1.0]) / np.sqrt(2), np.sqrt(2) / 2) - 0.5) < 1e-12
    assert _halfplane_area(sq, np.array([1.0, 0.0]), -0.1) == 0.0
