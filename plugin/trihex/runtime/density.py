"""Density functions on [0,1)^2 for adaptive sampling: callables and images (EXR, PNG, .npy).

An image is read as luminance (Rec. 709 weights); the point (x, y) reads pixel column
floor(x W) and row floor(y H) (row 0 first). Values must be finite and >= 0, not all zero.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from trihex.errors import TrihexError

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: Safety factor on a callable's tabulated maximum when it bounds a tile (see Density).
CALLABLE_MARGIN = 1.25


class DensityError(TrihexError):
    """A density is negative, non-finite, all zero, or cannot be read."""


def _check_values(values: np.ndarray, what: str) -> None:
    bad_nan = int(np.isnan(values).sum())
    bad_inf = int(np.isinf(values).sum())
    bad_neg = int((values < 0).sum())
    if bad_nan or bad_inf or bad_neg:
        parts = [f"{n} {c}" for c, n in (("NaN", bad_nan), ("infinite", bad_inf),
                                          ("negative", bad_neg)) if n]
        raise DensityError(f"{what} has {', '.join(parts)} values; a density must be finite and "
                           ">= 0 (clamp or fix the data)")
    if not (values > 0).any():
        raise DensityError(f"{what} is zero everywhere; nothing to sample")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Luminance (H, W) float64 of an EXR, PNG or .npy image."""
    p = Path(path)
    if not p.is_file():
        raise DensityError(f"density file {p} not found")
    suffix = p.suffix.lower()
    try:
        if suffix == ".exr":
            import OpenEXR
            channels = OpenEXR.File(str(p)).parts[0].channels
            if "RGB" in channels:
                img = channels["RGB"].pixels
            elif "RGBA" in channels:
                img = channels["RGBA"].pixels[..., :3]
            elif all(c in channels for c in "RGB"):
                img = np.stack([channels[c].pixels for c in "RGB"], axis=-1)
            else:
                img = next(iter(channels.values())).pixels
        elif suffix == ".png":
            import matplotlib.image
            img = matplotlib.image.imread(str(p))
        elif suffix == ".npy":
            img = np.load(p, allow_pickle=False)
        else:
            raise DensityError(f"density file {p}: unsupported format '{suffix}' (use .exr, .png, .npy)")
    except DensityError:
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file
        raise DensityError(f"density file {p} cannot be read ({exc})") from None
    img = np.asarray(img, dtype=np.float64)
    if img.ndim == 3:
        img = img[..., :3] @ LUMINANCE if img.shape[2] >= 3 else img[..., 0]
    if img.ndim != 2 or img.size == 0:
        raise DensityError(f"density file {p} is not a 2D image (shape {img.shape})")
    return img


