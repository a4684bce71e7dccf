"""Figures: spectrum panels (image, radial power, anisotropy) and tiling pictures."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from trihex.runtime import hexlattice as hx  # noqa: E402
from trihex.fileio import publish  # noqa: E402
from trihex.analysis import spectrum as sp  # noqa: E402
from trihex.runtime.tiling import load_tiling, window_tiles  # noqa: E402


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """Save atomically (temp file + rename), then close the figure."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
        publish(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def spectrum_axes(axes, spec: sp.Spectrum, label: str = "", nu_show: float = 2.5,
                  color: str = "C0") -> None:
    """Draw power image (log10), radial power and anisotropy into three axes."""
    ax_img, ax_rad, ax_ani = axes
    lim = nu_show * np.sqrt(spec.n_mean)
    sel_x = np.abs(spec.kx) <= lim
    sel_y = np.abs(spec.ky) <= lim
    img = spec.power[np.ix_(sel_x, sel_y)].T.copy()
    img[img.shape[0] // 2, img.shape[1] // 2] = np.nan   # hide DC
    ax_img.imshow(np.log10(np.maximum(img, 1e-3)), origin="lower", cmap="gray", vmin=-1.5, vmax=1.0,
                  extent=[-nu_show, nu_show, -nu_show, nu_show], interpolation="nearest")
    ax_img.set_title(label, fontsize=9)
    ax_img.set_xticks([])
    ax_img.set_yticks([])
    nu, mean, ani = sp.radial(spec, nu_max=nu_show * 1.2)
    ax_rad.plot(nu, mean, color=color, lw=1, label=label)
    ax_rad.axhline(1.0, color="0.6", lw=0.6, ls="--")
    ax_rad.set_xlim(0, nu_show)
    ax_rad.set_xlabel(r"$\nu = |k|/\sqrt{N}$")
    ax_rad.set_ylabel("radial power")
    ax_ani.plot(nu, ani, color=color, lw=1, label=label)
    ax_ani.axhline(-10 * np.log10(spec.realizations), color="0.6", lw=0.6, ls="--")
    ax_ani.set_xlim(0, nu_show)
    ax_ani.set_ylim(-20, 10)
    ax_ani.set_xlabel(r"$\nu$")
    ax_ani.set_ylabel("anisotropy (dB)")


def spectrum_figure(spec: sp.Spectrum, title: str = "", nu_show: float = 2.5):
    """One figure: power spectrum image, radial curve and anisotropy curve."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    spectrum_axes(axes, spec, "", nu_show)
    fig.suptitle(f"{title}  (N = {spec.n_mean:.0f}, {spec.realizations} realizations)", fontsize=10)
    return fig


def _fine_cells(cells: np.ndarray, shapes: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray]:
    """Level-(L+depth) cells of each tile's cells and their tile index."""
    m, k, _ = cells.shape
    flat = cells.reshape(-1, 2)
    owner = np.repeat(np.arange(m), k)
    for _ in range(depth):
        flat = (hx.mul_alpha(flat)[:, None, :] + shapes[hx.cell_class(flat)]).reshape(-1, 2)
        owner = np.repeat(owner, hx.LAMBDA)
    return flat, owner


def tiling_picture(ax, tiling: str, n_tiles: int = 120, seed: int = 0, table=None,
                   resolution: int = 480) -> None:
    """Raster picture of a tiling (tiles coloured, centroids dotted) in the unit square."""
    til = load_tiling(table)
    pl, cells, z = window_tiles(tiling, n_tiles, seed, table, rotation=0.0)
    irregular = tiling.startswith("irregular")
    shapes = til.hextile_shapes if irregular else np.broadcast_to(hx.HEXTILE, (hx.LAMBDA, hx.LAMBDA, 2))
    depth = 2 if irregular else 0      # regular tilings: exact hexagons (lattice Voronoi cells)
    fine, owner = _fine_cells(cells, shapes, depth)
    fu = pl.to_unit(hx.to_complex(fine) / hx.ALPHA_C ** depth)
    g = (np.arange(resolution) + 0.5) / resolution
    gx, gy = np.meshgrid(g, g)
    _, idx = cKDTree(np.stack([fu.real, fu.imag], -1)).query(np.stack([gx.ravel(), gy.ravel()], -1))
    label = owner[idx].reshape(resolution, resolution)
    palette = np.random.default_rng(7).uniform(0.35, 0.95, size=(len(z), 3))
    img = palette[label]
    edge = np.zeros_like(label, dtype=bool)
    edge[:-1] |= label[:-1] != label[1:]
    edge[:, :-1] |= label[:, :-1] != label[:, 1:]
    img[edge] = 0.15
    ax.imshow(img, origin="lower", extent=[0, 1, 0, 1], interpolation="nearest")
    u = pl.to_unit(z)
    ax.plot(u.real, u.imag, "k.", ms=2.5)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(tiling, fontsize=9)
