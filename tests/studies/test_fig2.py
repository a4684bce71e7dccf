"""Paper Fig. 2 invariants at test scale (full scale: `trihex fig2`)."""

from trihex.analysis import spectrum as sp
from trihex.runtime import tiling as T


def _peak(name, n=2048, m=4):
    sets = [T.centroids(name, n, seed=s, rotation=0.0) for s in range(m)]
    return sp.largest_peak(sp.peak_spectrum(sets, nu_max=3.0))[0]


def test01_regular_hexagons_have_unit_peaks():
    assert _peak("hexagon") > 0.95


def test02_border_shuffling_alone_keeps_lattice_peaks():
    assert 0.8 < _peak("irregular-hextile") < 1.0


def test03_irregular_trihex_is_peak_free():
    assert _peak("irregular-trihex") < 0.1
