"""Target fidelity study (paper Fig. 14): trihex tables against their target spectrum and
against the direct optimizer's own point sets of the same N.

For every table built for a general-noise target, the radial power of N-point trihex sets
(averaged over seeds) and of direct PCF-matching optimizations on the torus (from white
noise, trihex.analysis.pairforce) are compared with the target curve: RMS deviation over
0 < nu <= 2 and the ratio trihex / optimizer, and the same over 0.25 < nu <= 2 (a local
optimizer started from white noise keeps power at the lowest frequencies, like Lloyd).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from tqdm import tqdm

from trihex.fileio import save_csv  # noqa: E402
from trihex.studies import figures
from trihex.analysis import spectrum as sp
from trihex.analysis.pairforce import optimize_torus
from trihex.sampling import sample
from trihex.tablefile import TableError, load_table
from trihex.analysis.targets import Target, from_arrays
from trihex.resources import resolve_table

NU_RMS = 2.0
NU_LOW = 0.25          # second RMS without the lowest frequencies (white-noise starts keep power there)


def table_target(table: str) -> Target:
    """The target a general-noise table was built for; a clear error for other tables."""
    path = resolve_table(table)
    arrays, meta = load_table(path, kind="lut")
    target = from_arrays(meta.get("target", ""), arrays)
    if target is None:
        raise TableError(f"table {path} has no target curve (target '{meta.get('target')}'); "
                         "the targets study needs a table built with --target other than blue")
    return target


def target_radial(target: Target, spec: sp.Spectrum, nu_max: float) -> np.ndarray:
    """The target's radial power on the same annuli as ``sp.radial(spec, nu_max=...)``."""
    t = sp.Spectrum(power=target.power_2d(spec.kx, spec.ky, spec.n_mean), kx=spec.kx,
                    ky=spec.ky, n_mean=spec.n_mean, realizations=1)
    return sp.radial(t, nu_max=nu_max)[1]


def rms_deviation(spec: sp.Spectrum, target: Target, nu_max: float = NU_RMS,
                  nu_min: float = 0.0) -> float:
    """RMS of (radial power - target) over annuli with nu_min < nu <= nu_max."""
    nu, mean, _ = sp.radial(spec, nu_max=nu_max)
    tgt = target_radial(target, spec, nu_max)
    sel = nu > nu_min
    return float(np.sqrt(np.mean((mean[sel] - tgt[sel]) ** 2)))


def fidelity_study(out: Path, tables=("step", "ramp"), n: int = 4096, seeds: int = 10,
                   optimizer_seeds: int = 10, iterations: int = 300,
                   progress: bool = True) -> list[dict]:
    """Figure targets.png and targets.csv; returns one row per table."""
    targets = {t: table_target(t) for t in tables}          # fail before any compute
    fig, axes = plt.subplots(len(tables), 5, figsize=(20, 3.9 * len(tables)), squeeze=False)
    rows = []
    bar = tqdm(total=len(tables) * (seeds + optimizer_seeds), desc="targets",
               disable=not progress, leave=False)
    for row, (table, target) in enumerate(targets.items()):
        tri = []
        for s in range(seeds):
            tri.append(sample(n, seed=s, table=table))
            bar.update()
        opt = []
        for s in range(optimizer_seeds):
            white = np.random.default_rng(5000 + s).random((n, 2))
            opt.append(optimize_torus(white, target, iterations=iterations)[0])
            bar.update()
        spec_t = sp.periodogram(tri, nu_max=2.5)
        spec_o = sp.periodogram(opt, nu_max=2.5)
        rms_t, rms_o = rms_deviation(spec_t, target), rms_deviation(spec_o, target)
        hi_t = rms_deviation(spec_t, target, nu_min=NU_LOW)
        hi_o = rms_deviation(spec_o, target, nu_min=NU_LOW)
        rows.append({"table": table, "target": target.spec, "n": n, "seeds": seeds,
                     "optimizer_seeds": optimizer_seeds, "rms_trihex": rms_t,
                     "rms_optimizer": rms_o, "ratio": rms_t / rms_o,
                     "rms_trihex_above_low": hi_t, "rms_optimizer_above_low": hi_o,
                     "ratio_above_low": hi_t / hi_o})
        ax = axes[row]
        ax[0].plot(tri[0][:, 0], tri[0][:, 1], "k.", ms=1.5)
        ax[0].set_xlim(0, 0.35), ax[0].set_ylim(0, 0.35), ax[0].set_aspect("equal")
        ax[0].set_title(f"trihex '{table}' ({target.spec})", fontsize=9)
        for col, (spec, label) in enumerate([(spec_t, "trihex"), (spec_o, "optimizer")]):
            figures.spectrum_axes([ax[1 + col], ax[3], ax[4]], spec, label, 2.0,
                                  color=f"C{col}")
            ax[1 + col].set_title(f"{label}: RMS {rms_t if col == 0 else rms_o:.3f}",
                                  fontsize=9)
        nu = sp.radial(spec_t, nu_max=2.4)[0]
        ax[3].plot(nu, target_radial(target, spec_t, 2.4), color="k", lw=1.2, ls=":",
                   label="target")
        ax[3].set_ylim(0, max(2.0, 1.2 * float(target.power.max())))
        ax[3].legend(fontsize=8)
        ax[3].set_title(f"radial power; RMS trihex/optimizer {rms_t / rms_o:.2f} "
                        f"({hi_t / hi_o:.2f} for nu > {NU_LOW:g})", fontsize=8)
    bar.close()
    fig.suptitle(f"Target fidelity, N = {n}: trihex ({seeds} seeds) vs direct PCF-matching "
                 f"optimizer ({optimizer_seeds} seeds, {iterations} iterations, from white noise)",
                 fontsize=11)
    fig.subplots_adjust(hspace=0.35, top=0.9)
    figures.save_figure(fig, out / "targets.png", dpi=80)
    keys = list(rows[0])
    save_csv(out / "targets.csv", keys,
             [[f"{r[k]:.4f}" if isinstance(r[k], float) else r[k] for k in keys] for r in rows])
    return rows
