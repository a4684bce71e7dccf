"""``trihex study ...``: one subcommand per study, each owning its options and defaults."""
from __future__ import annotations

import argparse

import numpy as np

from trihex.cli.args import (int_list, names, non_negative_int, point_count, positive_int,
                              resolution)
from trihex.errors import TrihexError
from trihex.fileio import output_dir

#: Reconstruction filters of ``study pixel --filter``.
FILTERS = ("box", "gaussian")

_OUT = "results/study"


def add_study(sub) -> None:
    p = sub.add_parser("study", help="studies: point sets, integration, renders, envmaps, targets",
                       description="Measurement studies; each writes CSV and figures to --out. "
                       "'trihex study STUDY --help' lists a study's options.")
    studies = p.add_subparsers(dest="study", metavar="STUDY", required=True,
                               parser_class=type(p))
    for add in (_add_uniform, _add_integration, _add_adaptive, _add_pixel, _add_pixelsets,
                _add_stratasets, _add_envmap, _add_lightsets, _add_targets):
        q = add(studies)
        q.add_argument("--out", default=_OUT, help=f"output directory (default {_OUT})")
        q.add_argument("--quiet", action="store_true", help="no progress bar")


# ------------------------------------------------------------------------- point sets
def _add_uniform(studies):
    q = studies.add_parser("uniform", help="blue-noise quality of uniform trihex sets",
                           description="Spectra, radial power, anisotropy and distances of "
                           "trihex sets against white noise and a direct Lloyd optimization.")
    q.add_argument("-n", type=point_count, default=4096, help="points per set (default 4096)")
    q.add_argument("--seeds", type=positive_int, default=10, help="sets per sampler (default 10)")
    q.set_defaults(func=_run_uniform)
    return q


def _run_uniform(args) -> None:
    out = output_dir(args.out)
    from trihex.studies import points          # matplotlib: after the checks
    rows = points.uniform_quality(out, n=args.n, seeds=args.seeds, progress=not args.quiet)
    print(f"{'sampler':<24} {'band(0,.5]':>10} {'|k|<=4':>8} {'peak':>6} {'aniso dB':>9} "
          f"{'dmin':>6} {'worst':>6} {'NN':>6}")
    for r in rows:
        print(f"{r['sampler']:<24} {r['band_0_0.5']:>10.4f} {r['low_k_le_4']:>8.4f} "
              f"{r['radial_peak']:>6.2f} {r['anisotropy_db']:>9.2f} {r['dmin_mean']:>6.3f} "
              f"{r['dmin_worst']:>6.3f} {r['nn_mean']:>6.3f}")
    print(f"white-noise anisotropy floor: {-10 * np.log10(args.seeds):.2f} dB; wrote "
          f"{out / 'uniform_quality.png'} and .csv")


def _add_integration(studies):
    q = studies.add_parser("integration", help="2D integration error vs N",
                           description="MSE vs N on step edges, disks and Gaussians for white, "
                           "jittered, scrambled Sobol, Lloyd and trihex sets.")
    q.add_argument("--max-n", type=positive_int, default=16384,
                   help="largest N, of the sequence 4^3 .. 4^7 (default 16384)")
    q.add_argument("--seeds", type=positive_int, default=10,
                   help="realizations per N (default 10)")
    q.set_defaults(func=_run_integration)
    return q


def _run_integration(args) -> None:
    ns = tuple(4 ** k for k in range(3, 8) if 4 ** k <= args.max_n)
    if not ns:
        raise TrihexError(f"--max-n {args.max_n} is below the smallest N of the sequence "
                          "4^3 .. 4^7; give --max-n 64 or more")
    out = output_dir(args.out)
    from trihex.studies import points          # matplotlib: after the checks
    rows = points.integration_error(out, ns=ns, seeds=args.seeds, progress=not args.quiet)
    slopes = {}
    for r in rows:
        slopes.setdefault((r["sampler"], r["family"]), r["slope"])
    for (sampler, family), slope in slopes.items():
        print(f"{sampler:<22} {family:<12} slope {slope:6.2f}")
    print(f"wrote {out / 'integration_error.png'} and .csv")


