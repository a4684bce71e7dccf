"""Point-set studies: blue-noise quality of uniform sets and 2D integration error vs N."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy.special import ndtr
from scipy.stats import qmc
from tqdm import tqdm

from trihex.fileio import save_csv  # noqa: E402
from trihex.studies import figures
from trihex.sampling import sample
from trihex.analysis.metrics import point_metrics
from trihex.analysis.voronoi import lloyd_torus

LLOYD_ITERATIONS = 30


def _samplers(n: int) -> dict:
    def white(s):
        return np.random.default_rng(1000 + s).random((n, 2))

    def lloyd(s):
        return lloyd_torus(white(s), LLOYD_ITERATIONS)
    return {"white noise": white, f"Lloyd ({LLOYD_ITERATIONS} it., torus)": lloyd,
            "trihex centroids": lambda s: sample(n, seed=s, table="raw"),
            "trihex blue": lambda s: sample(n, seed=s)}


def uniform_quality(out: Path, n: int = 4096, seeds: int = 10, progress: bool = True) -> list[dict]:
    """Figure + CSV comparing trihex with white noise and a direct Lloyd optimization."""
    samplers = _samplers(n)
    fig, axes = plt.subplots(4, len(samplers), figsize=(4 * len(samplers), 14),
                             gridspec_kw={"height_ratios": [1, 1, 0.6, 0.6]})
    rows = []
    for col, (name, fn) in enumerate(tqdm(samplers.items(), desc="samplers", disable=not progress,
                                          leave=False)):
        sets = [fn(s) for s in range(seeds)]
        m = point_metrics(sets)
        rows.append({"sampler": name, **{k: v for k, v in m.items() if k != "spec"}})
        ax = axes[0, col]
        ax.plot(sets[0][:, 0], sets[0][:, 1], "k.", ms=1.2)
        ax.set_xlim(0, 0.5)
        ax.set_ylim(0, 0.5)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        figures.spectrum_axes(axes[1:, col], m["spec"], name, 2.0, color=f"C{col}")
        axes[1, col].set_title(f"band {m['band_0_0.5']:.3f}, dmin {m['dmin_mean']:.2f}", fontsize=9)
        axes[2, col].set_ylim(0, 4)
    fig.suptitle(f"Uniform point sets, N = {n}, {seeds} realizations (upper-left quarter shown)",
                 fontsize=11)
    fig.subplots_adjust(hspace=0.3, top=0.94)
    figures.save_figure(fig, out / "uniform_quality.png", dpi=80)
    keys = [k for k in rows[0] if k != "sampler"]
    save_csv(out / "uniform_quality.csv", ["sampler"] + keys,
             [[r["sampler"]] + [f"{r[k]:.4f}" if isinstance(r[k], float) else r[k] for k in keys]
              for r in rows])
    return rows


# ---------------------------------------------------------------------------- integration
def _integrands(rng: np.random.Generator, m: int) -> dict:
    """Families of 2D integrands with exact integrals over [0,1)^2: f(pts) -> (m, N)."""
    nrm, off, step_area = random_edges(m, rng, spread=0.3)
    cen = rng.uniform(0.25, 0.75, (m, 2))
    rad = rng.uniform(0.05, 0.2, m)
    gc = rng.uniform(0.3, 0.7, (m, 2))
    gs = rng.uniform(0.05, 0.12, m)
    g_int = np.prod(gs[:, None] * np.sqrt(2 * np.pi)
                    * (ndtr((1 - gc) / gs[:, None]) - ndtr(-gc / gs[:, None])), axis=1)
    return {
        "step edges": (lambda p: (p @ nrm.T < off).T.astype(float), step_area),
        "disks": (lambda p: (np.hypot(p[None, :, 0] - cen[:, None, 0], p[None, :, 1] - cen[:, None, 1])
                             < rad[:, None]).astype(float), np.pi * rad ** 2),
        "gaussians": (lambda p: np.exp(-((p[None, :, 0] - gc[:, None, 0]) ** 2
                                         + (p[None, :, 1] - gc[:, None, 1]) ** 2) / (2 * gs[:, None] ** 2)),
                      g_int),
    }


def random_edges(m: int, rng: np.random.Generator, spread: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(normals (m, 2), offsets (m,), exact areas (m,)) of m step edges {x : n.x < c} across
    the unit square: uniform normal direction, offset within ``spread`` of the centre."""
    ang = rng.uniform(0, 2 * np.pi, m)
    nrm = np.stack([np.cos(ang), np.sin(ang)], -1)
    off = nrm @ np.array([0.5, 0.5]) + rng.uniform(-spread, spread, m)
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    area = np.array([_halfplane_area(corners, nrm[i], off[i]) for i in range(m)])
    return nrm, off, area


