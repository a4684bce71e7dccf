"""CLI commands on point sets and tilings: sample, centroids, spectrum, fig2, bench.

Each ``add_*`` function adds one subcommand, with its defaults, to the ``trihex`` parser.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from trihex.cli.args import (float_in, int_list, load_points, point_count, positive_int,
                              resolution)
from trihex.errors import TrihexError
from trihex.fileio import check_output, output_dir, save_csv, save_npy
from trihex.runtime.tiling import TILINGS, load_tiling


def add_sample(sub) -> None:
    p = sub.add_parser("sample", help="a trihex point set in [0,1)^2",
                       description="Write float64 points in [0,1)^2 from the tiling and an offset "
                       "table, for a random rigid placement drawn from the seed: exactly N "
                       "(uniform), or N in expectation following --density (adaptive).")
    p.add_argument("-n", type=positive_int, required=True,
                   help="number of points (at most 2**28)")
    p.add_argument("--seed", type=int, default=0, help="placement seed (default 0)")
    p.add_argument("--table", default=None,
                   help="offset table name or .npz path (default blue; 'raw' = tile centroids)")
    p.add_argument("--density", default=None,
                   help="density image (EXR, PNG luminance, or .npy): adaptive sampling with "
                   "expected count N; pixel column = floor(x W), row = floor(y H)")
    p.add_argument("--out", required=True, help="output .npy file")
    p.set_defaults(func=run_sample)


def run_sample(args) -> None:
    from trihex.sampling import sample
    out = check_output(args.out)
    pts = sample(args.n, seed=args.seed, table=args.table, density=args.density)
    save_npy(out, pts)
    print(f"wrote {len(pts)} points to {out}")


def add_centroids(sub) -> None:
    p = sub.add_parser("centroids", help="tile centroids of a tiling in [0,1)^2",
                       description="Write float64 (M, 2) tile centroids in [0,1)^2 of a tiling "
                       "scaled to n tiles per unit area, under a random rigid placement (M ~ n).")
    p.add_argument("--tiling", required=True, choices=TILINGS,
                   metavar="{" + ",".join(TILINGS) + "}")
    p.add_argument("-n", type=positive_int, required=True,
                   help="tiles per unit area (at most 2**28)")
    p.add_argument("--seed", type=int, default=0, help="placement seed (default 0)")
    p.add_argument("--rotation", type=float, default=None,
                   help="fix the rotation (degrees) instead of drawing it")
    p.add_argument("--table", default=None, help="tiling table name or .npz path (default: tiling)")
    p.add_argument("--out", required=True, help="output .npy file")
    p.set_defaults(func=run_centroids)


def run_centroids(args) -> None:
    from trihex.runtime.tiling import centroids
    out = check_output(args.out)
    rot = None if args.rotation is None else np.radians(args.rotation)
    pts = centroids(args.tiling, args.n, seed=args.seed, table=args.table, rotation=rot)
    save_npy(out, pts)
    print(f"wrote {len(pts)} {args.tiling} centroids to {out}")


def add_spectrum(sub) -> None:
    p = sub.add_parser("spectrum", help="power spectrum figure of point sets",
                       description="Exact-DFT periodogram averaged over the given point sets "
                       "(each .npy is (N, 2) or (R, N, 2)); writes one figure with the power "
                       "spectrum, radial power and anisotropy.")
    p.add_argument("points", nargs="+", help=".npy point files (realizations)")
    p.add_argument("--out", required=True, help="output .png")
    p.add_argument("--csv", default=None, help="also write the radial curves as CSV")
    p.add_argument("--nu-max", type=float_in(1.0, 10.0), default=3.0,
                   help="largest nu computed, 1 .. 10 (default 3)")
    p.add_argument("--title", default=None, help="figure title (default: the file names)")
    p.set_defaults(func=run_spectrum)


def run_spectrum(args) -> None:
    out = check_output(args.out)
    csv_out = check_output(args.csv) if args.csv else None
    sets = []
    for f in args.points:
        a = load_points(f)
        sets.extend(a if a.ndim == 3 else [a])
    if any((s < 0).any() or (s >= 1).any() for s in sets):
        raise TrihexError("points must lie in [0,1)^2")
    from trihex.analysis import spectrum      # after the checks: bad input fails fast
    from trihex.studies import figures
    spec = spectrum.periodogram(sets, nu_max=args.nu_max)
    peak = spectrum.largest_peak(spectrum.peak_spectrum(sets, nu_max=args.nu_max))
    title = args.title or ", ".join(Path(f).name for f in args.points)
    figures.save_figure(figures.spectrum_figure(spec, title, nu_show=min(args.nu_max, 2.5)), out)
    nu, mean, ani = spectrum.radial(spec)
    if csv_out:
        save_csv(csv_out, ["nu", "power", "anisotropy_db"], zip(nu, mean, ani))
    print(f"N = {spec.n_mean:.0f}, {spec.realizations} sets; band power (0,0.5] = "
          f"{spectrum.band_power(spec):.4f}; largest peak (nu >= 0.5, DC = 1) = {peak[0]:.4f} "
          f"at nu = {peak[1]:.3f}; wrote {out}" + (f" and {csv_out}" if csv_out else ""))


def add_fig2(sub) -> None:
    p = sub.add_parser("fig2", help="reproduce the paper's Fig. 2 (tilings and centroid spectra)",
                       description="Tiling pictures, centroid spectra and largest peaks of the "
                       "four tilings (paper Fig. 2 c-f).")
    p.add_argument("--out", default="results/fig2", help="output directory (default results/fig2)")
    p.add_argument("-n", type=point_count, default=4096,
                   help="points per realization (default 4096)")
    p.add_argument("--realizations", type=positive_int, default=10, help="default 10")
    p.add_argument("--table", default=None, help="tiling table (default: tiling)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_fig2)


def run_fig2(args) -> None:
    load_tiling(args.table)                     # a bad table fails before the output directory
    out = output_dir(args.out)
    from trihex.studies.fig2 import figure2    # matplotlib: after the checks
    figure2(out, n=args.n, realizations=args.realizations, table=args.table,
            progress=not args.quiet)


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="sampling speed against numpy's generator, in one run",
                       description="Uniform sampling time for n = 1e3 .. 1e{max-exp} (best of "
                       "--repeats) and its ratio to numpy's default_rng().random((n, 2)) "
                       "measured in the same run; adaptive speed; peak memory of the largest "
                       "uniform run relative to its output array.")
    p.add_argument("--max-exp", type=int, default=7, choices=range(3, 9), metavar="{3..8}",
                   help="largest n = 10^k (default 7)")
    p.add_argument("--repeats", type=positive_int, default=3, help="default 3")
    p.add_argument("--table", default=None, help="offset table (default blue)")
    p.add_argument("--density", default=None, help="density image for the adaptive rows")
    p.add_argument("--backend", default="llvm", choices=("llvm", "cuda", "none"),
                   help="Dr.Jit backend of the 'uniform, BACKEND' rows (the same sets built "
                        "there) and of the image density's 'adaptive (...), BACKEND' rows "
                        "(default llvm; none: numpy only)")
    p.add_argument("--csv", default=None, help="also write the rows as CSV")
    p.add_argument("--tables", default=None,
                   help="also time uniform sampling (n = 1e6, best of 5, interleaved) with each "
                   "of these comma-separated tables, as ratios to the first (e.g. "
                   "blue-type,step,ramp: is the runtime independent of the target?)")
    p.add_argument("--render", action="store_true",
                   help="also time 256^2, 64 spp renders (path_box; env_diffuse = envmap warp, "
                   "and trihex_envmap with its pool build time) with trihex against Mitsuba's "
                   "independent sampler (llvm_ad_rgb)")
    p.add_argument("--process", action="store_true",
                   help="also time whole-process renders (fresh Python: load path_box 256^2, "
                   "render, write the EXR) with trihex against multijitter, interleaved pairs, "
                   "with the trihex cache fresh and warm, and their peak memory")
    p.add_argument("--process-spp", type=int_list, default=[16, 64, 256],
                   help="spp of --process (default 16,64,256)")
    p.add_argument("--process-film", type=int_list, default=[], metavar="SPP,...",
                   help="also time film mode (trihex-film) against multijitter, both with a "
                   "gaussian filter, whole-process as --process, at these spp (e.g. 64)")
    p.add_argument("--process-adaptive", type=int_list, default=[], metavar="SPP,...",
                   help="also time the trihex_adaptive integrator against multijitter, both "
                   "with a gaussian filter, whole-process as --process, at these budgets")
    p.add_argument("--process-scene", default="path_box", choices=("aa_checker", "direct_area",
                   "env_diffuse", "path_box", "sky_object", "caustic_glass"),
                   help="scene of --process/--process-film/--process-adaptive (default "
                   "path_box)")
    p.add_argument("--process-size", type=_size, default=(256, 256), metavar="WxH",
                   help="film size of --process/--process-film (default 256x256)")
    p.add_argument("--pairs", type=positive_int, default=5,
                   help="interleaved pairs per --process figure (default 5)")
    p.add_argument("--chart", default=None,
                   help="also write a PNG of M points/s against N (uniform, adaptive on "
                   "--density or a smooth callable, numpy) to this path")
    p.set_defaults(func=run_bench)


def _size(text: str) -> tuple[int, int]:
    """--process-size: WxH, both in 1..8192."""
    try:
        w, h = resolution(text)
    except argparse.ArgumentTypeError:
        h = None
    if h is None or max(w, h) > 8192:
        raise argparse.ArgumentTypeError(f"expected WxH with 1 <= W, H <= 8192, got '{text}'")
    return w, h


def _bench_tables(text: str | None) -> list[str]:
    """The --tables of bench, each loaded now so that a bad one fails before any timing."""
    from trihex.runtime.lut import load_lut
    tables = [t.strip() for t in text.split(",") if t.strip()] if text else []
    if text and not tables:
        raise TrihexError(f"--tables expects comma-separated table names, got '{text}'")
    for t in tables:
        load_lut(t)
    return tables


def run_bench(args) -> None:
    from trihex.runtime.density import as_density
    from trihex.studies import bench
    csv_out = check_output(args.csv) if args.csv else None
    density = as_density(args.density) if args.density else None      # read before timing
    tables = _bench_tables(args.tables)
    sizes = tuple(10 ** k for k in range(3, args.max_exp + 1))
    backend = None if args.backend == "none" else args.backend
    if backend is not None:
        from trihex.runtime.jit import jit_module
        jit_module(backend)                                             # usable, or an error
    rows = bench.run_bench(sizes, table=args.table, repeats=args.repeats, density=density,
                           jit_backend=backend)
    bench.print_rows(rows)
    if csv_out:
        keys = list(rows[0])
        save_csv(csv_out, keys, [[r[k] for k in keys] for r in rows])
    if tables:
        bench.print_table_rows(bench.table_speeds(tables, repeats=max(args.repeats, 5)))
    if args.chart:
        chart = check_output(args.chart)
        rows = bench.throughput_chart(chart, density=args.density, jit_backend=backend)
        print(f"{'N':>9} {'uniform M/s':>12} {'adaptive M/s':>13} {'numpy M/s':>10} "
              f"{'uniform x numpy':>16} {'Dr.Jit M/s':>11} {'Dr.Jit adaptive':>16}")
        for r in rows:
            print(f"{r['n']:>9} {r['uniform']:>12.2f} {r['adaptive']:>13.2f} {r['numpy']:>10.1f} "
                  f"{r['uniform'] / r['numpy']:>16.3f} {r.get('jit', np.nan):>11.2f} "
                  f"{r.get('jit_adaptive', np.nan):>16.2f}")
        print(f"wrote {chart}")
    if args.process or args.process_film or args.process_adaptive:
        where = dict(scene=args.process_scene, res=args.process_size, pairs=args.pairs)
        rows = bench.render_process(spps=tuple(args.process_spp), **where) \
            if args.process else []
        if args.process_film:
            rows += bench.render_process(spps=tuple(args.process_film), rfilter="gaussian",
                                         **where)
        if args.process_adaptive:
            rows += bench.render_process(spps=tuple(args.process_adaptive),
                                         rfilter="gaussian", sampler="trihex-adaptive",
                                         **where)
        bench.print_process_rows(rows)
    if args.render:
        bench.print_render_rows(
            bench.render_overhead(repeats=args.repeats)
            + bench.render_overhead("env_diffuse", repeats=args.repeats,
                                    samplers=("independent", "trihex", "trihex_envmap")))
