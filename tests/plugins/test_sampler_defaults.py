"""The trihex sampler's defaults: ``mode = 'auto'`` (film mode where it is valid) and
``dims = 'cmj'`` (correlated multi-jittered dimensions after the film position)."""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

from helpers import llvm_only  # noqa: E402
from trihex.plugins.registry import PluginError  # noqa: E402
from trihex.runtime.cmj import (cmj_grid, cmj_points, kensler_permute,  # noqa: E402
                                shift_grid, strata_bank)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _scene(spp=8, res=12, filt="gaussian", integrator="path", **sampler):
    return {"type": "scene",
            "integrator": {"type": integrator, "max_depth": 3},
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3],
                                                                  target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": res, "height": res,
                                "rfilter": {"type": filt}},
                       "sampler": {"type": "trihex", "sample_count": spp, **sampler}},
            "shape": {"type": "sphere", "bsdf": {"type": "diffuse"}},
            "light": {"type": "constant"}}


def _mode_after_render(d) -> str:
    sc = mi.load_dict(d)
    mi.render(sc, seed=1)
    text = str(sc.sensors()[0].sampler())
    return text[text.index("mode='") + 6:text.index("', dims")]


# -- mode = auto ---------------------------------------------------------------------------

@llvm_only
def test01_auto_picks_film_mode_by_filter_and_integrator(llvm):
    assert _mode_after_render(_scene()) == "auto (film: tiles 22x22)"       # 8 spp
    assert _mode_after_render(_scene(filt="box")) == "auto (per-pixel: box filter)"
    assert _mode_after_render(_scene(integrator="ptracer")) == \
        "auto (per-pixel: adjoint integrator)"
    assert _mode_after_render(_scene(filt="tent")) == "auto (film: tiles 22x22)"


@llvm_only
def test02_auto_renders_as_the_mode_it_picks(llvm):
    """auto under a gaussian filter renders as film mode (up to the rounding of the
    filter's scatter-adds, whose order follows the threads: CI saw 1-ulp differences), under
    a box filter as pixel mode, bit for bit; pixel mode under the gaussian is far off."""
    def img(**kw):
        return np.array(mi.render(mi.load_dict(_scene(**kw)), seed=3))
    auto = img()
    assert np.allclose(auto, img(mode="film"), rtol=1e-5, atol=1e-6)
    assert np.array_equal(img(filt="box"), img(filt="box", mode="pixel"))
    assert np.abs(auto - img(mode="pixel")).max() > 1e-3


@llvm_only
def test03_auto_without_a_film_is_per_pixel_not_an_error(llvm):
    """A sampler seeded alone (no sensor, no film properties): per-pixel sets, where
    mode='film' refuses."""
    s = mi.load_dict({"type": "trihex", "sample_count": 4})
    s.seed(0, 64)
    assert np.array(s.next_2d()).shape == (2, 64)
    f = mi.load_dict({"type": "trihex", "sample_count": 4, "mode": "film"})
    with pytest.raises(Exception, match="film is unknown"):
        f.seed(0, 64)


def test04_auto_is_per_pixel_in_scalar_variants(scalar):
    s = mi.load_dict({"type": "trihex", "sample_count": 4})
    assert "mode='auto (scalar: per-pixel)'" in str(s)


def test05_bad_mode_and_dims_name_the_choices(scalar):
    for prop, value, valid in (("mode", "tiles", "auto, pixel, film"),
                               ("dims", "sobol", "cmj, trihex"),
                               ("pixel_points", "sobol", "cmj, trihex")):
        with pytest.raises(Exception) as info:
            mi.load_dict({"type": "trihex", prop: value})
        last = str(info.value).strip().splitlines()[-1]
        assert last == (f"{PluginError.__name__}: [trihex sampler] property '{prop}' must be "
                        f"one of {valid} (got '{value}')"), last


# -- dims = cmj ----------------------------------------------------------------------------

def _strata_ok(v: np.ndarray, n: int) -> bool:
    """Exactly one of the n values in every 1/n stratum."""
    return sorted(np.floor(v * n).astype(int)) == list(range(n))


