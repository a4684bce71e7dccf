"""``trihex bench``: sampling speed as ratios against baselines measured in the same run."""
from __future__ import annotations

import time
import tracemalloc

import numpy as np

from trihex.density import as_density
from trihex.lut import load_lut
from trihex.sampling import sample


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def run_bench(sizes=(10 ** 3, 10 ** 4, 10 ** 5, 10 ** 6, 10 ** 7), table=None, repeats: int = 3,
              density=None) -> list[dict]:
    """Rows (mode, n, seconds, M points/s, numpy seconds, ratio to numpy)."""
    lut = load_lut(table)
    sample(1000, table=lut)                       # warm caches (table load, cached arrays)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        t = _best(lambda: sample(n, seed=1, table=lut), repeats)
        t_np = _best(lambda: rng.random((n, 2)), repeats)
        rows.append({"mode": "uniform", "n": n, "seconds": t, "mpts_per_s": n / t / 1e6,
                     "numpy_seconds": t_np, "speed_vs_numpy": t_np / t})
    dens = as_density(density if density is not None else (lambda xy: 0.05 + xy[:, 0] ** 2))
    for n in sizes[-2:]:
        count = []
        t = _best(lambda: count.append(len(sample(n, seed=1, table=lut, density=dens))), repeats)
        rows.append({"mode": f"adaptive ({dens.name})", "n": n, "seconds": t,
                     "mpts_per_s": count[-1] / t / 1e6, "numpy_seconds": np.nan,
                     "speed_vs_numpy": np.nan})
    n = sizes[-1]
    tracemalloc.start()
    pts = sample(n, seed=1, table=lut)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rows.append({"mode": "uniform peak memory / output", "n": n, "seconds": np.nan,
                 "mpts_per_s": np.nan, "numpy_seconds": np.nan, "speed_vs_numpy": peak / pts.nbytes})
    return rows


def print_rows(rows: list[dict]) -> None:
    print(f"{'mode':<34} {'n':>9} {'seconds':>9} {'M pts/s':>8} {'numpy s':>9} {'ratio':>7}")
    for r in rows:
        print(f"{r['mode']:<34} {r['n']:>9} {r['seconds']:>9.4f} {r['mpts_per_s']:>8.2f} "
              f"{r['numpy_seconds']:>9.4f} {r['speed_vs_numpy']:>7.2f}")