def _add_adaptive(studies):
    q = studies.add_parser("adaptive", help="counts and density match of adaptive sampling",
                           description="trihex.sample(n, density=...) on the quadratic ramp x^2 "
                           "(a callable) and an environment map's luminance x sin(theta): mean "
                           "count against n over seeds, binned counts against the density "
                           "(pooled over seeds), and a figure of one realization of each.")
    q.add_argument("--map", default="sunset",
                   help="map of scenes/envmaps or an .exr path (default sunset)")
    q.add_argument("--seeds", type=positive_int, default=20,
                   help="seeds of the ramp (the map uses half as many; default 20)")
    q.set_defaults(func=_run_adaptive)
    return q


def _run_adaptive(args) -> None:
    from trihex.studies.envmap import map_path
    path = map_path(args.map)
    out = output_dir(args.out)
    from trihex.studies.adaptive import adaptive_study
    rows = adaptive_study(out, path, seeds_ramp=args.seeds, seeds_sky=max(1, args.seeds // 2),
                          progress=not args.quiet)
    print(f"{'density':<26} {'n':>7} {'seeds':>5} {'mean count':>11} {'bins':>6} "
          f"{'mean |dev|':>10} {'max |dev|':>9} {'Poisson':>8}")
    for r in rows:
        print(f"{r['density']:<26} {r['expected']:>7} {r['seeds']:>5} {r['mean_count']:>11.1f} "
              f"{r['bins']:>6} {r['mean_abs_dev']:>10.4f} {r['max_abs_dev']:>9.4f} "
              f"{r['poisson']:>8.4f}")
    print(f"wrote {out / 'adaptive.png'} and .csv")


# ---------------------------------------------------------------------------- renders
def _render_options(q, seeds: int, res: int | None) -> None:
    q.add_argument("--spp", type=int_list, default=[1, 4, 16, 64, 256],
                   help="samples per pixel (default 1,4,16,64,256)")
    q.add_argument("--seeds", type=positive_int, default=seeds,
                   help=f"renders per sampler and spp (default {seeds})")
    if res is not None:
        q.add_argument("--res", type=positive_int, default=res,
                       help=f"image width and height (default {res})")
    q.add_argument("--bias-renders", type=non_negative_int, default=16,
                   help="trihex renders of the bias check (default 16; 0 = off)")


def _crop(text: str) -> tuple[int, int, int, int]:
    """argparse type: 'X,Y,W,H', the film's crop window in pixels."""
    parts = text.split(",")
    try:
        x, y, w, h = (int(p) for p in parts)
    except ValueError:
        x = y = w = h = -1
    if min(x, y) < 0 or min(w, h) < 1:
        raise argparse.ArgumentTypeError(f"expected X,Y,W,H (offsets >= 0, sizes >= 1), "
                                         f"got '{text}'")
    return x, y, w, h


def _ref_spp(text: str) -> int | None:
    """argparse type: 'auto' (None) or a positive integer."""
    return None if text == "auto" else positive_int(text)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return v


def _filters(text: str) -> tuple[str, ...]:
    """--filter: 'box', 'gaussian' or both, comma-separated."""
    items = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
    bad = [t for t in items if t not in FILTERS]
    if bad or not items:
        raise argparse.ArgumentTypeError(f"unknown filter '{','.join(bad) or text}'; valid: "
                                         f"{', '.join(FILTERS)} (or both, comma-separated)")
    return items


def _add_pixel(studies):
    from trihex.studies.render import SCENES
    q = studies.add_parser("pixel", help="Mitsuba renders of scenes with every sampler",
                           description="Renders of project scenes (--scenes) or of any "
                           "Mitsuba 3 scene file (--scene) with Mitsuba's samplers and trihex "
                           "against cached references: CSV (scene, sampler, spp, seed, mse, "
                           "seconds, filter, res, ref_spp), MSE vs spp, MSE vs time, error "
                           "spectra, a bias check of trihex (z-scores) and a verdict per scene. "
                           "Finished cells are kept in OUT/pixel_cells.jsonl: a rerun renders "
                           "only the cells it has not got. --workers / --scheduler run the "
                           "renders on Dask with the in-process numbers (bit for bit with a "
                           "box filter; a filter that splats into neighbouring pixels, such as "
                           "gaussian, adds Mitsuba's thread-order rounding, up to 1e-4 "
                           "relative, even between two in-process runs).")
    q.add_argument("--scenes", default=None,
                   help=f"comma-separated project scenes (default {','.join(SCENES)} when no "
                   "--scene is given)")
    q.add_argument("--scene", action="append", default=[], metavar="FILE.xml",
                   help="a Mitsuba 3 scene file (or a project scene name); repeatable. The "
                   "study sets its sensor's sampler, sample count and seed and keeps the rest")
    q.add_argument("--sensor", default=None, metavar="ID",
                   help="the sensor to render (id or index) in scenes with several")
    q.add_argument("--samplers", default=None,
                   help="comma-separated samplers (default all); trihex:TABLE is trihex with "
                   "another offset table, e.g. trihex:step; trihex-film[:TABLE] is trihex in "
                   "film mode (one set over the film; not rendered under a box filter); "
                   "trihex-adaptive is the trihex_adaptive integrator around the scene's, "
                   "adaptive-stop the per-pixel stopping rule on multijitter (both: "
                   "+NAME=VALUE sets the integrator's properties, e.g. "
                   "trihex-adaptive+metric=mse; not rendered under a box filter)")
    _render_options(q, seeds=4, res=None)
    q.add_argument("--res", type=resolution, default=None, metavar="N|WxH",
                   help="film size: N (project scenes N x N; a --scene file width N at its "
                   "own aspect) or WxH (default: 128 for project scenes, a file's own size)")
    q.add_argument("--crop", type=_crop, default=None, metavar="X,Y,W,H",
                   help="render only this window of the film (pixels)")
    q.add_argument("--filter", type=_filters, default=None, metavar="box|gaussian",
                   help="reconstruction filter, or both (box,gaussian: every scene once per "
                   "filter, labelled SCENE_FILTER); default: box for project scenes, a "
                   "--scene file keeps its own")
    q.add_argument("--ref-spp", type=_ref_spp, default=None, metavar="N|auto",
                   help="reference spp (default auto: noise below 2 %% of the smallest MSE, "
                   "from a pilot; project scenes at least 8192, aa_checker 16384)")
    q.add_argument("--target-mse", type=_positive_float, default=None, metavar="MSE",
                   help="the verdict's MSE (default: the largest of the samplers' smallest "
                   "mean MSEs, reached by all)")
    q.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="render on a local Dask cluster of N worker processes (each with "
                   "cores / N Dr.Jit threads); default: in this process")
    q.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="render on an existing Dask cluster (e.g. tcp://host:8786); scene "
                   "files must be at the same paths on its workers")
    q.add_argument("--images", action="store_true", help="also write 16-spp PNGs")
    q.add_argument("--no-report", dest="report", action="store_false",
                   help="no report.html (the table, charts, the images of independent, "
                   "multijitter and trihex beside the reference, error maps; on by default, "
                   "implies --images)")
    q.set_defaults(func=_run_pixel)
    return q


