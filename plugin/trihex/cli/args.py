"""Argument types and the one-line-error parser shared by the CLI's commands."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from trihex.errors import TrihexError
from trihex.runtime.tiling import check_count


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {v}")
    return v


def point_count(text: str) -> int:
    """argparse type: a point count, 1 <= n <= MAX_POINTS (2**28)."""
    try:
        return check_count(positive_int(text))
    except TrihexError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def float_in(lo: float, hi: float):
    """argparse type factory: a number in [lo, hi]."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = np.nan
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected a number in [{lo:g}, {hi:g}], got '{text}'")
        return v
    return parse


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def int_list(text: str) -> list[int]:
    """argparse type: comma-separated positive integers ('1,4,16')."""
    try:
        values = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive integers, got '{text}'")
    return values


def resolution(text: str) -> tuple[int, int | None]:
    """argparse type: 'N' (width N, height None) or 'WxH' (positive integers)."""
    w, sep, h = text.lower().partition("x")
    try:
        return positive_int(w), positive_int(h) if sep else None
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected N or WxH (positive integers), got "
                                         f"'{text}'") from None


def names(text: str, valid, what: str, open_prefix: str | tuple = ()) -> list[str]:
    """Comma-separated names, each in ``valid`` (or starting with an ``open_prefix``)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    prefixes = (open_prefix,) if isinstance(open_prefix, str) else open_prefix
    bad = [t for t in items if t not in valid
           and not any(t.startswith(p) and len(t) > len(p) for p in prefixes)]
    if bad or not items:
        raise TrihexError(f"unknown {what} '{','.join(bad) or text}'; valid: {', '.join(valid)}")
    return items


def load_points(path: str) -> np.ndarray:
    """Read an (N, 2) or (R, N, 2) .npy point file, with one-line errors."""
    p = Path(path)
    if not p.is_file():
        raise TrihexError(f"point file {p} not found")
    try:
        a = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise TrihexError(f"point file {p} is not a readable .npy array ({exc})") from None
    if a.ndim not in (2, 3) or a.shape[-1] != 2 or a.shape[-2] == 0:
        raise TrihexError(f"point file {p} has shape {a.shape}; expected (N, 2) or (R, N, 2)")
    if not np.all(np.isfinite(a)):
        raise TrihexError(f"point file {p} contains NaN or infinite coordinates")
    return a.astype(np.float64)
