"""Type-keyed offset lookup tables (paper Sec. 4.1-4.2) for a target spectrum.

For every rank column r, large level-3 patches are built from random roots over the
children with rank <= r. The offsets are optimized *tied*: every point sits at its
centroid plus the current offset of its key (parent type, slot); one Lloyd step (exact
Voronoi centroids, fixed outer band) proposes a move for every core point, and each key's
offset moves by the mean proposal over all its occurrences. Iterating makes the table a
fixed point of the averaged Lloyd map, so neighbouring keys' offsets are consistent with
each other (averaging independent Lloyd runs instead gave band power 0.031 and
d_min/d_hex 0.35 at N = 4096; tied: 0.019 and 0.50). Offsets are in child-level units.

General-noise targets (``step``, ``peak``, ``radial``, ``pcf``, ``points``, ``aniso``;
trihex.analysis.targets) use the same tied scheme with a PCF-matching gradient (trihex.analysis.pairforce)
instead of the Lloyd step: the patches of a column are matched together, so the PCF is an
ensemble statistic over ~10^4-10^5 core points (paper Sec. 4.2: general-noise optimizers
need far more than 6 neighbours; every point here sees 5 spacings of its patch).
"""
from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from trihex.runtime import hexlattice as hx
from trihex.runtime.lut import COLUMNS
from trihex.analysis.pairforce import PcfEnergy
from trihex.analysis.targets import parse_target
from trihex.tablefile import save_table
from trihex.runtime.tiling import DEFAULT_TABLE, load_tiling
from trihex.resources import resolve_table
from trihex_builder import __version__
from trihex.analysis.voronoi import voronoi_centroids
from trihex_builder.parts import parts_dir, run_columns

MAX_PATCHES = 8
PARENT_SPACING = float(np.sqrt(3 * hx.LAMBDA * hx.CELL_AREA))   # child units
PCF_CUT = 5.0                   # PCF-matching cutoff, in point spacings
GROW, MAX_STEP = 1.15, 0.3      # PCF step control: growth per accepted step, largest move (spacings)


def _patch(rules, root: int, level: int):
    a, t = rules.root_anchor(root), np.array([root])
    for _ in range(level):
        a, t = rules.subdivide(a, t)
    c0 = (hx.to_complex(rules.root_anchor(root)[0]) + rules.centroid[root]) * hx.ALPHA_C ** level
    dist = np.abs(rules.centroids(a, t) - c0) * abs(hx.ALPHA_C)     # in child units
    order = np.argsort(dist, kind="stable")
    return a[order], t[order], dist[order]


