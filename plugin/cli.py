"""The ``trihex`` command line.

Bad input ends with one line ``trihex <command>: error: ...`` on stderr and exit code 2;
outputs are written atomically, so a failed run leaves no partial file.
"""
from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from trihex import __version__
from trihex.tablefile import TableError, publish
from trihex.tiling import TILINGS


class CLIError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _check_output(path: str | os.PathLike) -> Path:
    """Fail fast (before any compute) when an output path cannot be written."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise CLIError(f"output {path} is a directory; give a file name")
    if not parent.is_dir():
        raise CLIError(f"cannot write {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise CLIError(f"cannot write {path}: directory {parent} is not writable")
    return path


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write bytes to path through a temp file in the same directory and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_npy(path: Path, array: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, array)
    write_atomic(path, buf.getvalue())


def save_csv(path: Path, header: list[str], rows) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_atomic(path, buf.getvalue().encode())


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {v}")
    return v


def load_points(path: str) -> np.ndarray:
    """Read an (N, 2) or (R, N, 2) .npy point file, with one-line errors."""
    p = Path(path)
    if not p.is_file():
        raise CLIError(f"point file {p} not found")
    try:
        a = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise CLIError(f"point file {p} is not a readable .npy array ({exc})") from None
    if a.ndim not in (2, 3) or a.shape[-1] != 2 or a.shape[-2] == 0:
        raise CLIError(f"point file {p} has shape {a.shape}; expected (N, 2) or (R, N, 2)")
    if not np.all(np.isfinite(a)):
        raise CLIError(f"point file {p} contains NaN or infinite coordinates")
    return a.astype(np.float64)


# ------------------------------------------------------------------------------ commands
def cmd_centroids(args) -> None:
    from trihex.tiling import centroids
    out = _check_output(args.out)
    rot = None if args.rotation is None else np.radians(args.rotation)
    pts = centroids(args.tiling, args.n, seed=args.seed, table=args.table, rotation=rot)
    save_npy(out, pts)
    print(f"wrote {len(pts)} {args.tiling} centroids to {out}")


def cmd_spectrum(args) -> None:
    from trihex import figures, spectrum
    out = _check_output(args.out)
    csv_out = _check_output(args.csv) if args.csv else None
    sets = []
    for f in args.points:
        a = load_points(f)
        sets.extend(a if a.ndim == 3 else [a])
    if any((s < 0).any() or (s >= 1).any() for s in sets):
        raise CLIError("points must lie in [0,1)^2")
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


def cmd_sample(args) -> None:
    from trihex.sampling import sample
    out = _check_output(args.out)
    pts = sample(args.n, seed=args.seed, table=args.table, density=args.density)
    save_npy(out, pts)
    print(f"wrote {len(pts)} points to {out}")


def cmd_bench(args) -> None:
    from trihex.bench import print_rows, run_bench
    csv_out = _check_output(args.csv) if args.csv else None
    sizes = tuple(10 ** k for k in range(3, args.max_exp + 1))
    rows = run_bench(sizes, table=args.table, repeats=args.repeats, density=args.density)
    print_rows(rows)
    if csv_out:
        keys = list(rows[0])
        save_csv(csv_out, keys, [[r[k] for k in keys] for r in rows])
    if args.tables:
        from trihex.bench import print_table_rows, table_speeds
        tables = [t.strip() for t in args.tables.split(",") if t.strip()]
        print_table_rows(table_speeds(tables, repeats=max(args.repeats, 5)))
    if args.render:
        from trihex.bench import print_render_rows, render_overhead
        from trihex.render import RenderError
        try:
            print_render_rows(render_overhead(repeats=args.repeats)
                              + render_overhead("env_diffuse", repeats=args.repeats,
                                                samplers=("independent", "trihex",
                                                          "trihex_envmap")))
        except RenderError as exc:
            raise CLIError(str(exc)) from None


def _output_dir(path: str) -> Path:
    """Create (if needed) a writable output directory, failing fast with one line."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CLIError(f"output {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"cannot create output directory {out} ({exc.strerror})") from None
    _check_output(out / "probe.png")
    return out


def _csv_list(text: str, valid, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in valid
           and not (what == "sampler" and t.startswith("trihex:") and len(t) > 7)]
    if bad or not items:
        raise CLIError(f"unknown {what} '{','.join(bad) or text}'; valid: {', '.join(valid)}")
    return items