def _halfplane_area(poly: np.ndarray, nrm: np.ndarray, off: float) -> float:
    """Area of {x in polygon : nrm.x < off} (one Sutherland-Hodgman clip)."""
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        da, db = nrm @ a - off, nrm @ b - off
        if da < 0:
            out.append(a)
        if (da < 0) != (db < 0):
            out.append(a + (b - a) * da / (da - db))
    if len(out) < 3:
        return 0.0
    q = np.array(out)
    return 0.5 * abs(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(q[:, 1], np.roll(q[:, 0], -1)))


def integration_error(out: Path, ns=(64, 256, 1024, 4096, 16384), seeds: int = 8, m: int = 32,
                      lloyd_max_n: int = 4096, progress: bool = True) -> list[dict]:
    """MSE vs N chart and CSV: white, jittered, scrambled Sobol, Lloyd, trihex."""
    fams = _integrands(np.random.default_rng(7), m)

    def jitter(n, s):
        k = int(round(np.sqrt(n)))
        g = np.stack(np.meshgrid(np.arange(k), np.arange(k)), -1).reshape(-1, 2)
        return (g + np.random.default_rng(2000 + s).random((k * k, 2))) / k

    samplers = {
        "white noise": lambda n, s: np.random.default_rng(1000 + s).random((n, 2)),
        "jittered": jitter,
        "scrambled Sobol": lambda n, s: qmc.Sobol(2, scramble=True, seed=3000 + s).random(n),
        f"Lloyd ({LLOYD_ITERATIONS} it.)": lambda n, s: (
            lloyd_torus(np.random.default_rng(1000 + s).random((n, 2)), LLOYD_ITERATIONS)
            if n <= lloyd_max_n else None),
        "trihex blue": lambda n, s: sample(n, seed=s),
    }
    rows = []
    jobs = [(name, n) for name in samplers for n in ns]
    for name, n in tqdm(jobs, desc="integration", disable=not progress, leave=False):
        err = {f: [] for f in fams}
        for s in range(seeds):
            pts = samplers[name](n, s)
            if pts is None:
                break
            for f, (fn, exact) in fams.items():
                err[f].append(fn(pts).mean(axis=1) - exact)
        for f in fams:
            if err[f]:
                rows.append({"sampler": name, "family": f, "n": n,
                             "mse": float(np.mean(np.square(err[f])))})
    fig, axes = plt.subplots(1, len(fams), figsize=(5 * len(fams), 4.2))
    slopes = {}
    for ax, f in zip(axes, fams):
        for i, name in enumerate(samplers):
            r = [x for x in rows if x["sampler"] == name and x["family"] == f]
            if len(r) < 2:
                continue
            n_ = np.array([x["n"] for x in r])
            e_ = np.array([x["mse"] for x in r])
            slope = float(np.polyfit(np.log(n_), np.log(e_), 1)[0])
            slopes[(name, f)] = slope
            ax.loglog(n_, e_, "o-", color=f"C{i}", ms=3, label=f"{name} ({slope:.2f})")
        ax.set_title(f, fontsize=10)
        ax.set_xlabel("N")
        ax.set_ylabel("MSE")
        ax.legend(fontsize=7)
    fig.suptitle(f"Integration MSE vs N ({m} integrands per family, {seeds} realizations; slopes in "
                 "parentheses)", fontsize=10)
    figures.save_figure(fig, out / "integration_error.png", dpi=90)
    for r in rows:
        r["slope"] = slopes.get((r["sampler"], r["family"]), np.nan)
    save_csv(out / "integration_error.csv", ["sampler", "family", "n", "mse", "slope"],
             [[r["sampler"], r["family"], r["n"], f"{r['mse']:.4e}", f"{r['slope']:.3f}"] for r in rows])
    return rows
