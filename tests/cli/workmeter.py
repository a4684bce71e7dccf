"""Run ``trihex ARGS`` in this process and write the work it did to ``$TRIHEX_WORKMETER``.

``python workmeter.py ARGS...``: the CLI's exit code is this process's. The JSON record
holds the calls of every function that does a command's real work (a Mitsuba render, a
point set, a sampler bank, a table build), by name, and the process's peak resident memory
(libraries included). Tests bound these instead of a time, so a loaded or
slow machine cannot fail them.
"""
from __future__ import annotations

import json
import os
import sys
import resource

#: (file name suffix, function name) of the functions that do a command's work.
WORK = {
    ("mitsuba/python/util.py", "render"),
    ("trihex/runtime/uniform.py", "sample_uniform"),
    ("trihex/runtime/uniform.py", "sample_uniform_sets"),
    ("trihex/runtime/adaptive.py", "sample_adaptive"),
    ("trihex/runtime/bank.py", "build_bank"),
    ("trihex_builder/build.py", "build_tiling"),
    ("trihex_builder/lut.py", "build_lut"),
}


def main(argv: list[str]) -> int:
    calls: dict[str, int] = {}
    names = {name for _, name in WORK}

    def profile(frame, event, arg):
        if event == "call" and frame.f_code.co_name in names:
            path = frame.f_code.co_filename.replace(os.sep, "/")
            for suffix, name in WORK:
                if name == frame.f_code.co_name and path.endswith(suffix):
                    calls[name] = calls.get(name, 0) + 1

    sys.setprofile(profile)
    try:
        from trihex.cli.main import main as cli
        code = cli(argv)
    except SystemExit as exc:              # argparse's own errors
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.setprofile(None)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        with open(os.environ["TRIHEX_WORKMETER"], "w") as f:
            json.dump({"calls": calls, "peak_bytes": peak}, f)
    return code or 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