@llvm_only
@pytest.mark.parametrize("spp", [7, 12, 16, 64])
def test06_pixel_mode_later_dimensions_one_point_per_stratum(llvm, spp):
    """Pixel mode: in every pixel, each projection of the film dimension and of every later
    2D dimension holds one point per 1/spp stratum (and so does next_1d). The film
    dimension is pixel_points' whatever dims is: CMJ by default, a trihex set with
    pixel_points='trihex'."""
    w, h = 5, 3
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "pixel",
                      "film_width": w, "film_height": h})
    s.seed(2, w * h * spp)
    film = np.array(s.next_2d())
    dims = [np.array(s.next_2d()), np.array(s.next_1d())[None], np.array(s.next_2d())]
    for pix in range(w * h):
        lanes = slice(pix * spp, (pix + 1) * spp)
        for v in [film] + dims:
            assert all(_strata_ok(c[lanes], spp) for c in v)
    t = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "pixel", "dims": "trihex",
                      "film_width": w, "film_height": h})
    t.seed(2, w * h * spp)
    assert np.array_equal(film, np.array(t.next_2d()))        # the film position is CMJ's
    later = np.array(t.next_2d())
    assert not np.array_equal(dims[0], later)
    b = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "pixel", "dims": "trihex",
                      "pixel_points": "trihex", "film_width": w, "film_height": h})
    b.seed(2, w * h * spp)
    bank = np.array(b.next_2d())
    assert not np.array_equal(film, bank)                     # a trihex bank set
    assert np.array_equal(later, np.array(b.next_2d()))      # the later ones: the same


