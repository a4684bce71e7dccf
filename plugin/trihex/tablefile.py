"""Versioned, checksummed table files (.npz written byte-deterministically).

A table is a zip of .npy members plus ``meta.json``; the metadata carries the format
version and a SHA-256 over every array (name, dtype, shape, bytes), checked at load.
:func:`table_array` checks one array's dtype, shape and values for the table's readers.

The derived-data cache lives here too (the lowest layer that reads tables): arrays computed
from a table (the sampler's point banks, a table's members uncompressed for memory mapping)
are stored under :func:`cache_dir`, each entry one file holding its full key, dtype, shape
and a CRC-32 of its bytes. An entry whose key, size or CRC does not match is rebuilt, never
used; entries are written atomically, so concurrent processes at worst both build one.
``$TRIHEX_CACHE_DIR`` moves the cache, ``TRIHEX_CACHE=0`` turns it off.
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


def load_table_mapped(path: str | os.PathLike, kind: str | None = None
                      ) -> tuple[dict[str, np.ndarray], dict, bool]:
    """:func:`load_table` through the cache: (arrays, meta, from_cache).

    Once a table has been read and verified in full, its members are kept uncompressed in
    the cache (keyed by the table's checksum), and later loads memory-map them after
    checking each entry's CRC: only meta.json is read from the zip, and only the pages a
    caller touches become resident. Without a usable cache entry this is ``load_table``
    (arrays in memory) and the members are stored for next time.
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
    arrays, meta = load_table(path, kind)
    if isinstance(checksum, str):
        for name, a in arrays.items():
            cache_store("member", {"table_checksum": checksum, "member": name}, a)
    return arrays, meta, False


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


# ------------------------------------------------------------------------ derived-data cache
#: Version of the cache entry layout (part of every entry's key).
CACHE_VERSION = 1
_MAGIC = b"TRIHEXC1"
_ALIGN = 64
_OFF = ("0", "off", "no", "false")


def cache_dir() -> Path | None:
    """The cache directory, or None when caching is off (``TRIHEX_CACHE=0``).

    ``$TRIHEX_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/trihex``, else
    ``~/.cache/trihex``. The directory is created on the first store.
    """
    if os.environ.get("TRIHEX_CACHE", "1").strip().lower() in _OFF:
        return None
    override = os.environ.get("TRIHEX_CACHE_DIR")
    if override:
        return Path(override)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "trihex"


def _entry_path(root: Path, kind: str, key: dict) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]
    return root / f"{kind}-{digest}.bin"


def _crc(fh, nbytes: int) -> int:
    crc, left = 0, nbytes
    while left > 0:
        chunk = fh.read(min(left, 1 << 22))
        if not chunk:
            return -1
        crc = zlib.crc32(chunk, crc)
        left -= len(chunk)
    return crc


def cache_load(kind: str, key: dict, mmap: bool = False) -> np.ndarray | None:
    """The cached array for (kind, key), or None (cache off, absent, foreign or corrupt).

    The whole entry is read and its CRC checked first; ``mmap=True`` then returns a
    read-only memory map (pages are read as they are touched), else an array in memory.
    """
    root = cache_dir()
    if root is None:
        return None
    path = _entry_path(root, kind, key)
    full = dict(key, kind=kind, cache_version=CACHE_VERSION)
    try:
        with open(path, "rb") as fh:
            if fh.read(len(_MAGIC)) != _MAGIC:
                return None
            size = int.from_bytes(fh.read(8), "little")
            if not 0 < size < 1 << 20:
                return None
            head = json.loads(fh.read(size))
            if head.get("key") != full:
                return None
            dtype, shape = np.dtype(head["dtype"]), tuple(head["shape"])
            nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            offset = head["offset"]
            if os.fstat(fh.fileno()).st_size != offset + nbytes:
                return None
            fh.seek(offset)
            if mmap and nbytes:
                if _crc(fh, nbytes) != head["crc32"]:
                    return None
                return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape)
            data = fh.read(nbytes)
            if len(data) != nbytes or zlib.crc32(data) != head["crc32"]:
                return None
            return np.frombuffer(bytearray(data), dtype=dtype).reshape(shape)
    except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError):
        return None


def cache_store(kind: str, key: dict, array: np.ndarray) -> Path | None:
    """Store an array for (kind, key) atomically; the entry's path, or None when the cache
    is off or cannot be written (caching is an optimisation: failures are silent)."""
    root = cache_dir()
    if root is None:
        return None
    a = _c_array(array)
    if a.dtype.hasobject:
        raise TypeError("cache entries hold plain arrays")
    full = dict(key, kind=kind, cache_version=CACHE_VERSION)
    data = memoryview(a).cast("B") if a.size else b""
    head = {"key": full, "dtype": a.dtype.str, "shape": list(a.shape),
            "crc32": zlib.crc32(data)}
    text = json.dumps(dict(head, offset=0), sort_keys=True).encode()
    offset = -(-(len(_MAGIC) + 8 + len(text) + 16) // _ALIGN) * _ALIGN
    text = json.dumps(dict(head, offset=offset), sort_keys=True).encode()
    text += b" " * (offset - len(_MAGIC) - 8 - len(text))
    path = _entry_path(root, kind, key)
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(_MAGIC + len(text).to_bytes(8, "little") + text)
            fh.write(data)
        publish(tmp, path)
        return path
    except OSError:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        return None