def _run_pixel(args) -> None:
    from trihex.studies import render as rd
    from trihex.studies.pixel import SAMPLERS, NOISE_TARGET, run_study, scene_specs, summarize
    if args.scenes is not None:
        scenes = names(args.scenes, list(rd.SCENES), "scene")
    else:
        scenes = [] if args.scene else list(rd.SCENES)
    samplers = names(args.samplers, SAMPLERS + (rd.PIXEL_SAMPLER, *rd.ADAPTIVE_SAMPLERS),
                     "sampler", tuple(f"{k}{c}" for k in ("trihex", rd.FILM_SAMPLER,
                                                          rd.PIXEL_SAMPLER,
                                                          *rd.ADAPTIVE_SAMPLERS)
                                      for c in ":+")) if args.samplers else list(SAMPLERS)
    if args.workers is not None and args.scheduler is not None:
        raise TrihexError("give --workers (a local Dask cluster) or --scheduler (an existing "
                          "one), not both")
    out = output_dir(args.out)
    specs = scene_specs(names=scenes, files=args.scene, sensor=args.sensor, res=args.res,
                        crop=args.crop, filt=args.filter)
    st = run_study(out, specs, samplers=samplers, spps=args.spp, seeds=args.seeds,
                   ref_spp=args.ref_spp, bias_renders=args.bias_renders, images=args.images,
                   report=args.report,
                   progress=not args.quiet, workers=args.workers, scheduler=args.scheduler,
                   target_mse=args.target_mse)
    _print_render_summary(summarize(st.rows), st.bias, "scene",
                          max([12] + [len(s.label) + 1 for s in specs]))
    for label, r in st.references.items():
        line = f"reference {label}: {r['sampler']} {r['spp']} spp" + (
            " (auto)" if r["auto"] else "")
        if r["noise_ratio"] is not None:
            line += (f", noise {r['noise']:.3g} = {100 * r['noise_ratio']:.2f} % of the "
                     f"smallest MSE ({r['smallest_mse']:.3g})")
            if r["noise_ratio"] > NOISE_TARGET:
                need = 1024 * int(np.ceil(r["spp"] * r["noise_ratio"] / NOISE_TARGET / 1024))
                line += f"; above {100 * NOISE_TARGET:.0f} %: rerun with --ref-spp {need}"
        print(line)
    for v in st.verdicts.values():
        print(f"verdict {v['text']}")
    c = st.cells
    others = ", ".join(f"{c[k]} {k}" for k in ("pilot renders", "reference renders",
                                              "bias renders", "image renders") if c[k])
    print(f"cells: {c['rendered']} rendered, {c['done']} already done, {c['skipped']} skipped "
          f"(spp the sampler rounds, film mode under a box filter); {others or 'no other renders'}; {st.backend}")
    print(f"wrote {out / 'pixel.csv'}, {out / 'pixel_study.png'} (cells: "
          f"{out / 'pixel_cells.jsonl'})" + (f", {out / 'report.html'}" if args.report else ""))


