"""Offset lookup tables D[r, id] (paper Sec. 4.1): offsets from child centroids.

A LUT table (kind "lut") holds ``offsets`` (K, 37, 36, 2): for prototype row k, child slot
i and rank column r (the parent keeps children 0..r), a Cartesian displacement in
child-level lattice units from the child's limit centroid (entries with i > r unused).
``key_of_state`` maps each key the runtime propagates to its row: tile types for a
type-keyed table, structural states (with ``state_trans``) for state-keyed ones.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from trihex.tablefile import TableError, load_table
from trihex.runtime.tiling import Tiling, load_tiling
from trihex.resources import resolve_table

COLUMNS = 36


@dataclass(frozen=True)
class Lut:
    """Offsets and (optionally) the structural-state automaton they are keyed by."""
    offsets: np.ndarray                 # (K, 37, 36) complex128
    key_of_state: np.ndarray            # (R,) row of each propagated key
    state_trans: np.ndarray | None      # (R, 37) or None (keys are tile types)
    root_state: np.ndarray | None       # (n_root_types,) state of each root type
    tiling: Tiling
    meta: dict
    row_type: np.ndarray | None = None  # (K,) tile type of each row, when known

    def position_table(self, rules) -> tuple[np.ndarray, bool]:
        """(table (K, 36, 36) complex per (row, column, slot <= 35), folded).

        Rows are the offset rows, laid out by column so one parent reads 36 contiguous
        values. When every row belongs to one tile type (type-keyed tables, and state-keyed
        ones with ``row_type``) the child positions are folded in (folded = True: one gather
        per parent); otherwise the caller adds them per type.
        """
        cache = self.__dict__.setdefault("_cache", {})
        if "table" not in cache:
            by_col = np.ascontiguousarray(self.offsets[:, :COLUMNS, :].transpose(0, 2, 1))
            row_type = self.row_type
            if row_type is None and self.state_trans is None and np.array_equal(
                    self.key_of_state, np.arange(rules.n_types)):
                row_type = np.arange(rules.n_types)
            if row_type is not None:
                by_col += rules.child_position[row_type][:, None, :COLUMNS]
                cache["folded"] = True
            else:
                cache["folded"] = False
            cache["table"] = by_col
        return cache["table"], cache["folded"]

    @property
    def fixed_orientation(self) -> bool:
        """Anisotropic tables: offsets hold in the lattice frame, so no random rotation."""
        return self.meta.get("report", {}).get("orientation") == "fixed"

    def lookup(self, parent_key: np.ndarray, slot: np.ndarray, column: np.ndarray) -> np.ndarray:
        """Complex offsets (child-level units) for children of parents with these keys."""
        flat = self.key_of_state[parent_key] * (37 * COLUMNS)
        flat += slot * COLUMNS
        flat += column
        return self.offsets.reshape(-1).take(flat)


def raw_lut(tiling: Tiling) -> Lut:
    """A LUT of zero offsets: samples at the tile centroids."""
    n_types = tiling.irregular.n_types
    return Lut(offsets=np.zeros((1, 37, COLUMNS), np.complex128),
               key_of_state=np.zeros(n_types, np.int64), state_trans=None, root_state=None,
               tiling=tiling, meta={"target": "centroids", "keying": "none"})


def unpack_offsets(packed: np.ndarray) -> np.ndarray:
    """(K, 666, ...) entries slot <= r, column-major -> (K, 37, 36, ...), zeros elsewhere."""
    out = np.zeros((packed.shape[0], 37, COLUMNS) + packed.shape[2:], packed.dtype)
    start = 0
    for r in range(COLUMNS):
        out[:, :r + 1, r] = packed[:, start:start + r + 1]
        start += r + 1
    return out


@lru_cache(maxsize=8)
def _load(path: str, mtime: float) -> Lut:
    arrays, meta = load_table(path, kind="lut")
    tiling = load_tiling(meta.get("tiling_table", None) and resolve_table(meta["tiling_table"]))
    if meta.get("tiling_checksum") != tiling.meta.get("checksum"):
        raise TableError(f"table file {path} was built for another tiling table "
                         f"(checksum {str(meta.get('tiling_checksum'))[:12]}); rebuild it with "
                         "'trihex build --lut'")
    try:
        if "offsets_packed" in arrays:          # state-keyed tables store slot <= r only
            off = unpack_offsets(arrays["offsets_packed"])
        else:
            off = arrays["offsets"]
        off = off.astype(np.float64)
        offsets = off[..., 0] + 1j * off[..., 1]
        trans = arrays.get("state_trans")
        key = arrays["key_of_state"].astype(np.int64)
        row_type = None
        if "state_type" in arrays:                 # rows of state-keyed tables keep one type
            row_type = np.zeros(len(offsets), np.int64)
            row_type[key] = arrays["state_type"]
        return Lut(offsets=offsets, key_of_state=key,
                   state_trans=None if trans is None else trans.astype(np.int32),  # 3 % faster
                   root_state=None if trans is None else arrays["root_state"].astype(np.int64),
                   tiling=tiling, meta=meta, row_type=row_type)
    except KeyError as exc:
        raise TableError(f"table file {path} lacks the array {exc}; rebuild it") from None


def load_lut(table: str | os.PathLike | None = None) -> Lut:
    """Load (and cache) a LUT table by name ('blue') or path; 'raw' gives centroids."""
    if table == "raw":
        return raw_lut(load_tiling())
    path = resolve_table(table if table is not None else "blue")
    try:
        mtime = path.stat().st_mtime
    except OSError:
        mtime = -1.0
    return _load(str(path), mtime)