def _spp_list(text: str) -> list[int]:
    try:
        spps = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise CLIError(f"--spp expects comma-separated positive integers, got '{text}'") from None
    if not spps or min(spps) < 1:
        raise CLIError(f"--spp expects comma-separated positive integers, got '{text}'")
    return spps


def cmd_study_pixel(args) -> None:
    from trihex import render as rd
    from trihex.study_pixel import SAMPLERS, pixel_study, summarize
    scenes = _csv_list(args.scenes, list(rd.SCENES), "scene") if args.scenes else list(rd.SCENES)
    samplers = _csv_list(args.samplers, SAMPLERS, "sampler") if args.samplers else list(SAMPLERS)
    spps = _spp_list(args.spp or "1,4,16,64,256")
    out = _output_dir(args.out)
    try:
        rows, bias = pixel_study(out, scenes=scenes, spps=spps, seeds=args.seeds or 4,
                                 res=args.res or 128, samplers=samplers, bias_renders=args.bias_renders,
                                 images=args.images, progress=not args.quiet)
    except rd.RenderError as exc:
        raise CLIError(str(exc)) from None
    _print_render_summary(summarize(rows), bias, "scene", 12)
    print(f"wrote {out / 'pixel.csv'}, {out / 'pixel_study.png'}")


def _print_render_summary(summ: dict, bias: dict, what: str, width: int) -> None:
    """MSE / seconds / ratio-to-independent table of a render study, then its bias checks."""
    print(f"{what:<{width}} {'sampler':<12} {'spp':>5} {'MSE':>10} {'seconds':>8} {'MSE/indep':>9}")
    for key, v in summ.items():
        scene, sampler, spp = key.split("|")
        ind = summ.get(f"{scene}|independent|{spp}")
        ratio = f"{v['mse'] / ind['mse']:9.3f}" if ind else f"{'':9}"
        print(f"{scene:<{width}} {sampler:<12} {spp:>5} {v['mse']:>10.3e} {v['seconds']:>8.3f} "
              f"{ratio}")
    for key, b in bias.items():
        print(f"bias {key}: mean of {b['renders']} renders at {b['spp']} spp, "
              f"z = {b['z_image']:+.2f}; pixels with |z| > 3: {100 * b['frac_pixels_3sigma']:.2f} %")


def cmd_study_envmap(args) -> None:
    from trihex import render as rd
    from trihex.study_envmap import MAPS, SAMPLERS, envmap_study
    from trihex.study_pixel import summarize
    maps = [m.strip() for m in args.maps.split(",") if m.strip()] if args.maps else list(MAPS)
    samplers = _csv_list(args.samplers, SAMPLERS, "sampler") if args.samplers else list(SAMPLERS)
    spps = _spp_list(args.spp or "1,4,16,64,256")
    out = _output_dir(args.out)
    try:
        rows, bias, chi2 = envmap_study(out, maps=maps, spps=spps, seeds=args.seeds or 3,
                                  res=args.res or 96, samplers=samplers,
                                  bias_renders=args.bias_renders, chi2_sets=args.chi2_sets,
                                  progress=not args.quiet)
    except rd.RenderError as exc:
        raise CLIError(str(exc)) from None
    summ = summarize([dict(r, scene=f"{r['map']}/{r['object']}/{r['strategy']}") for r in rows])
    _print_render_summary(summ, bias, "map/object/strategy", 28)
    for m, c in chi2.items():
        print(f"chi2 {rd.ADAPTIVE_LIGHT} {m}: {c['points']} pool directions (S = "
              f"{c['sample_count']}, {c['sets']} sets) vs pdf_direction: p = {c['p_value']:.3g}, "
              + ("passed" if c["passed"] else "REJECTED"))
    print(f"wrote {out / 'envmap.csv'}, {out / 'envmap_study.png'}")


def cmd_study_targets(args) -> None:
    from trihex.study_targets import fidelity_study
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    if not tables:
        raise CLIError("--tables expects comma-separated table names, e.g. step,ramp")
    out = _output_dir(args.out)
    rows = fidelity_study(out, tables=tables, n=args.n, seeds=args.seeds or 10,
                          optimizer_seeds=args.optimizer_seeds, iterations=args.iterations,
                          progress=not args.quiet)
    print(f"{'table':<10} {'target':<36} {'RMS trihex':>10} {'RMS optim.':>10} {'ratio':>6}"
          f" {'(nu > 0.25)':>18}")
    for r in rows:
        print(f"{r['table']:<10} {r['target']:<36} {r['rms_trihex']:>10.4f} "
              f"{r['rms_optimizer']:>10.4f} {r['ratio']:>6.2f} {r['rms_trihex_above_low']:>6.3f} "
              f"{r['rms_optimizer_above_low']:>6.3f} {r['ratio_above_low']:>4.2f}")
    print(f"RMS of radial power - target over 0 < nu <= 2 (and 0.25 < nu <= 2), N = {args.n}; "
          f"wrote {out / 'targets.png'} and .csv")


