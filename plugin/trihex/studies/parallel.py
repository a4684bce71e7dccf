"""Where the pixel study's renders run: this process, or Dask (dask.distributed).

``InProcess`` runs the work units in order in this process, as the study always did, and
never imports Dask. ``DaskBackend`` runs them on a local cluster of ``workers`` processes,
each with its share of the cores for Dr.Jit's thread pool, or on an existing cluster by its
scheduler's address (there, each worker gets the cores of its host divided by the workers
on that host). Both hand back results as they finish; the study's numbers do not depend on
the backend, since every unit loads its scene afresh and renders with a fixed seed.
"""
from __future__ import annotations

import os
from collections import Counter
from typing import Callable, Iterable, Iterator

from trihex.errors import TrihexError


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                       # not Linux
        return os.cpu_count() or 1


class InProcess:
    """Every unit in this process, in order."""
    description = "in-process"
    threads: int | None = None

    def share(self, obj):
        return obj

    def run(self, fn: Callable, items: Iterable[tuple]) -> Iterator[tuple[int, object]]:
        """(index, result) of ``fn(*item)`` for each item (a tuple of arguments, which may
        hold what ``share`` returned), as each finishes."""
        for i, item in enumerate(items):
            yield i, fn(*item)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DaskBackend(InProcess):
    """Units as Dask tasks: a LocalCluster of ``workers`` processes, or ``scheduler``."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError:
            raise TrihexError("--workers and --scheduler need Dask: pip install "
                              "'dask[distributed]' (or pip install -e .[dev])") from None
        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise TrihexError(f"cannot connect to the Dask scheduler {scheduler} "
                                  f"({exc})") from None
            self.description = f"Dask scheduler {scheduler}"
        else:
            share = max(1, cores() // workers)
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                        processes=True, dashboard_address=None,
                                        silence_logs=logging.ERROR, memory_limit=0,
                                        env={"DRJIT_NUM_THREADS": str(share)})
            self.client = Client(self.cluster)
            self.description = f"local Dask cluster, {workers} workers x {share} threads"
        self.threads = self._share_cores()

    def _share_cores(self) -> int | None:
        """Give each worker the cores of its host / the workers on that host (Dr.Jit)."""
        from trihex.studies.cells import set_threads
        if "n_workers" in _params(self.client.scheduler_info):
            info = self.client.scheduler_info(n_workers=-1)["workers"]
        else:
            info = self.client.scheduler_info()["workers"]
        if not info:
            raise TrihexError(f"{self.description} has no workers")
        per_host = Counter(w.get("host") for w in info.values())
        n_cores = self.client.run(cores)
        shares = {addr: max(1, n_cores.get(addr, 1) // per_host[w.get("host")])
                  for addr, w in info.items()}
        for addr, n in shares.items():
            self.client.run(set_threads, n, workers=[addr])
        return min(shares.values())

    def share(self, obj):
        return self.client.scatter(obj, broadcast=True)

    def run(self, fn: Callable, items: Iterable[tuple]) -> Iterator[tuple[int, object]]:
        from distributed import as_completed
        futures = {self.client.submit(fn, *item, pure=False): i
                   for i, item in enumerate(items)}
        try:
            for fut in as_completed(list(futures)):
                yield futures[fut], fut.result()
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def _params(fn) -> tuple:
    import inspect
    try:
        return tuple(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        return ()


def backend(workers: int | None = None, scheduler: str | None = None) -> InProcess:
    """The backend the options ask for (no Dask import without them)."""
    if workers is None and scheduler is None:
        return InProcess()
    return DaskBackend(workers=workers, scheduler=scheduler)