def _add_envmap(studies):
    q = studies.add_parser("envmap", help="environment-map lighting with every sampler",
                           description="Environment maps through Mitsuba's envmap warp on a "
                           "diffuse and a glossy object, emitter sampling only and MIS, every "
                           "sampler and trihex_envmap against cached references (CSV, MSE vs "
                           "spp and vs time per map, chi^2 of trihex_envmap).")
    q.add_argument("--maps", default=None,
                   help="comma-separated maps of scenes/envmaps or .exr paths "
                   "(default sunset,courtyard,forest,sunrise,studio)")
    q.add_argument("--samplers", default=None, help="comma-separated samplers (default all)")
    _render_options(q, seeds=3, res=96)
    q.add_argument("--chi2-sets", type=non_negative_int, default=4096,
                   help="light-pool sets (64 samples each) of the chi^2 test of trihex_envmap "
                   "per map (default 4096; 0 = off)")
    q.add_argument("--bias-spp", type=int_list, default=[16],
                   help="spp of the bias checks, each with --bias-renders renders of distinct "
                   "render seeds (default 16)")
    q.add_argument("--no-report", dest="report", action="store_false",
                   help="no report.html (table, chart, images beside the reference, error maps)")
    q.set_defaults(func=_run_envmap)
    return q


def _run_envmap(args) -> None:
    from trihex.studies import render as rd
    from trihex.studies.envmap import MAPS, SAMPLERS, envmap_study
    from trihex.studies.pixel import summarize
    maps = _maps(args.maps, list(MAPS))
    samplers = names(args.samplers, SAMPLERS, "sampler", "trihex:") if args.samplers \
        else list(SAMPLERS)
    out = output_dir(args.out)
    rows, bias, chi2 = envmap_study(out, maps=maps, spps=args.spp, seeds=args.seeds,
                                    report=args.report,
                                    res=args.res, samplers=samplers,
                                    bias_renders=args.bias_renders, chi2_sets=args.chi2_sets,
                                    bias_spps=tuple(args.bias_spp), progress=not args.quiet)
    summ = summarize([dict(r, scene=f"{r['map']}/{r['object']}/{r['strategy']}") for r in rows])
    _print_render_summary(summ, bias, "map/object/strategy", 28)
    for m, c in chi2.items():
        print(f"chi2 {rd.ADAPTIVE_LIGHT} {m}: {c['points']} pool directions (S = "
              f"{c['sample_count']}, {c['sets']} sets) vs pdf_direction: p = {c['p_value']:.3g}, "
              + ("passed" if c["passed"] else "REJECTED"))
    print(f"wrote {out / 'envmap.csv'}, {out / 'envmap_study.png'}"
          + (f", {out / 'report.html'}" if args.report else ""))


def _maps(text: str | None, default: list[str], extra: tuple[str, ...] = ()) -> list[str]:
    """The --maps of a study (envmaps, or the names in ``extra``), checked before any output."""
    from trihex.studies.envmap import map_path
    maps = [m.strip() for m in text.split(",") if m.strip()] if text else default
    if not maps:
        raise TrihexError(f"--maps expects comma-separated map names, got '{text}'")
    for m in maps:
        if m not in extra:
            map_path(m)
    return maps


