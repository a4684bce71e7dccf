"""``trihex study stratasets``: film mode's later-dimension sets alone, without rendering.

In film mode every pixel draws its later dimensions from a set of exactly its count n_q of
points, which varies around spp from pixel to pixel (``trihex.runtime.cmj``). Here every
method gives ``sets`` independently randomized sets of each size n, and every set
integrates ``INTEGRANDS`` smooth bumps exp(-|u - c|^2 / 0.1) (random centres) and as many
step edges (uniform normal direction, offset within 0.3 of the centre). The MSE over sets
and integrands is given over that of n independent uniform points (1 = no better than
random) and over multijitter's where it has sets of n.

Methods (each a set of exactly n points):

* ``multijitter``: Mitsuba's sampler, a pixel's first 2D dimension (its later ones are
  drawn alike), for the counts it renders exactly (it rounds 13 up to 15, for example);
* ``bank``: what film mode draws, the shipped bank (``strata_bank``) under the sampler's
  shifts of the x and y sub-strata and a fresh jitter (a host twin of the kernel);
* ``cmj-uniform``: CMJ with uniformly random permutations (instead of Kensler's hashed
  ones), the same shifts, for sizes with a CMJ grid;
* ``lattice`` (tried for the bank, not kept): the rank-1 lattice {(i, i g mod n)} of the
  generator with the least weighted alias sum (``lattice_generator``), mirrored or
  transposed at random, shifted cyclically in x.
"""
from __future__ import annotations

import functools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.special import erf  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.runtime.bank import MAX_BANK_POINTS, power_of_two_sets  # noqa: E402
from trihex.runtime.cmj import (BANK_SETS, _grid_points, cmj_grid,  # noqa: E402
                                has_grid, shift_grid, strata_bank)
from trihex.fileio import save_csv  # noqa: E402
from trihex.studies import render as rd  # noqa: E402
from trihex.studies.pixelsets import sampler_sets  # noqa: E402

METHODS = ("multijitter", "bank", "cmj-uniform", "lattice")
BASELINE = "multijitter"
#: The pixel counts film mode meets at 16, 64 and 256 spp (docs/results.md).
SIZES = tuple(range(13, 20)) + tuple(range(60, 69)) + tuple(range(251, 262))
INTEGRANDS = 32
BUMP_WIDTH = 0.1
#: Weight exponent of the lattice criterion: alias k weighs |k|^-ALIAS_POWER.
ALIAS_POWER = 6
#: Reach of the criterion's sum in the reduced basis of the aliases (|a|, |b| <= it).
ALIAS_REACH = 3
#: Most generators compared (evenly spaced among the candidates beyond it).
MAX_GENERATORS = 4096


