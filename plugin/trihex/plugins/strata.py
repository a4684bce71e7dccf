"""Stratified samples of a per-lane set size, in the render kernel (Dr.Jit).

When every pixel holds its own number of samples n_q (``trihex_adaptive``'s film points),
the dimensions after the film position need a stratified set of exactly n_q points per
pixel and dimension, with n_q a per-lane value. Mitsuba's ``permute_kensler`` takes one size
per call, so :func:`permute` is Kensler's hashed permutation (2013, "Correlated
Multi-Jittered Sampling", Sec. 3) written with a per-lane size, cycle walking in a
``dr.while_loop``.

* ``sample_1d(rank, n, key)``: stratum ``permute(rank)`` of n, jittered: exactly one point
  per 1/n stratum.
* ``sample_2d(rank, n, key)``: point ``permute(rank)`` of the pixel's first n points of the
  (0, 2)-sequence (van der Corput, Sobol'), XOR-scrambled per pixel and dimension (as
  Mitsuba's ``ldsampler``): a (0, m, 2)-net when n = 2^m, near-stratified in both
  projections for any n, and every point uniform on [0, 1)^2 (the scramble is uniform), so
  estimators stay unbiased.

The keys come from the caller's hashes of (pixel, dimension, pass); lanes of one pixel
share them, and their ranks 0 .. n - 1 make the set.
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from trihex.runtime.cmj import TEA_ROUNDS as ROUNDS

_BELOW_ONE = float(1.0 - 2.0 ** -24)


def permute(i: "mi.UInt32", n: "mi.UInt32", key: "mi.UInt32") -> "mi.UInt32":
    """A pseudo-random permutation of 0 .. n - 1 (per lane: ``n`` >= 1 and ``i`` < n may
    differ per lane), chosen by ``key``: Kensler's hash on the next power of two, repeated
    while the value is >= n (cycle walking keeps it a bijection of 0 .. n - 1)."""
    n = dr.maximum(mi.UInt32(n), 1)          # padding lanes of a packet may read 0
    w = n - 1
    for s in (1, 2, 4, 8, 16):
        w |= w >> s

    def body(i):
        i ^= key
        i *= 0xE170893D
        i ^= key >> 16
        i ^= (i & w) >> 4
        i ^= key >> 8
        i *= 0x0929EB3F
        i ^= key >> 23
        i ^= (i & w) >> 1
        i *= 1 | key >> 27
        i *= 0x6935FA69
        i ^= (i & w) >> 11
        i *= 0x74DCB303
        i ^= (i & w) >> 2
        i *= 0x9E501CC3
        i ^= (i & w) >> 2
        i *= 0xC860A3DF
        i &= w
        i ^= i >> 5
        return (i,)

    i = body(mi.UInt32(i))[0]
    i = dr.while_loop((i,), lambda i: i >= n, body, labels=("i",),
                      label="trihex_permute")[0]
    return (i + key) % n


def sample_1d(rank: "mi.UInt32", n: "mi.UInt32", key: "mi.UInt32") -> "mi.Float":
    """Stratum ``permute(rank, n, key)`` of n, jittered uniformly inside it."""
    j = permute(rank, n, key)
    jitter = mi.sample_tea_float32(key, rank + 0x51ED27, ROUNDS)
    return dr.minimum((mi.Float(j) + jitter) / mi.Float(n), _BELOW_ONE)


#: Sobol's second-dimension direction numbers v_b (v_0 = 2^31, v_{b+1} = v_b ^ (v_b >> 1)),
#: for indices below 2^20 (a pixel's count is far smaller).
_SOBOL2 = [1 << 31]
for _ in range(19):
    _SOBOL2.append(_SOBOL2[-1] ^ (_SOBOL2[-1] >> 1))


def _to_unit(bits: "mi.UInt32") -> "mi.Float":
    return dr.minimum(mi.Float(bits >> 8) * 2.0 ** -24, _BELOW_ONE)


def sample_2d(rank: "mi.UInt32", n: "mi.UInt32", key: "mi.UInt32") -> "mi.Point2f":
    """Point ``permute(rank, n, key)`` of the XOR-scrambled (0, 2)-sequence's first n: the
    van der Corput (bit-reversed) and Sobol' coordinates of the index, in Dr.Jit operations
    (Mitsuba's ``radical_inverse_2`` / ``sobol_2`` through its ``mi`` alias keep the variant
    they were first looked up in: a scalar test before an LLVM render broke them)."""
    j = permute(rank, n, key)
    s0, s1 = mi.sample_tea_32(key, mi.UInt32(0x2545F491))
    y = mi.UInt32(s1)
    for b, v in enumerate(_SOBOL2):
        y ^= dr.select((j & (1 << b)) != 0, mi.UInt32(v), mi.UInt32(0))
    return mi.Point2f(_to_unit(dr.brev(j) ^ s0), _to_unit(y))
