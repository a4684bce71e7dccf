"""Offset lookup table for the blue-noise target (paper Sec. 4.1-4.2), keyed by tile type.

For every rank column r, large level-3 patches are built from random roots over the
children with rank <= r. The offsets are optimized *tied*: every point sits at its
centroid plus the current offset of its key (parent type, slot); one Lloyd step (exact
Voronoi centroids, fixed outer band) proposes a move for every core point, and each key's
offset moves by the mean proposal over all its occurrences. Iterating makes the table a
fixed point of the averaged Lloyd map, so neighbouring keys' offsets are consistent with
each other (averaging independent Lloyd runs instead gave band power 0.031 and
d_min/d_hex 0.35 at N = 4096; tied: 0.019 and 0.50). Offsets are in child-level units.
"""
from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import numpy as np

from trihex import hexlattice as hx
from trihex.lut import COLUMNS
from trihex.tablefile import save_table
from trihex.tiling import load_tiling, resolve_table
from trihex_builder import __version__
from trihex_builder.lloyd import voronoi_centroids
from trihex_builder.parts import parts_dir, run_columns

MAX_PATCHES = 8
PARENT_SPACING = float(np.sqrt(3 * hx.LAMBDA * hx.CELL_AREA))   # child units


def _patch(rules, root: int, level: int):
    a, t = rules.root_anchor(root), np.array([root])
    for _ in range(level):
        a, t = rules.subdivide(a, t)
    c0 = (hx.to_complex(rules.root_anchor(root)[0]) + rules.centroid[root]) * hx.ALPHA_C ** level
    dist = np.abs(rules.centroids(a, t) - c0) * abs(hx.ALPHA_C)     # in child units
    order = np.argsort(dist, kind="stable")
    return a[order], t[order], dist[order]


