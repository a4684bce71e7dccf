"""The per-user cache of derived arrays (point banks, uncompressed table members).

Arrays computed from a table are stored under :func:`cache_dir`, each entry one file holding
its full key, dtype, shape and a CRC-32 of its bytes. An entry whose key, size or CRC does
not match is rebuilt, never used; entries are written atomically, so concurrent processes
at worst both build one. ``$TRIHEX_CACHE_DIR`` moves the cache, ``TRIHEX_CACHE=0`` turns it
off.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zlib
from pathlib import Path

import numpy as np

from trihex.fileio import publish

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
    """CRC-32 of the next ``nbytes`` of ``fh`` (-1 if it ends first), read into one
    reused buffer (a fresh buffer per read costs a third more than the CRC itself)."""
    buf = memoryview(bytearray(min(nbytes, 1 << 22)))
    crc, left = 0, nbytes
    while left > 0:
        got = fh.readinto(buf[:min(left, len(buf))])
        if not got:
            return -1
        crc = zlib.crc32(buf[:got], crc)
        left -= got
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
    a = np.ascontiguousarray(array)
    if a.dtype.hasobject:
        raise TypeError("cache entries hold plain arrays")
    writer = CacheWriter.open(kind, key, a.dtype, a.shape)
    if writer is None:
        return None
    writer.write(memoryview(a).cast("B") if a.size else b"")
    return writer.commit()


class CacheWriter:
    """An entry written piece by piece (the CRC as it goes), then published atomically by
    :meth:`commit`; :meth:`abort` drops it. Writing errors make it silent: ``commit``
    returns None then, as :func:`cache_store` does."""

    def __init__(self, root: Path, path: Path, head: dict):
        self.path, self.head, self.crc, self.size = path, head, 0, 0
        self.tmp = self.fh = None
        # the header is sized for the longest CRC and rewritten with the real one at commit
        self.offset = -(-(len(_MAGIC) + 8 + len(self._text(0xFFFFFFFF, 10 ** 12)) + 16)
                        // _ALIGN) * _ALIGN
        try:
            root.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = tempfile.mkstemp(dir=root, prefix=f".{path.name}.", suffix=".tmp")
            self.fh = os.fdopen(fd, "wb")
            self.fh.seek(self.offset)
        except OSError:
            self.abort()

    @classmethod
    def open(cls, kind: str, key: dict, dtype, shape) -> "CacheWriter | None":
        """A writer for (kind, key) of an array of ``dtype`` and ``shape``; None when the
        cache is off."""
        root = cache_dir()
        if root is None:
            return None
        full = dict(key, kind=kind, cache_version=CACHE_VERSION)
        head = {"key": full, "dtype": np.dtype(dtype).str, "shape": [int(x) for x in shape]}
        return cls(root, _entry_path(root, kind, key), head)

    def _text(self, crc: int, offset: int) -> bytes:
        return json.dumps(dict(self.head, crc32=crc, offset=offset), sort_keys=True).encode()

    def write(self, data) -> None:
        if self.fh is None:
            return
        self.crc = zlib.crc32(data, self.crc)
        self.size += len(data)
        try:
            self.fh.write(data)
        except OSError:
            self.abort()

    def commit(self) -> Path | None:
        """Publish the entry (the array's bytes must all have been written); its path."""
        if self.fh is None:
            return None
        expected = int(np.prod(self.head["shape"], dtype=np.int64)) * np.dtype(
            self.head["dtype"]).itemsize
        if self.size != expected:
            self.abort()
            raise ValueError(f"cache entry got {self.size} bytes, expected {expected}")
        text = self._text(self.crc, self.offset)
        text += b" " * (self.offset - len(_MAGIC) - 8 - len(text))
        try:
            self.fh.seek(0)
            self.fh.write(_MAGIC + len(text).to_bytes(8, "little") + text)
            self.fh.close()
            self.fh = None
            publish(self.tmp, self.path)
            return self.path
        except OSError:
            self.abort()
            return None

    def abort(self) -> None:
        if self.fh is not None:
            try:
                self.fh.close()
            except OSError:
                pass
            self.fh = None
        if self.tmp is not None and os.path.exists(self.tmp):
            os.unlink(self.tmp)
        self.tmp = None
