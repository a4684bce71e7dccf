"""Helpers shared by the tests: the CLI runner, the one-line-error check, variant markers."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

#: The llvm_* variants need LLVM 19 (DRJIT_LIBLLVM_PATH, set by `make test`).
HAS_LLVM = bool(os.environ.get("DRJIT_LIBLLVM_PATH"))
llvm_only = pytest.mark.skipif(not HAS_LLVM, reason="needs LLVM 19: run through `make test`")
VARIANTS = ["scalar_rgb", pytest.param("llvm_ad_rgb", marks=llvm_only)]


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """Run ``trihex ARGS`` in a fresh process."""
    return subprocess.run([sys.executable, "-m", "trihex.cli.main", *args], capture_output=True,
                          text=True, cwd=cwd)


def one_line_error(res: subprocess.CompletedProcess) -> None:
    """Exit code 2 and exactly one stderr line naming the error, no traceback."""
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "error" in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def use_variant(variant: str):
    """Activate a Mitsuba variant and register the trihex plugins; returns ``mi``."""
    import mitsuba as mi
    import trihex
    mi.set_variant(variant)
    trihex.register()
    return mi
