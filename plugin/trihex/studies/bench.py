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


def _best_interleaved(fns, repeats: int) -> list[float]:
    """Best time of each of ``fns``, run interleaved (drift on a shared machine hits all)."""
    best = [np.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            best[i] = min(best[i], _best(fn, 1))
    return best


def _on_jit(n: int, lut, backend: str, copy: bool = False, density=None) -> int:
    """A set (uniform, or adaptive with ``density``) built on a Dr.Jit backend, finished
    (and copied to numpy if ``copy``); its point count."""
    import drjit as dr
    pts = sample(n, seed=1, table=lut, density=density, backend=backend)
    if copy:
        np.array(pts)
    dr.sync_thread()
    return dr.width(pts)


def smooth(xy):
    """The smooth test density 0.05 + x^2 (its name labels the adaptive rows)."""
    return 0.05 + xy[:, 0] ** 2


def run_bench(sizes=(10 ** 3, 10 ** 4, 10 ** 5, 10 ** 6, 10 ** 7), table=None, repeats: int = 3,
              density=None, bank_spps=(64, 256), jit_backend: str | None = "llvm"
              ) -> list[dict]:
    """Rows (mode, n, seconds, M points/s, numpy seconds, ratio to numpy).

    Uniform sampling and numpy's ``rng.random((n, 2))`` are timed interleaved, and with
    ``jit_backend`` the same sets built on that Dr.Jit backend (left there, and copied back
    to a numpy array). Adaptive rows cover ``density`` and, when it is another density, the
    smooth callable 0.05 + x^2 too.
    Bank rows time building the sampler's bank (256 sets, no cache) per spp in
    ``bank_spps``; their n is the bank's point count."""
    lut = load_lut(table)
    sample(1000, table=lut)                       # warm caches (table load, cached arrays)
    sample(sizes[-1], table=lut)                  # (the position table of large calls)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        t, t_np = _best_interleaved([lambda: sample(n, seed=1, table=lut),
                                     lambda: rng.random((n, 2))], repeats)
        rows.append({"mode": "uniform", "n": n, "seconds": t, "mpts_per_s": n / t / 1e6,
                     "numpy_seconds": t_np, "speed_vs_numpy": t_np / t})
    if jit_backend is not None:
        _on_jit(sizes[-1], lut, jit_backend)      # compile the kernel (cached afterwards)
        for n in sizes:
            t, t_copy, t_np = _best_interleaved([lambda: _on_jit(n, lut, jit_backend),
                                                 lambda: _on_jit(n, lut, jit_backend, True),
                                                 lambda: rng.random((n, 2))], repeats)
            for mode, sec in ((f"uniform, {jit_backend} (Dr.Jit)", t),
                              (f"uniform, {jit_backend}, copied to numpy", t_copy)):
                rows.append({"mode": mode, "n": n, "seconds": sec, "mpts_per_s": n / sec / 1e6,
                             "numpy_seconds": t_np, "speed_vs_numpy": t_np / sec})
    denss = [as_density(density if density is not None else smooth)]
    if density is not None:
        denss.append(as_density(smooth))
    for dens in denss:
        sample(10 ** 4, seed=1, table=lut, density=dens)
        for n in sizes[-2:]:
            count = []
            t = _best(lambda: count.append(len(sample(n, seed=1, table=lut, density=dens))),
                      repeats)
            rows.append({"mode": f"adaptive ({dens.name})", "n": n, "seconds": t,
                         "mpts_per_s": count[-1] / t / 1e6, "numpy_seconds": np.nan,
                         "speed_vs_numpy": np.nan})
        if jit_backend is not None and dens.means is not None:    # images: kernels
            _on_jit(10 ** 4, lut, jit_backend, density=dens)
            for n in sizes[-2:]:
                count = []
                t = _best(lambda: count.append(_on_jit(n, lut, jit_backend, density=dens)),
                          repeats)
                rows.append({"mode": f"adaptive ({dens.name}), {jit_backend} (Dr.Jit)",
                             "n": n, "seconds": t, "mpts_per_s": count[-1] / t / 1e6,
                             "numpy_seconds": np.nan, "speed_vs_numpy": np.nan})
    if bank_spps:
        from trihex.runtime.bank import build_bank
        for spp in bank_spps:
            t = _best(lambda: build_bank(lut, spp, 256, 0), 1)
            rows.append({"mode": f"bank build ({spp} spp x 256 sets)", "n": spp * 256,
                         "seconds": t, "mpts_per_s": spp * 256 / t / 1e6,
                         "numpy_seconds": np.nan, "speed_vs_numpy": np.nan})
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
    w = max([34] + [len(r["mode"]) for r in rows])
    print(f"{'mode':<{w}} {'n':>9} {'seconds':>9} {'M pts/s':>8} {'numpy s':>9} {'ratio':>7}")
    for r in rows:
        print(f"{r['mode']:<{w}} {r['n']:>9} {r['seconds']:>9.4f} {r['mpts_per_s']:>8.2f} "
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


# ------------------------------------------------------------------ whole-process render
#: The whole-process render: a fresh Python loads the scene, renders it once and writes the
#: EXR; run as ``python -c PROCESS_SCRIPT SCENE SAMPLER SPP RES OUT.exr``. trihex and
#: multijitter run the same script (both register the trihex plugins).
PROCESS_SCRIPT = r"""
import os
import sys
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
import trihex
trihex.register()
scene_xml, sampler, spp, size, rfilter, out = sys.argv[1:7]
width, _, height = size.partition("x")
text = open(scene_xml).read()
text = text.replace('<integer name="width" value="$res"/>', f'<integer name="width" value="{width}"/>')
text = text.replace('<integer name="height" value="$res"/>',
                    f'<integer name="height" value="{height}"/>')
if sampler == "trihex-film":
    sampler = "trihex"
    text = text.replace('<sampler type="$sampler">',
                        '<sampler type="$sampler"><string name="mode" value="film"/>')
elif sampler == "trihex-adaptive":                  # the scene's integrator wrapped
    import xml.etree.ElementTree as ET
    from trihex.studies.scenefile import wrap_integrator
    sampler, root = "trihex", ET.fromstring(text)
    wrap_integrator(root, "trihex_adaptive", {})
    text = ET.tostring(root, encoding="unicode")
mi.file_resolver().prepend(os.path.dirname(scene_xml))
scene = mi.load_string(text, sampler=sampler, spp=spp, filter=rfilter)
img = mi.render(scene, spp=int(spp))
mi.util.write_bitmap(out, img)
try:                                   # this process's own peak (not its parent's at fork)
    hwm = open("/proc/self/status").read().split("VmHWM:")[1].split()[0]
    sys.stderr.write(f"trihex-bench-peak-kib {hwm}\n")
except (OSError, IndexError):
    pass
"""
#: The sampler whose whole-process cost ``render_process`` measures, per filter: film mode
#: only under a filter other than the box (with a box it falls back to per-pixel sets).
PROCESS_SAMPLER = {"box": "trihex", "gaussian": "trihex-film"}


def _run_process(args: list[str], env: dict) -> tuple[float, float]:
    """(wall seconds, peak RSS MiB) of one child process. The peak is the child's own VmHWM,
    which it reports on Linux: getrusage's ru_maxrss of a child counts the parent's resident
    memory it was forked from (a benchmark process holding 10^7 points made every child
    read 1.2 GB); elsewhere ru_maxrss of the waited child."""
    import os
    import subprocess
    import sys
    import tempfile
    with tempfile.TemporaryFile("w+") as err:
        t = time.perf_counter()
        pid = subprocess.Popen([sys.executable, "-c", PROCESS_SCRIPT, *args], env=env,
                               stdout=subprocess.DEVNULL, stderr=err).pid
        _, status, usage = os.wait4(pid, 0)
        wall = time.perf_counter() - t
        err.seek(0)
        text = err.read()
    if status != 0:
        raise RuntimeError(f"render process {args} failed (status {status}): {text[-500:]}")
    peak = [line.split()[1] for line in text.splitlines()
            if line.startswith("trihex-bench-peak-kib ")]
    return wall, (int(peak[-1]) if peak else usage.ru_maxrss) / 1024


def render_process(scene: str = "path_box", res: int | tuple = 256, spps=(16, 64, 256),
                   pairs: int = 5, baseline: str = "multijitter", rfilter: str = "box",
                   sampler: str | None = None) -> list[dict]:
    """trihex / baseline whole-process render (PROCESS_SCRIPT): median wall-time ratio and
    peak-memory ratio over ``pairs`` interleaved pairs, per spp, with the trihex cache fresh
    (an empty cache directory before every trihex run) and warm (filled by a first run).
    ``rfilter`` 'gaussian' times film mode (``PROCESS_SAMPLER``), both under that filter;
    ``res``: N (N x N) or (width, height); ``sampler`` 'trihex-adaptive' times the
    ``trihex_adaptive`` integrator around the scene's (a non-box ``rfilter``)."""
    sampler = sampler or PROCESS_SAMPLER[rfilter]
    width, height = (res, res) if isinstance(res, int) else res
    import os
    import shutil
    import tempfile
    from trihex.resources import scenes_dir
    xml = str(scenes_dir() / f"{scene}.xml")
    rows = []
    with tempfile.TemporaryDirectory(prefix="trihex-bench-") as tmp:
        out = os.path.join(tmp, "out.exr")
        base_env = dict(os.environ)
        for spp in spps:
            args = [xml, "{}", str(spp), f"{width}x{height}", rfilter, out]
            for mode in ("fresh", "warm"):
                cache = os.path.join(tmp, f"cache-{mode}-{spp}")
                env = dict(base_env, TRIHEX_CACHE_DIR=cache)
                if mode == "warm":
                    _run_process(_with(args, sampler), env)           # fills the cache
                _run_process(_with(args, baseline), env)               # warm-up (page cache)
                walls, mems = [], []
                for _ in range(pairs):
                    if mode == "fresh":
                        shutil.rmtree(cache, ignore_errors=True)
                    a = _run_process(_with(args, sampler), env)
                    b = _run_process(_with(args, baseline), env)
                    walls.append(a[0] / b[0])
                    mems.append((a[1], b[1]))
                mem_a = float(np.median([m[0] for m in mems]))
                mem_b = float(np.median([m[1] for m in mems]))
                rows.append({"scene": scene, "res": f"{width}x{height}", "spp": spp,
                             "cache": mode,
                             "sampler": sampler, "filter": rfilter,
                             "pairs": pairs, "time_ratio": float(np.median(walls)),
                             "time_ratio_max": float(np.max(walls)),
                             "peak_mib": mem_a, "baseline_peak_mib": mem_b,
                             "memory_ratio": mem_a / mem_b})
    return rows


def _with(args: list[str], sampler: str) -> list[str]:
    return [a.format(sampler) if a == "{}" else a for a in args]


def print_process_rows(rows: list[dict], baseline: str = "multijitter") -> None:
    print(f"{'whole-process render (fresh python)':<52} {'cache':>6} {'time x ' + baseline:>18} "
          f"{'max':>6} {'peak MiB':>9} {'base MiB':>9} {'mem x':>6}")
    for r in rows:
        label = (f"{r['sampler']}, {r['scene']} {r['res']} {r['spp']} spp, {r['filter']} "
                 f"({r['pairs']} pairs)")
        print(f"{label:<52} {r['cache']:>6} {r['time_ratio']:>18.3f} {r['time_ratio_max']:>6.2f} "
              f"{r['peak_mib']:>9.0f} {r['baseline_peak_mib']:>9.0f} {r['memory_ratio']:>6.2f}")


def throughput_chart(path, sizes=(10 ** 3, 10 ** 4, 10 ** 5, 10 ** 6, 10 ** 7), table=None,
                     density=None, repeats: int = 3, jit_backend: str | None = None
                     ) -> list[dict]:
    """M points/s against N for uniform and adaptive sampling (and numpy's white noise, in
    the same run; with ``jit_backend`` uniform sets built on it too, and adaptive ones when
    the density is an image), plotted to ``path``; returns the rows."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lut = load_lut(table)
    sample(1000, table=lut)
    dens = as_density(density if density is not None else smooth)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        t_u = _best(lambda: sample(n, seed=1, table=lut), repeats)
        count = []
        t_a = _best(lambda: count.append(len(sample(n, seed=1, table=lut, density=dens))),
                    repeats)
        t_np = _best(lambda: rng.random((n, 2)), repeats)
        rows.append({"n": n, "uniform": n / t_u / 1e6, "adaptive": count[-1] / t_a / 1e6,
                     "numpy": n / t_np / 1e6})
        if jit_backend is not None:
            _on_jit(n, lut, jit_backend)
            rows[-1]["jit"] = n / _best(lambda: _on_jit(n, lut, jit_backend), repeats) / 1e6
        if jit_backend is not None and dens.means is not None:
            count.append(_on_jit(n, lut, jit_backend, density=dens))
            t_j = _best(lambda: _on_jit(n, lut, jit_backend, density=dens), repeats)
            rows[-1]["jit_adaptive"] = count[-1] / t_j / 1e6
    curves = [("uniform", "trihex uniform (numpy)"),
              ("adaptive", f"trihex adaptive ({dens.name})"),
              ("numpy", "numpy rng.random((N, 2))")]
    if jit_backend is not None:
        curves.insert(1, ("jit", f"trihex uniform (Dr.Jit {jit_backend}, left there)"))
    if "jit_adaptive" in rows[0]:
        curves.insert(3, ("jit_adaptive", f"trihex adaptive (Dr.Jit {jit_backend})"))
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in curves:
        ax.loglog([r["n"] for r in rows], [r[key] for r in rows], "o-", label=label)
    ax.set_xlabel("N (points)")
    ax.set_ylabel("M points / s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return rows
