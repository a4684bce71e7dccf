"""Versioned, checksummed table files (.npz written byte-deterministically).

A table is a zip of .npy members plus ``meta.json``; the metadata carries the format
version and a SHA-256 over every array (name, dtype, shape, bytes), checked at load.
:func:`table_array` checks one array's dtype, shape and values for the table's readers.

:func:`load_table_mapped` keeps an uncompressed copy of a table's members in the cache
(``trihex.cache``) and memory-maps it: the first load streams each member from the zip into
its entry (checksummed on the way), later loads only check the entries' CRCs.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from trihex.cache import CacheWriter, cache_dir, cache_load, cache_store
from trihex.errors import TrihexError
from trihex.fileio import publish
from trihex.resources import table_names, tables_dir

FORMAT_VERSION = 1
_EPOCH = (1980, 1, 1, 0, 0, 0)
_FIX = "rebuild it with 'trihex build' or restore it with 'git checkout tables/'"
#: dtype kinds of :func:`table_array`: the numpy kinds each accepts, and its name.
_KINDS = {"i": ("iu", "an integer"), "f": ("f", "a float"), "c": ("c", "a complex")}


class TableError(TrihexError):
    """A table file is missing, unreadable, corrupt or of the wrong version."""


def _c_array(a) -> np.ndarray:
    a = np.asarray(a)
    return a if a.flags.c_contiguous else a.copy(order="C")


def content_checksum(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over the arrays in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = _c_array(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_table(path: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict) -> str:
    """Write arrays + metadata atomically (temp file, then rename); returns the checksum."""
    path = Path(path)
    if path.is_dir():
        raise TableError(f"output {path} is a directory; give a .npz file name")
    meta = dict(meta, format_version=FORMAT_VERSION, checksum=content_checksum(arrays))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w") as zf:
            for name in sorted(arrays):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, _c_array(arrays[name]),
                                          allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue())
            info = zipfile.ZipInfo("meta.json", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, json.dumps(meta, sort_keys=True, indent=1))
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return meta["checksum"]


def _not_found(path: Path) -> str:
    """Message for a missing table: the installed names for a name, else the fix."""
    if path.parent.resolve() == tables_dir().resolve():
        return (f"table '{path.stem}' not found in {path.parent}; available tables: "
                f"{', '.join(table_names())} (or give the path of a .npz file)")
    return f"table file {path} not found; {_FIX}"


def _check_path(path: Path) -> None:
    if path.is_dir():
        raise TableError(f"table {path} is a directory; give a table name or a .npz file")
    if not path.is_file():
        raise TableError(_not_found(path))


def _check_meta(path: Path, meta: dict, kind: str | None) -> None:
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise TableError(f"table file {path} has format version {version}, this trihex reads "
                         f"version {FORMAT_VERSION}; {_FIX}")
    if kind is not None and meta.get("kind") != kind:
        raise TableError(f"table file {path} is a '{meta.get('kind')}' table, expected '{kind}'; "
                         f"give a {kind} table")


def read_meta(path: str | os.PathLike, kind: str | None = None) -> dict:
    """A table's metadata (meta.json only, no member is read), its format version and kind
    checked: enough to name a table's content by its checksum (cache keys)."""
    path = Path(path)
    _check_path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {_FIX}") from None
    _check_meta(path, meta, kind)
    return meta