def cmd_study_lightsets(args) -> None:
    from trihex import render as rd
    from trihex.study_envmap import MAPS
    from trihex.study_lightsets import BUILTIN, lightset_study
    maps = ([m.strip() for m in args.maps.split(",") if m.strip()] if args.maps
            else ["constant", *MAPS])
    spps = _spp_list(args.spp or "4,16,64,256")
    out = _output_dir(args.out)
    try:
        rows = lightset_study(out, maps=maps, spps=spps, sets=args.sets, progress=not args.quiet)
    except rd.RenderError as exc:
        raise CLIError(str(exc)) from None
    best = {}
    for r in rows:
        if r["method"] in BUILTIN:
            k = (r["map"], r["S"])
            best[k] = min(best.get(k, np.inf), r["rel_mse"])
    methods = list(dict.fromkeys(r["method"] for r in rows))
    print(f"{'map':<10} {'S':>4} " + " ".join(f"{m[:20]:>20}" for m in methods))
    for (m, s) in dict.fromkeys((r["map"], r["S"]) for r in rows):
        vals = {r["method"]: r["rel_mse"] for r in rows if r["map"] == m and r["S"] == s}
        print(f"{m:<10} {s:>4} " + " ".join(f"{vals[k]:>11.3e} ({vals[k] / best[(m, s)]:5.2f})"
                                           for k in methods))
    print("relative MSE of unoccluded diffuse irradiance (ratio to the best built-in); wrote "
          f"{out / 'lightsets.csv'}, {out / 'lightsets.png'}")


def cmd_study(args) -> None:
    if args.what == "lightsets":
        return cmd_study_lightsets(args)
    if args.what == "targets":
        return cmd_study_targets(args)
    if args.what == "pixel":
        return cmd_study_pixel(args)
    if args.what == "envmap":
        return cmd_study_envmap(args)
    out = _output_dir(args.out)
    from trihex import study_points as st
    if args.what == "uniform":
        rows = st.uniform_quality(out, n=args.n, seeds=args.seeds or 10, progress=not args.quiet)
        print(f"{'sampler':<24} {'band(0,.5]':>10} {'|k|<=4':>8} {'peak':>6} {'aniso dB':>9} "
              f"{'dmin':>6} {'worst':>6} {'NN':>6}")
        for r in rows:
            print(f"{r['sampler']:<24} {r['band_0_0.5']:>10.4f} {r['low_k_le_4']:>8.4f} "
                  f"{r['radial_peak']:>6.2f} {r['anisotropy_db']:>9.2f} {r['dmin_mean']:>6.3f} "
                  f"{r['dmin_worst']:>6.3f} {r['nn_mean']:>6.3f}")
        print(f"white-noise anisotropy floor: {-10 * np.log10(args.seeds or 10):.2f} dB; wrote "
              f"{out / 'uniform_quality.png'} and .csv")
    else:
        ns = tuple(4 ** k for k in range(3, 8) if 4 ** k <= args.max_n)
        rows = st.integration_error(out, ns=ns, seeds=args.seeds or 10, progress=not args.quiet)
        seen = set()
        for r in rows:
            if (r["sampler"], r["family"]) not in seen:
                seen.add((r["sampler"], r["family"]))
                print(f"{r['sampler']:<22} {r['family']:<12} slope {r['slope']:6.2f}")
        print(f"wrote {out / 'integration_error.png'} and .csv")


def cmd_fig2(args) -> None:
    from trihex.fig2 import figure2
    out = _output_dir(args.out)
    figure2(out, n=args.n, realizations=args.realizations, table=args.table, progress=not args.quiet)


def cmd_build(argv: list[str]) -> int:
    try:
        from trihex_builder.cli import main as build_main
    except ImportError:
        raise CLIError("the offline builder (trihex_builder) is not installed; "
                       "run 'pip install -e .' from the repository") from None
    return build_main(argv, prog="trihex build")


