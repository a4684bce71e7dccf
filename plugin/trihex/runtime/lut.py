"""Offset lookup tables D[r, id] (paper Sec. 4.1): offsets from child centroids.

A LUT table (kind "lut") holds ``offsets`` (K, 37, 36, 2): for prototype row k, child slot
i and rank column r (the parent keeps children 0..r), a Cartesian displacement in
child-level lattice units from the child's limit centroid (entries with i > r unused).
``key_of_state`` maps each key the runtime propagates to its row: tile types for a
type-keyed table, structural states (with ``state_trans``) for state-keyed ones.

Tables come through the cache (``trihex.tablefile.load_table_mapped``): once verified, a
table's members are memory-mapped, and a state-keyed table keeps its offsets packed
(float16, slot <= column): samplers gather the entries they read
(:meth:`Lut.positions`, :meth:`Lut.lookup`), uniform sets read the two columns they use
from a small folded table (:meth:`Lut.column_table`, 7 MB for the default table), and the
unpacked complex ``offsets`` (K x 37 x 36 x 16 bytes, 136 MB for the default table) and the
full position table are built only when asked for.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from trihex.cache import cache_load, cache_store
from trihex.tablefile import (TableError, load_table_mapped, read_meta, release_pages,
                              table_array)
from trihex.runtime.tiling import Tiling, load_tiling
from trihex.resources import resolve_table

COLUMNS = 36
SLOTS = 37
PACKED = COLUMNS * (COLUMNS + 1) // 2       # entries slot <= r of one row
_FIX = "rebuild it with 'trihex build lut'"


@dataclass(frozen=True)
class Lut:
    """Offsets and (optionally) the structural-state automaton they are keyed by.

    ``offsets=None`` with ``packed`` given: ``offsets`` is unpacked from ``packed`` on first
    access (samplers read ``packed`` directly).
    """
    offsets: np.ndarray                 # (K, 37, 36) complex128
    key_of_state: np.ndarray            # (R,) row of each propagated key
    state_trans: np.ndarray | None      # (R, 37) or None (keys are tile types)
    root_state: np.ndarray | None       # (n_root_types,) state of each root type
    tiling: Tiling
    meta: dict
    row_type: np.ndarray | None = None  # (K,) tile type of each row, when known
    packed: np.ndarray | None = None    # (K, 666, 2) float16 entries slot <= column

    def __post_init__(self):
        if self.offsets is None:
            if self.packed is None or self.row_type is None:
                raise ValueError("a Lut needs offsets, or packed offsets and row types")
            object.__delattr__(self, "offsets")          # built by __getattr__ when read

    def __getattr__(self, name):
        if name == "offsets":
            off = _complex(unpack_offsets(self.packed))
            object.__setattr__(self, "offsets", off)
            return off
        raise AttributeError(f"'Lut' object has no attribute '{name}'")

    @property
    def _lazy(self) -> bool:
        """Offsets still packed: read entries from ``packed``."""
        return "offsets" not in self.__dict__

    def position_table(self, rules) -> tuple[np.ndarray, bool]:
        """(table (K, 36, 36) complex per (row, column, slot <= 35), folded).

        Rows are the offset rows, laid out by column so one parent reads 36 contiguous
        values. When every row belongs to one tile type (type-keyed tables, and state-keyed
        ones with ``row_type``) the child positions are folded in (folded = True: one gather
        per parent); otherwise the caller adds them per type.
        """
        cache = self.__dict__.setdefault("_cache", {})
        if "table" not in cache and self._lazy:      # from the packed entries, row by row
            by_col = np.zeros((len(self.packed), COLUMNS, COLUMNS), np.complex128)
            start = 0
            for r in range(COLUMNS):
                by_col[:, r, :r + 1] = _complex(self.packed[:, start:start + r + 1])
                start += r + 1
            by_col += rules.child_position[self.row_type][:, None, :COLUMNS]
            cache["table"], cache["folded"] = by_col, True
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

    def column_table(self, rules, lo: int, hi: int) -> np.ndarray | None:
        """Columns lo..hi-1 of the folded :meth:`position_table` ((K, hi - lo, 36) complex,
        the same values), built from the packed offsets without the full table when the
        offsets are packed (cached); None when the table is not folded. Uniform sets read
        two columns only, and a 7 MB table gathers much faster than the 133 MB one."""
        cache = self.__dict__.setdefault("_cache", {})
        key = ("columns", lo, hi)
        if key not in cache:
            if self._lazy and "table" not in cache:
                sub = np.zeros((len(self.packed), hi - lo, COLUMNS), np.complex128)
                for r in range(lo, hi):
                    start = r * (r + 1) // 2
                    sub[:, r - lo, :r + 1] = _complex(self.packed[:, start:start + r + 1])
                sub += rules.child_position[self.row_type][:, None, :COLUMNS]
                cache[key] = sub
            else:
                table, folded = self.position_table(rules)
                cache[key] = np.ascontiguousarray(table[:, lo:hi]) if folded else None
        return cache[key]

    def positions(self, rules, rows: np.ndarray, column: np.ndarray, types: np.ndarray
                  ) -> np.ndarray:
        """(P, 36) complex child positions + offsets (child-level units, relative to the
        parent's alpha * anchor) of parents of tile types ``types`` with offset rows
        ``rows``, read in column ``column``, slots 0..35. A fresh array."""
        cache = self.__dict__.setdefault("_cache", {})
        if self._lazy and "table" not in cache and len(rows) * 4 > len(self.packed) * COLUMNS:
            self.position_table(rules)   # large calls touch most rows: one gather is faster
        if self._lazy and "table" not in cache:
            slots = np.arange(COLUMNS)
            invalid = slots > column[:, None]
            idx = (rows * PACKED + column * (column + 1) // 2)[:, None] + slots
            np.copyto(idx, 0, where=invalid)
            # one 4-byte gather per entry (its float16 pair), cast into the output, then
            # (offset or 0) + child position per component
            pairs = self._packed_pairs().take(idx).view(np.float16)
            zz = np.empty(idx.shape, np.complex128)
            np.copyto(zz.view(np.float64), pairs)
            np.copyto(zz, 0, where=invalid)
            zz += rules.child_position[:, :COLUMNS].take(self.row_type[rows], axis=0)
            return zz
        table, folded = self.position_table(rules)
        zz = table[rows, column]
        if not folded:
            zz += rules.child_position[types, :COLUMNS]
        return zz

    def position_bound(self, rules) -> float:
        """An upper bound of |child position + offset| over every entry of slots 0..35
        (child-level units, relative to the parent's alpha * anchor): the largest over slots
        of max |child position| + max |offset|, with slack for rounding (cached)."""
        cache = self.__dict__.setdefault("_cache", {})
        if "bound" not in cache:
            off = np.zeros(SLOTS)
            if self._lazy and len(self.packed):
                # per entry, the largest |x| and |y| over rows (float16 bits without the sign
                # order like the magnitudes): sqrt(x^2 + y^2) bounds every row's offset
                bits = np.asarray(self.packed).view(np.uint16) & np.uint16(0x7FFF)
                mx = bits.max(axis=0).view(np.float16).astype(np.float64)   # (666, 2)
                mod = np.sqrt(np.square(mx).sum(axis=-1))
                slot_of = np.concatenate([np.arange(r + 1) for r in range(COLUMNS)])
                np.maximum.at(off, slot_of, mod)
            elif self.offsets.size:
                off = np.abs(self.offsets).max(axis=(0, 2))
            cp = np.abs(rules.child_position).max(axis=0)
            cache["bound"] = float((cp + off)[:COLUMNS].max()) * (1 + 1e-6) + 1e-9
        return cache["bound"]

    def _packed_pairs(self) -> np.ndarray:
        """``packed`` as one uint32 per entry (its float16 (x, y) pair), a plain ndarray."""
        cache = self.__dict__.setdefault("_cache", {})
        if "pairs" not in cache:
            p = np.ascontiguousarray(np.asarray(self.packed))
            cache["pairs"] = p.reshape(-1, 2).view(np.uint32).reshape(-1)
        return cache["pairs"]

    def release_pages(self) -> None:
        """Hand back the resident pages of this table's memory-mapped members (a build read
        many of them once; later reads fault them in again from the OS page cache)."""
        release_pages(self.__dict__.get("_mapped", {}))

    @property
    def fixed_orientation(self) -> bool:
        """Anisotropic tables: offsets hold in the lattice frame, so no random rotation."""
        return self.meta.get("report", {}).get("orientation") == "fixed"

    def lookup(self, parent_key: np.ndarray, slot: np.ndarray, column: np.ndarray) -> np.ndarray:
        """Complex offsets (child-level units) for children of parents with these keys."""
        if self._lazy:
            column = np.asarray(column)
            slot = np.asarray(slot)
            idx = self.key_of_state[parent_key] * PACKED
            idx += column * (column + 1) // 2
            idx += slot
            return self._from_packed(idx, slot > column)
        flat = self.key_of_state[parent_key] * (37 * COLUMNS)
        flat += slot * COLUMNS
        flat += column
        return self.offsets.reshape(-1).take(flat)

    def lookup_children(self, parent_key: np.ndarray, column: np.ndarray, parent: np.ndarray,
                        slot: np.ndarray) -> np.ndarray:
        """``lookup(parent_key[parent], slot, column[parent])``, with the per-parent part
        of the index computed once per parent (``parent_key``, ``column`` per parent;
        ``parent``, ``slot`` per child)."""
        if not self._lazy:
            return self.lookup(parent_key.take(parent), slot, column.take(parent))
        base = self.key_of_state[parent_key] * PACKED
        base += column * (column + 1) // 2
        idx = base.take(parent)
        idx += slot
        return self._from_packed(idx, slot > column.take(parent))

    def _from_packed(self, idx: np.ndarray, invalid: np.ndarray) -> np.ndarray:
        """Complex offsets of packed entries ``idx`` (0 where ``invalid``: a slot past the
        column): one 4-byte gather per entry (its float16 pair), cast into the output."""
        any_invalid = bool(invalid.any())
        if any_invalid:
            idx[invalid] = 0
        pairs = self._packed_pairs().take(idx).view(np.float16).reshape(idx.shape + (2,))
        out = np.empty(idx.shape, np.complex128)
        np.copyto(out.view(np.float64).reshape(idx.shape + (2,)), pairs)
        if any_invalid:
            out[invalid] = 0.0
        return out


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


def _complex(off: np.ndarray) -> np.ndarray:
    off = off.astype(np.float64)
    return off[..., 0] + 1j * off[..., 1]


def _offsets(path: str, arrays: dict[str, np.ndarray], rows: int | str, values: bool = True
             ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(complex offsets (K, 37, 36), None) of a LUT table from ``offsets``, or (None, packed
    (K, 666, 2)) from ``offsets_packed``.

    ``rows`` is the row count (the tiling's type count) or, when free, its name.
    """
    what = "tile types" if isinstance(rows, int) else rows
    if "offsets_packed" in arrays:              # state-keyed tables store slot <= r only
        return None, table_array(path, arrays, "offsets_packed", (rows, PACKED, 2), "f", _FIX,
                                 layout=f"{what} x entries slot <= column x 2", values=values)
    off = table_array(path, arrays, "offsets", (rows, SLOTS, COLUMNS, 2), "f", _FIX,
                      layout=f"{what} x slots x columns x 2", values=values)
    return _complex(off), None


def _state_arrays(path: str, arrays: dict[str, np.ndarray], rows: int, n_types: int,
                  values: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(key_of_state, state_trans, root_state, row_type) of a state-keyed table, checked."""
    key = table_array(path, arrays, "key_of_state", ("states",), "i", _FIX, below=rows,
                      values=values)
    n_states = len(key)
    trans = table_array(path, arrays, "state_trans", (n_states, SLOTS), "i", _FIX,
                        below=n_states, values=values)
    root = table_array(path, arrays, "root_state", ("roots",), "i", _FIX, below=n_states,
                       values=values)
    state_type = table_array(path, arrays, "state_type", (n_states,), "i", _FIX, below=n_types,
                             values=values)
    row_type = np.zeros(rows, np.int64)         # rows of state-keyed tables keep one type
    row_type[key] = state_type
    key = key if key.dtype == np.int64 else key.astype(np.int64)
    trans = trans if trans.dtype == np.int32 else trans.astype(np.int32)    # int32: 3 % faster
    return key, trans, root.astype(np.int64), row_type


#: Version of the checks a table passes at load (a cached "checked" mark names it).
_CHECKS = 1


@lru_cache(maxsize=8)
def _load(path: str, mtime: float) -> Lut:
    arrays, meta, cached = load_table_mapped(path, kind="lut")
    mapped = dict(arrays)
    # plain ndarray views of the memory maps (same pages): numpy's memmap subclass makes
    # every gather from them about 3x slower
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    tiling = load_tiling(meta.get("tiling_table", None) and resolve_table(meta["tiling_table"]))
    if meta.get("tiling_checksum") != tiling.meta.get("checksum"):
        raise TableError(f"table file {path} was built for another tiling table "
                         f"(checksum {str(meta.get('tiling_checksum'))[:12]}); {_FIX}")
    mark = {"table_checksum": meta.get("checksum"), "tiling_checksum": meta.get("tiling_checksum"),
            "checks": _CHECKS}
    # value checks read every element; a table whose members come from the cache was
    # checked when they were stored (the mark), so only shapes and dtypes are checked then
    values = not (cached and cache_load("lut-checked", mark) is not None)
    n_types = tiling.irregular.n_types
    if "state_trans" not in arrays:             # type-keyed: one row per tile type
        offsets, _ = _offsets(path, arrays, n_types, values)
        key = table_array(path, arrays, "key_of_state", (n_types,), "i", _FIX, below=n_types,
                          values=values)
        lut = Lut(offsets=offsets, key_of_state=key.astype(np.int64), state_trans=None,
                  root_state=None, tiling=tiling, meta=meta)
    else:
        offsets, packed = _offsets(path, arrays, "rows", values)
        rows = len(offsets if packed is None else packed)
        key, trans, root, row_type = _state_arrays(path, arrays, rows, n_types, values)
        lut = Lut(offsets=offsets, key_of_state=key, state_trans=trans, root_state=root,
                  tiling=tiling, meta=meta, row_type=row_type, packed=packed)
    lut.__dict__["_mapped"] = mapped
    if values:
        cache_store("lut-checked", mark, np.zeros(0, np.uint8))
        lut.release_pages()          # the checks touched every page; samplers touch few
    return lut


def load_lut(table: str | os.PathLike | None = None) -> Lut:
    """Load (and cache) a LUT table by name ('blue') or path; 'raw' gives centroids."""
    if table == "raw":
        return raw_lut(load_tiling())
    return _load(*_cache_key(table))


def _cache_key(table: str | os.PathLike | None) -> tuple[str, float]:
    """(path, modification time) of a table name or path: what the loaders cache by."""
    path = resolve_table(table if table is not None else "blue")
    try:
        mtime = path.stat().st_mtime
    except OSError:
        mtime = -1.0
    return str(path), mtime


@lru_cache(maxsize=32)
def _identity(path: str, mtime: float) -> tuple[str | None, str | None]:
    meta = read_meta(path, kind="lut")
    return meta.get("checksum"), meta.get("tiling_checksum")


def lut_identity(table: str | os.PathLike | None = None) -> tuple[str | None, str | None]:
    """(table checksum, tiling checksum) of a LUT table from its metadata alone (no member
    is read): what names the table's content in cache keys. A missing file or one that is
    no LUT table raises the TableError ``load_lut`` would."""
    if table == "raw":
        lut = raw_lut(load_tiling())
        return lut.meta.get("checksum"), lut.tiling.meta.get("checksum")
    return _identity(*_cache_key(table))
