"""``trihex build``: offline construction of the tables."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def make_parser(prog: str = "trihex build") -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description="Build the trihex tiling table: triple-edge modifiers, "
                "bi-periodic irregular hextiles, 407 balanced trihex rules (and 11 regular ones), "
                "void-and-cluster ranks and exact limit centroids. Deterministic for a seed.")
    p.add_argument("--out", default="tables/tiling.npz", help="output table (default tables/tiling.npz)")
    p.add_argument("--seed", type=int, default=0, help="build seed (default 0)")
    p.add_argument("--solutions", type=int, default=16,
                   help="valid partitions generated per rule before balancing (default 16)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: up to 2)")
    p.add_argument("--rank-roots", type=int, default=2,
                   help="root tiles of the level-3 ranking patch (default 2)")
    p.add_argument("--rank-level", type=int, default=3,
                   help="subdivision level of the ranking patch (default 3)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def main(argv: list[str] | None = None, prog: str = "trihex build") -> int:
    args = make_parser(prog).parse_args(argv)
    out = Path(args.out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        print(f"{prog}: error: cannot write {out}: directory {parent} is missing or not writable",
              file=sys.stderr)
        return 2
    if args.solutions < 1 or (args.workers is not None and args.workers < 1) or args.rank_roots < 1 or args.rank_level < 1:
        print(f"{prog}: error: --solutions, --workers, --rank-roots and --rank-level must be >= 1", file=sys.stderr)
        return 2
    from trihex_builder.build import build_tiling
    report = build_tiling(out, seed=args.seed, n_solutions=args.solutions, workers=args.workers,
                          rank_roots=args.rank_roots, rank_level=args.rank_level, progress=not args.quiet)
    report.pop("modifier_assignment", None)
    print(json.dumps(report, indent=1))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
