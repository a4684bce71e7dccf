"""``trihex bench``: sampling speed as ratios against baselines measured in the same run."""
from __future__ import annotations

import time
import tracemalloc

import numpy as np

from trihex.runtime.density import as_density
from trihex.runtime.lut import load_lut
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


def table_speeds(tables, n: int = 10 ** 6, repeats: int = 5) -> list[dict]:
    """Uniform sampling time per table (best of ``repeats``, interleaved), ratio to the first."""
    luts = {t: load_lut(t) for t in tables}
    for lut in luts.values():
        sample(1000, table=lut)
    best = {t: np.inf for t in tables}
    for k in range(repeats):
        for t, lut in luts.items():
            best[t] = min(best[t], _best(lambda: sample(n, seed=1 + k, table=lut), 1))
    base = best[tables[0]]
    return [{"table": t, "target": luts[t].meta.get("target", "?"),
             "keying": luts[t].meta.get("keying", "?"), "n": n, "seconds": best[t],
             "mpts_per_s": n / best[t] / 1e6, "time_vs_first": best[t] / base} for t in tables]


def print_table_rows(rows: list[dict]) -> None:
    print(f"{'table':<12} {'target':<28} {'keying':<20} {'n':>8} {'seconds':>8} {'M pts/s':>8} "
          f"{'x first':>8}")
    for r in rows:
        print(f"{r['table']:<12} {r['target'][:28]:<28} {r['keying']:<20} {r['n']:>8} "
              f"{r['seconds']:>8.4f} {r['mpts_per_s']:>8.2f} {r['time_vs_first']:>8.3f}")


def print_rows(rows: list[dict]) -> None:
    print(f"{'mode':<34} {'n':>9} {'seconds':>9} {'M pts/s':>8} {'numpy s':>9} {'ratio':>7}")
    for r in rows:
        print(f"{r['mode']:<34} {r['n']:>9} {r['seconds']:>9.4f} {r['mpts_per_s']:>8.2f} "
              f"{r['numpy_seconds']:>9.4f} {r['speed_vs_numpy']:>7.2f}")


def render_overhead(scene: str = "path_box", res: int = 256, spp: int = 64, repeats: int = 3,
                    samplers=("independent", "trihex")) -> list[dict]:
    """Render time per sampler (best of ``repeats`` after a warm-up), same run, llvm_ad_rgb;
    ``load_seconds``: the scene load (for trihex_envmap: its light-pool build)."""
    import time
    from trihex.studies import render as rd
    rd.use_variant()
    scenes, load = {}, {}
    for s in samplers:
        t = time.perf_counter()
        scenes[s] = rd.load_scene(scene, s, spp, res)
        load[s] = time.perf_counter() - t
    for s, sc in scenes.items():
        rd.render(sc, spp, seed=0)                # compile + trihex bank
    best = {s: np.inf for s in samplers}
    for k in range(repeats):                      # interleaved: drift hits both alike
        for s, sc in scenes.items():
            best[s] = min(best[s], rd.render(sc, spp, seed=1 + k)[1])
    base = best[samplers[0]]
    return [{"scene": scene, "res": res, "spp": spp, "sampler": s, "seconds": best[s],
             "time_vs_independent": best[s] / base, "load_seconds": load[s]} for s in samplers]


def print_render_rows(rows: list[dict]) -> None:
    print(f"{'render (llvm_ad_rgb, best of 3)':<34} {'sampler':>13} {'seconds':>9} {'x indep.':>9} "
          f"{'load s':>7}")
    for r in rows:
        label = f"{r['scene']} {r['res']}^2 {r['spp']} spp"
        print(f"{label:<34} {r['sampler']:>13} {r['seconds']:>9.3f} {r['time_vs_independent']:>9.3f} "
              f"{r['load_seconds']:>7.2f}")
