"""Reproduction of the paper's Fig. 2 (c-f): tilings, centroid spectra and their largest peaks."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from tqdm import tqdm

from trihex.fileio import save_csv  # noqa: E402
from trihex.studies import figures
from trihex.analysis import spectrum as sp
from trihex.runtime.tiling import TILINGS, centroids


def figure2(out: Path, n: int = 4096, realizations: int = 10, table=None, progress: bool = True
            ) -> list[dict]:
    """Write fig2.png and fig2_peaks.csv under ``out``; returns the peak rows.

    The realizations share the tiling's orientation (random translation, random root),
    so lattice peaks add up coherently: the peak test is as strict as it can be.
    """
    fig, axes = plt.subplots(4, 4, figsize=(15, 14), gridspec_kw={"height_ratios": [1, 1, 0.6, 0.6]})
    rows = []
    for col, name in enumerate(tqdm(TILINGS, desc="fig2", disable=not progress, leave=False)):
        sets = [centroids(name, n, seed=s, table=table, rotation=0.0) for s in range(realizations)]
        spec = sp.periodogram(sets, nu_max=2.5)
        height, nu = sp.largest_peak(sp.peak_spectrum(sets, nu_max=3.0))
        rows.append({"tiling": name, "peak": height, "nu": nu, "n_mean": spec.n_mean,
                     "band_0_0.5": sp.band_power(spec)})
        figures.tiling_picture(axes[0, col], name, seed=1, table=table)
        figures.spectrum_axes(axes[1:, col], spec, name, 2.0, color=f"C{col}")
        axes[1, col].set_title(f"largest peak {height:.3f} at nu={nu:.2f}", fontsize=9)
        axes[2, col].set_ylim(0, 3)
    fig.suptitle(f"Tile centroids of four tilings (paper Fig. 2 c-f): N ~ {n}, {realizations} "
                 "realizations; peaks with DC = 1, nu >= 0.5", fontsize=11)
    fig.subplots_adjust(hspace=0.3, top=0.94)
    figures.save_figure(fig, out / "fig2.png", dpi=80)
    save_csv(out / "fig2_peaks.csv", ["tiling", "largest_peak", "nu", "n_mean", "band_power_0_0.5"],
             [[r["tiling"], f"{r['peak']:.5f}", f"{r['nu']:.3f}", f"{r['n_mean']:.1f}",
               f"{r['band_0_0.5']:.4f}"] for r in rows])
    print(f"{'tiling':<18} {'largest peak':>12} {'at nu':>7} {'band(0,0.5]':>12}")
    for r in rows:
        print(f"{r['tiling']:<18} {r['peak']:>12.4f} {r['nu']:>7.3f} {r['band_0_0.5']:>12.4f}")
    print(f"wrote {out / 'fig2.png'} and {out / 'fig2_peaks.csv'}")
    return rows
