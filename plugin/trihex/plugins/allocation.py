"""Where ``trihex_adaptive`` puts its samples: a per-pixel density from a pilot's statistics.

The error of pixel q under a film point process of intensity lambda_q (samples per pixel
area) is about v_q / lambda_q, with v_q the variance of one sample there, weighted by the
metric: ``mse`` v = mean over RGB of var_c; ``relmse`` v = mean over RGB of
var_c / (ref_c^2 + 0.01), ref the pilot's mean (the metric of Rousselle et al. 2011).
Minimising sum_q v_q / lambda_q over allocations of the budget gives lambda ∝ sqrt(v); with
the pilot's uniform lambda0 already spent and a floor f on the adaptive pass it is
water-filling: lambda = max(lambda0 + f, c sqrt(v)), c chosen so that the adaptive pass
spends its budget exactly (``allocate``).

The pilot's v is noisy (a few samples a pixel): ``smooth`` blurs it with a Gaussian of the
given width (pixels, edge-normalised) before the allocation, and the floor keeps regions
where the pilot saw no variance sampled.
"""
from __future__ import annotations

import numpy as np

#: The relMSE's epsilon (Rousselle, Knaus and Zwicker 2011).
REL_EPS = 0.01
METRICS = ("relmse", "mse")


def error_weight(mean: np.ndarray, var: np.ndarray, metric: str) -> np.ndarray:
    """(H, W) per-sample error weight v from per-pixel (H, W, 3) sample mean and variance."""
    var = np.maximum(var, 0.0)
    if metric == "mse":
        return var.mean(axis=-1)
    if metric == "relmse":
        return (var / (mean * mean + REL_EPS)).mean(axis=-1)
    raise ValueError(f"metric must be one of {', '.join(METRICS)} (got '{metric}')")


def _blur_axis(img: np.ndarray, kernel: np.ndarray, axis: int) -> np.ndarray:
    """``img`` convolved with the odd-length ``kernel`` along ``axis``, zero outside."""
    r = len(kernel) // 2
    pad = [(0, 0)] * img.ndim
    pad[axis] = (r, r)
    p = np.pad(img, pad)
    n = img.shape[axis]
    out = np.zeros_like(img)
    window = [slice(None)] * img.ndim
    for i, k in enumerate(kernel):
        window[axis] = slice(i, i + n)
        out += k * p[tuple(window)]
    return out


def smooth(img: np.ndarray, sigma: float) -> np.ndarray:
    """``img`` blurred by a Gaussian of standard deviation ``sigma`` pixels (radius 3 sigma),
    normalised by the kernel's weight inside the image (edges are not darkened)."""
    if sigma <= 0:
        return img.copy()
    r = max(1, int(np.ceil(3 * sigma)))
    x = np.arange(-r, r + 1)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    k /= k.sum()
    ones = np.ones_like(img)
    num = _blur_axis(_blur_axis(img, k, 0), k, 1)
    den = _blur_axis(_blur_axis(ones, k, 0), k, 1)
    return num / den


def allocate(v: np.ndarray, lam0: float, budget: float, floor: float) -> np.ndarray:
    """(H, W) intensity of the adaptive pass (samples per pixel area, mean ``budget``):
    lambda1 = max(f, c sqrt(v) - lam0), f = floor * budget, c such that the mean is
    ``budget`` (the allocation minimising sum v / (lam0 + lambda1), module docs). Where v is
    zero everywhere it is uniform."""
    if not 0 < floor <= 1:
        raise ValueError(f"floor must be in (0, 1] (got {floor})")
    s = np.sqrt(np.maximum(v, 0.0)).ravel()
    f = floor * budget
    if not np.isfinite(s).all():
        raise ValueError("the pilot's error estimate is not finite")
    if s.max() <= 0 or floor == 1:
        return np.full(v.shape, float(budget))
    # mean(max(f, c s - lam0)) is continuous and increasing in c: solve it exactly on the
    # sorted s (the pixels above the floor are those with c s > lam0 + f)
    order = np.sort(s)[::-1]
    n = len(order)
    csum = np.cumsum(order)
    total = budget * n
    # with the k largest above the floor: c csum[k-1] - k lam0 + (n - k) f = total
    k = np.arange(1, n + 1)
    c = (total + k * lam0 - (n - k) * f) / np.where(csum > 0, csum, np.inf)
    # valid k: the k-th largest is above the floor at c and the (k+1)-th is not
    above = c * order > lam0 + f
    nxt = np.append(order[1:], 0.0)
    ok = above & (c * nxt <= lam0 + f)
    kk = int(np.flatnonzero(ok)[0]) if ok.any() else n - 1
    lam1 = np.maximum(f, c[kk] * s - lam0)
    lam1 *= total / lam1.sum()                  # rounding: the budget exactly
    return lam1.reshape(v.shape)


def oracle_gain(v: np.ndarray) -> float:
    """The most any allocation gains over uniform sampling for per-pixel variances
    (weighted) v: (mean sqrt v)^2 / mean v (docs/results.md, the oracle)."""
    v = np.maximum(np.asarray(v, np.float64), 0)
    return float(np.mean(np.sqrt(v)) ** 2 / np.mean(v)) if v.mean() > 0 else 1.0