@llvm_only
def test07_film_mode_later_dimensions_one_point_per_stratum_of_the_pixel_count(llvm):
    """Film mode: pixel q holding n_q film points: each projection of a later dimension over
    its lanes holds one point per 1/n_q stratum."""
    w, h, spp = 9, 7, 16
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "film",
                      "film_width": w, "film_height": h})
    s.seed(4, w * h * spp)
    off = np.array(s.next_2d(), dtype=np.float64).T
    lane_pixel = np.arange(w * h * spp) // spp
    pts = off + np.stack([lane_pixel % w, lane_pixel // w], axis=1)
    q = (np.floor(pts[:, 1]) * w + np.floor(pts[:, 0])).astype(int)
    later = [np.array(s.next_2d()), np.array(s.next_2d()), np.array(s.next_1d())[None]]
    for pix in range(w * h):
        m = q == pix
        n = int(m.sum())
        assert n > 0
        for v in later:
            assert all(_strata_ok(c[m], n) for c in v), (pix, n)


def test08_cmj_sets_of_any_size():
    """cmj_points: exact grids are CMJ (one point per cell of the grid and per 1/n stratum
    of each projection); strata_bank: every set's strata are permutations."""
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 12, 16, 61, 64, 65):
        pts = cmj_points(n, 5, rng)
        assert pts.shape == (5, n, 2) and pts.min() >= 0 and pts.max() < 1
        m, k = cmj_grid(n)
        if k <= 2 * m:
            for p in pts:
                assert _strata_ok(p[:, 0], n) and _strata_ok(p[:, 1], n)
                cells = np.floor(p[:, 0] * m) * k + np.floor(p[:, 1] * k)
                assert len(set(cells)) == n
        bank = strata_bank(n, 5, 3)
        assert np.array_equal(np.sort(bank, axis=1),
                              np.broadcast_to(np.arange(n, dtype=np.float32)[:, None], (5, n, 2)))


def test08b_strata_bank_sets_keep_their_grid():
    """Sizes with a CMJ grid get CMJ sets (one point per grid cell), with Kensler's
    permutations: every set's x sub-strata, by row, are a cyclic shift of one of the hash's
    permutations of the rows; the others a latinized set shifted in x only (grid (1, n))."""
    for n in (16, 18, 64):
        cols, rows = shift_grid(n)
        assert (cols, rows) == cmj_grid(n)
        keys = np.arange(4096, dtype=np.uint64) * 0x9E3779B9 % (1 << 32)
        hashed = {tuple((p - p[0]) % rows)
                  for p in kensler_permute(np.arange(rows)[None], rows, keys[:, None])}
        for s in strata_bank(n, 8, 1):
            cells = (s[:, 0] // rows) * rows + s[:, 1] // cols
            assert len(set(cells)) == n
            sub = np.zeros(rows, np.int64)
            sub[(s[:, 1] // cols).astype(int)] = s[:, 0] % rows      # x sub-stratum of row j
            assert tuple((sub - sub[0]) % rows) in hashed, n
    for n in (7, 13, 17, 65):
        assert shift_grid(n) == (1, n)


@llvm_only
def test08c_kensler_permute_is_mitsubas(llvm):
    """The bank's host permutation is Mitsuba's permute_kensler, bit for bit."""
    rng = np.random.default_rng(1)
    for n in (1, 3, 4, 7, 16, 100, 1000):
        i = rng.integers(0, n, 2000).astype(np.uint32)
        key = rng.integers(0, 1 << 32, 2000, dtype=np.uint64).astype(np.uint32)
        want = np.array(llvm.permute_kensler(llvm.UInt32(i), n, llvm.UInt32(key)))
        assert np.array_equal(kensler_permute(i, n, key), want), n


@llvm_only
def test09_film_mode_passes_match_one_pass_statistically(llvm):
    """samples_per_pass = 4 of 16 spp (four film sets) against one pass: the image means
    agree within their noise, and the MSE against a reference is that of the mean of four
    independent 4-spp renders (what four passes are)."""
    level = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)                 # 'samples_per_pass' is deprecated
    try:
        ref_d = _scene(spp=256, res=16)
        ref_d["sensor"]["sampler"] = {"type": "independent", "sample_count": 256}
        ref = np.array(mi.render(mi.load_dict(ref_d), seed=9))
        one, four, quarters = [], [], []
        scene4 = mi.load_dict(_scene(spp=4, res=16))
        for seed in range(4):
            one.append(np.array(mi.render(mi.load_dict(_scene(spp=16, res=16)), seed=seed)))
            d = _scene(spp=16, res=16)
            d["integrator"]["samples_per_pass"] = 4
            four.append(np.array(mi.render(mi.load_dict(d), seed=seed)))
            quarters.append(np.mean([np.array(mi.render(scene4, seed=100 + 4 * seed + k))
                                     for k in range(4)], axis=0))
    finally:
        mi.set_log_level(level)
    one, four, quarters = np.array(one), np.array(four), np.array(quarters)
    mse4, mse_q = ((four - ref) ** 2).mean(), ((quarters - ref) ** 2).mean()
    assert 0.6 < mse4 / mse_q < 1.7, (mse_q, mse4)
    sigma = np.sqrt(((one - ref) ** 2).mean() / one[0].size * 2)
    assert abs(one.mean() - four.mean()) < 5 * sigma


@llvm_only
@pytest.mark.parametrize("mode", ["pixel", "film"])
def test10_cmj_samples_are_uniform_across_pixels(llvm, mode):
    """A fixed lane of every pixel (pixel mode: sample 0; film mode: each pixel's first
    lane) in a later dimension: uniform over [0, 1)^2 across 64 x 64 pixels (chi^2 over
    8 x 8 cells), so the per-pixel randomization is not constant."""
    from scipy.stats import chi2
    w = h = 64
    spp = 4
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": mode,
                      "film_width": w, "film_height": h})
    s.seed(5, w * h * spp)
    s.next_2d()
    v = np.array(s.next_2d())[:, ::spp]
    cells = np.histogram2d(v[0], v[1], bins=8, range=[[0, 1], [0, 1]])[0].ravel()
    e = cells.sum() / cells.size
    assert ((cells - e) ** 2 / e).sum() < chi2.ppf(0.999, cells.size - 1)


@llvm_only
def test11_hashes_do_not_correlate_jitters(llvm):
    """The jitter inside a CMJ sub-stratum is independent between a pixel's points and
    between neighbouring pixels (4-round TEA keyed by counters correlated them: 0.46
    between a pixel's points, 0.44 between neighbouring pixels' hashes)."""
    spp, pixels = 4, 1 << 14
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "pixel"})
    s.seed(1, pixels * spp)
    s.next_2d()                                           # the film position
    for _ in range(2):                                    # two later dimensions
        p = np.array(s.next_2d(), dtype=np.float64).T.reshape(pixels, spp, 2)
        cell = (np.floor(p[..., 0] * 2) + 2 * np.floor(p[..., 1] * 2)).astype(int)
        jx = (p[..., 0] * 4) % 1.0                           # x = (col + (sy + jx) / 2) / 2
        by_cell = np.take_along_axis(jx, np.argsort(cell, axis=1), axis=1)   # cells 0..3
        c = np.corrcoef(np.concatenate([by_cell[1:], by_cell[:-1]], axis=1).T)
        assert np.abs(c - np.eye(8)).max() < 0.05, np.abs(c - np.eye(8)).max()
