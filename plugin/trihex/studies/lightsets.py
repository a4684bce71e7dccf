"""``trihex study lightsets``: the light-sample sets alone, without rendering.

The minimal scene of environment lighting: an unoccluded diffuse point with normal n
gathers E(n) = integral of L(w) cos+(n . w) dw. Every method draws ``sets`` independent
sets of S light samples, exactly as one pixel of a render would get them (built-in
samplers and the ``trihex`` sampler through Mitsuba's ``envmap`` warp: method (a); the
``trihex_envmap`` pool: method (b), exact and fixed count), and each set's estimate
mean_i lum(w_i) cos+(n . d_i) is compared with a quadrature of E(n) for ``NORMALS``
normals spread over the sphere. The relative MSE (sum over normals and sets of the
squared error over the sum of E(n)^2) isolates what the renders mix with BSDFs,
visibility and pixel filters: how well each method's sets integrate light. A constant
map ("constant", written to the output folder) isolates the geometry of the domain:
there every method samples the sphere uniformly.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv  # noqa: E402
from trihex.runtime.density import LUMINANCE  # noqa: E402
from trihex.studies import render as rd  # noqa: E402
from trihex.studies.envmap import MAPS, map_path  # noqa: E402
from trihex.studies.pixel import COLORS  # noqa: E402

NORMALS = 32
#: Mitsuba's samplers compared here (orthogonal needs a prime sample count per set).
BUILTIN = tuple(s for s in rd.BUILTIN_SAMPLERS if s != "orthogonal")
SAMPLERS = BUILTIN + ("trihex",)
POOLS = {"trihex_envmap": "exact", "trihex_envmap:fixed": "fixed"}
METHODS = SAMPLERS + tuple(POOLS)
QUADRATURE = 2048          # equal-area grid QUADRATURE^2 of the reference E(n)


def fibonacci_normals(k: int = NORMALS) -> np.ndarray:
    """(k, 3) unit vectors spread evenly over the sphere (Fibonacci spiral)."""
    i = np.arange(k) + 0.5
    y = 1 - 2 * i / k
    r = np.sqrt(1 - y * y)
    phi = np.pi * (3 - np.sqrt(5)) * i
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=-1)


def _directions(mi, em, uv: np.ndarray):
    """Directions, luminance weights L / pdf of ``em.sample_direction`` at 2D samples uv."""
    import drjit as dr
    it = dr.zeros(mi.Interaction3f, len(uv))
    ds, w = em.sample_direction(it, mi.Point2f(uv[:, 0].astype(np.float32),
                                               uv[:, 1].astype(np.float32)))
    return np.array(ds.d).T.astype(np.float64), np.array(w).T.astype(np.float64) @ LUMINANCE


def irradiance(mi, em, normals: np.ndarray, k: int = QUADRATURE) -> np.ndarray:
    """E(n) for every normal by midpoint quadrature on a k x k equal-area grid."""
    import drjit as dr
    out = np.zeros(len(normals))
    g = (np.arange(k) + 0.5) / k
    for rows in np.array_split(np.arange(k), 8):
        s, t = np.meshgrid(g, g[rows])
        ct = 1 - 2 * t.ravel()
        st = np.sqrt(np.maximum(0, 1 - ct * ct))
        d = np.stack([np.sin(2 * np.pi * s.ravel()) * st, ct, -np.cos(2 * np.pi * s.ravel()) * st],
                     -1)
        si = dr.zeros(mi.SurfaceInteraction3f, len(d))
        si.wi = mi.Vector3f(*(-d.T.astype(np.float32)))
        lum = np.array(em.eval(si)).T.astype(np.float64) @ LUMINANCE
        out += (np.maximum(d @ normals.T, 0) * lum[:, None]).sum(axis=0)
    return out * 4 * np.pi / (k * k)


def _estimates(d: np.ndarray, w: np.ndarray, normals: np.ndarray, sets: int) -> np.ndarray:
    """(sets, normals) per-set means of w cos+(n . d); samples ordered by set."""
    c = np.maximum(d @ normals.T, 0) * w[:, None]
    return c.reshape(sets, -1, len(normals)).mean(axis=1)


def constant_map(out: Path) -> Path:
    """A constant 64 x 32 RGB map (radiance 1) in ``out``."""
    import mitsuba as mi
    path = out / "constant.exr"
    mi.Bitmap(np.ones((32, 64, 3), np.float32)).write(str(path))
    return path


def lightset_study(out: Path, maps=("constant",) + MAPS, spps=(4, 16, 64, 256),
                   sets: int = 1024, methods=METHODS, seed: int = 0, progress: bool = True
                   ) -> list[dict]:
    """Relative MSE of every method's light-sample sets per map and S; CSV and chart."""
    mi = rd.use_variant()
    out.mkdir(parents=True, exist_ok=True)
    paths = {m: None if m == "constant" else map_path(m) for m in maps}     # check first
    paths = {m: constant_map(out) if p is None else p for m, p in paths.items()}
    normals = fibonacci_normals()
    rows = []
    bar = tqdm(total=len(maps) * len(spps) * len(methods), desc="light sets",
               disable=not progress, leave=False)
    for name, path in paths.items():
        env = mi.load_dict({"type": "envmap", "filename": str(path)})
        truth = irradiance(mi, env, normals)
        norm = float((truth ** 2).sum())
        for spp in spps:
            for method in methods:
                if method in POOLS:
                    em = mi.load_dict({"type": "trihex_envmap", "filename": str(path),
                                       "sample_count": spp, "sets": sets, "seed": seed,
                                       "count": POOLS[method]})
                    q = np.repeat(np.arange(em.Q), spp)
                    j = np.tile(np.arange(spp), em.Q)
                    n_sets = em.Q
                    uv = np.stack([(j + 0.5) / spp, (q + 0.5) / em.Q], -1)
                    d, w = _directions(mi, em, uv)
                else:
                    smp = mi.load_dict({"type": method, "sample_count": spp})
                    smp.set_samples_per_wavefront(spp)
                    smp.seed(seed, sets * spp)
                    n_sets = sets
                    d, w = _directions(mi, env, np.array(smp.next_2d()).T)
                est = _estimates(d, w, normals, n_sets)
                rows.append({"map": name, "method": method, "S": spp, "sets": n_sets,
                             "rel_mse": float(((est - truth) ** 2).sum() / n_sets / norm)})
                bar.update()
    bar.close()
    save_csv(out / "lightsets.csv", list(rows[0]), [list(r.values()) for r in rows])
    _chart(rows, list(paths), out / "lightsets.png")
    return rows


def _chart(rows: list[dict], maps: list[str], path: Path) -> None:
    cols = min(3, len(maps))
    grid = (len(maps) + cols - 1) // cols
    fig, axes = plt.subplots(grid, cols, figsize=(3.6 * cols, 3.2 * grid), squeeze=False)
    for ax in axes.ravel()[len(maps):]:
        ax.set_visible(False)
    for ax, m in zip(axes.ravel(), maps):
        for method in dict.fromkeys(r["method"] for r in rows):
            sel = [r for r in rows if r["map"] == m and r["method"] == method]
            ax.loglog([r["S"] for r in sel], [r["rel_mse"] for r in sel], marker="o", ms=3,
                      color=COLORS.get(method.split(":")[0]),
                      ls="--" if method.endswith(":fixed") else "-", label=method)
        ax.set_title(m)
        ax.set_xlabel("light samples S")
        ax.grid(True, which="both", alpha=0.3)
    for row in axes:
        row[0].set_ylabel("relative MSE of E(n)")
    axes[0][-1].legend(fontsize=6)
    fig.suptitle("light-sample sets alone: unoccluded diffuse irradiance, 32 normals")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
