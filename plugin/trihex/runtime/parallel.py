"""Blocks of independent numpy work on a few threads (numpy releases the GIL in its loops).

Samplers split their per-tile work into blocks whose results do not depend on the split, so
the points are the same bits whatever :data:`THREADS` is; the threads only let the machine's
cores share the passes over the large arrays.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

#: Threads for block work. None: the machine's core count, at most 4; 1: no threads.
#: ``$TRIHEX_THREADS`` sets it too.
THREADS: int | None = None
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_lock = threading.Lock()


def threads(blocks: int, per_thread: int = 4) -> int:
    """Threads for ``blocks`` blocks: one per ``per_thread`` blocks, up to :data:`THREADS`."""
    t = THREADS
    if t is None:
        env = os.environ.get("TRIHEX_THREADS", "").strip()
        t = int(env) if env.isdigit() and int(env) > 0 else min(4, _cores())
    return max(1, min(t, blocks // per_thread))


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _executor(t: int) -> ThreadPoolExecutor:
    """The shared pool, with at least ``t`` workers (threads start as they are needed; a
    smaller pool is replaced, not shut down, so callers that hold it may still submit)."""
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < t:
            size = max(t, 4)
            _pool, _pool_size = ThreadPoolExecutor(size, thread_name_prefix="trihex"), size
        return _pool


def run_shares(count: int, block: int, work, per_thread: int = 4) -> list:
    """``work(start, stop)`` over [0, count) in contiguous shares of whole blocks of ``block``
    items, one share per thread; the results in order. ``work`` must not depend on the
    split (every block computed alike) and is called once with (0, count) without threads."""
    blocks = -(-count // block)
    t = threads(blocks, per_thread)
    if t == 1:
        return [work(0, count)]
    cuts = [min(count, (blocks * i // t) * block) for i in range(t + 1)]
    ex = _executor(t)
    return [f.result() for f in [ex.submit(work, cuts[i], cuts[i + 1]) for i in range(t)]]


def map_blocks(fn, count: int, block: int, per_thread: int = 2, serial: bool = False) -> list:
    """[fn(slice) for each block of ``block`` items of [0, count)], in order, blocks spread
    over the threads (``fn`` independent per block; ``serial``: in the calling thread)."""
    slices = [slice(b, min(b + block, count)) for b in range(0, count, block)]
    t = 1 if serial else threads(len(slices), per_thread)
    if t == 1:
        return [fn(s) for s in slices]
    return list(_executor(t).map(fn, slices))
