"""The ``trihex`` sampler's bank: per-pixel trihex point sets, chosen for the torus.

Each set has exactly spp points (``trihex.runtime.uniform``); the sampler wraps every set
around the unit torus with a Cranley-Patterson shift, so of ``candidates(spp)`` placements
per kept set the ones with the lowest toroidal edge energy are kept, and by default both 1D
projections are stratified (``latinize``).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np


def toroidal_energy(points: np.ndarray, k_max: int) -> np.ndarray:
    """sum_{0<|k|<=k_max} |S(k)|^2 / (N^2 |k|^3) of point sets (C, N, 2) on the unit torus.

    Under a uniform random toroidal shift, the variance of the N-point mean of f is
    sum_{k != 0} |f_k|^2 |S(k)|^2 / N^2 with S(k) = sum_j exp(2 pi i k.x_j); |k|^-3 is the
    orientation-averaged power of a straight edge, so this is the expected squared error
    on edge integrands up to a constant. S over the half-plane kx >= 0 is one batched
    product of the per-point powers exp(2 pi i x)^kx and exp(2 pi i y)^ky.
    """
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

    Banks are cached in the process and on disk (``trihex.cache.cache_dir``), keyed by
    the table's checksum, the arguments and :data:`BANK_VERSION`.
    """
    from trihex.runtime.lut import load_lut
    from trihex.cache import cache_load, cache_store
    lut = load_lut(table)
    key = {"table_checksum": lut.meta.get("checksum"),
           "tiling_checksum": lut.tiling.meta.get("checksum"),
           "spp": int(spp), "sets": int(sets), "seed": int(seed),
           "projections": str(projections), "bank_version": BANK_VERSION}
    out = cache_load("bank", key)
    if out is not None and out.shape == (sets, spp, 2) and out.dtype == np.float32:
        out.setflags(write=False)
        return out
    out = build_bank(lut, spp, sets, seed, projections)
    cache_store("bank", key, out)
    out.setflags(write=False)
    return out


def build_bank(lut, spp: int, sets: int, seed: int, projections: str = "stratified"
               ) -> np.ndarray:
    """The bank of :func:`point_bank`, built (no cache): all candidate placements are
    sampled together (``sample_uniform_sets``, in blocks of about 2^18 points)."""
    from trihex.runtime.uniform import sample_uniform_sets
    ss = np.random.SeedSequence([seed, spp, 0x7A1E])
    factor = candidates(spp)
    children = ss.spawn(sets * factor)
    block = max(1, (1 << 18) // spp)
    cand = np.concatenate([sample_uniform_sets(spp, lut, children[i:i + block])
                           for i in range(0, len(children), block)])
    if projections == "stratified":
        cand = latinize(cand)
    if factor > 1:
        k_max = int(min(16, max(2, 2 * np.sqrt(spp))))
        batch = max(1, (1 << 21) // (spp * 3 * k_max))
        energy = np.concatenate([toroidal_energy(cand[i:i + batch], k_max)
                                 for i in range(0, len(cand), batch)])
        cand = cand[np.sort(np.argsort(energy, kind="stable")[:sets])]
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