def _gather(rules, r: int, roots, patches: int, level: int, core: int, min_core: int,
            margin) -> list[tuple]:
    """Patches of column r: (z0, dist - r_core, keys) per root, the core parents first.

    ``margin(k)`` (child units) is how far beyond the core the patch extends; the core
    holds ``max(min_core, core // k)`` parents per patch (fewer if the safe disc is small).
    """
    k = r + 1
    extra = margin(k)
    # The whole patch must lie in the root's safe disc (child units), or points border void.
    safe = rules.root_radius * 37.0 ** ((level + 1) / 2) - extra
    n_fit = int(np.pi * safe ** 2 / PARENT_SPACING ** 2)
    n_core = min(max(min_core, core // k), n_fit)
    n_roots = min(len(roots), max(patches, int(np.ceil(core // k / n_core))))
    out = []
    for root in roots[:n_roots]:
        a, t, dist = _patch(rules, int(root), level)
        r_core = dist[n_core - 1]
        sel = dist <= r_core + extra
        a, t, dist = a[sel], t[sel], dist[sel]
        z0 = (hx.to_complex(hx.mul_alpha(a))[:, None] + rules.child_position[t, :k]).ravel()
        keys = (t[:, None] * hx.LAMBDA + np.arange(k)[None, :]).ravel()
        out.append((z0, np.repeat(dist - r_core, k), keys))
    return out


def _lloyd_band(k: int) -> float:
    return max(4 * PARENT_SPACING, 10 * PARENT_SPACING / np.sqrt(k))


def _column_job(args):
    """Tied Lloyd offsets (T, 37) and occurrence counts for rank column r."""
    tiling_path, r, roots, patches, level, core, min_core, iterations = args[:8]
    rules = load_tiling(tiling_path).irregular
    n_keys = rules.n_types * hx.LAMBDA
    band = _lloyd_band(r + 1)
    data = [(z0, rel > band, rel <= 0, keys) for z0, rel, keys in _gather(
        rules, r, roots, patches, level, core, min_core, lambda k: band + 3 * PARENT_SPACING)]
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


def _pcf_column_job(args):
    """Tied PCF-matching offsets (T, 37) and occurrence counts for rank column r.

    All points of a patch sit at centroid + offset[key]; the ensemble PCF of the core
    points (every patch of the column together) is matched to the target, and each key's
    offset follows the exact gradient of that energy summed over its occurrences. Each
    move is scaled so the largest key moves ``step`` spacings; a worse energy rejects the
    move and halves the step, an improvement grows it by 5 %.
    """
    tiling_path, r, roots, patches, level, core, min_core, iterations, spec = args
    rules = load_tiling(tiling_path).irregular
    n_keys = rules.n_types * hx.LAMBDA
    k = r + 1
    sp = PARENT_SPACING / np.sqrt(k)
    eng = PcfEnergy(parse_target(spec), r_cut=PCF_CUT)
    reach = (PCF_CUT / np.linalg.svd(eng.matrix, compute_uv=False).min() + 2.0) * sp
    zs, keys, core_m, pi, pj = [], [], [], [], []
    base = 0
    for z0, rel, key in _gather(rules, r, roots, patches, level, core, min_core,
                                lambda kk: reach + 2 * PARENT_SPACING):
        w = np.stack([z0.real, z0.imag], -1) / sp
        pairs = cKDTree(w).query_pairs(reach / sp, output_type="ndarray")
        c = rel[pairs[:, 0]] <= 0
        c2 = rel[pairs[:, 1]] <= 0
        pairs = pairs[c | c2]
        zs.append(z0), keys.append(key), core_m.append(rel <= 0)
        pi.append(pairs[:, 0] + base), pj.append(pairs[:, 1] + base)
        base += len(z0)
    z0, keys, core_m = np.concatenate(zs), np.concatenate(keys), np.concatenate(core_m)
    i, j = np.concatenate(pi), np.concatenate(pj)
    weight = core_m[i].astype(np.float64) + core_m[j]
    n_core, n_pts = float(core_m.sum()), len(z0)
    count = np.bincount(keys[core_m], minlength=n_keys)
    used = np.bincount(keys, minlength=n_keys) > 0

    def energy(off):
        z = (z0 + off[keys]) / sp
        d = np.stack([(z[i] - z[j]).real, (z[i] - z[j]).imag], -1)
        e, grad = eng.pair_gradient(d, i, j, weight, n_core, n_pts)
        g_key = (np.bincount(keys, weights=grad[:, 0], minlength=n_keys)
                 + 1j * np.bincount(keys, weights=grad[:, 1], minlength=n_keys))
        return e, np.where(used, g_key, 0)

    offsets = np.zeros(n_keys, np.complex128)
    e, g = energy(offsets)
    e_start, step = e, 0.05
    for _ in range(iterations):
        norm = np.abs(g).max()
        if norm == 0 or step < 1e-3:
            break
        trial = offsets - g * (step * sp / norm)
        e_new, g_new = energy(trial)
        if e_new < e:
            offsets, e, g = trial, e_new, g_new
            step = min(step * GROW, MAX_STEP)
        else:
            step *= 0.5
    shape = (rules.n_types, hx.LAMBDA)
    return r, {"offsets": offsets.reshape(shape), "count": count.reshape(shape),
               "energy": np.array([e_start, e])}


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
              keep_parts: bool = False, smooth: float = 0.0, target: str = "blue") -> dict:
    """Build a type-keyed LUT for a target spec (trihex.analysis.targets); returns the build report.

    Finished columns are saved under ``.<out>.parts/`` as they arrive, so an interrupted
    build resumes where it stopped; the parts are removed once the table is written
    (``keep_parts`` keeps them). ``smooth`` > 0: Gaussian smoothing of every (type, slot)
    offset across the rank columns r >= slot where it is used (sigma in columns, paper
    Sec. 4.1), with weights renormalized over the used and covered columns.
    """
    t0 = time.perf_counter()
    goal = parse_target(target)                    # fails before any compute
    tiling_path = str(resolve_table(tiling or DEFAULT_TABLE))
    til = load_tiling(tiling_path)
    rules = til.irregular
    rng = np.random.default_rng(np.random.SeedSequence([seed, 4242]))
    extra = () if goal.kind == "blue" else (target,)
    jobs = [(tiling_path, r, rng.choice(rules.root_types, size=MAX_PATCHES, replace=False), patches,
             level, core, min_core, iterations) + extra for r in range(COLUMNS)]
    curve = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                    for a in goal.arrays().values())).hexdigest()[:16]
    offsets = np.zeros((rules.n_types, hx.LAMBDA, COLUMNS), np.complex128)
    covered = np.zeros((rules.n_types, hx.LAMBDA, COLUMNS), np.int64)
    # Resumable: each finished column is kept under <out>.parts/ until the table is written.
    key = (til.meta["checksum"], seed, patches, level, core, min_core, iterations, __version__)
    if extra:
        key += (goal.spec, curve, PCF_CUT)
    fingerprint = hashlib.sha256(repr(key).encode()).hexdigest()[:16]
    parts = parts_dir(out)
    results = run_columns({job[1]: job for job in jobs},
                          _pcf_column_job if extra else _column_job, parts, fingerprint,
                          workers, f"lut columns ({goal.spec})", progress)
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
    if extra:
        e = np.array([res["energy"] for res in results.values()])
        report["pcf_energy_ratio_median"] = float(np.median(e[:, 1] / e[:, 0]))
    optimizer = (f"tied-pcf-matching (cut {PCF_CUT:g} spacings)" if extra else "tied-lloyd")
    if not goal.isotropic:
        # offsets live in the lattice frame: the runtime must not rotate the tiling
        report["orientation"] = "fixed"
    meta = {"kind": "lut", "target": goal.spec, "optimizer": optimizer, "keying": "type",
            "parameters": {"patches": patches, "level": level, "core": core, "min_core": min_core,
                           "iterations": iterations, "dtype": dtype,
                           **({"smooth": smooth} if smooth > 0 else {})},
            "seed": seed, "builder_version": __version__, "tiling_checksum": til.meta["checksum"],
            "fallback": "uncovered entries are zero offsets (the child centroid)",
            "report": {k: v for k, v in report.items() if k != "seconds"}}
    arrays = {"offsets": arr, "key_of_state": np.arange(rules.n_types, dtype=np.int32)}
    if extra:
        arrays.update(goal.arrays())
    save_table(out, arrays, meta)
    if not keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    return report
