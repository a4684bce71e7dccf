"""Run ``trihex`` commands and record the work each did: ``python workmeter.py BATCH.json``.

BATCH.json lists cases ``{"argv": [...], "cwd": DIR, "log": FILE}``. This process imports
the command line once, then runs every case in a forked child (its own working folder,
stdout and stderr, exit code), so a case costs its own work, not the interpreter's start.
Each case's ``log`` receives a JSON record: the exit code, stdout, stderr, the calls of every
function that does a command's real work (a Mitsuba render, a point set, a sampler bank, a
table build), by name, and the child's peak resident memory. Tests bound these instead of a
time, so a loaded or slow machine cannot fail them.

Mitsuba is not imported before the fork (its thread pools would not survive it): a case
that needs it imports it in its child.
"""
from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import threading

#: (file name suffix, function name) of the functions that do a command's work.
WORK = {
    ("mitsuba/python/util.py", "render"),
    ("trihex/runtime/uniform.py", "sample_uniform"),
    ("trihex/runtime/uniform.py", "sample_uniform_sets"),
    ("trihex/runtime/adaptive.py", "sample_adaptive"),
    ("trihex/runtime/bank.py", "build_bank"),
    ("trihex_builder/build.py", "build_tiling"),
    ("trihex_builder/lut.py", "build_lut"),
    ("trihex_builder/film_tiles.py", "build_tile"),
}


def _child(argv: list[str], log: str, out_fd: int, err_fd: int) -> int:
    """The case, in the forked child: its exit code; its record written to ``log``."""
    calls: dict[str, int] = {}
    names = {name for _, name in WORK}

    def profile(frame, event, arg):
        if event == "call" and frame.f_code.co_name in names:
            path = frame.f_code.co_filename.replace(os.sep, "/")
            for suffix, name in WORK:
                if name == frame.f_code.co_name and path.endswith(suffix):
                    calls[name] = calls.get(name, 0) + 1

    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    sys.setprofile(profile)
    threading.setprofile(profile)             # work started on a thread counts too
    try:
        from trihex.cli.main import main as cli
        code = cli(argv)
    except SystemExit as exc:              # argparse's own errors
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:                  # a bug: its traceback on the case's stderr
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
        sys.stdout.flush()
        sys.stderr.flush()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        with open(log, "w") as f:
            json.dump({"calls": calls, "peak_bytes": peak}, f)
    return code or 0


def run_batch(cases: list[dict]) -> None:
    import trihex.cli.main  # noqa: F401 - imported once, before the forks
    for case in cases:
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            pid = os.fork()
            if pid == 0:
                code = 1
                try:
                    os.chdir(case["cwd"])
                    code = _child(case["argv"], case["log"], out.fileno(), err.fileno())
                finally:
                    os._exit(code)
            _, status = os.waitpid(pid, 0)
            out.seek(0)
            err.seek(0)
            try:
                with open(case["log"]) as f:
                    record = json.load(f)
            except (OSError, ValueError):        # the child died before its record
                record = {"calls": {"(died)": 1}, "peak_bytes": 0}
            record.update(returncode=os.waitstatus_to_exitcode(status),
                          stdout=out.read().decode(errors="replace"),
                          stderr=err.read().decode(errors="replace"))
            with open(case["log"], "w") as f:
                json.dump(record, f)


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        run_batch(json.load(f))