def _column_job(args):
    """Tied Lloyd offsets (T, 37) and occurrence counts for rank column r."""
    tiling_path, r, roots, patches, level, core, min_core, iterations = args
    rules = load_tiling(tiling_path).irregular
    n_keys = rules.n_types * hx.LAMBDA
    k = r + 1
    band = max(4 * PARENT_SPACING, 10 * PARENT_SPACING / np.sqrt(k))
    # The whole patch must lie in the root's safe disc (child units), or free points border void.
    safe = rules.root_radius * 37.0 ** ((level + 1) / 2) - band - 3 * PARENT_SPACING
    n_fit = int(np.pi * safe ** 2 / PARENT_SPACING ** 2)
    n_core = min(max(min_core, core // k), n_fit)
    n_roots = min(len(roots), max(patches, int(np.ceil(core // k / n_core))))
    data = []
    for root in roots[:n_roots]:
        a, t, dist = _patch(rules, int(root), level)
        r_core = dist[n_core - 1]
        sel = dist <= r_core + band + 3 * PARENT_SPACING
        a, t, dist = a[sel], t[sel], dist[sel]
        z0 = (hx.to_complex(hx.mul_alpha(a))[:, None] + rules.child_position[t, :k]).ravel()
        keys = (t[:, None] * hx.LAMBDA + np.arange(k)[None, :]).ravel()
        data.append((z0, np.repeat(dist > r_core + band, k), np.repeat(dist <= r_core, k), keys))
    offsets = np.zeros(n_keys, np.complex128)
    count = sum(np.bincount(keys[core_m], minlength=n_keys) for _, _, core_m, keys in data)
    for _ in range(iterations):
        total = np.zeros(n_keys, np.complex128)
        for z0, fixed, core_m, keys in data:
            z = z0 + np.where(fixed, 0, offsets[keys])
            step = voronoi_centroids(z) - z
            m = core_m & np.isfinite(step)
            total += (np.bincount(keys[m], weights=step[m].real, minlength=n_keys)
                      + 1j * np.bincount(keys[m], weights=step[m].imag, minlength=n_keys))
        offsets += np.where(count > 0, total / np.maximum(count, 1), 0)
    shape = (rules.n_types, hx.LAMBDA)
    return r, {"offsets": offsets.reshape(shape), "count": count.reshape(shape)}


def smooth_columns(offsets: np.ndarray, valid: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along the last axis (rank columns) over valid entries only."""
    r = np.arange(offsets.shape[-1])
    w = np.exp(-0.5 * ((r[:, None] - r[None, :]) / sigma) ** 2)             # (R, R)
    v = valid.astype(np.float64)
    num = (offsets * v) @ w.T
    den = v @ w.T
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / den, 0)
    return np.where(valid, out, offsets)


def build_lut(out: str | Path, tiling: str | Path | None = None, seed: int = 0, patches: int = 6,
              level: int = 3, core: int = 24000, min_core: int = 1500, iterations: int = 15,
              workers: int = 2, dtype: str = "float16", progress: bool = True,
              keep_parts: bool = False, smooth: float = 0.0) -> dict:
    """Build the type-keyed blue-noise LUT; returns the build report.

    Finished columns are saved under ``.<out>.parts/`` as they arrive, so an interrupted
    build resumes where it stopped; the parts are removed once the table is written
    (``keep_parts`` keeps them). ``smooth`` > 0: Gaussian smoothing of every (type, slot)
    offset across the rank columns r >= slot where it is used (sigma in columns, paper
    Sec. 4.1), with weights renormalized over the used and covered columns.
    """
    t0 = time.perf_counter()
    tiling_path = str(resolve_table(tiling))
    til = load_tiling(tiling_path)
    rules = til.irregular
    rng = np.random.default_rng(np.random.SeedSequence([seed, 4242]))
    jobs = [(tiling_path, r, rng.choice(rules.root_types, size=MAX_PATCHES, replace=False), patches,
             level, core, min_core, iterations) for r in range(COLUMNS)]
    offsets = np.zeros((rules.n_types, hx.LAMBDA, COLUMNS), np.complex128)
    covered = np.zeros((rules.n_types, hx.LAMBDA, COLUMNS), np.int64)
    # Resumable: each finished column is kept under <out>.parts/ until the table is written.
    fingerprint = hashlib.sha256(repr((til.meta["checksum"], seed, patches, level, core, min_core,
                                       iterations, __version__)).encode()).hexdigest()[:16]
    parts = parts_dir(out)
    results = run_columns({job[1]: job for job in jobs}, _column_job, parts, fingerprint,
                          workers, "lut columns", progress)
    for r, res in results.items():
        offsets[:, :, r], covered[:, :, r] = res["offsets"], res["count"]
    used = np.arange(hx.LAMBDA)[None, :, None] <= np.arange(COLUMNS)[None, None, :]
    missing = int(((covered == 0) & used).sum())
    if smooth > 0:
        offsets = smooth_columns(offsets, (covered > 0) & used, smooth)
    arr = np.stack([offsets.real, offsets.imag], axis=-1).astype(dtype)
    err16 = float(np.abs(arr[..., 0].astype(np.float64) + 1j * arr[..., 1] - offsets)[
        np.broadcast_to(used, offsets.shape)].max())
    report = {"keying": "type", "entries": int(used.sum() * rules.n_types),
              "uncovered_entries": missing, "median_occurrences": float(np.median(covered[np.broadcast_to(used, covered.shape)])),
              "mean_offset": float(np.abs(offsets)[np.broadcast_to(used, offsets.shape)].mean()),
              f"max_{dtype}_error": err16, "seconds": round(time.perf_counter() - t0, 1)}
    meta = {"kind": "lut", "target": "blue", "optimizer": "tied-lloyd", "keying": "type",
            "parameters": {"patches": patches, "level": level, "core": core, "min_core": min_core,
                           "iterations": iterations, "dtype": dtype,
                           **({"smooth": smooth} if smooth > 0 else {})},
            "seed": seed, "builder_version": __version__, "tiling_checksum": til.meta["checksum"],
            "fallback": "uncovered entries are zero offsets (the child centroid)",
            "report": {k: v for k, v in report.items() if k != "seconds"}}
    save_table(out, {"offsets": arr, "key_of_state": np.arange(rules.n_types, dtype=np.int32)}, meta)
    if not keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    return report