BoxQuery = Callable[[np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class Density:
    """A density on [0,1)^2: point evaluation, box queries, and its mean.

    ``box_max(xy, h)`` bounds and ``box_mean(xy, h)`` averages the density over the squares
    of half-size h centred at xy, so a whole tile can be bounded before its children are
    looked at. An image answers from a max pyramid (the 2x2 cells covering the box: a true
    upper bound, ``exact_bound``) and a mean pyramid (the level whose pixel matches the box;
    unbiased over random placements); a callable from the max pyramid of its midpoint
    tabulation (one grid cell wider, x CALLABLE_MARGIN: a bound for densities smooth at the
    grid's scale) and from its value at the centre.
    """
    evaluate: Callable[[np.ndarray], np.ndarray]
    mean: float
    name: str
    box_max: BoxQuery
    box_mean: BoxQuery
    positive: bool = False                 # > 0 everywhere (no zero-density region to drop)
    exact_bound: bool = False              # box_max is a true upper bound (images)
    thread_safe: bool = True               # evaluate/box_mean may run on several threads
    #                                        (box_max always may: a pyramid lookup)
    means: tuple | None = None             # an image's mean pyramid (level 0: the image),
    #                                        for kernels that read it themselves


def mean_level(half: float, w: int, h: int, top: int) -> int:
    """The mean-pyramid level whose pixel matches a box of half-size ``half`` over a W x H
    image with levels 0 .. top (what ``box_mean`` reads)."""
    span = 2 * half * max(w, h)                              # box size in level-0 pixels
    return int(np.clip(np.floor(np.log2(max(span, 1.0))), 0, top))


def _pyramids(img: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Mean and max pyramids (2x2 pooling, edge-padded to even sizes)."""
    means, maxes = [img], [img]
    while max(means[-1].shape) > 1:
        a, b = means[-1], maxes[-1]
        pad = ((0, a.shape[0] % 2), (0, a.shape[1] % 2))
        a, b = np.pad(a, pad, mode="edge"), np.pad(b, pad, mode="edge")
        means.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
        maxes.append(np.maximum(np.maximum(b[0::2, 0::2], b[1::2, 0::2]),
                                np.maximum(b[0::2, 1::2], b[1::2, 1::2])))
    return means, maxes


def from_image(img: np.ndarray, name: str = "image") -> Density:
    """Piecewise-constant density of an (H, W) array, pixel (floor(yH), floor(xW))."""
    img = np.asarray(img, dtype=np.float64)
    _check_values(img, name)
    h, w = img.shape
    means, maxes = _pyramids(img)
    top = len(means) - 1

    flat = img.ravel()

    def evaluate(xy: np.ndarray) -> np.ndarray:
        col = np.clip((xy[:, 0] * w).astype(np.int64), 0, w - 1)
        row = np.clip((xy[:, 1] * h).astype(np.int64), 0, h - 1)
        row *= w
        row += col
        return flat.take(row)

    def box_mean(xy: np.ndarray, half: float) -> np.ndarray:
        m = mean_level(half, w, h, top)
        lev = means[m]
        lh, lw = lev.shape
        # floor(x W / 2^m) as one multiply (xy in [0, 1): the clip only guards rounding)
        col = np.minimum((xy[:, 0] * (w / 2 ** m)).astype(np.int64), lw - 1)
        row = np.minimum((xy[:, 1] * (h / 2 ** m)).astype(np.int64), lh - 1)
        return lev.ravel().take(row * lw + col)

    def box_max(xy: np.ndarray, half: float) -> np.ndarray:
        span = 2 * half * max(w, h)
        m = min(int(np.clip(np.floor(np.log2(max(span, 1.0))), 0, top)) + 1, top)
        mxa = maxes[m]                                       # cells >= box: 2x2 cover it
        mh, mw = mxa.shape
        flat_max = mxa.ravel()

        def cell(v: np.ndarray, size: int) -> np.ndarray:    # clip of integers, in place
            v >>= m
            np.maximum(v, 0, out=v)
            return np.minimum(v, size - 1, out=v)

        x0 = cell(((xy[:, 0] - half) * w).astype(np.int64), mw)
        x1 = cell(((xy[:, 0] + half) * w).astype(np.int64), mw)
        y0 = cell(((xy[:, 1] - half) * h).astype(np.int64), mh)
        y1 = cell(((xy[:, 1] + half) * h).astype(np.int64), mh)
        y0 *= mw
        y1 *= mw
        out = np.maximum(flat_max.take(y0 + x0), flat_max.take(y0 + x1))
        return np.maximum(out, np.maximum(flat_max.take(y1 + x0), flat_max.take(y1 + x1)),
                          out=out)

    return Density(evaluate=evaluate, mean=float(img.mean()), name=name, box_max=box_max,
                   box_mean=box_mean, positive=bool(img.min() > 0), exact_bound=True,
                   means=tuple(means))


def from_callable(fn: Callable[[np.ndarray], np.ndarray], grid: int = 1024) -> Density:
    """Density of a vectorized callable f((M, 2)) -> (M,); its mean by a midpoint grid."""
    g = (np.arange(grid) + 0.5) / grid
    xy = np.stack(np.meshgrid(g, g, indexing="xy"), axis=-1).reshape(-1, 2)
    values = np.asarray(fn(xy), dtype=np.float64).reshape(-1)
    if values.shape != (len(xy),):
        raise DensityError(f"density callable returned shape {np.shape(values)} for {len(xy)} points")
    _check_values(values, "density callable")

    def evaluate(pts: np.ndarray) -> np.ndarray:
        v = np.asarray(fn(pts), dtype=np.float64).reshape(-1)
        # two reductions, no temporaries: a NaN makes min() NaN, an infinity shows in one
        if len(v) and not (v.min() >= 0 and np.isfinite(v.max())):
            raise DensityError("density callable returned negative or non-finite values")
        return v

    table = from_image(values.reshape(grid, grid), name="callable tabulation")

    def box_max(xy: np.ndarray, half: float) -> np.ndarray:
        return CALLABLE_MARGIN * table.box_max(xy, half + 1.0 / grid)
    return Density(evaluate=evaluate, mean=float(values.mean()),
                   name=getattr(fn, "__name__", "callable"), box_max=box_max,
                   box_mean=lambda xy, half: evaluate(xy), thread_safe=False)


def as_density(density) -> Density:
    """A Density from a Density, a callable, an (H, W) array or an image path."""
    if isinstance(density, Density):
        return density
    if callable(density):
        return from_callable(density)
    if isinstance(density, (str, os.PathLike)):
        return from_image(read_image(density), name=str(density))
    return from_image(np.asarray(density), name="density array")
