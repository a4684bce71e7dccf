"""Exact-DFT periodograms of 2D point sets in [0,1)^2 and the field's summary curves.

P(k) = |sum_j exp(-2 pi i k.x_j)|^2 / N on integer frequencies k (white noise: E[P] = 1),
averaged over realizations; radial power and anisotropy (dB) against nu = |k| / sqrt(N);
peaks with DC normalized to 1 (|sum|^2 / N^2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_CHUNK = 4096


def _dft(points: np.ndarray, kx: np.ndarray, ky: np.ndarray,
         weights: np.ndarray | None = None) -> np.ndarray:
    """F[a, b] = sum_j w_j exp(-2 pi i (kx[a] x_j + ky[b] y_j)), exact, via separability."""
    out = np.zeros((len(kx), len(ky)), dtype=np.complex128)
    for s in range(0, len(points), _CHUNK):
        p = points[s:s + _CHUNK]
        ex = np.exp(-2j * np.pi * np.outer(p[:, 0], kx))
        ey = np.exp(-2j * np.pi * np.outer(p[:, 1], ky))
        if weights is not None:
            ex *= weights[s:s + _CHUNK, None]
        out += ex.T @ ey
    return out


@dataclass
class Spectrum:
    """An averaged periodogram on the frequency grid k = (kx[a], ky[b])."""
    power: np.ndarray      # (K, K) mean of |F|^2 / N (white noise = 1)
    kx: np.ndarray
    ky: np.ndarray
    n_mean: float          # mean number of points per realization
    realizations: int

    @property
    def nu(self) -> np.ndarray:
        """nu = |k| / sqrt(N) on the grid."""
        return np.hypot(self.kx[:, None], self.ky[None, :]) / np.sqrt(self.n_mean)


def _as_sets(point_sets) -> list[np.ndarray]:
    if isinstance(point_sets, np.ndarray) and point_sets.ndim == 2:
        point_sets = [point_sets]
    sets = [np.asarray(p, dtype=np.float64) for p in point_sets]
    for p in sets:
        if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
            raise ValueError(f"a point set must be a non-empty (N, 2) array, got shape {p.shape}")
    return sets


def periodogram(point_sets, nu_max: float = 3.0, kmax: int | None = None) -> Spectrum:
    """Average exact periodogram over realizations, for integer |kx|, |ky| <= kmax.

    Default kmax = ceil(nu_max * sqrt(N)).
    """
    sets = _as_sets(point_sets)
    n_mean = float(np.mean([len(p) for p in sets]))
    kmax = int(np.ceil(nu_max * np.sqrt(n_mean))) if kmax is None else int(kmax)
    k = np.arange(-kmax, kmax + 1, dtype=np.float64)
    power = np.zeros((len(k), len(k)))
    for p in sets:
        power += np.abs(_dft(p, k, k)) ** 2 / len(p)
    return Spectrum(power=power / len(sets), kx=k, ky=k, n_mean=n_mean, realizations=len(sets))


def radial(spec: Spectrum, bin_width: float = 0.5, nu_max: float | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radial mean power and anisotropy (dB) in annuli of ``bin_width`` integer-k units.

    Returns (nu_centres, mean_power, anisotropy_db); DC excluded. Anisotropy is
    10 log10(variance / mean^2) over the annulus (white noise, M sets: -10 log10 M).
    """
    kr = np.hypot(spec.kx[:, None], spec.ky[None, :]).ravel()
    p = spec.power.ravel()
    kmax = min(spec.kx.max(), spec.ky.max())
    if nu_max is not None:
        kmax = min(kmax, nu_max * np.sqrt(spec.n_mean))
    edges = np.arange(0.5, kmax + bin_width, bin_width)
    idx = np.digitize(kr, edges) - 1
    ok = (idx >= 0) & (idx < len(edges) - 1)
    cnt = np.bincount(idx[ok], minlength=len(edges) - 1)
    s1 = np.bincount(idx[ok], weights=p[ok], minlength=len(edges) - 1)
    s2 = np.bincount(idx[ok], weights=p[ok] ** 2, minlength=len(edges) - 1)
    good = cnt > 1
    mean = s1[good] / cnt[good]
    var = (s2[good] - cnt[good] * mean ** 2) / (cnt[good] - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        aniso = 10 * np.log10(np.maximum(var, 1e-300) / mean ** 2)
    centres = 0.5 * (edges[:-1] + edges[1:])[good] / np.sqrt(spec.n_mean)
    return centres, mean, aniso


def peak_spectrum(point_sets, nu_max: float = 3.0, oversample: int = 4) -> Spectrum:
    """DC-normalized averaged spectrum |sum w e|^2 / (sum w)^2 for peak detection.

    A separable Hann window suppresses leakage of the square's edges, and the frequency
    grid is ``oversample`` times finer than the integers, so that a peak falling between
    integer frequencies is still seen at (nearly) full height. A perfect lattice gives 1.
    """
    sets = _as_sets(point_sets)
    n_mean = float(np.mean([len(p) for p in sets]))
    kmax = nu_max * np.sqrt(n_mean)
    kx = np.arange(-np.ceil(kmax * oversample), np.ceil(kmax * oversample) + 1) / oversample
    ky = kx[kx >= 0]   # P(-k) = P(k): half plane suffices
    power = np.zeros((len(kx), len(ky)))
    for p in sets:
        w = (np.sin(np.pi * p[:, 0]) * np.sin(np.pi * p[:, 1])) ** 2
        power += np.abs(_dft(p, kx, ky, w)) ** 2 / w.sum() ** 2
    return Spectrum(power=power / len(sets), kx=kx, ky=ky, n_mean=n_mean, realizations=len(sets))


def largest_peak(spec: Spectrum, nu_min: float = 0.5) -> tuple[float, float]:
    """(height, nu) of the largest value of a DC-normalized spectrum at nu >= nu_min."""
    p = np.where(spec.nu >= nu_min, spec.power, -np.inf)
    i = np.unravel_index(np.argmax(p), p.shape)
    return float(p[i]), float(spec.nu[i])


def band_power(spec: Spectrum, nu_lo: float = 0.0, nu_hi: float = 0.5) -> float:
    """Mean power over nu_lo < nu <= nu_hi (DC excluded)."""
    nu = spec.nu
    m = (nu > nu_lo) & (nu <= nu_hi)
    return float(spec.power[m].mean())
