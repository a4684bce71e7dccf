"""Adaptive-sampling study: counts and density match of ``trihex.sample(n, density=...)``.

Two densities: the quadratic ramp x^2 (a callable) and an environment map's luminance
x sin(theta) (an image, so that points per unit square follow solid angle). For each, the
expected count against the mean count over seeds, and binned counts against the density's
integral over each bin (pooled over seeds); a figure shows one realization of each.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv  # noqa: E402
from trihex.runtime.density import read_image  # noqa: E402
from trihex.sampling import sample  # noqa: E402
from trihex.studies import figures  # noqa: E402


def ramp(p: np.ndarray) -> np.ndarray:
    """The quadratic ramp density x^2."""
    return p[:, 0] ** 2


def sky_density(path: Path) -> np.ndarray:
    """Luminance x sin(theta) of a lat-long map (rows: theta from 0 to pi)."""
    lum = read_image(path)
    theta = (np.arange(lum.shape[0]) + 0.5) / lum.shape[0] * np.pi
    return lum * np.sin(theta)[:, None]


def binned(sets: list[np.ndarray], expected: np.ndarray) -> dict:
    """Counts of the pooled sets in the bins of ``expected`` (rows y, columns x) against it."""
    h, w = expected.shape
    counts = sum(np.histogram2d(p[:, 1], p[:, 0], bins=(h, w), range=[[0, 1], [0, 1]])[0]
                 for p in sets)
    dev = counts / expected - 1
    return {"mean_abs_dev": float(np.mean(np.abs(dev))), "max_abs_dev": float(np.abs(dev).max()),
            "poisson": float(np.mean(1 / np.sqrt(expected))), "dev": dev}


def adaptive_study(out: Path, sky: Path, n_ramp: int = 2000, n_sky: int = 100_000,
                   seeds_ramp: int = 20, seeds_sky: int = 10, progress: bool = True
                   ) -> list[dict]:
    """Counts and binned density match of both densities; CSV, figure; returns the rows."""
    img = sky_density(sky)
    rows = []
    bar = tqdm(total=seeds_ramp + seeds_sky, desc="adaptive study", disable=not progress)
    ramp_sets = []
    for s in range(seeds_ramp):
        ramp_sets.append(sample(n_ramp, seed=s, density=ramp))
        bar.update(1)
    sky_sets = []
    for s in range(seeds_sky):
        sky_sets.append(sample(n_sky, seed=s, density=img))
        bar.update(1)
    bar.close()
    edges = np.linspace(0, 1, 11)
    ramp_bins = (edges[1:] ** 3 - edges[:-1] ** 3) * n_ramp * seeds_ramp  # integral of 3x^2 / 3
    h, w = img.shape
    cell = img[:h - h % 8, :w - w % 16].reshape(8, h // 8, 16, w // 16).sum(axis=(1, 3))
    sky_bins = cell / cell.sum() * n_sky * seeds_sky
    for name, sets, n, expected in (("ramp x^2", ramp_sets, n_ramp, ramp_bins[None, :]),
                                    (f"{sky.stem} x sin(theta)", sky_sets, n_sky, sky_bins)):
        b = binned(sets, expected)
        rows.append({"density": name, "expected": n, "seeds": len(sets),
                     "mean_count": float(np.mean([len(p) for p in sets])),
                     "bins": f"{expected.shape[0]}x{expected.shape[1]}",
                     "mean_abs_dev": b["mean_abs_dev"], "max_abs_dev": b["max_abs_dev"],
                     "poisson": b["poisson"]})
    save_csv(out / "adaptive.csv", list(rows[0]), [list(r.values()) for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    p = ramp_sets[0]
    axes[0].scatter(p[:, 0], p[:, 1], s=1.5, c="k")
    axes[0].set(xlim=(0, 1), ylim=(0, 1), aspect="equal")
    axes[0].set_title(f"quadratic ramp x^2\nexpected {n_ramp}, got {len(p)}", fontsize=10)
    q = sample(n_sky // 5, seed=0, density=img)
    back = np.log1p(read_image(sky))
    axes[1].imshow(back, cmap="gray", extent=(0, 1, 1, 0), aspect="auto", vmin=0,
                   vmax=2 * np.percentile(back, 99))
    axes[1].scatter(q[:, 0], q[:, 1], s=0.2, c="r", alpha=0.5)
    axes[1].set(xlim=(0, 1), ylim=(1, 0))
    axes[1].set_title(f"{sky.name}, density = luminance x sin(theta)\nexpected {n_sky // 5}, "
                      f"got {len(q)}", fontsize=10)
    figures.save_figure(fig, out / "adaptive.png")
    return rows
