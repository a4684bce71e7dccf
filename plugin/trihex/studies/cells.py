"""The pixel study's units of work, and its append-only cell ledger.

A *cell* is one timed render (scene, sampler, spp, seed) measured against the scene's
reference. ``render_cell`` and ``render_image`` run wherever the backend puts them (this
process or a Dask worker: ``trihex.studies.parallel``); each loads its scene afresh from the
SceneSpec and renders with the seed of the study's formula, so a cell's numbers do not depend
on where, after what, or on how many threads it ran. A process warms up (compiles the
kernels of) a scene and sampler configuration once before its first timed render.

The ledger ``pixel_cells.jsonl`` holds one JSON line per finished cell, keyed by a hash of
everything its numbers depend on. Each line is written whole with one ``write`` and an
``fsync``; a trailing partial line (a run killed mid-write) is ignored and cut off before
the next append, so an interrupted study loses only the cells in flight.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

#: Render seeds are spaced by 2^24 so that the built-in samplers' per-pixel hashes
#: (TEA(key, spp * pixel + seed)) never repeat across seeds (see ``trihex.studies.pixel``).
SEED_STRIDE = 1 << 24
WARMUP_SEED = SEED_STRIDE * 255

_STATE: dict = {"variant": None, "threads": None, "warm": set()}


def cell_seed(k: int) -> int:
    """The render seed of seed index k (the same in every run and on every backend)."""
    return 1 + SEED_STRIDE * int(k)


def setup(variant: str, threads: int | None = None):
    """Activate the variant (and the trihex plugins) once per process; set Dr.Jit's threads."""
    from trihex.studies import render as rd
    if _STATE["variant"] != variant:
        rd.use_variant(variant)
        _STATE["variant"] = variant
    if threads and _STATE["threads"] != threads:
        import drjit as dr
        dr.set_thread_count(int(threads))
        _STATE["threads"] = threads


def set_threads(threads: int) -> int:
    """Dr.Jit's thread-pool size of this process (run on each Dask worker)."""
    import drjit as dr
    dr.set_thread_count(int(threads))
    _STATE["threads"] = int(threads)
    return int(threads)


def _render(scene, spp: int, seed: int) -> tuple[np.ndarray, float]:
    from trihex.studies import render as rd
    return rd.render(scene, spp, seed=seed)


def render_image(task: dict) -> tuple[np.ndarray, int]:
    """(image, the sampler's actual spp) of one untimed render: a reference chunk, a pilot
    or bias render. ``task``: spec, sampler, spp, seed, variant, threads."""
    from trihex.studies import scenefile
    setup(task["variant"], task.get("threads"))
    scene = scenefile.load(task["spec"], task["sampler"], task["spp"])
    actual = int(scene.sensors()[0].sampler().sample_count())
    if actual != task["spp"]:
        return np.zeros(0), actual
    img, _ = _render(scene, task["spp"], task["seed"])
    return img, actual


def render_cell(task: dict, ref: np.ndarray) -> dict:
    """One cell: the MSE and relMSE of a timed render against ``ref``. ``task``: spec, sampler, spp,
    k (seed index), variant, threads, spectrum (also return the error spectrum), image (also
    return the image). A sampler that rounds spp (orthogonal: prime squares) is skipped."""
    from trihex.studies import scenefile
    setup(task["variant"], task.get("threads"))
    spec, spp = task["spec"], task["spp"]
    scene = scenefile.load(spec, task["sampler"], spp)
    actual = int(scene.sensors()[0].sampler().sample_count())
    if actual != spp:
        return {"skip": True, "actual": actual}
    warm = (spec.key, task["sampler"], spp)
    if warm not in _STATE["warm"]:
        _render(scene, spp, WARMUP_SEED)              # kernel compile, not timed
        _STATE["warm"].add(warm)
    img, sec = _render(scene, spp, cell_seed(task["k"]))
    err = img - ref
    out = {"skip": False, "actual": actual, "mse": float(np.mean(err ** 2)),
           "relmse": relmse(img, ref), "seconds": sec}
    counts = getattr(scene.integrator(), "counts", None)       # an adaptive integrator's
    if task.get("image") and counts is not None:
        out["samples"] = (sum(counts) if isinstance(counts, tuple) else counts).astype(
            np.float32)
    if task.get("spectrum"):
        f, p = radial_error_spectrum(err)
        out["spectrum"] = [f.tolist(), [None if not np.isfinite(v) else float(v) for v in p]]
    if task.get("image"):
        out["image"] = img.astype(np.float32)
    return out


def relmse(img: np.ndarray, ref: np.ndarray) -> float:
    """Mean relative squared error (x - ref)^2 / (ref^2 + 0.01) (Rousselle et al. 2011)."""
    from trihex.plugins.allocation import REL_EPS
    return float(np.mean((img - ref) ** 2 / (ref * ref + REL_EPS)))


def radial_error_spectrum(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radially averaged |FFT|^2 of a luminance error image (frequency in cycles/pixel)."""
    from trihex.runtime.density import LUMINANCE
    e = err @ LUMINANCE
    e = e - e.mean()
    p = np.abs(np.fft.fft2(e)) ** 2 / e.size
    fy, fx = np.meshgrid(np.fft.fftfreq(e.shape[0]), np.fft.fftfreq(e.shape[1]), indexing="ij")
    f = np.hypot(fx, fy)
    bins = np.linspace(0, 0.5, 26)
    idx = np.digitize(f.ravel(), bins) - 1
    ok = (idx >= 0) & (idx < len(bins) - 1)
    s = np.bincount(idx[ok], weights=p.ravel()[ok], minlength=len(bins) - 1)
    c = np.bincount(idx[ok], minlength=len(bins) - 1)
    with np.errstate(invalid="ignore"):
        return 0.5 * (bins[1:] + bins[:-1]), s / c


class Ledger:
    """Append-only JSON lines of finished cells (``records``: key -> record)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.records: dict = {}
        self._fd: int | None = None
        self._good = 0                       # bytes up to the last complete line
        if self.path.is_file():
            data = self.path.read_bytes()
            end = data.rfind(b"\n") + 1
            self._good = end
            for line in data[:end].splitlines():
                try:
                    rec = json.loads(line)
                except ValueError:
                    continue                 # a damaged line: that cell is rendered again
                if isinstance(rec, dict) and "key" in rec:
                    self.records[rec["key"]] = rec

    def append(self, record: dict) -> None:
        """Write one complete line (one write, then fsync) and remember it."""
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
            if os.fstat(self._fd).st_size > self._good:
                os.ftruncate(self._fd, self._good)   # drop a partial trailing line
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        os.write(self._fd, line)
        os.fsync(self._fd)
        self.records[record["key"]] = record

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
