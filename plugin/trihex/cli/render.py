"""``trihex render``: render a Mitsuba 3 scene file with the trihex sampler.

Mitsuba's own ``mitsuba`` executable cannot load Python plugins; this command is its
counterpart for trihex: the scene is the user's, but for its sensor's sampler.
"""
from __future__ import annotations

import time
from pathlib import Path

from trihex.cli.args import positive_int, resolution
from trihex.errors import TrihexError
from trihex.fileio import check_output

#: The scene rendered when none is given, and the parameters it is rendered with.
DEFAULT_SCENE = "path_box"
DEFAULT_PARAMS = {"res": "256", "filter": "gaussian", "spp": "64"}


def add_render(sub) -> None:
    p = sub.add_parser(
        "render", help="render a Mitsuba scene file with the trihex sampler",
        description="Render a Mitsuba 3 scene (.xml) with its sensor's sampler replaced by "
        "trihex (--sampler keep: the file's own). Writes an EXR (every film channel) and an "
        "sRGB PNG preview beside it. Without a scene, renders the bundled path-traced scene "
        f"'{DEFAULT_SCENE}' (256x256, 64 spp, gaussian filter).")
    p.add_argument("scene", nargs="?", help="Mitsuba scene file (default: the bundled scene)")
    p.add_argument("-o", "--output", help="output EXR (default: SCENE_NAME.exr here)")
    p.add_argument("--spp", type=positive_int, help="samples per pixel (default: the file's)")
    p.add_argument("--sampler", default="trihex",
                   help="trihex (default), keep (the file's sampler) or a Mitsuba sampler: "
                   "independent, stratified, multijitter, orthogonal, ldsampler")
    p.add_argument("--mode", help="the trihex sampler's mode: auto (default: film mode where "
                   "the filter allows), pixel, film")
    p.add_argument("--dims", help="the trihex sampler's later dimensions: cmj (default), "
                   "trihex")
    p.add_argument("--adaptive", action="store_true",
                   help="adaptive film sampling: the scene's integrator inside "
                   "trihex_adaptive (a pilot, then the samples where the pilot saw error; "
                   "needs the trihex sampler and a non-box filter); adds the channel "
                   "sample_density")
    p.add_argument("--res", type=resolution, metavar="WxH", help="film size (default: the file's)")
    p.add_argument("--seed", type=int, default=0, help="render seed (mi.render's for the first pass; default 0)")
    p.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")
    p.add_argument("--sensor", help="the sensor to render, by id or index, when there are several")
    p.add_argument("--passes", type=positive_int,
                   help="independent passes of spp/passes samples, averaged (default: by "
                   "size, at most 2^27 lanes a pass)")
    p.add_argument("-D", dest="defines", action="append", default=[], metavar="NAME=VALUE",
                   help="set the scene parameter $NAME (as 'mitsuba -D'); repeatable")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_render)


def run_render(args) -> None:
    from trihex.plugins.sampler import DIMS, MODES
    from trihex.resources import scenes_dir
    from trihex.studies.render import DEFAULT_VARIANT
    from trihex.studies.renderjob import parse_defines
    props = {}
    for name, valid in (("mode", MODES), ("dims", DIMS)):
        value = getattr(args, name)
        if value is not None and value not in valid:
            raise TrihexError(f"unknown --{name} '{value}'; valid: {', '.join(valid)}")
        if value is not None:
            props[name] = value
    if args.res is not None and args.res[1] is None:
        raise TrihexError(f"--res expects WxH, got {args.res[0]}")
    params = parse_defines(args.defines)
    if args.scene is None:
        path = scenes_dir() / f"{DEFAULT_SCENE}.xml"
        params = {**DEFAULT_PARAMS, **params}
        note = f"no scene given: rendering the bundled scene {DEFAULT_SCENE} " \
               "(path tracer, gaussian filter)"
    else:
        path = Path(args.scene).expanduser()
        if path.is_dir():
            raise TrihexError(f"scene {path} is a directory; give a Mitsuba .xml file")
        if not path.is_file():
            raise TrihexError(f"scene file {path} not found")
        note = None
    out = Path(args.output) if args.output else Path(f"{path.stem}.exr")
    if out.suffix.lower() != ".exr":
        raise TrihexError(f"output {out} must be an .exr file (a .png preview is written "
                          "beside it)")
    check_output(out)
    check_output(out.with_suffix(".png"))
    from trihex.studies.render import use_variant
    from trihex.studies.renderjob import load_job, peak_memory_mb, render_job, write_outputs
    use_variant(args.variant or DEFAULT_VARIANT)
    if note:
        print(note)
    job = load_job(path, spp=args.spp, sampler=args.sampler, props=props, params=params,
                   sensor=args.sensor, res=args.res, passes=args.passes,
                   adaptive=args.adaptive)
    t = time.perf_counter()
    image, names = render_job(job, args.seed, progress=not args.quiet)
    seconds = time.perf_counter() - t
    png = write_outputs(image, names, out)
    w, h = job.size
    passes = f"{job.passes} pass" + ("es" if job.passes > 1 else "")
    print(f"rendered {path.name}: {w}x{h}, {job.spp} spp ({passes}), sampler "
          f"{job.sampler}, {seconds:.1f} s, peak memory "
          f"{peak_memory_mb():.0f} MB -> {out}, {png}")
    if args.adaptive:
        pilot, rest = job.scene.integrator().last
        print(f"trihex_adaptive: pilot {pilot} samples, adaptive pass {rest} samples "
              "(where they went: the EXR's channel sample_density)")
