"""Handing memory back to the OS after a large one-off build (a film set, a bank)."""
from __future__ import annotations

import ctypes
import ctypes.util
from functools import lru_cache


@lru_cache(maxsize=1)
def _libc():
    name = ctypes.util.find_library("c")
    try:
        lib = ctypes.CDLL(name) if name else None
    except OSError:
        return None
    return lib if lib is not None and hasattr(lib, "malloc_trim") else None


def trim_heap() -> bool:
    """Return the C heap's free pages to the OS (glibc ``malloc_trim``): numpy's freed
    temporaries otherwise stay resident in the allocator's arenas (one per thread) and add
    to the process's peak when the render runs. False where there is no such call."""
    lib = _libc()
    if lib is None:
        return False
    lib.malloc_trim(0)
    return True
