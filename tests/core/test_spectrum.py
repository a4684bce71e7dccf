"""The analysis module against white noise and lattices."""
import numpy as np

from trihex.analysis import spectrum as sp
from trihex.runtime import tiling as T


def test01_white_noise_has_unit_power_and_floor_anisotropy(np_rng):
    m = 8
    sets = [np_rng.random((1024, 2)) for _ in range(m)]
    spec = sp.periodogram(sets, nu_max=2.0)
    nu, mean, ani = sp.radial(spec, bin_width=2.0)
    sel = nu > 0.3
    assert abs(mean[sel].mean() - 1.0) < 0.03
    assert abs(ani[sel].mean() - (-10 * np.log10(m))) < 0.7


def test02_square_lattice_peaks_are_one():
    g = (np.stack(np.meshgrid(np.arange(32), np.arange(32)), -1).reshape(-1, 2) + 0.5) / 32
    spec = sp.periodogram([g], kmax=40)
    i = np.argmin(np.abs(spec.kx - 32))
    j = np.argmin(np.abs(spec.ky - 0))
    assert abs(spec.power[i, j] / len(g) - 1.0) < 1e-9
    assert abs(sp.largest_peak(sp.peak_spectrum([g], nu_max=1.5))[0] - 1.0) < 1e-6


def test03_rotated_hex_lattice_peak_near_one():
    sets = [T.centroids("hexagon", 2048, seed=s, rotation=0.3) for s in range(3)]
    h, nu = sp.largest_peak(sp.peak_spectrum(sets, nu_max=1.2))
    assert h > 0.9 and abs(nu - 1.075) < 0.02


def test04_jitter_is_blue_at_low_frequency(np_rng):
    n = 32
    g = (np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2) + np_rng.random((n * n, 2))) / n
    spec = sp.periodogram([g], nu_max=1.0)
    assert sp.band_power(spec, 0, 0.3) < 0.2


def test05_bad_point_sets_are_rejected():
    import pytest
    with pytest.raises(ValueError):
        sp.periodogram([np.zeros((5, 3))])
