"""``trihex study pixelsets``: the samplers' per-pixel sets alone, on step edges.

A pixel's film integral over an edge is the minimal integrand a per-pixel set meets in the
pixel study. Every sampler gives ``sets`` pixels' sets of spp points, as a render's first 2D
dimension gets them (Mitsuba's samplers and the ``trihex`` sampler, one pixel per set), and
every set integrates ``edges`` random step edges across the unit square (uniform normal
direction, offset within 0.35 of the centre): the MSE over sets and edges, against each
edge's exact area, with its ratio to multijitter's.

One diagnostic set family that no sampler ships isolates the cut-and-wrap seam:
``trihex:torus-lloyd``, the trihex sampler's raw bank sets relaxed on the torus by Lloyd
(``LLOYD_ITERATIONS``; no seam), their projections stratified as the sampler's, and shifted
per pixel as the sampler shifts them.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv  # noqa: E402
from trihex.studies import render as rd  # noqa: E402
from trihex.studies.pixel import COLORS  # noqa: E402
from trihex.studies.points import random_edges  # noqa: E402

#: Mitsuba's samplers compared here (orthogonal needs a prime sample count per set).
BUILTIN = tuple(s for s in rd.BUILTIN_SAMPLERS if s != "orthogonal")
DIAGNOSTIC = "trihex:torus-lloyd"
METHODS = BUILTIN + ("trihex", DIAGNOSTIC)
LLOYD_ITERATIONS = 8
BASELINE = "multijitter"
#: Edge offsets lie within this distance of the pixel centre.
EDGE_SPREAD = 0.35


def edge_mse(points: np.ndarray, nrm: np.ndarray, off: np.ndarray, area: np.ndarray) -> float:
    """Mean over sets and edges of (set mean of the edge's indicator - its area)^2, for
    point sets (S, N, 2)."""
    total = 0.0
    step = max(1, (1 << 22) // (points.shape[1] * len(off)))
    for i in range(0, len(points), step):
        p = points[i:i + step]
        est = (p @ nrm.T < off).mean(axis=1)                          # (s, m)
        total += float(((est - area) ** 2).sum())
    return total / (len(points) * len(off))


def sampler_sets(mi, method: str, spp: int, sets: int, seed: int) -> np.ndarray:
    """(sets, spp, 2): one pixel's first next_2d per set, from a Mitsuba sampler."""
    smp = mi.load_dict({"type": method, "sample_count": spp})
    smp.set_samples_per_wavefront(spp)
    smp.seed(seed, sets * spp)
    return np.array(smp.next_2d(), dtype=np.float64).T.reshape(sets, spp, 2)


def torus_lloyd_sets(spp: int, sets: int, seed: int) -> np.ndarray:
    """The diagnostic family: the sampler's raw bank relaxed on the torus, stratified
    projections, a random bank set and a random shift per pixel."""
    from trihex.analysis.voronoi import lloyd_torus
    from trihex.runtime.bank import latinize, point_bank
    raw = point_bank("blue", spp, 256, 0, projections="trihex").astype(np.float64)
    bank = latinize(np.stack([lloyd_torus(s, LLOYD_ITERATIONS) for s in raw]))
    rng = np.random.default_rng([seed, spp, 0x10D])
    pick = bank[rng.integers(0, len(bank), sets)]
    return (pick + rng.random((sets, 1, 2))) % 1.0


def pixelset_study(out: Path, spps=(4, 16, 64, 256), sets: int = 1024, edges: int = 256,
                   methods=METHODS, seed: int = 0, progress: bool = True) -> list[dict]:
    """Step-edge MSE of every method's per-pixel sets per spp; CSV and chart."""
    mi = rd.use_variant()
    out.mkdir(parents=True, exist_ok=True)
    nrm, off, area = random_edges(edges, np.random.default_rng([seed, 0xED6E]), EDGE_SPREAD)
    rows = []
    bar = tqdm(total=len(spps) * len(methods), desc="pixel sets", disable=not progress,
               leave=False)
    for spp in spps:
        for method in methods:
            pts = (torus_lloyd_sets(spp, sets, seed) if method == DIAGNOSTIC
                   else sampler_sets(mi, method, spp, sets, seed))
            rows.append({"method": method, "spp": spp, "sets": sets, "edges": edges,
                         "mse": edge_mse(pts, nrm, off, area)})
            bar.update()
    bar.close()
    base = {r["spp"]: r["mse"] for r in rows if r["method"] == BASELINE}
    for r in rows:
        r["vs_multijitter"] = r["mse"] / base[r["spp"]] if r["spp"] in base else float("nan")
    save_csv(out / "pixelsets.csv", list(rows[0]), [list(r.values()) for r in rows])
    _chart(rows, out / "pixelsets.png")
    return rows


def _chart(rows: list[dict], path: Path) -> None:
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        style = dict(marker="o", ms=3, color=COLORS.get(method.split(":")[0]),
                     ls="--" if method == DIAGNOSTIC else "-", label=method)
        a.loglog([r["spp"] for r in sel], [r["mse"] for r in sel], **style)
        b.loglog([r["spp"] for r in sel], [r["vs_multijitter"] for r in sel], **style)
    a.set_ylabel("step-edge MSE of a pixel's set")
    b.set_ylabel(f"MSE / {BASELINE}")
    spps = sorted({r["spp"] for r in rows})
    for ax in (a, b):
        ax.set_xlabel("samples per pixel")
        ax.set_xticks(spps, [str(v) for v in spps])
        ax.minorticks_off()
        ax.grid(True, which="major", alpha=0.3)
    b.legend(fontsize=7)
    fig.suptitle("per-pixel sets alone: random step edges across the pixel")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
