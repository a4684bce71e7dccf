"""The ``trihex`` sampler's bank: per-pixel trihex point sets, chosen for the torus.

Each set has exactly spp points (``trihex.runtime.uniform``); the sampler wraps every set
around the unit torus with a Cranley-Patterson shift, so of ``candidates(spp)`` placements
per kept set the ones with the lowest toroidal edge energy are kept, and by default both 1D
projections are stratified (``latinize``).
"""
from __future__ import annotations

import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np


def toroidal_energy(points: np.ndarray, k_max: int) -> np.ndarray:
    """sum_{0<|k|<=k_max} |S(k)|^2 / (N^2 |k|^3) of point sets (C, N, 2) on the unit torus.

    Under a uniform random toroidal shift, the variance of the N-point mean of f is
    sum_{k != 0} |f_k|^2 |S(k)|^2 / N^2 with S(k) = sum_j exp(2 pi i k.x_j); |k|^-3 is the
    orientation-averaged power of a straight edge, so this is the expected squared error
    on edge integrands up to a constant.

    S is summed over the half-plane kx > 0 or (kx = 0, ky > 0) (S(-k) = conj S(k)) in real
    arithmetic: with cx, sx = cos, sin(2 pi kx x) (angle-addition recurrence over kx) and
    cy, sy likewise for ky >= 0 (y's negative frequencies are conjugates),
    S(kx, +-ky) = (cx.cy -+ sx.sy) + i (sx.cy +- cx.sy), and all four products over the
    points are one batched real matrix product. Energies
    agree with the direct complex sum to a relative 1e-13 or so (test_bank pins the selected
    sets against it).
    """
    m = k_max + 1

    def trig(v: np.ndarray) -> np.ndarray:
        """(C, N) coordinates -> (2m, C, N): cos(2 pi k v) for k = 0..k_max, then the sines,
        by the angle-addition recurrence from k = 1 (error ~ k ulp; contiguous planes)."""
        out = np.empty((2 * m,) + v.shape)
        cos, sin = out[:m], out[m:]
        ph = 2.0 * np.pi * v
        cos[0], sin[0] = 1.0, 0.0
        np.cos(ph, out=cos[1])
        np.sin(ph, out=sin[1])
        c1, s1 = cos[1], sin[1]
        tmp = np.empty_like(ph)
        for j in range(2, m):
            np.multiply(cos[j - 1], c1, out=cos[j])
            cos[j] -= np.multiply(sin[j - 1], s1, out=tmp)
            np.multiply(sin[j - 1], c1, out=sin[j])
            sin[j] += np.multiply(cos[j - 1], s1, out=tmp)
        return out

    tx = trig(points[..., 0])
    ty = trig(points[..., 1])
    prod = np.matmul(tx.transpose(1, 0, 2), ty.transpose(1, 2, 0))     # (C, 2m, 2m)
    a, d = prod[:, :m, :m], prod[:, :m, m:]               # cx.cy, cx.sy
    c, b = prod[:, m:, :m], prod[:, m:, m:]               # sx.cy, sx.sy
    w_plus, w_minus = _energy_weights(k_max)
    e = np.einsum("ckl,kl->c", (a - b) ** 2 + (c + d) ** 2, w_plus)
    e += np.einsum("ckl,kl->c", (a + b) ** 2 + (c - d) ** 2, w_minus)
    return e / points.shape[1] ** 2


