"""Film mode's default film points: the projective film tiles (trihex.runtime.film_tiles)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import llvm_only
from trihex.runtime import film_tiles as ft
from trihex.runtime.cmj import shift_grid
from trihex.plugins.sampler import ALIGNED_SPW


@pytest.fixture(scope="module")
def tiles():
    t = ft.load_film_tiles()
    assert sorted(t) == [1, 2, 4, 8, 16, 32, 64, 128, 256], "tables/film_tiles.npz"
    return t


def test01_shipped_tiles_stratified_per_cell(tiles):
    """Every cell of every tile holds one point per 1/n stratum of x and of y."""
    for n, tl in tiles.items():
        assert tl.points.shape[1:] == (tl.side ** 2, n, 2) and tl.side == ft.tile_side(n)
        strata = (tl.points.astype(np.int64) * n) >> 16
        want = np.broadcast_to(np.arange(n), strata.shape[:-1])
        for c in range(2):
            assert np.array_equal(np.sort(strata[..., c], axis=-1), want), (n, c)


def test02_draws_keep_strata_and_count_pixels(tiles):
    """Under every symmetry the cells stay stratified, and the pixel counts of the quadrant
    tables are the points that film_points puts in each pixel (around the film)."""
    tl = tiles[16]
    for g in range(8):
        d = ft.Draw(1, g, (3, 5), (0.3, 0.8))
        p = ft.transformed(tl, d)
        for c in range(2):
            assert np.array_equal(np.sort((p[..., c].astype(np.int64) * 16) >> 16, axis=-1),
                                  np.broadcast_to(np.arange(16), p.shape[:-1]))
        for w, h in ((24, 16), (13, 7), (41, 35)):         # seams at the film wrap
            pts = ft.film_points(tl, d, w, h)
            pix = np.floor(pts).astype(np.int64)
            real = np.bincount(pix[:, 1] * w + pix[:, 0], minlength=w * h).reshape(h, w)
            _, counts = ft.quadrants(p, d.shift)
            assert np.array_equal(ft.pixel_counts(counts, d, tl.side, w, h), real)
            assert real.sum() == w * h * 16


def test03_film_points_uniform(tiles):
    """Averaged over draws, points are uniform inside the pixel (8 x 8 bins) and over the
    film's pixels: the shift makes every point uniform. A draw's points are one pattern,
    not independent, so each bin's mean is tested against its spread over the draws."""
    tl, w, h, draws = tiles[4], 20, 12, 200
    sub = np.zeros((draws, 64))
    per_pixel = np.zeros((draws, w * h))
    rng = np.random.default_rng(0)
    for s in range(draws):
        pts = ft.film_points(tl, ft.draw(tl, [9, s]), w, h, rng.random((w * h, 4, 2)))
        f = np.floor((pts - np.floor(pts)) * 8).astype(int)
        sub[s] = np.bincount(f[:, 1] * 8 + f[:, 0], minlength=64)
        pix = np.floor(pts).astype(int)
        per_pixel[s] = np.bincount(pix[:, 1] * w + pix[:, 0], minlength=w * h)
    for obs, expected in ((sub, w * h * 4 / 64), (per_pixel, 4.0)):
        z = (obs.mean(0) - expected) / (obs.std(0, ddof=1) / np.sqrt(draws))
        assert np.abs(z).max() < 4.5, np.abs(z).max()


# -- the sampler ----------------------------------------------------------------------------

def _sampler(mi, w, h, spp, **props):
    return mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "film",
                         "film_width": w, "film_height": h, **props})


@llvm_only
@pytest.mark.filterwarnings("ignore:.*filter unchecked")
@pytest.mark.parametrize("w,h,spp,seed", [(13, 7, 16, 3), (13, 7, 16, 5), (13, 7, 16, 6),
                                         (13, 7, 16, 11), (8, 8, 4, 3), (5, 9, 1, 3),
                                         (9, 7, 64, 4), (11, 6, 8, 3)])
