"""Minimum-distance repair of an offset table, measured on the runtime's own output.

The state-keyed offsets are optimized per state against the ring's type-keyed positions, so
the rare closest pairs of real output straddle two parents whose own offsets never met in
the optimizer (d_min/d_hex ~0.53 at N = 4096 while the mean NN distance is 0.87). The repair
samples uniform sets with the runtime (``sample_uniform(..., entries=True)`` tells which
table entry placed each point), finds the pairs closer than ``radius`` d_hex, and moves each
entry by the mean over *all* its occurrences of the half-overlap push away from its partner
(a pair-repulsion step restricted to close pairs, averaged like the tied Lloyd steps of the
builder). Entries that never take part in a close pair do not move, so the spectrum stays.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from trihex.runtime.lut import Lut, load_lut
from trihex.analysis.metrics import d_hex, point_metrics
from trihex.tablefile import load_table, save_table
from trihex.resources import resolve_table
from trihex.runtime.uniform import sample_uniform
from trihex_builder.state_lut import pack

#: (radius in d_hex, iterations): first clear the worst pairs, then open the margin.
SCHEDULE = ((0.66, 30), (0.70, 40))
_METRICS = ("band_0_0.5", "low_k_le_4", "radial_peak", "dmin_mean", "dmin_worst", "nn_mean")


def _with_offsets(lut: Lut, offsets: np.ndarray) -> Lut:
    return dataclasses.replace(lut, offsets=offsets)     # a fresh Lut: no position cache


def quality(lut: Lut, n: int = 4096, seeds=range(10)) -> dict:
    """The uniform-quality figures of merit the repair must keep (spectrum) or raise (d_min)."""
    m = point_metrics([sample_uniform(n, lut, seed=s) for s in seeds])
    return {k: round(float(m[k]), 4) for k in _METRICS}


def close_pair_push(lut: Lut, n: int, radius: float, seeds) -> tuple[np.ndarray, np.ndarray, int]:
    """(flat entries seen, their mean push over all their occurrences, close pairs) over
    the sets of ``seeds`` (sparse: only the entries the sets read)."""
    entries, pushed, moves = [], [], []
    pairs_total = 0
    r = radius * d_hex(n)
    for seed in seeds:
        pts, entry, scale = sample_uniform(n, lut, seed=int(seed), entries=True)
        entries.append(entry)
        pairs = cKDTree(pts).query_pairs(r, output_type="ndarray")
        if len(pairs) == 0:
            continue
        pairs_total += len(pairs)
        i, j = pairs[:, 0], pairs[:, 1]
        dv = (pts[i, 0] - pts[j, 0]) + 1j * (pts[i, 1] - pts[j, 1])
        d = np.abs(dv)
        move = 0.5 * (r - d) * dv / np.maximum(d, 1e-300) / scale     # entry units
        pushed += [entry[i], entry[j]]
        moves += [move, -move]
    seen, occ = np.unique(np.concatenate(entries), return_counts=True)
    push = np.zeros(len(seen), complex)
    if pushed:
        at = np.searchsorted(seen, np.concatenate(pushed))
        v = np.concatenate(moves)
        push = (np.bincount(at, weights=v.real, minlength=len(seen))
                + 1j * np.bincount(at, weights=v.imag, minlength=len(seen)))
    return seen, push / occ, pairs_total


def repair_lut(table: str | Path, out: str | Path, n: int = 4096, batch: int = 60,
               schedule=SCHEDULE, seed: int = 0, progress: bool = True) -> dict:
    """Repair ``table`` (a name or path) and write it to ``out`` in the same format."""
    t0 = time.perf_counter()
    path = resolve_table(table)
    lut = load_lut(path)
    arrays, meta = load_table(path, kind="lut")
    before = quality(lut, n)
    offsets = lut.offsets.copy()
    flat = offsets.reshape(-1)
    rng = np.random.default_rng(seed)
    trace = []
    bar = tqdm(total=sum(it for _, it in schedule), desc="repair", disable=not progress)
    for radius, iterations in schedule:
        for _ in range(iterations):
            seeds = rng.integers(1 << 31, size=batch)
            seen, push, pairs = close_pair_push(_with_offsets(lut, offsets), n, radius, seeds)
            flat[seen] += push
            trace.append(round(pairs / batch, 2))
            bar.set_postfix(radius=radius, pairs_per_set=trace[-1])
            bar.update(1)
    bar.close()
    changed = int((np.abs(offsets - lut.offsets) > 1e-12).sum())
    key = "offsets_packed" if "offsets_packed" in arrays else "offsets"
    values = pack(offsets) if key == "offsets_packed" else offsets
    arrays = dict(arrays)
    arrays[key] = np.stack([values.real, values.imag], axis=-1).astype(arrays[key].dtype)
    rounded = _rounded(arrays[key], key, lut)
    after = quality(rounded, n)
    meta = dict(meta)
    meta["parameters"] = {**meta["parameters"], "repair": {
        "n": n, "batch": batch, "schedule": [list(s) for s in schedule], "seed": seed,
        "from": Path(path).name}}
    report = {"before": before, "after": after, "changed_entries": changed,
              "close_pairs_per_set": trace[::10] + trace[-1:]}
    meta["report"] = {**meta["report"], "repair": report}    # no timing: same seed, same bytes
    save_table(out, arrays, meta)
    return {**report, "seconds": round(time.perf_counter() - t0, 1)}


def _rounded(stored: np.ndarray, key: str, lut: Lut) -> Lut:
    """The Lut the stored (possibly float16) array gives, as the runtime will read it."""
    from trihex.runtime.lut import unpack_offsets
    off = unpack_offsets(stored) if key == "offsets_packed" else stored
    off = off.astype(np.float64)
    return _with_offsets(lut, off[..., 0] + 1j * off[..., 1])