def _print_render_summary(summ: dict, bias: dict, what: str, width: int) -> None:
    """MSE / relMSE / seconds / ratio-to-independent table of a render study, then its bias
    checks."""
    sw = max([12] + [len(k.split("|")[1]) + 1 for k in summ])
    rel = any(np.isfinite(v.get("relmse", np.nan)) for v in summ.values())
    print(f"{what:<{width}} {'sampler':<{sw}} {'spp':>5} {'MSE':>10} "
          + (f"{'relMSE':>10} " if rel else "") + f"{'seconds':>8} {'MSE/indep':>9}")
    for key, v in summ.items():
        scene, sampler, spp = key.split("|")
        ind = summ.get(f"{scene}|independent|{spp}")
        ratio = f"{v['mse'] / ind['mse']:9.3f}" if ind else f"{'':9}"
        print(f"{scene:<{width}} {sampler:<{sw}} {spp:>5} {v['mse']:>10.3e} "
              + (f"{v.get('relmse', np.nan):>10.3e} " if rel else "")
              + f"{v['seconds']:>8.3f} {ratio}")
    for key, b in bias.items():
        sq = (f"; squared bias / noise {b['sq_bias_ratio']:.3f}" if "sq_bias_ratio" in b
              else "")
        print(f"bias {key}: mean of {b['renders']} renders at {b['spp']} spp, "
              f"z = {b['z_image']:+.2f}; pixels with |z| > 3: "
              f"{100 * b['frac_pixels_3sigma']:.2f} %{sq}")
        if key.endswith("|multijitter") and "oracle_relmse" in b:
            held = (f"; allocating from one half of them and scored on the other: relMSE "
                    f"x{b['oracle_heldout_relmse']:.3f}, MSE x{b['oracle_heldout_mse']:.3f}"
                    if "oracle_heldout_relmse" in b else "")
            print(f"oracle {key.split('|')[0]}: an allocation knowing every pixel's variance "
                  f"gives relMSE x{b['oracle_relmse']:.3f}, MSE x{b['oracle_mse']:.3f} of "
                  f"uniform multijitter (from these {b['renders']} renders){held}")


# ------------------------------------------------------------------------- pixel sets
def _add_pixelsets(studies):
    q = studies.add_parser("pixelsets", help="per-pixel sets alone on step edges (no render)",
                           description="Step-edge MSE of one pixel's set (its first 2D "
                           "dimension) for Mitsuba's samplers and trihex, against multijitter; "
                           "a diagnostic trihex family relaxed on the torus (no cut-and-wrap "
                           "seam) shows what the seam costs.")
    q.add_argument("--spp", type=int_list, default=[4, 16, 64, 256],
                   help="samples per pixel (default 4,16,64,256)")
    q.add_argument("--sets", type=positive_int, default=1024,
                   help="pixels (sets) per sampler and spp (default 1024)")
    q.add_argument("--edges", type=positive_int, default=256,
                   help="random step edges each set integrates (default 256)")
    q.set_defaults(func=_run_pixelsets)
    return q


def _run_pixelsets(args) -> None:
    from trihex.studies.pixelsets import METHODS, pixelset_study
    if max(args.spp) * args.sets * args.edges > 1 << 31:
        raise TrihexError("--spp x --sets x --edges is over 2^31 point-edge tests; "
                          "lower --sets or --edges")
    out = output_dir(args.out)
    rows = pixelset_study(out, spps=args.spp, sets=args.sets, edges=args.edges,
                          progress=not args.quiet)
    print(f"{'spp':>5} " + " ".join(f"{m[:18]:>25}" for m in METHODS))
    for spp in args.spp:
        vals = {r["method"]: r for r in rows if r["spp"] == spp}
        print(f"{spp:>5} " + " ".join(f"{vals[m]['mse']:>15.3e} ({vals[m]['vs_multijitter']:5.2f})"
                                      for m in METHODS))
    print(f"step-edge MSE of a pixel's set (ratio to multijitter); wrote {out / 'pixelsets.csv'}, "
          f"{out / 'pixelsets.png'}")