def test04_lanes_get_the_tile(llvm, tiles, w, h, spp, seed):
    """The lanes' film positions are the host twin's points (each within the jitter of the
    1/65536 step of a distinct one), for each of the four cases of the shift (each
    coordinate below or above 1/2); lanes in the order of the pixel each point lies in,
    or (ALIGNED_SPW) lane i of block P the pixel's point i while i < n_P and other pixels'
    points past spw after it; the later
    dimensions are keyed by that pixel: its lanes' ranks are 0 .. n_q - 1, next_1d hits
    each 1/n_q stratum of the pixel once, and a later next_2d each stratum of both
    projections once and, where n_q has a CMJ grid m x k, each of its cells once."""
    from scipy.spatial import cKDTree
    mi = llvm
    s = _sampler(mi, w, h, spp, seed=5)
    s.seed(seed, w * h * spp)             # seeds 3, 5, 6, 11: the shift's four cases
    off = np.array(s.next_2d(), dtype=np.float64).T
    lane_pixel = np.arange(w * h * spp) // spp
    p = off + np.stack([lane_pixel % w, lane_pixel // w], axis=1)
    d = ft.draw(tiles[spp], [5, seed, 0, 0x711E])
    want = ft.film_points(tiles[spp], d, w, h)
    dist, near = cKDTree(want, boxsize=[w, h]).query(p % [w, h])    # around the film
    assert dist.max() < 3e-5 and len(np.unique(near)) == len(p)
    assert f"mode='film (tiles {tiles[spp].side}x{tiles[spp].side}; filter unchecked)'" in str(s)
    q = np.array(s.fl_q, dtype=np.int64)
    r = np.array(s.fl_r, dtype=np.int64)
    n = np.array(s.fl_n, dtype=np.int64)
    pix = np.floor(p).astype(np.int64) % [w, h]
    inside = np.abs(p - np.round(p)).min(axis=1) > 1e-4     # clear of a pixel border
    assert np.array_equal(q[inside], (pix[:, 1] * w + pix[:, 0])[inside])
    if ALIGNED_SPW[0] <= spp <= ALIGNED_SPW[1]:              # own points first
        i = np.arange(len(q)) % spp
        own = i < np.bincount(q, minlength=w * h)[lane_pixel]
        assert np.array_equal(q[own], lane_pixel[own]) and np.array_equal(r[own], i[own])
        assert np.all(r[~own] >= spp) and np.all(q[~own] != lane_pixel[~own])
    else:
        assert np.all(np.diff(q) >= 0)                      # lanes in pixel order
    u = np.array(s.next_1d())
    v = np.array(s.next_2d(), dtype=np.float64).T
    grids = 0
    for pixel in range(w * h):
        m = q == pixel
        k = int(m.sum())
        assert np.all(n[m] == k)
        assert sorted(r[m]) == list(range(k))
        assert sorted(np.floor(u[m] * k).astype(int)) == list(range(k))
        for c in range(2):
            assert sorted(np.floor(v[m, c] * k).astype(int)) == list(range(k))
        if k == 0:
            continue
        cols, rows = shift_grid(k)
        cells = np.floor(v[m, 0] * cols) + cols * np.floor(v[m, 1] * rows)
        assert sorted(cells.astype(int)) == list(range(k)), (pixel, k, cols, rows)
        grids += cols > 1
    assert grids > 0 or spp < 4


@llvm_only
@pytest.mark.filterwarnings("ignore:.*filter unchecked")
def test05_counts_without_tiles_use_the_film_set(llvm):
    """A pass's samples per pixel that the table lacks (here 3), and film_points='trihex',
    draw the trihex film set."""
    mi = llvm
    for spp, props in ((3, {}), (4, {"film_points": "trihex"})):
        s = _sampler(mi, 6, 5, spp, **props)
        s.seed(1, 6 * 5 * spp)
        s.next_2d()
        assert "mode='film (trihex film set; filter unchecked)'" in str(s)
    with pytest.raises(Exception, match="film_points"):
        _sampler(mi, 6, 5, 4, film_points="grid")
