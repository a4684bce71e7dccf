"""Resumable per-column builds: finished columns are kept as parts until the table is written."""
from __future__ import annotations

import multiprocessing as mp
import os
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm import tqdm


def parts_dir(out: str | Path) -> Path:
    """``.<out name>.parts/`` next to the output table (created)."""
    parts = Path(out).parent / f".{Path(out).name}.parts"
    parts.mkdir(exist_ok=True)
    return parts


def run_columns(jobs: dict[int, object], fn: Callable, parts: Path, fingerprint: str,
                workers: int, desc: str, progress: bool = True) -> dict[int, dict[str, np.ndarray]]:
    """Results {column: arrays} of ``fn(job) -> (column, arrays)`` over ``jobs``.

    Columns whose part file exists are loaded instead of recomputed; the others run in a
    pool (largest column first) and each result is saved atomically as it arrives.
    """
    results: dict[int, dict[str, np.ndarray]] = {}
    todo = []
    for r, job in jobs.items():
        part = parts / f"{fingerprint}-r{r:02d}.npz"
        if part.is_file():
            with np.load(part) as f:
                results[r] = {k: f[k] for k in f.files}
        else:
            todo.append(job)
    with mp.get_context("fork").Pool(workers) as pool:
        for r, arrays in tqdm(pool.imap_unordered(fn, todo[::-1]), total=len(jobs),
                              initial=len(jobs) - len(todo), desc=desc, disable=not progress,
                              leave=False):
            results[r] = arrays
            tmp = parts / f".{fingerprint}-r{r:02d}.tmp.npz"
            np.savez(tmp, **arrays)
            os.replace(tmp, parts / f"{fingerprint}-r{r:02d}.npz")
    return results
