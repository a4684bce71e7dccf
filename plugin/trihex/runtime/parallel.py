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


def pipeline(items: list, steps: list, depth: int | None = None) -> list:
    """Each item through ``steps`` in turn, [(fn, threaded), ...]: threaded steps run on the
    pool, the others on the calling thread (a user's callable), while later items' threaded
    steps go on around them. The results in item order; ``depth`` items at most in flight
    (default: the thread count + 1, which bounds the working memory)."""
    from collections import deque
    t = threads(len(items), 1)
    if t == 1:
        out = []
        for item in items:
            for fn, _ in steps:
                item = fn(item)
            out.append(item)
        return out
    ex = _executor(t)
    depth = depth or t + 1
    out: list = [None] * len(items)
    flight: deque = deque()                     # [index, next step, value or future]

    def advance(entry: list) -> bool:
        """Run the entry's calling-thread steps up to its next threaded one (submitted);
        True when it is done."""
        i, k, v = entry
        if k > 0 and steps[k - 1][1]:
            v = v.result()
        while k < len(steps) and not steps[k][1]:
            v = steps[k][0](v)
            k += 1
        if k == len(steps):
            out[i] = v
            return True
        entry[1], entry[2] = k + 1, ex.submit(steps[k][0], v)
        return False

    nxt = 0
    while flight or nxt < len(items):
        while len(flight) < depth and nxt < len(items):
            entry = [nxt, 0, items[nxt]]
            nxt += 1
            if not advance(entry):
                flight.append(entry)
        entry = flight.popleft()
        if not advance(entry):
            flight.append(entry)
    return out


def map_items(fn, items: list, per_thread: int = 1) -> list:
    """[fn(item) for item in items], in order, spread over the threads (``fn`` independent
    per item)."""
    t = threads(len(items), per_thread)
    if t == 1:
        return [fn(i) for i in items]
    return list(_executor(t).map(fn, items))


def concatenate(arrays: list) -> "np.ndarray":
    """``np.concatenate(arrays)`` along the first axis (non-empty list of arrays of one
    dtype and row shape), the copies (and the output's first page touches) shared out to
    the threads."""
    import numpy as np
    sizes = [len(a) for a in arrays]
    ends = np.cumsum(sizes)
    out = np.empty((int(ends[-1]),) + arrays[0].shape[1:], arrays[0].dtype)

    def work(start: int, stop: int) -> None:
        for i in range(start, stop):
            out[ends[i] - sizes[i]:ends[i]] = arrays[i]

    run_shares(len(arrays), 1, work)
    return out
