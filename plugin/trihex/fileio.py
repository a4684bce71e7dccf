"""Output files written atomically (temp file + rename), and output-path checks.

A failed or interrupted write leaves no partial file: every output goes to a temp file in
the target's directory and is renamed into place once complete.
"""
from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path
from typing import Iterable

import numpy as np

from trihex.errors import TrihexError


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Give a finished temp file the usual permissions (0666 & ~umask) and rename it into place."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, path)


def write_with(path: str | os.PathLike, write) -> None:
    """``write(tmp)`` a temp file beside ``path`` (with its suffix, for writers that choose
    the format by it), then rename it into place; no file is left if ``write`` fails."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write bytes to path through a temp file in the same directory and a rename."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
    write_with(path, write)


def save_npy(path: str | os.PathLike, array: np.ndarray) -> None:
    """Write one array as .npy, atomically."""
    buf = io.BytesIO()
    np.save(buf, array)
    write_atomic(path, buf.getvalue())


def save_csv(path: str | os.PathLike, header: list[str], rows: Iterable) -> None:
    """Write a header and rows as CSV, atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_atomic(path, buf.getvalue().encode())


def check_output(path: str | os.PathLike) -> Path:
    """Fail fast (before any compute) when an output file cannot be written."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise TrihexError(f"output {path} is a directory; give a file name")
    if not parent.is_dir():
        raise TrihexError(f"cannot write {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise TrihexError(f"cannot write {path}: directory {parent} is not writable")
    return path


def output_dir(path: str | os.PathLike) -> Path:
    """Create (if needed) a writable output directory, failing fast with one line."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise TrihexError(f"output {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrihexError(f"cannot create output directory {out} ({exc.strerror})") from None
    check_output(out / "probe.png")
    return out
