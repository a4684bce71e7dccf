"""Figures of merit of uniform point sets, shared by the builder and the studies."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from trihex.analysis import spectrum as sp


def d_hex(n: int) -> float:
    """Nearest-neighbour distance of the hexagonal lattice with n points per unit area."""
    return float(np.sqrt(2.0 / (np.sqrt(3.0) * n)))


def point_metrics(sets: list[np.ndarray]) -> dict:
    """Spectral and distance figures of merit over realizations of one sampler."""
    n = len(sets[0])
    spec = sp.periodogram(sets, nu_max=2.5)
    nu, mean, ani = sp.radial(spec)
    kr = np.hypot(spec.kx[:, None], spec.ky[None, :])
    nn = [cKDTree(p).query(p, k=2)[0][:, 1] / d_hex(len(p)) for p in sets]
    sel = (nu > 0.5) & (nu < 2.5)
    return {"n": n, "band_0_0.5": sp.band_power(spec, 0, 0.5),
            "low_k_le_4": float(spec.power[(kr > 0) & (kr <= 4)].mean()),
            "radial_peak": float(mean.max()), "peak_nu": float(nu[np.argmax(mean)]),
            "anisotropy_db": float(ani[sel].mean()),
            "floor_db": -10 * np.log10(len(sets)),
            "dmin_mean": float(np.mean([x.min() for x in nn])),
            "dmin_worst": float(np.min([x.min() for x in nn])),
            "nn_mean": float(np.mean([x.mean() for x in nn])), "spec": spec}