@lru_cache(maxsize=32)
def _energy_weights(k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """|k|^-3 weights (kx, ky >= 0) of S(kx, ky) and S(kx, -ky) over the half-plane."""
    kx = np.arange(0, k_max + 1)[:, None]
    ky = np.arange(0, k_max + 1)[None, :]
    k2 = kx ** 2 + ky ** 2
    w = np.where(k2 <= k_max ** 2, np.maximum(k2, 1) ** -1.5, 0.0)
    w_plus = np.where((ky > 0) | (kx > 0), w, 0.0)       # (kx, ky): ky > 0, or ky = 0 < kx
    w_minus = np.where((ky > 0) & (kx > 0), w, 0.0)      # (kx, -ky): kx > 0 < ky
    return w_plus, w_minus


def lowest_energy(cand: np.ndarray, sets: int, k_max: int) -> np.ndarray:
    """Sorted indices of the ``sets`` candidates (C, N, 2) of lowest toroidal energy, ties
    to the lower index: the selection of :func:`toroidal_energy_complex` (the bank's
    definition, its rounding included), found with the faster :func:`toroidal_energy`.

    The two energies differ by ~1e-15 relative, so only candidates within a band of 1e-10
    around the threshold (the sets-th smallest energy) can rank differently; the complex
    form decides among those. Many candidates share the band only for sets with
    mathematically equal energies (mirror images, repeated latinized sets at tiny spp).
    """
    batch = max(1, (1 << 20) // (cand.shape[1] * 4 * (k_max + 1)))
    energy = np.concatenate([toroidal_energy(cand[i:i + batch], k_max)
                             for i in range(0, len(cand), batch)])
    if sets >= len(energy):
        return np.arange(len(energy))
    t = np.partition(energy, sets - 1)[sets - 1]
    w_plus, w_minus = _energy_weights(k_max)
    tol = 1e-10 * t + 1e-12 * k_max * float(w_plus.sum() + w_minus.sum())
    below = np.flatnonzero(energy < t - tol)
    band = np.flatnonzero(np.abs(energy - t) <= tol)
    step = max(1, (1 << 21) // (cand.shape[1] * 3 * k_max))
    exact = np.concatenate([toroidal_energy_complex(cand[band[i:i + step]], k_max)
                            for i in range(0, len(band), step)])
    pick = band[np.argsort(exact, kind="stable")[:sets - len(below)]]
    return np.sort(np.concatenate([below, pick]))


def toroidal_energy_complex(points: np.ndarray, k_max: int) -> np.ndarray:
    """:func:`toroidal_energy` as first written (complex powers over the full ky range, one
    einsum): the reference whose rounding decides near-ties in :func:`lowest_energy`, so
    banks stay those of :data:`BANK_VERSION` 1. Per set, independent of the batch."""
    kx = np.arange(0, k_max + 1)
    ky = np.arange(-k_max, k_max + 1)
    ex = np.exp(2j * np.pi * points[..., 0, None] * kx)                          # (C, N, K+1)
    ey = np.exp(2j * np.pi * points[..., 1, None] * ky)                          # (C, N, 2K+1)
    s = np.abs(np.einsum("cnk,cnl->ckl", ex, ey)) ** 2
    k2 = kx[:, None] ** 2 + ky[None, :] ** 2
    half = (kx[:, None] > 0) | ((kx[:, None] == 0) & (ky[None, :] > 0))
    w = np.where(half & (k2 <= k_max ** 2), np.maximum(k2, 1) ** -1.5, 0.0)
    return (s * w).sum(axis=(1, 2)) / points.shape[1] ** 2


#: Version of the bank's content for a configuration (part of the cache key): bump it
#: whenever the sets a configuration gives change.
BANK_VERSION = 1


@lru_cache(maxsize=8)
def point_bank(table: str, spp: int, sets: int, seed: int, projections: str = "stratified"
               ) -> np.ndarray:
    """(sets, spp, 2) float32 trihex sets in [0,1)^2 (distinct placements; cached).

    ``projections='stratified'`` replaces each coordinate by its rank midpoint
    ((rank + 1/2) / spp): both 1D projections become stratified like multijitter's while
    the 2D arrangement (the order along each axis) is kept; 'trihex' keeps the raw sets.
    The sampler wraps every set around the unit torus (Cranley-Patterson shift), where
    the cut edges of a planar patch meet: of ``candidates(spp)`` x sets placements, the
    sets with the lowest toroidal edge energy are kept.

    Banks come from the process, then from the banks shipped with the tables
    (:func:`shipped_bank`: the default configurations, built offline), then from the disk
    cache (``trihex.cache.cache_dir``), keyed by the table's checksum, the arguments and
    :data:`BANK_VERSION`; else they are built (:func:`build_bank`) and stored there. The
    table's members are read only to build one.
    """
    from trihex.runtime.lut import load_lut, lut_identity
    from trihex.cache import cache_load, cache_store
    from trihex.memory import trim_heap
    table_sum, tiling_sum = lut_identity(table)
    key = {"table_checksum": table_sum, "tiling_checksum": tiling_sum,
           "spp": int(spp), "sets": int(sets), "seed": int(seed),
           "projections": str(projections), "bank_version": BANK_VERSION}
    out = shipped_bank(key)
    if out is None:
        out = cache_load("bank", key)
        if out is None or out.shape != (sets, spp, 2) or out.dtype != np.float32:
            lut = load_lut(table)
            out = build_bank(lut, spp, sets, seed, projections)
            cache_store("bank", key, out)
            lut.release_pages()              # the build read much of the table once
            trim_heap()
    out.setflags(write=False)
    return out


#: Folder (in the tables directory) of the banks shipped with the tables, one file per
#: table (``trihex build banks``).
SHIPPED_DIR = "banks"


def shipped_bank(key: dict) -> np.ndarray | None:
    """The bank of ``key`` (:func:`point_bank`'s cache key) from a shipped bank file whose
    table checksum, tiling checksum, seed, projections and version match, else None (also
    when the member is unreadable: the bank is then built)."""
    from trihex.tablefile import TableError, read_member
    for path, meta in _shipped_files():
        if all(meta.get(k) == key[k] for k in ("table_checksum", "tiling_checksum", "seed",
                                                "projections", "bank_version")):
            try:
                ranks = read_member(path, shipped_name(key["spp"], key["sets"]))
            except TableError:
                return None
            if ranks is not None and ranks.shape == (key["sets"], key["spp"], 2):
                return from_ranks(ranks)
    return None


@lru_cache(maxsize=1)
def _shipped_files() -> tuple[tuple[Path, dict], ...]:
    """(path, meta) of every shipped bank file (its metadata only: a bank is read alone, its
    zip CRC checked, when asked for); unreadable files are skipped."""
    from trihex.resources import tables_dir
    from trihex.tablefile import TableError, read_meta
    out = []
    for path in sorted((tables_dir() / SHIPPED_DIR).glob("*.npz")):
        try:
            out.append((path, read_meta(path, kind="bank")))
        except TableError:
            continue
    return tuple(out)


def shipped_name(spp: int, sets: int) -> str:
    """Member name of a (spp, sets) bank in a shipped bank file."""
    return f"spp{int(spp)}_sets{int(sets)}"


def to_ranks(bank: np.ndarray) -> np.ndarray:
    """A stratified bank (sets, spp, 2) as its coordinate ranks (uint8, or uint16 past 256
    points): the exact inverse of :func:`from_ranks` (a ValueError otherwise)."""
    spp = bank.shape[1]
    ranks = np.rint(bank.astype(np.float64) * spp - 0.5).astype(np.int64)
    if ranks.min() < 0 or ranks.max() >= spp or not np.array_equal(from_ranks(ranks), bank):
        raise ValueError("the bank is not a stratified one (coordinates (rank + 1/2) / spp)")
    return ranks.astype(np.uint8 if spp <= 256 else np.uint16)


def from_ranks(ranks: np.ndarray) -> np.ndarray:
    """The stratified bank of coordinate ranks (sets, spp, 2): float32 (rank + 1/2) / spp,
    rounded as :func:`build_bank` rounds :func:`latinize`'s output."""
    spp = ranks.shape[1]
    out = ((ranks.astype(np.int64) + 0.5) / spp).astype(np.float32)
    np.minimum(out, np.float32(1.0) - np.float32(2.0 ** -24), out=out)
    return out


#: Cap on a bank's points (sets x spp: 32 MiB of float32 pairs).
MAX_BANK_POINTS = 1 << 22


def power_of_two_sets(requested: int, per_set: int, cap: int, plugin: str | None = None
                      ) -> int:
    """Largest power of two <= requested that keeps sets * per_set within ``cap`` points
    (the sampler's bank and the emitter's light pool). With ``plugin`` given, a value that
    differs from ``requested`` is announced with a warning naming the plugin."""
    n = 1 << max(0, int(requested).bit_length() - 1)
    while n > 1 and n * per_set > cap:
        n //= 2
    if plugin is not None and n != requested:
        why = (f"the cap of {cap} points at {per_set} per set" if n * 2 <= requested
               and (n * 2) * per_set > cap else "a power of two")
        warnings.warn(f"[{plugin}] property 'sets' = {requested} adjusted to {n} ({why})",
                      stacklevel=3)
    return n


def film_count_range(spw: int) -> tuple[int, int]:
    """Pixel counts a film set of ``spw`` points per pixel nearly always stays within: its
    counts spread like spw^0.3 (standard deviation 0.45, 0.73, 1.15, 1.7, 2.5 at 1, 4, 16,
    64, 256), and this range is about four of those either side."""
    d = int(np.ceil(1.8 * spw ** 0.3))
    return max(1, spw - d), spw + d


def film_sets(requested: int, largest: int) -> int:
    """Sets per size in film mode's per-pixel banks: a quarter of ``sets``, at least 16 (or
    ``sets``, if fewer): every pixel's set is shifted at random, and a film set needs
    banks of some 5-25 sizes, each built once per configuration and cached."""
    return power_of_two_sets(min(requested, max(16, requested // 4)), largest,
                             MAX_BANK_POINTS)


#: Placements sampled at once when a bank is built (bounds the descent's working set).
BUILD_BLOCK = 256


def build_bank(lut, spp: int, sets: int, seed: int, projections: str = "stratified"
               ) -> np.ndarray:
    """The bank of :func:`point_bank`, built (no cache): all candidate placements are
    sampled together (``sample_uniform_sets``, in blocks of at most :data:`BUILD_BLOCK`
    placements and about 2^18 points: a placement's descent holds a few hundred tiles
    whatever its spp, so small sets are bounded by the placement count)."""
    from trihex.runtime.uniform import sample_uniform_sets
    ss = np.random.SeedSequence([seed, spp, 0x7A1E])
    factor = candidates(spp)
    children = ss.spawn(sets * factor)
    block = max(1, min(BUILD_BLOCK, (1 << 18) // spp))
    cand = np.concatenate([sample_uniform_sets(spp, lut, children[i:i + block])
                           for i in range(0, len(children), block)])
    if projections == "stratified":
        cand = latinize(cand)
    if factor > 1:
        cand = cand[lowest_energy(cand, sets, int(min(16, max(2, 2 * np.sqrt(spp)))))]
    out = cand.astype(np.float32)
    # float32 rounding may map x < 1 to 1.0: keep the half-open square
    np.minimum(out, np.float32(1.0) - np.float32(2.0 ** -24), out=out)
    return out


def latinize(points: np.ndarray) -> np.ndarray:
    """Stratify both 1D projections: coordinate -> (its rank + 1/2) / N, per set and axis."""
    n = points.shape[1]
    ranks = np.argsort(np.argsort(points, axis=1, kind="stable"), axis=1, kind="stable")
    return (ranks + 0.5) / n


def candidates(spp: int) -> int:
    """Placements drawn per kept set (toroidal selection; 1 = none)."""
    return 1 if spp < 2 else 8 if spp <= 256 else 2 if spp <= 1024 else 1
