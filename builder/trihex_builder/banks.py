"""Build the banks shipped with a table: the ``trihex`` sampler's default configurations.

A render whose bank configuration (table, spp, sets, seed 0, stratified projections) is
shipped reads it from ``tables/banks/<table>.npz`` instead of building it at its first
``seed()``. The file holds each bank as its coordinate ranks (``trihex.runtime.bank.to_ranks``,
exact), the same sets :func:`trihex.runtime.bank.build_bank` gives, and is keyed by the
table's and the tiling's checksums: a rebuilt table needs its banks rebuilt (a stale file
is ignored, and its configurations are built at render time again).
"""
from __future__ import annotations

import time
from pathlib import Path

from tqdm import tqdm

from trihex.runtime import bank as bk
from trihex.runtime.lut import load_lut, lut_identity
from trihex.tablefile import save_table

#: Sets of the sampler's default ``sets`` property.
DEFAULT_SETS = 256
#: Pixel counts of film mode are shipped for film_count_range(spw) widened by this much.
FILM_WIDEN = 3


def shipped_configs(max_spp: int, film_max_spw: int, sets: int = DEFAULT_SETS
                    ) -> list[tuple[int, int]]:
    """(spp, sets) of the banks to ship: pixel mode's for every power-of-two spp up to
    ``max_spp``, and film mode's per-pixel banks (``film_sets`` sets) for the pixel counts
    of film sets at every power-of-two spw up to ``film_max_spw``."""
    out = set()
    spp = 1
    while spp <= max_spp:
        out.add((spp, bk.power_of_two_sets(sets, spp, bk.MAX_BANK_POINTS)))
        spp *= 2
    spw = 1
    while spw <= film_max_spw:
        lo, hi = bk.film_count_range(spw)
        lo, hi = max(1, lo - FILM_WIDEN), hi + FILM_WIDEN
        for n in range(lo, hi + 1):
            out.add((n, bk.film_sets(sets, hi)))
        spw *= 2
    return sorted(out)


def build_banks(table: str, out: Path, max_spp: int = 1024, film_max_spw: int = 128,
                progress: bool = True) -> dict:
    """Write the shipped bank file of ``table`` (seed 0, stratified projections)."""
    lut = load_lut(table)
    table_sum, tiling_sum = lut_identity(table)
    configs = shipped_configs(max_spp, film_max_spw)
    arrays, t0 = {}, time.perf_counter()
    for spp, sets in tqdm(configs, desc="banks", disable=not progress, leave=False):
        arrays[bk.shipped_name(spp, sets)] = bk.to_ranks(
            bk.build_bank(lut, spp, sets, 0, "stratified"))
    meta = {"kind": "bank", "table": Path(str(table)).stem, "table_checksum": table_sum,
            "tiling_checksum": tiling_sum, "seed": 0, "projections": "stratified",
            "bank_version": bk.BANK_VERSION, "entries": [list(c) for c in configs]}
    save_table(out, arrays, meta)
    return {"banks": len(configs), "points": int(sum(s * n for s, n in configs)),
            "seconds": round(time.perf_counter() - t0, 1), "table_checksum": table_sum}
