"""Find an LLVM that drjit's LLVM backend can use (LLVM >= 19).

drjit's LLVM backend aborts the process with ``LLVM ERROR: Cannot select ... fminimum``
on LLVM 14/15, so the ``llvm_*`` variants need ``DRJIT_LIBLLVM_PATH`` pointing at LLVM 19
or newer. ``python -m trihex.llvm`` prints the library found (used by the Makefile).
"""
from __future__ import annotations

import glob
import os
import re
import sys

MIN_VERSION = 19
_PATTERNS = ("/usr/lib/*-linux-gnu/libLLVM.so.*", "/usr/lib/*-linux-gnu/libLLVM-*.so*",
             "/usr/lib/llvm-*/lib/libLLVM.so.*", "/usr/lib/llvm-*/lib/libLLVM-*.so*",
             "/usr/lib64/libLLVM.so.*", "/usr/local/lib/libLLVM.so.*",
             "/opt/homebrew/opt/llvm/lib/libLLVM.dylib", "/usr/local/opt/llvm/lib/libLLVM.dylib")


def _version(path: str) -> int:
    m = re.search(r"libLLVM[-.](?:so\.)?(\d+)", os.path.basename(path))
    if m:
        return int(m.group(1))
    m = re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else MIN_VERSION  # Homebrew's current LLVM


def find_libllvm() -> str | None:
    """``$DRJIT_LIBLLVM_PATH`` if set to a file, else the newest LLVM >= 19 found, else None."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and os.path.isfile(env):
        return env
    found = [p for pat in _PATTERNS for p in glob.glob(pat)
             if os.path.isfile(p) and _version(p) >= MIN_VERSION]
    return max(found, key=lambda p: (_version(p), -len(p))) if found else None


if __name__ == "__main__":
    lib = find_libllvm()
    if lib is None:
        sys.exit(1)
    print(lib)
