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

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


class DensityError(ValueError):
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
    """A density on [0,1)^2: point evaluation, box mean and box upper bound, and its mean.

    ``box_mean(xy, h)`` / ``box_max(xy, h)``: mean / an upper bound of the density over
    the squares of half-size h centred at xy (an image answers exactly from a summed-area
    table and a max pyramid; a callable falls back to its value at the centre).
    """
    evaluate: Callable[[np.ndarray], np.ndarray]
    box_mean: BoxQuery
    box_max: BoxQuery
    mean: float
    name: str


def _max_pyramid(img: np.ndarray) -> list[np.ndarray]:
    levels = [img]
    while max(levels[-1].shape) > 1:
        a = levels[-1]
        a = np.pad(a, ((0, a.shape[0] % 2), (0, a.shape[1] % 2)), mode="edge")
        levels.append(np.maximum(np.maximum(a[0::2, 0::2], a[1::2, 0::2]),
                                 np.maximum(a[0::2, 1::2], a[1::2, 1::2])))
    return levels


def from_image(img: np.ndarray, name: str = "image") -> Density:
    """Piecewise-constant density of an (H, W) array, pixel (floor(yH), floor(xW))."""
    img = np.asarray(img, dtype=np.float64)
    _check_values(img, name)
    h, w = img.shape
    sat = np.zeros((h + 1, w + 1))
    sat[1:, 1:] = img.cumsum(axis=0).cumsum(axis=1)
    pyramid = _max_pyramid(img)

    def pixel_box(xy: np.ndarray, half: float):
        x0 = np.clip(((xy[:, 0] - half) * w).astype(np.int64), 0, w - 1)
        x1 = np.clip(((xy[:, 0] + half) * w).astype(np.int64), 0, w - 1)
        y0 = np.clip(((xy[:, 1] - half) * h).astype(np.int64), 0, h - 1)
        y1 = np.clip(((xy[:, 1] + half) * h).astype(np.int64), 0, h - 1)
        return x0, x1, y0, y1

    def evaluate(xy: np.ndarray) -> np.ndarray:
        col = np.clip((xy[:, 0] * w).astype(np.int64), 0, w - 1)
        row = np.clip((xy[:, 1] * h).astype(np.int64), 0, h - 1)
        return img[row, col]

    def box_mean(xy: np.ndarray, half: float) -> np.ndarray:
        x0, x1, y0, y1 = pixel_box(xy, half)
        total = sat[y1 + 1, x1 + 1] - sat[y0, x1 + 1] - sat[y1 + 1, x0] + sat[y0, x0]
        return total / ((x1 - x0 + 1) * (y1 - y0 + 1))

    def box_max(xy: np.ndarray, half: float) -> np.ndarray:
        x0, x1, y0, y1 = pixel_box(xy, half)
        span = max(int((x1 - x0).max(initial=0)), int((y1 - y0).max(initial=0)), 1)
        m = min(int(np.ceil(np.log2(span))), len(pyramid) - 1)
        lev = pyramid[m]
        out = np.zeros(len(xy))
        for yy in (y0 >> m, y1 >> m):
            for xx in (x0 >> m, x1 >> m):
                out = np.maximum(out, lev[np.minimum(yy, lev.shape[0] - 1), np.minimum(xx, lev.shape[1] - 1)])
        return out
    return Density(evaluate=evaluate, box_mean=box_mean, box_max=box_max, mean=float(img.mean()),
                   name=name)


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
        if np.isnan(v).any() or (v < 0).any() or np.isinf(v).any():
            raise DensityError("density callable returned negative or non-finite values")
        return v

    def at_centre(xy: np.ndarray, half: float) -> np.ndarray:
        return evaluate(xy)
    return Density(evaluate=evaluate, box_mean=at_centre, box_max=at_centre, mean=float(values.mean()),
                   name=getattr(fn, "__name__", "callable"))


def as_density(density) -> Density:
    """A Density from a Density, a callable, an (H, W) array or an image path."""
    if isinstance(density, Density):
        return density
    if callable(density):
        return from_callable(density)
    if isinstance(density, (str, os.PathLike)):
        return from_image(read_image(density), name=str(density))
    return from_image(np.asarray(density), name="density array")
