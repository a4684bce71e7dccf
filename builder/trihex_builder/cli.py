"""``trihex build``: offline construction of the tables (tiling, offset LUTs)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from trihex.errors import TrihexError
from trihex_builder.build import SOLUTIONS


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def make_parser(prog: str = "trihex build") -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description="Offline builder of the trihex tables. Deterministic for a "
                "seed (same seed, same bytes).")
    sub = p.add_subparsers(dest="what", metavar="{tiling,lut,states,repair,banks,film-tiles}",
                           parser_class=_Parser, required=True)
    t = sub.add_parser("tiling", help="the tiling table (modifiers, hextiles, rules, ranks)",
                       description="Build the tiling table: triple-edge modifiers, bi-periodic "
                       "irregular hextiles, 407 balanced trihex rules (and 11 regular ones), "
                       "void-and-cluster ranks and exact limit centroids (~95 s on 2 cores).")
    t.add_argument("--out", default="tables/tiling.npz", help="default tables/tiling.npz")
    t.add_argument("--seed", type=int, default=0, help="build seed (default 0)")
    t.add_argument("--solutions", type=int, default=SOLUTIONS,
                   help=f"valid partitions generated per rule before balancing (default {SOLUTIONS})")
    t.add_argument("--rank-roots", type=int, default=2,
                   help="root tiles of the ranking patch (default 2)")
    t.add_argument("--rank-level", type=int, default=3,
                   help="subdivision level of the ranking patch (default 3)")
    lut = sub.add_parser("lut", help="an offset lookup table for a target spectrum",
                         description="Build an offset LUT. --states type: tied Lloyd relaxation: "
                         "the rank-<=r children of large patches sit at centroid + offset[parent "
                         "type, slot, r]; each Lloyd step (exact Voronoi centroids) moves every "
                         "offset by the mean proposal over its occurrences (~6.6 min on 2 cores). "
                         "--states full: per structural state, Lloyd on a patch of the state's "
                         "tile and its ring (ring children fixed at type-keyed positions); "
                         "all 139,343 states take 40 min on 2 cores and 14 GB (325 MB table; --top S keeps the S "
                         "most frequent). --states compressed: the "
                         "committed default from a full table (5 s, 19 MB at --rows 6000).")
    lut.add_argument("--out", default=None,
                     help="default tables/blue-type.npz (type), tables/blue-full.npz (full), "
                     "tables/blue.npz (compressed: the committed default)")
    lut.add_argument("--target", default="blue",
                     help="target spectrum (default blue): blue | step:nu0=0.45 | "
                     "peak:nu0=0.45,height=2.5 | radial:FILE.csv (columns nu,P; nu = |k|/sqrt(N)) "
                     "| pcf:FILE.csv (columns r,g; r in mean spacings 1/sqrt(N)) | "
                     "points:FILE.npy (spectrum of an (N,2) set) | aniso:ratio=1.5,angle=0,nu0=0.45. "
                     "Non-blue targets: tied PCF matching, --states type only")
    lut.add_argument("--quick", action="store_true",
                     help="type: fewer patches and iterations per column: 2 and 20 for "
                     "general targets (~11 min on 2 cores instead of ~22; rougher, see docs/results.md), "
                     "2 and 8 for blue (not timed)")
    lut.add_argument("--states", default="type", choices=["type", "full", "compressed"],
                     help="what the offsets are keyed by: 'type' (407 x 37 x 36, tied Lloyd; "
                     "default), 'full' (structural states, per-state Lloyd on ring patches "
                     "over the type table --base), 'compressed' (the --rows most frequent "
                     "states of a full table --from; the other states read their type's row)")
    lut.add_argument("--base", default="blue-type",
                     help="full: the type-keyed table the states refine (default blue-type)")
    lut.add_argument("--top", type=int, default=None,
                     help="full: optimize only the TOP most frequent states (default: all)")
    lut.add_argument("--from", dest="source", default="tables/blue-full.npz",
                     help="compressed: the full state-keyed table (default tables/blue-full.npz)")
    lut.add_argument("--rows", type=int, default=6000,
                     help="compressed: state rows kept (default 6000; ~2.6 KB each)")
    lut.add_argument("--seed", type=int, default=0, help="build seed (default 0)")
    lut.add_argument("--patches", type=int, default=None,
                     help="patches per rank column (default 6 for blue, 2 for general targets)")
    lut.add_argument("--iterations", type=int, default=None,
                     help="type: tied iterations (default 15 Lloyd steps for blue, 40 "
                     "gradient steps for general targets)")
    lut.add_argument("--min-core", type=int, default=1500,
                     help="fewest core parents per patch (default 1500)")
    lut.add_argument("--dtype", default="float16", choices=["float16", "float32"])
    lut.add_argument("--smooth", type=float, default=0.0,
                     help="Gaussian smoothing of offsets across rank columns, sigma in columns "
                     "(paper Sec. 4.1; default 0 = off)")
    stt = sub.add_parser("states", help="the structural-state closure (l = 1)",
                         description="Structural states: a tile's type plus its 1-ring of "
                         "edge-adjacent trihexes; closure from the root tiles with the transition "
                         "table child state = f(parent state, slot) (~65 s on 2 cores, 139k states "
                         "for the committed tiling; 3 MB).")
    stt.add_argument("--out", default="tables/states.npz", help="default tables/states.npz")
    rep = sub.add_parser("repair", help="raise d_min of an offset table (close-pair repulsion)",
                         description="Minimum-distance repair: sample uniform sets with the "
                         "runtime, push apart the table entries of every pair closer than 0.66 "
                         "then 0.70 d_hex (mean push over each entry's occurrences; 70 rounds "
                         "of --batch sets), and write the table in its own format (~2 min for "
                         "the default table).")
    rep.add_argument("--out", default=None, help="default: overwrite the input table")
    rep.add_argument("-n", type=int, default=4096, help="points per set (default 4096)")
    rep.add_argument("--batch", type=int, default=60, help="sets per round (default 60)")
    rep.add_argument("--seed", type=int, default=0, help="seed of the sampled sets (default 0)")
    bnk = sub.add_parser("banks", help="the sampler's default banks, shipped with a table",
                         description="Build the point banks of the trihex sampler's default "
                         "configurations (sets 256, seed 0, stratified projections; every "
                         "power-of-two spp up to --max-spp, and film mode's per-pixel banks up "
                         "to --film-max-spw) for a table, so that a first render reads them "
                         "instead of building them (~15 s on 2 cores, 2 MB). Rebuild them "
                         "whenever the table changes: a stale file is ignored.")
    bnk.add_argument("--out", default=None, help="default tables/banks/TABLE.npz")
    bnk.add_argument("--max-spp", type=int, default=1024,
                     help="largest pixel-mode spp shipped (default 1024)")
    bnk.add_argument("--film-max-spw", type=int, default=128,
                     help="largest film-mode samples per pixel shipped (default 128)")
    ftl = sub.add_parser("film-tiles", help="film mode's projective film tiles",
                         description="Build the projective film tiles of the trihex sampler's "
                         "film mode (tables/film_tiles.npz): for every count n, tiles of T x T "
                         "cells with n points a cell, both projections of every cell stratified "
                         "and blue noise across the cells (about 25 min on 2 cores for the "
                         "default counts).")
    ftl.add_argument("--out", default=None, help="default tables/film_tiles.npz")
    ftl.add_argument("--counts", default="1,2,4,8,16,32,64,128,256",
                     help="points per cell, comma-separated (default powers of two to 256)")
    ftl.add_argument("--tiles", type=int, default=4, help="tiles per count (default 4)")
    ftl.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    ftl.add_argument("--quiet", action="store_true", help="no progress bar")
    for q in (rep, bnk):
        q.add_argument("--table", default="blue", help="table name or path (default blue)")
        q.add_argument("--quiet", action="store_true", help="no progress bar")
    for q in (lut, stt):
        q.add_argument("--tiling", default=None, help="tiling table (default tables/tiling.npz)")
    for q in (t, lut, stt):
        q.add_argument("--workers", type=int, default=None, help="processes (default: up to 2)")
        q.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def main(argv: list[str] | None = None, prog: str = "trihex build") -> int:
    """Run ``trihex build``; a user error prints one line and returns 2."""
    args = make_parser(prog).parse_args(argv)
    try:
        report, out = _build(args)
    except TrihexError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=1))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


def _check_numbers(args) -> None:
    ints = {k: v for k, v in vars(args).items()
            if k in ("solutions", "rank_roots", "rank_level", "patches", "iterations", "min_core",
                     "workers", "top", "rows", "n", "batch", "max_spp", "film_max_spw",
                     "tiles")
            and v is not None}
    for k, v in ints.items():
        if v < 1:
            raise TrihexError(f"--{k.replace('_', '-')} must be >= 1")
    if getattr(args, "max_spp", 0) > 1 << 14 or getattr(args, "film_max_spw", 0) > 1 << 10:
        raise TrihexError("--max-spp is at most 16384 and --film-max-spw at most 1024 (larger "
                          "banks are built at render time in about as long as they would "
                          "take here)")
    if getattr(args, "smooth", 0.0) < 0:
        raise TrihexError("--smooth must be >= 0")


def _counts(text: str) -> list[int]:
    """--counts: distinct integers 1 .. 1024."""
    try:
        counts = sorted({int(v) for v in text.split(",")})
    except ValueError:
        raise TrihexError(f"--counts {text!r}: give comma-separated integers, e.g. 4,16,64")
    if not counts or counts[0] < 1 or counts[-1] > 1024:
        raise TrihexError(f"--counts {text!r}: every count must be in 1 .. 1024")
    return counts


def _build(args) -> tuple[dict, Path]:
    goal = None
    if args.what == "lut":
        from trihex.analysis.targets import parse_target
        goal = parse_target(args.target)
        if goal.kind != "blue" and args.states != "type":
            raise TrihexError(f"--states {args.states} refines blue-noise tables only; "
                              f"build '{goal.spec}' with --states type")
        general = goal.kind != "blue"
        quick = (2, 20) if general else (2, 8)
        full = (2, 40) if general else (6, 15)
        defaults = quick if args.quick else full
        args.patches = args.patches if args.patches is not None else defaults[0]
        args.iterations = args.iterations if args.iterations is not None else defaults[1]
    if args.what == "repair" and args.out is None:
        from trihex.resources import resolve_table
        args.out = str(resolve_table(args.table))
    if args.what == "banks" and args.out is None:
        from trihex.resources import resolve_table, tables_dir
        from trihex.runtime.bank import SHIPPED_DIR
        args.out = str(tables_dir() / SHIPPED_DIR / f"{resolve_table(args.table).stem}.npz")
    if args.what == "film-tiles" and args.out is None:
        from trihex.resources import tables_dir
        from trihex.runtime.film_tiles import FILE
        args.out = str(tables_dir() / FILE)
    if args.what == "film-tiles":
        args.count_list = _counts(args.counts)
    if args.out is None and goal is not None and goal.kind != "blue":
        args.out = f"tables/{goal.name}.npz"
    elif args.out is None:
        args.out = {"type": "tables/blue-type.npz", "full": "tables/blue-full.npz",
                    "compressed": "tables/blue.npz"}[args.states]
    out = Path(args.out)
    if out.is_dir():
        raise TrihexError(f"output {out} is a directory; give a .npz file name")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise TrihexError(f"cannot write {out}: directory {parent} is missing or not writable")
    _check_numbers(args)
    workers = getattr(args, "workers", None) or min(2, os.cpu_count() or 1)
    if args.what == "tiling":
        from trihex_builder.build import build_tiling
        report = build_tiling(out, seed=args.seed, n_solutions=args.solutions, workers=workers,
                              rank_roots=args.rank_roots, rank_level=args.rank_level,
                              progress=not args.quiet)
        report.pop("modifier_assignment", None)
    elif args.what == "states":
        from trihex_builder.states import build_states
        report = build_states(out, tiling=args.tiling, workers=workers, progress=not args.quiet)
    elif args.what == "banks":
        from trihex_builder.banks import build_banks
        report = build_banks(args.table, out, max_spp=args.max_spp,
                             film_max_spw=args.film_max_spw, progress=not args.quiet)
    elif args.what == "film-tiles":
        from trihex_builder.film_tiles import write_film_tiles
        report = write_film_tiles(out, args.count_list, tiles=args.tiles, seed=args.seed,
                                  progress=not args.quiet)
    elif args.what == "repair":
        from trihex_builder.repair import repair_lut
        report = repair_lut(args.table, out, n=args.n, batch=args.batch, seed=args.seed,
                            progress=not args.quiet)
    elif args.states == "full":
        from trihex_builder.state_lut import build_state_lut
        report = build_state_lut(out, tiling=args.tiling, base=args.base, top=args.top,
                                 workers=workers, dtype=args.dtype, progress=not args.quiet)
    elif args.states == "compressed":
        from trihex_builder.state_lut import compress_lut
        report = compress_lut(args.source, out, rows=args.rows, dtype=args.dtype)
    else:
        from trihex_builder.lut import build_lut
        report = build_lut(out, tiling=args.tiling, seed=args.seed, patches=args.patches,
                           iterations=args.iterations, min_core=args.min_core, workers=workers,
                           dtype=args.dtype, progress=not args.quiet, smooth=args.smooth,
                           target=goal.spec)
    return report, out


if __name__ == "__main__":
    sys.exit(main())
