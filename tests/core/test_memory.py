"""trihex.memory.trim_heap: freed small numpy temporaries go back to the OS."""
import numpy as np
import pytest

from trihex.memory import trim_heap


def _rss_kb() -> int | None:
    try:
        return int(open("/proc/self/status").read().split("VmRSS:")[1].split()[0])
    except (OSError, IndexError):
        return None


def test01_trim_returns_freed_arena_pages():
    if _rss_kb() is None or not trim_heap():
        pytest.skip("needs glibc and /proc")
    keep, drop = [], []
    for i in range(3000):                 # 64 KB blocks: below the mmap threshold, on the heap
        (keep if i % 50 == 0 else drop).append(np.ones(8000))
    before = _rss_kb()
    del drop                              # free pages inside the heap, held by the allocator
    freed = _rss_kb()
    trim_heap()
    after = _rss_kb()
    assert sum(a[0] for a in keep) == len(keep)
    assert before - after > 100_000       # ~180 MB of blocks freed, most returned
    assert after < freed