def make_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="trihex", description="Tile-based sampling with user-specified Fourier spectra "
                "(Wachtel et al. 2014): tiling, analysis and (later) Mitsuba 3 plugins.")
    p.add_argument("--version", action="version", version=f"trihex {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    c = sub.add_parser("centroids", help="tile centroids of a tiling in [0,1)^2",
                       description="Write float64 (M, 2) tile centroids in [0,1)^2 of a tiling scaled "
                       "to n tiles per unit area, under a random rigid placement (M ~ n).")
    c.add_argument("--tiling", required=True, choices=TILINGS, metavar="{" + ",".join(TILINGS) + "}")
    c.add_argument("-n", type=_positive_int, required=True, help="tiles per unit area")
    c.add_argument("--seed", type=int, default=0, help="placement seed (default 0)")
    c.add_argument("--rotation", type=float, default=None,
                   help="fix the rotation (degrees) instead of drawing it")
    c.add_argument("--table", default=None, help="tiling table name or .npz path (default: tiling)")
    c.add_argument("--out", required=True, help="output .npy file")
    c.set_defaults(func=cmd_centroids)

    s = sub.add_parser("spectrum", help="power spectrum figure of point sets",
                       description="Exact-DFT periodogram averaged over the given point sets "
                       "(each .npy is (N, 2) or (R, N, 2)); writes one figure with the power "
                       "spectrum, radial power and anisotropy.")
    s.add_argument("points", nargs="+", help=".npy point files (realizations)")
    s.add_argument("--out", required=True, help="output .png")
    s.add_argument("--csv", default=None, help="also write the radial curves as CSV")
    s.add_argument("--nu-max", type=float, default=3.0, help="largest nu computed (default 3)")
    s.add_argument("--title", default=None)
    s.set_defaults(func=cmd_spectrum)

    sm = sub.add_parser("sample", help="a trihex point set in [0,1)^2",
                        description="Write float64 points in [0,1)^2 from the tiling and an offset table, "
                        "for a random rigid placement drawn from the seed: exactly N (uniform), or "
                        "N in expectation following --density (adaptive).")
    sm.add_argument("-n", type=_positive_int, required=True, help="number of points")
    sm.add_argument("--seed", type=int, default=0, help="placement seed (default 0)")
    sm.add_argument("--table", default=None,
                    help="offset table name or .npz path (default blue; 'raw' = tile centroids)")
    sm.add_argument("--density", default=None,
                    help="density image (EXR, PNG luminance, or .npy): adaptive sampling with "
                    "expected count N; pixel column = floor(x W), row = floor(y H)")
    sm.add_argument("--out", required=True, help="output .npy file")
    sm.set_defaults(func=cmd_sample)

    f = sub.add_parser("fig2", help="reproduce the paper's Fig. 2 (tilings and centroid spectra)",
                       description="Tiling pictures, centroid spectra and largest peaks of the four "
                       "tilings (paper Fig. 2 c-f).")
    f.add_argument("--out", default="results/fig2", help="output directory (default results/fig2)")
    f.add_argument("-n", type=_positive_int, default=4096, help="points per realization (default 4096)")
    f.add_argument("--realizations", type=_positive_int, default=10, help="default 10")
    f.add_argument("--table", default=None)
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.set_defaults(func=cmd_fig2)

    st = sub.add_parser("study", help="studies: uniform point-set quality, integration error",
                        description="'uniform': spectra, radial power, anisotropy and distances of "
                        "trihex sets against white noise and a direct Lloyd optimization. "
                        "'integration': MSE vs N on step edges, disks and Gaussians against white, "
                        "jittered, scrambled Sobol and Lloyd. 'pixel': Mitsuba renders of the "
                        "scenes/ with every built-in sampler and trihex against cached references: "
                        "CSV (scene, sampler, spp, seed, mse, seconds), MSE vs spp, MSE vs time and "
                        "error spectra, and a bias check of trihex (z-scores). 'envmap': "
                        "environment maps through Mitsuba's envmap warp on a diffuse and a glossy "
                        "object, emitter sampling only and MIS, every sampler against cached "
                        "references (CSV, MSE vs spp and vs time per map). 'targets': radial "
                        "spectra of tables built for general-noise targets (--tables) against "
                        "the target curve and a direct PCF-matching optimization of the same N "
                        "(RMS deviation over 0 < nu <= 2, ratio trihex / optimizer). 'lightsets': "
                        "light-sample sets alone, no render: relative MSE of unoccluded diffuse "
                        "irradiance (32 normals) per map and S for the built-in samplers and "
                        "trihex through envmap's warp, and the trihex_envmap pool (exact and "
                        "fixed count); a constant map isolates the domain's geometry.")
    st.add_argument("what", choices=["uniform", "integration", "pixel", "envmap", "lightsets",
                                     "targets"])
    st.add_argument("--out", default="results/study", help="output directory (default results/study)")
    st.add_argument("-n", type=_positive_int, default=4096, help="points (uniform study; default 4096)")
    st.add_argument("--max-n", type=_positive_int, default=16384,
                    help="largest N of the integration study (default 16384)")
    st.add_argument("--seeds", type=_positive_int, default=None,
                    help="realizations / renders per point (default 10; pixel: 4)")
    st.add_argument("--scenes", default=None, help="pixel: comma-separated scenes (default all)")
    st.add_argument("--samplers", default=None,
                    help="pixel / envmap: comma-separated samplers (default all); trihex:TABLE "
                    "is trihex with another offset table, e.g. trihex:step")
    st.add_argument("--spp", default=None,
                    help="pixel / envmap: spp list (default 1,4,16,64,256); lightsets: light "
                    "samples per set (default 4,16,64,256)")
    st.add_argument("--sets", type=_positive_int, default=1024,
                    help="lightsets: sets per method, map and S (default 1024)")
    st.add_argument("--res", type=_positive_int, default=None,
                    help="pixel / envmap: image size (default 128 / 96)")
    st.add_argument("--maps", default=None,
                    help="envmap: comma-separated maps of scenes/envmaps or .exr paths "
                    "(default sunset,courtyard,forest,sunrise,studio)")
    st.add_argument("--chi2-sets", type=int, default=4096,
                    help="envmap: light-pool sets (64 samples each) of the chi^2 test of "
                    "trihex_envmap per map (default 4096; 0 = off)")
    st.add_argument("--bias-renders", type=int, default=16,
                    help="pixel / envmap: trihex renders of the bias check (default 16; 0 = off)")
    st.add_argument("--images", action="store_true", help="pixel: also write 16-spp PNGs")
    st.add_argument("--tables", default="step,ramp",
                    help="targets: comma-separated tables (default step,ramp)")
    st.add_argument("--optimizer-seeds", type=_positive_int, default=10,
                    help="targets: direct optimizations per table (default 10)")
    st.add_argument("--iterations", type=_positive_int, default=300,
                    help="targets: gradient steps of each direct optimization (default 300)")
    st.add_argument("--quiet", action="store_true")
    st.set_defaults(func=cmd_study)

    b = sub.add_parser("bench", help="sampling speed against numpy's generator, in one run",
                       description="Uniform sampling time for n = 1e3 .. 1e{max-exp} (best of "
                       "--repeats) and its ratio to numpy's default_rng().random((n, 2)) measured in "
                       "the same run; adaptive speed; peak memory of the largest uniform run "
                       "relative to its output array.")
    b.add_argument("--max-exp", type=int, default=7, choices=range(3, 9), metavar="{3..8}",
                   help="largest n = 10^k (default 7)")
    b.add_argument("--repeats", type=_positive_int, default=3)
    b.add_argument("--table", default=None)
    b.add_argument("--density", default=None, help="density image for the adaptive rows")
    b.add_argument("--csv", default=None)
    b.add_argument("--tables", default=None,
                   help="also time uniform sampling (n = 1e6, best of 5, interleaved) with each "
                   "of these comma-separated tables, as ratios to the first (e.g. "
                   "blue-type,step,ramp: is the runtime independent of the target?)")
    b.add_argument("--render", action="store_true",
                   help="also time 256^2, 64 spp renders (path_box; env_diffuse = envmap warp, "
                   "and method (b) trihex_envmap with its pool build time) with trihex "
                   "against Mitsuba's independent sampler (llvm_ad_rgb)")
    b.set_defaults(func=cmd_bench)

    sub.add_parser("build", help="build tables (offline builder; see 'trihex build --help')",
                   add_help=False)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = make_parser()
    try:
        if argv and argv[0] == "build":
            return cmd_build(argv[1:])
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        args.func(args)
        return 0
    except (CLIError, TableError, ValueError) as exc:
        cmd = argv[0] if argv else ""
        print(f"trihex {cmd}: error: {exc}".replace("trihex : ", "trihex: "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("trihex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
