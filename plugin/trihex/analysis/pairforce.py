"""PCF-matching pair-force engine (Oeztireli & Gross 2012; Heck et al. 2013; Zhou et al. 2012).

One energy for every general-noise target: the ensemble kernel-smoothed pair correlation
of the *core* points,

    g_b = 1 / (n_core 2 pi s_b) sum_{i in core} sum_{j != i, s_ij < r_cut} k(s_b - s_ij),

against the target's PCF smoothed by the same Gaussian kernel k (width ``sigma``),
E = sum_b (g_b - t_b)^2 ds. Distances are in mean spacings of the set, measured in the
target's metric (|B d| for anisotropic targets). The exact gradient is a pair force
dE/dx_i = sum_j c_ij phi(s_ij) B^T B (x_i - x_j) / s_ij, with c_ij the number of core
points in the pair and phi tabulated on a fine grid each iteration. Used by the builder
(tied offsets on tiling patches) and by :func:`optimize_torus` (a direct optimization of N
free points on the unit torus, the reference the tables are compared with).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from trihex.analysis.targets import Target

FINE = 0.004                   # phi / histogram grid step (spacings)


class PcfEnergy:
    """Energy and pair-force profile of one target (isotropic frame)."""

    def __init__(self, target: Target, r_cut: float = 5.0, sigma: float = 0.08,
                 ds: float = 0.02):
        self.r_cut, self.sigma = float(r_cut), float(sigma)
        self.matrix = np.asarray(target.matrix, np.float64)
        self.metric = self.matrix.T @ self.matrix
        self.fine = np.arange(0.5, int(r_cut / FINE)) * FINE             # fine bin centres
        self.s_b = np.arange(ds, r_cut - 3 * sigma, ds)                  # energy bins
        self.ds = ds
        u = self.s_b[:, None] - self.fine[None, :]
        kern = np.exp(-0.5 * (u / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma)
        self._k = kern * FINE                                           # (B, F)
        self._dk = u / sigma ** 2 * kern                                # d k(s_b - s)/ds
        # target smoothed like the estimator: (1 / 2 pi s_b) int k(s_b - s) 2 pi s g(s) ds
        self.t_b = (self._k @ (self.fine * target.pcf_at(self.fine))) / self.s_b

    def pcf(self, s: np.ndarray, weight: np.ndarray, n_core: float) -> np.ndarray:
        """Smoothed ensemble PCF at ``s_b`` from pair distances and core multiplicities."""
        idx, frac = self._cell(s)
        m = len(self.fine)
        hist = (np.bincount(idx, weights=weight * (1 - frac), minlength=m + 1)
                + np.bincount(idx + 1, weights=weight * frac, minlength=m + 1))[:m]
        return (self._k @ hist) / (n_core * 2 * np.pi * self.s_b * FINE)

    def _cell(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear (cloud-in-cell) position of distances on the fine grid."""
        u = np.clip(s / FINE - 0.5, 0, len(self.fine) - 1)
        idx = np.minimum(u.astype(np.int64), len(self.fine) - 2)
        return idx, u - idx

    def evaluate(self, d: np.ndarray, weight: np.ndarray, n_core: float
                 ) -> tuple[float, np.ndarray]:
        """(E, per-pair force vectors dE/dd) for pair differences ``d`` (P, 2) = x_i - x_j."""
        md = d @ self.matrix.T
        s = np.sqrt((md ** 2).sum(1))
        inside = s < self.r_cut
        g = self.pcf(s[inside], weight[inside], n_core)
        res = g - self.t_b
        energy = float((res ** 2).sum() * self.ds)
        rho = 2 * res * self.ds / (n_core * 2 * np.pi * self.s_b)
        phi = rho @ self._dk                                             # dE/ds per unit weight
        idx, frac = self._cell(s)
        phi_s = phi[idx] * (1 - frac) + phi[idx + 1] * frac
        coef = np.where(inside, weight * phi_s / np.maximum(s, 1e-9), 0.0)
        return energy, coef[:, None] * (d @ self.metric)

    def pair_gradient(self, d: np.ndarray, i: np.ndarray, j: np.ndarray, weight: np.ndarray,
                      n_core: float, n_points: int) -> tuple[float, np.ndarray]:
        """(E, dE/dx (n_points, 2)) for pairs (i, j) with differences d = x_i - x_j."""
        energy, f = self.evaluate(d, weight, n_core)
        grad = np.zeros((n_points, 2))
        for c in range(2):
            grad[:, c] = (np.bincount(i, weights=f[:, c], minlength=n_points)
                          - np.bincount(j, weights=f[:, c], minlength=n_points))
        return energy, grad


def _torus_pairs(w: np.ndarray, side: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    pairs = cKDTree(w, boxsize=side).query_pairs(radius, output_type="ndarray")
    return pairs[:, 0], pairs[:, 1]


def optimize_torus(points: np.ndarray, target: Target, iterations: int = 300,
                   r_cut: float = 5.0, step: float = 0.1) -> tuple[np.ndarray, list[float]]:
    """Direct PCF-matching gradient descent of N points on the unit torus.

    Each move is scaled so that its largest displacement is ``step`` spacings; the step
    grows by 5 % after an improvement and halves (the move rejected) otherwise. Returns
    the best points and the accepted energies.
    """
    n = len(points)
    side = np.sqrt(n)                        # unit density: distances in mean spacings
    eng = PcfEnergy(target, r_cut=r_cut)
    # metric distances |B d| <= r_cut imply |d| <= r_cut / smallest singular value of B
    reach = r_cut / np.linalg.svd(eng.matrix, compute_uv=False).min()

    def energy(w):
        i, j = _torus_pairs(w, side, reach)
        d = w[i] - w[j]
        d -= side * np.round(d / side)
        return eng.pair_gradient(d, i, j, np.full(len(i), 2.0), n, n)

    w = np.mod(np.asarray(points, np.float64), 1.0) * side
    e, grad = energy(w)
    history = [e]
    for _ in range(iterations):
        norm = np.sqrt((grad ** 2).sum(1)).max()
        if norm == 0 or step < 1e-3:
            break
        w_new = np.mod(w - grad * (step / norm), side)
        e_new, grad_new = energy(w_new)
        if e_new < e:
            w, e, grad = w_new, e_new, grad_new
            history.append(e)
            step = min(step * 1.05, 0.2)
        else:
            step *= 0.5
    return w / side, history