# ------------------------------------------------------------------------ strata sets
def _add_stratasets(studies):
    q = studies.add_parser("stratasets", help="film mode's later-dimension sets alone "
                           "(no render)",
                           description="MSE of film mode's later-dimension sets of each "
                           "pixel count n on smooth bumps and step edges, over independent "
                           "points and over Mitsuba's multijitter; with the constructions the "
                           "bank did not keep.")
    q.add_argument("--sizes", type=int_list, default=None,
                   help="set sizes n (default: 13-19, 60-68, 251-261, the counts around "
                   "16, 64 and 256 spp)")
    q.add_argument("--sets", type=positive_int, default=2000,
                   help="sets per method and size (default 2000)")
    q.set_defaults(func=_run_stratasets)
    return q


def _run_stratasets(args) -> None:
    from trihex.studies.stratasets import SIZES, stratasets_study
    sizes = tuple(args.sizes) if args.sizes else SIZES
    if max(sizes) * args.sets > 1 << 24:
        raise TrihexError("--sizes x --sets is over 2^24 points a method; lower --sets")
    out = output_dir(args.out)
    rows = stratasets_study(out, sizes=sizes, sets=args.sets, progress=not args.quiet)
    print(f"{'n':>4} {'method':>12} {'smooth/iid':>11} {'edge/iid':>9} {'smooth/mj':>10} "
          f"{'edge/mj':>8}")
    for r in rows:
        print(f"{r['n']:>4} {r['method']:>12} {r['smooth_vs_iid']:>11.4f} "
              f"{r['edge_vs_iid']:>9.4f} {r['smooth_vs_multijitter']:>10.3f} "
              f"{r['edge_vs_multijitter']:>8.3f}")
    print(f"wrote {out / 'stratasets.csv'}, {out / 'stratasets.png'}")


# ------------------------------------------------------------------------- light sets
def _add_lightsets(studies):
    q = studies.add_parser("lightsets", help="light-sample sets alone (no render)",
                           description="Relative MSE of unoccluded diffuse irradiance (32 "
                           "normals) per map and S for the built-in samplers, trihex through "
                           "envmap's warp and the trihex_envmap pool (exact and fixed count); a "
                           "constant map isolates the domain's geometry.")
    q.add_argument("--maps", default=None,
                   help="comma-separated maps: constant, maps of scenes/envmaps or .exr paths "
                   "(default constant,sunset,courtyard,forest,sunrise,studio)")
    q.add_argument("--spp", type=int_list, default=[4, 16, 64, 256],
                   help="light samples per set (default 4,16,64,256)")
    q.add_argument("--sets", type=positive_int, default=1024,
                   help="sets per method, map and S (default 1024)")
    q.set_defaults(func=_run_lightsets)
    return q


def _run_lightsets(args) -> None:
    from trihex.studies.envmap import MAPS
    from trihex.studies.lightsets import BUILTIN, lightset_study
    maps = _maps(args.maps, ["constant", *MAPS], extra=("constant",))
    out = output_dir(args.out)
    rows = lightset_study(out, maps=maps, spps=args.spp, sets=args.sets, progress=not args.quiet)
    best: dict = {}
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


# ---------------------------------------------------------------------------- targets
def _add_targets(studies):
    q = studies.add_parser("targets", help="fidelity of tables built for general targets",
                           description="Radial spectra of tables built for general-noise "
                           "targets against the target curve and a direct PCF-matching "
                           "optimization of the same N (RMS deviation over 0 < nu <= 2, ratio "
                           "trihex / optimizer).")
    q.add_argument("--tables", default="step,ramp",
                   help="comma-separated tables (default step,ramp)")
    q.add_argument("-n", type=point_count, default=4096, help="points per set (default 4096)")
    q.add_argument("--seeds", type=positive_int, default=10, help="sets per table (default 10)")
    q.add_argument("--optimizer-seeds", type=positive_int, default=10,
                   help="direct optimizations per table (default 10)")
    q.add_argument("--iterations", type=positive_int, default=300,
                   help="gradient steps of each direct optimization (default 300)")
    q.set_defaults(func=_run_targets)
    return q


def _run_targets(args) -> None:
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    if not tables:
        raise TrihexError("--tables expects comma-separated table names, e.g. step,ramp")
    out = output_dir(args.out)
    from trihex.studies.targets import fidelity_study   # matplotlib: after the checks
    rows = fidelity_study(out, tables=tables, n=args.n, seeds=args.seeds,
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