def read_member(path: str | os.PathLike, name: str) -> np.ndarray | None:
    """One array of a table file, read alone (its zip CRC-32 checked, not the table's
    SHA-256: for files whose members are independent records); None if it is absent."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            if f"{name}.npy" not in zf.namelist():
                return None
            data = zf.read(f"{name}.npy")
        return np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, zlib.error) as exc:
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {_FIX}") from None


def load_table_mapped(path: str | os.PathLike, kind: str | None = None
                      ) -> tuple[dict[str, np.ndarray], dict, bool]:
    """:func:`load_table` through the cache: (arrays, meta, from_cache).

    Once a table has been read and verified in full, its members are kept uncompressed in
    the cache (keyed by the table's checksum), and later loads memory-map them after
    checking each entry's CRC: only meta.json is read from the zip, and only the pages a
    caller touches become resident. Without usable entries the members are streamed from
    the zip into new entries (:func:`_stream_to_cache`, verified against the table's
    checksum before they are published) and mapped from there; with the cache off or
    unwritable this is ``load_table`` (arrays in memory).
    """
    path = Path(path)
    _check_path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            names = sorted(n[:-4] for n in zf.namelist() if n.endswith(".npy"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {_FIX}") from None
    _check_meta(path, meta, kind)
    checksum = meta.get("checksum")
    if cache_dir() is not None and isinstance(checksum, str):
        arrays = {}
        for name in names:
            a = cache_load("member", {"table_checksum": checksum, "member": name}, mmap=True)
            if a is None:
                break
            arrays[name] = a
        else:
            return arrays, meta, True
        arrays = _stream_to_cache(path, names, checksum)
        if arrays is not None:
            return arrays, meta, False
    arrays, meta = load_table(path, kind)
    if isinstance(checksum, str):
        for name, a in arrays.items():
            cache_store("member", {"table_checksum": checksum, "member": name}, a)
    return arrays, meta, False


def release_pages(arrays: dict[str, np.ndarray]) -> None:
    """Drop this process's resident pages of the memory-mapped members among ``arrays``
    (read-only file maps: a later touch reads them again from the OS page cache), e.g.
    after a check that read every element once. Other arrays are left alone."""
    import mmap
    advice = getattr(mmap, "MADV_DONTNEED", None)
    for a in arrays.values():
        m = getattr(a, "_mmap", None) if isinstance(a, np.memmap) else None
        if advice is not None and m is not None:
            try:
                m.madvise(advice)
            except (OSError, ValueError):
                pass


_STREAM_CHUNK = 1 << 22


def _stream_to_cache(path: Path, names: list[str], checksum: str
                     ) -> dict[str, np.ndarray] | None:
    """Decompress every member straight into its cache entry, the table's SHA-256 (the
    order and bytes of :func:`content_checksum`) computed as the bytes go by; the entries
    are published only when it matches, then memory-mapped. No member is ever held whole
    in memory. None (nothing published) when a member is not a plain C-order array or the
    cache cannot be written: the caller reads the table in memory then."""
    h = hashlib.sha256()
    writers = []
    try:
        with zipfile.ZipFile(path) as zf:
            for name in names:
                with zf.open(f"{name}.npy") as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        return None
                    if dtype.hasobject or (fortran and len(shape) > 1):
                        return None
                    w = CacheWriter.open("member", {"table_checksum": checksum, "member": name},
                                         dtype, shape)
                    if w is None or w.fh is None:
                        return None
                    writers.append(w)
                    h.update(f"{name}|{dtype.str}|{shape}|".encode())
                    while chunk := fh.read(_STREAM_CHUNK):
                        h.update(chunk)
                        w.write(chunk)
                    if w.fh is None:                        # a write failed
                        return None
                    expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                    if w.size != expected:
                        raise ValueError(f"member {name} holds {w.size} bytes, expected "
                                         f"{expected}")
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {_FIX}") from None
    finally:
        if len(writers) < len(names) or h.hexdigest() != checksum:
            for w in writers:
                w.abort()
    if h.hexdigest() != checksum:
        raise TableError(f"table file {path} fails its checksum (corrupt); {_FIX}")
    if any(w.commit() is None for w in writers):
        return None
    arrays = {}
    for name in names:
        a = cache_load("member", {"table_checksum": checksum, "member": name}, mmap=True)
        if a is None:
            return None
        arrays[name] = a
    return arrays


def load_table(path: str | os.PathLike, kind: str | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Read and verify a table file; raises TableError with the file name and the fix."""
    path = Path(path)
    _check_path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            arrays = {}
            for name in zf.namelist():
                if name.endswith(".npy"):
                    with zf.open(name) as fh:
                        arrays[name[:-4]] = np.lib.format.read_array(
                            io.BytesIO(fh.read()), allow_pickle=False)
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {_FIX}") from None
    _check_meta(path, meta, kind)
    if content_checksum(arrays) != meta.get("checksum"):
        raise TableError(f"table file {path} fails its checksum (corrupt); {_FIX}")
    return arrays, meta


def _shape_text(shape: tuple) -> str:
    """A shape as numpy prints it; named (free) sizes appear as their names."""
    return "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"


def table_array(path: str | os.PathLike, arrays: dict[str, np.ndarray], name: str,
                shape: tuple[int | str, ...], kind: str, fix: str, below: int | None = None,
                layout: str | None = None, values: bool = True) -> np.ndarray:
    """The array ``name`` of a loaded table, checked; a TableError names file, array and fix.

    ``shape`` holds sizes, or names for sizes that are free; ``kind`` is 'i' (integer), 'f'
    (float) or 'c' (complex). Float and complex values must be finite; integer values must
    lie in [0, below) when ``below`` is given (``values=False`` skips these two checks, for
    arrays already checked: they read every element). ``layout`` describes the axes in the
    message.
    """
    if name not in arrays:
        raise TableError(f"table file {path} lacks the array '{name}'; {fix}")
    a = arrays[name]
    kinds, what = _KINDS[kind]
    if a.dtype.kind not in kinds:
        raise TableError(f"table file {path}: array '{name}' has dtype {a.dtype}, expected "
                         f"{what} array; {fix}")
    if a.ndim != len(shape) or any(isinstance(e, int) and e != f for e, f in zip(shape, a.shape)):
        axes = f" ({layout})" if layout else ""
        raise TableError(f"table file {path}: array '{name}' has shape {a.shape}, expected "
                         f"{_shape_text(shape)}{axes}; {fix}")
    if not values:
        return a
    if kind != "i" and not np.isfinite(a).all():
        raise TableError(f"table file {path}: array '{name}' holds {int((~np.isfinite(a)).sum())} "
                         f"NaN or infinite values; {fix}")
    if below is not None and a.size and (a.min() < 0 or a.max() >= below):
        raise TableError(f"table file {path}: array '{name}' holds values outside [0, {below}) "
                         f"(found {a.min()} .. {a.max()}); {fix}")
    return a