def lattice_generator(n: int) -> int:
    """The generator g <= n / 2, coprime to n, of the rank-1 lattice {(i, i g mod n) / n}
    with the least alias sum  sum |k|^-6  over its aliases k = a b1 + b b2 (|a|, |b| <= 3,
    not both 0), b1, b2 a Lagrange-reduced basis of the frequencies with k_1 + g k_2 = 0
    mod n: where the lattice's power spectrum is n^2, so the sum weighs the variance it
    gives a randomly shifted integrand (at most 4096 candidates, evenly spaced). Of the
    powers 3, 4 and 6, 6 gave the lowest variance on this study's integrands."""
    if n <= 2:
        return 1
    g = np.arange(1, n // 2 + 1)
    g = g[np.gcd(g, n) == 1]
    if len(g) > MAX_GENERATORS:
        g = g[np.linspace(0, len(g) - 1, MAX_GENERATORS).astype(int)]
    b1 = np.stack([g, np.ones_like(g)], axis=-1).astype(np.float64)     # (g, 1) and (n, 0)
    b2 = np.stack([np.full_like(g, n), np.zeros_like(g)], axis=-1).astype(np.float64)
    for _ in range(64):                                   # Lagrange-Gauss reduction
        swap = (b2 * b2).sum(-1) < (b1 * b1).sum(-1)
        b1, b2 = np.where(swap[:, None], b2, b1), np.where(swap[:, None], b1, b2)
        m = np.rint((b1 * b2).sum(-1) / (b1 * b1).sum(-1))
        if not m.any():
            break
        b2 = b2 - m[:, None] * b1
    a, b = np.meshgrid(np.arange(-ALIAS_REACH, ALIAS_REACH + 1),
                       np.arange(-ALIAS_REACH, ALIAS_REACH + 1))
    keep = (a != 0) | (b != 0)
    a, b = a[keep], b[keep]
    k = a[None, :, None] * b1[:, None] + b[None, :, None] * b2[:, None]
    return int(g[np.argmin(((k * k).sum(-1) ** (-ALIAS_POWER / 2)).sum(-1))])


def lattice_strata(n: int, sets: int, rng: np.random.Generator) -> np.ndarray:
    """(sets, n, 2) int64 strata of the rank-1 lattice of ``lattice_generator(n)``, each set
    mirrored in y and / or transposed at random."""
    i = np.arange(n)
    lat = np.stack([i, i * lattice_generator(n) % n], axis=-1)
    flip = rng.integers(4, size=sets)                     # bit 0 mirror y, bit 1 transpose
    out = np.broadcast_to(lat, (sets, n, 2)).copy()
    out[flip & 1 == 1, :, 1] = n - 1 - out[flip & 1 == 1, :, 1]
    out[flip & 2 == 2] = out[flip & 2 == 2][..., ::-1]
    return out


@functools.lru_cache(maxsize=2)
def _integrands(seed: int):
    """Bump centres, edge normals and offsets, and the exact integrals: the bumps' by erf
    (separable), the edges' by a 2048^2 midpoint grid (error below 1e-6)."""
    rng = np.random.default_rng([seed, 0x5E75])
    c = rng.random((INTEGRANDS, 2))
    ang = rng.random(INTEGRANDS) * 2 * np.pi
    nrm = np.stack([np.cos(ang), np.sin(ang)], -1)
    off = (rng.random(INTEGRANDS) - 0.5) * 0.6
    r = np.sqrt(BUMP_WIDTH)
    one_d = np.sqrt(np.pi) * r / 2 * (erf((1 - c) / r) + erf(c / r))
    bump = one_d.prod(axis=1)
    g = (np.arange(2048) + 0.5) / 2048 - 0.5
    gx, gy = np.meshgrid(g, g)
    edge = np.array([(gx * nx + gy * ny < o).mean() for (nx, ny), o in zip(nrm, off)])
    return c, nrm, off, bump, edge


def integration_mse(pts: np.ndarray, seed: int = 0) -> tuple[float, float]:
    """(smooth, edge) MSE of the set means of the test integrands over (S, n, 2) sets."""
    c, nrm, off, bump, edge = _integrands(seed)
    x, y = pts[..., 0], pts[..., 1]
    err_s = err_e = 0.0
    for k in range(INTEGRANDS):
        est = np.exp(-((x - c[k, 0]) ** 2 + (y - c[k, 1]) ** 2) / BUMP_WIDTH).mean(axis=1)
        err_s += float(((est - bump[k]) ** 2).mean())
        est = ((x - 0.5) * nrm[k, 0] + (y - 0.5) * nrm[k, 1] < off[k]).mean(axis=1)
        err_e += float(((est - edge[k]) ** 2).mean())
    return err_s / INTEGRANDS, err_e / INTEGRANDS


def shifted(strata: np.ndarray, n: int, rng: np.random.Generator,
            grid: tuple[int, int] | None = None) -> np.ndarray:
    """Host twin of film mode's randomization of (S, n, 2) integer strata: uniform cyclic
    shifts of the x sub-strata (period: the grid's rows) and of the y sub-strata (its
    columns), then a uniform jitter inside the 1/n strata. (The kernel's third shift, of
    the point a rank reads, permutes a set's points and leaves the set as it is.)"""
    cols, rows = grid or shift_grid(n)
    x, y = strata[..., 0], strata[..., 1]
    s = len(strata)
    col, row = x // rows, y // cols
    x = col * rows + (x - col * rows + rng.integers(rows, size=(s, 1))) % rows
    y = row * cols + (y - row * cols + rng.integers(cols, size=(s, 1))) % cols
    return (np.stack([x, y], -1) + rng.random((s, n, 2))) / n


def method_sets(mi, method: str, n: int, sets: int, seed: int) -> np.ndarray | None:
    """(sets, n, 2) sets of ``method`` (None where it has no sets of n)."""
    rng = np.random.default_rng([seed, n, METHODS.index(method)])
    if method == "multijitter":                  # only the counts it renders exactly
        level = mi.log_level()
        mi.set_log_level(mi.LogLevel.Error)      # its warning that it rounds the count
        try:
            kept = mi.load_dict({"type": "multijitter", "sample_count": n}).sample_count()
        finally:
            mi.set_log_level(level)
        return sampler_sets(mi, "multijitter", n, sets, seed) if kept == n else None
    if method == "bank":
        bank = strata_bank(n, power_of_two_sets(BANK_SETS, n, MAX_BANK_POINTS), 0)
        return shifted(bank[rng.integers(len(bank), size=sets)], n, rng)
    if method == "lattice":
        return shifted(lattice_strata(n, sets, rng), n, rng, grid=(1, n))
    if method == "cmj-uniform":
        if not has_grid(n):
            return None
        pts = _grid_points(rng, sets, *cmj_grid(n))
        return shifted(np.argsort(np.argsort(pts, axis=1), axis=1).astype(np.float64), n, rng)
    return None


def stratasets_study(out: Path, sizes=SIZES, sets: int = 2000, seed: int = 0,
                     progress: bool = True) -> list[dict]:
    """Every method's (smooth, edge) MSE per size over iid and over multijitter; CSV and
    chart in ``out``."""
    mi = rd.use_variant()
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    bar = tqdm(total=len(sizes) * len(METHODS), desc="strata sets", disable=not progress,
               leave=False)
    for n in sizes:
        iid = integration_mse(np.random.default_rng([seed, n, 0x11D]).random((sets, n, 2)))
        base = (np.nan, np.nan)
        for method in METHODS:
            pts = method_sets(mi, method, n, sets, seed)
            bar.update()
            if pts is None:
                continue
            mse = integration_mse(pts)
            base = mse if method == BASELINE else base
            rows.append({"n": n, "method": method, "sets": sets,
                         "smooth_vs_iid": mse[0] / iid[0], "edge_vs_iid": mse[1] / iid[1],
                         "smooth_vs_multijitter": mse[0] / base[0],
                         "edge_vs_multijitter": mse[1] / base[1]})
    bar.close()
    save_csv(out / "stratasets.csv", list(rows[0]), [list(r.values()) for r in rows])
    _chart(rows, out / "stratasets.png")
    return rows


def _chart(rows: list[dict], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    sizes = sorted({r["n"] for r in rows})            # one column a size, in order
    breaks = [i for i in range(1, len(sizes)) if sizes[i] > 2 * sizes[i - 1]]
    for ax, kind in zip(axes, ("smooth", "edge")):
        for method in METHODS:
            sel = [r for r in rows if r["method"] == method]
            ax.plot([sizes.index(r["n"]) for r in sel], [r[f"{kind}_vs_iid"] for r in sel],
                    "o", ms=4, label=method)
        ax.set_xticks(range(len(sizes)), [str(n) for n in sizes], fontsize=6, rotation=90)
        ax.set_title(f"{kind} integrands")
        ax.set_xlabel("set size n (a pixel's count)")
        ax.grid(True, alpha=0.3)
        for i in breaks:                               # between the groups of sizes
            ax.axvline(i - 0.5, color="0.6", lw=0.6)
    axes[0].set_ylabel("MSE / independent points' MSE")
    axes[0].set_yscale("log")
    axes[1].legend(fontsize=7)
    fig.suptitle("film mode's later-dimension sets alone, by size")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
