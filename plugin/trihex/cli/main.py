"""The ``trihex`` command line: the parser and ``main``.

A user error (:class:`trihex.errors.TrihexError`) ends with one line
``trihex <command>: error: ...`` on stderr and exit code 2; any other exception is a bug and
keeps its traceback. Outputs are written atomically, so a failed run leaves no partial file.
"""
from __future__ import annotations

import sys

from trihex import __version__
from trihex.cli import commands, render, study
from trihex.cli.args import Parser
from trihex.errors import TrihexError


def make_parser() -> Parser:
    p = Parser(prog="trihex", description="Tile-based sampling with user-specified Fourier "
               "spectra (Wachtel et al. 2014): point sets, analysis, studies, and the table "
               "builder; the Mitsuba 3 plugins are registered by 'import trihex'.")
    p.add_argument("--version", action="version", version=f"trihex {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    render.add_render(sub)
    commands.add_sample(sub)
    commands.add_centroids(sub)
    commands.add_spectrum(sub)
    commands.add_fig2(sub)
    study.add_study(sub)
    commands.add_bench(sub)
    sub.add_parser("build", help="build tables (offline builder; see 'trihex build --help')",
                   add_help=False)
    return p


def _build(argv: list[str]) -> int:
    try:
        from trihex_builder.cli import main as build_main
    except ImportError:
        raise TrihexError("the offline builder (trihex_builder) is not installed; "
                          "install trihex from its repository ('pip install .')") from None
    return build_main(argv, prog="trihex build")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = make_parser()
    try:
        if argv and argv[0] == "build":
            return _build(argv[1:])
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        args.func(args)
        return 0
    except TrihexError as exc:
        cmd = " ".join(argv[:2]) if argv[:1] == ["study"] else (argv[0] if argv else "")
        print(f"trihex {cmd}: error: {exc}".replace("trihex : ", "trihex: "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("trihex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
