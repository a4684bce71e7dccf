"""Versioned, checksummed table files (.npz written byte-deterministically).

A table is a zip of .npy members plus ``meta.json``; the metadata carries the format
version and a SHA-256 over every array (name, dtype, shape, bytes), checked at load.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from trihex.errors import TrihexError
from trihex.fileio import publish

FORMAT_VERSION = 1
_EPOCH = (1980, 1, 1, 0, 0, 0)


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


def load_table(path: str | os.PathLike, kind: str | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Read and verify a table file; raises TableError with the file name and the fix."""
    path = Path(path)
    fix = "rebuild it with 'trihex build' or restore it with 'git checkout tables/'"
    if not path.is_file():
        raise TableError(f"table file {path} not found; {fix}")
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
        raise TableError(f"table file {path} is truncated or corrupt ({exc}); {fix}") from None
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise TableError(f"table file {path} has format version {version}, this trihex reads "
                         f"version {FORMAT_VERSION}; {fix}")
    if kind is not None and meta.get("kind") != kind:
        raise TableError(f"table file {path} is a '{meta.get('kind')}' table, expected '{kind}'")
    if content_checksum(arrays) != meta.get("checksum"):
        raise TableError(f"table file {path} fails its checksum (corrupt); {fix}")
    return arrays, meta
