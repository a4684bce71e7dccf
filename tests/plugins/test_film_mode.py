"""The trihex sampler's film mode (mode='film') with the trihex film set
(``film_points='trihex'``): one trihex set over the film's sample grid. The film tiles (the
default film points) are tested in test_film_tiles.py."""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from helpers import llvm_only  # noqa: E402
from trihex.plugins.film import film_set  # noqa: E402
from trihex.plugins.registry import PluginError  # noqa: E402
from trihex.runtime.lut import load_lut  # noqa: E402


@pytest.fixture(scope="module")
def lut():
    return load_lut("blue")


# -- the film set (numpy) -------------------------------------------------------------------

@pytest.mark.parametrize("w,h,spw", [(1, 1, 1), (4, 4, 1), (3, 5, 2), (16, 9, 4), (40, 7, 16),
                                     (7, 40, 16), (64, 64, 64)])
def test01_exact_count_sorted_by_pixel(lut, w, h, spw):
    fs = film_set(w, h, spw, [1, w, h], lut)
    assert fs.count == w * h * spw == len(fs.frac) == int(fs.start[-1])
    q = fs.pixels_of_points()
    assert np.all(np.diff(q) >= 0)                          # lane order = row-major pixels
    assert np.array_equal(fs.hint, q[np.arange(w * h) * spw])
    if w * h >= 64:                                         # blue noise: counts vary little
        assert fs.counts().var() < 0.5 * spw


def test02_non_square_and_stationary(lut):
    """Points per pixel, pooled over seeds, are uniform over a 40x10 film (no distortion
    along either axis, no edge or corner effect); chi^2 over 2x2-pixel cells."""
    from scipy.stats import chi2
    w, h, spw, seeds = 40, 10, 4, 40
    counts = np.zeros((h, w))
    sub = np.zeros((4, 4))                                  # position inside the pixel
    for s in range(seeds):
        fs = film_set(w, h, spw, [7, s], lut)
        counts += fs.counts().reshape(h, w)
        np.add.at(sub, (fs.frac[:, 1] // 64, fs.frac[:, 0] // 64), 1)
    cells = counts.reshape(h // 2, 2, w // 2, 2).sum(axis=(1, 3)).ravel()
    expected = seeds * spw * 4
    stat = ((cells - expected) ** 2 / expected).sum()
    # blue noise counts vary far less than Poisson: this only catches a density bias
    assert stat < chi2.ppf(0.999, len(cells) - 1)
    assert np.allclose(counts.mean(axis=0), seeds * spw, rtol=0.15)   # columns
    assert np.allclose(counts.mean(axis=1), seeds * spw, rtol=0.1)    # rows
    assert np.allclose(sub, sub.mean(), rtol=0.1)
    # a different seed gives a different set
    a, b = film_set(w, h, spw, [7, 0], lut), film_set(w, h, spw, [7, 1], lut)
    assert not np.array_equal(a.frac, b.frac)
    assert np.array_equal(a.frac, film_set(w, h, spw, [7, 0], lut).frac)


def test02b_counts_within_the_prebuilt_range_and_film_banks(lut):
    """Film sets' pixel counts stay within ``film_count_range`` (the per-pixel banks built
    before the first render); a film bank keeps every set's points (reordered) and pairs
    it with permutations of 0 .. n - 1."""
    from trihex.plugins.sampler import film_bank, film_count_range
    for spw in (1, 4, 16, 64):
        lo, hi = film_count_range(spw)
        for s in range(3):
            c = film_set(48, 40, spw, [3, s], lut).counts()
            assert c.max() <= hi and (c[c > 0].min() >= lo or spw == 1)
    bank = np.random.default_rng(0).random((8, 5, 2)).astype(np.float32)
    pts, perm = film_bank(bank, 7)
    pts, perm = pts.reshape(8, 5, 2), perm.reshape(8, 5)
    assert all(sorted(map(tuple, a)) == sorted(map(tuple, b)) for a, b in zip(pts, bank))
    assert not np.array_equal(pts, bank)
    assert np.array_equal(np.sort(perm, axis=1), np.tile(np.arange(5), (8, 1)))
    again = film_bank(bank, 7)
    assert np.array_equal(again[0], pts.reshape(-1)) and np.array_equal(again[1], perm.ravel())


# -- the sampler ----------------------------------------------------------------------------

def _sampler(w, h, spp, **props):
    return mi.load_dict({"type": "trihex", "sample_count": spp, "mode": "film",
                         "film_width": w, "film_height": h, "film_points": "trihex", **props})


def _film_points(sampler, w, h, spw):
    off = np.array(sampler.next_2d(), dtype=np.float64).T
    pixel = np.arange(w * h * spw) // spw
    return off + np.stack([pixel % w, pixel // w], axis=1)


@llvm_only
@pytest.mark.filterwarnings("ignore:.*filter unchecked")
def test03_lanes_get_the_film_set(llvm, lut):
    """Lane l's film position (pixel l // spw + the first next_2d) is point l of the film set
    for the render seed and pass; the other dimensions are in [0, 1)."""
    w, h, spp = 13, 7, 8
    s = _sampler(w, h, spp, seed=5)
    s.seed(3, w * h * spp)
    p = _film_points(s, w, h, spp)
    fs = film_set(w, h, spp, [5, 3, 0, 0xF11A], lut)
    q = fs.pixels_of_points()
    assert np.array_equal(np.floor(p[:, 1]) * w + np.floor(p[:, 0]), q)
    cell = (p - np.floor(p)) * 256 - fs.frac                # jitter inside the 1/256 cell
    assert cell.min() > -1e-3 and cell.max() < 1 + 1e-3
    for _ in range(3):
        v = np.array(s.next_2d())
        u = np.array(s.next_1d())
        assert v.min() >= 0 and v.max() < 1 and u.min() >= 0 and u.max() < 1
    # next_1d: every pixel's ranks hit every 1/n stratum of its count n
    s.seed(3, w * h * spp)
    s.next_2d()
    u = np.array(s.next_1d())
    n = fs.counts()[q]
    for pix in range(0, w * h, 11):
        m = q == pix
        assert sorted(np.floor(u[m] * n[m]).astype(int)) == list(range(n[m][0]))


@llvm_only
@pytest.mark.filterwarnings("ignore:.*filter unchecked")
def test04_passes_each_draw_a_fresh_film_set(llvm, lut):
    w, h, spp, spw = 6, 5, 8, 4
    s = _sampler(w, h, spp)
    s.seed(2, w * h * spw)                                   # two passes of 4
    first = _film_points(s, w, h, spw)
    s.advance()
    second = _film_points(s, w, h, spw)
    for k, p in enumerate((first, second)):
        q = film_set(w, h, spw, [0, 2, k, 0xF11A], lut).pixels_of_points()
        assert np.array_equal(np.floor(p[:, 1]) * w + np.floor(p[:, 0]), q)
    assert not np.allclose(first, second)


@llvm_only
def test05_bad_film_properties(llvm):
    with pytest.raises(Exception, match=r"\[trihex sampler\] property 'mode' must be one of"):
        mi.load_dict({"type": "trihex", "mode": "screen"})
    with pytest.raises(Exception, match="'film_width' and 'film_height' go together"):
        mi.load_dict({"type": "trihex", "mode": "film", "film_height": 8})
    with pytest.raises(Exception, match="property 'film_width' must be >= 1"):
        mi.load_dict({"type": "trihex", "mode": "film", "film_width": 0, "film_height": 8})
    with pytest.raises(Exception, match="property 'film_height' must be an integer"):
        mi.load_dict({"type": "trihex", "mode": "film", "film_width": 8, "film_height": "8"})
    with pytest.raises(PluginError, match="not a multiple of the 8x4 film's 32 pixels"):
        _sampler(8, 4, 4).seed(0, 100)
    blind = mi.load_dict({"type": "trihex", "mode": "film", "sample_count": 4})
    with pytest.raises(PluginError, match="mode 'film' on a wavefront of 256 lanes whose film "
                                          "is unknown: set the properties 'film_width'"):
        blind.seed(0, 256)
    sc = mi.load_dict(_scene(8, 6, 4, film_width=6, film_height=8))   # swapped
    with pytest.raises(PluginError, match=r"film_width x film_height = 6x8 do not match the "
                                          r"sensor's sample grid 8x6"):
        sc.integrator().render(sc, sc.sensors()[0], 0, 0)


# -- renders --------------------------------------------------------------------------------

def _ramp(res: int = 256) -> np.ndarray:
    """An RGB bitmap whose red is u and green v (texel centres): linear over the plane."""
    t = (np.arange(res) + 0.5) / res
    u, v = np.meshgrid(t, t)
    return np.stack([u, v, np.zeros_like(u)], axis=-1).astype(np.float32)


def _scene(w, h, spp, sampler="trihex", rfilter="gaussian", integrator="path",
           film=None, **props) -> dict:
    """An orthographic camera facing an emitter whose radiance is a linear ramp of the film
    position (a position-coded texture): an image whose pixels come from the wrong film
    positions is off by multiples of 1/W."""
    film_d = {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": rfilter},
              "pixel_format": "rgb", **(film or {})}
    samp = {"type": sampler, "sample_count": spp, **props}
    if sampler == "trihex":
        samp.setdefault("mode", "film")
    return {"type": "scene",
            "integrator": {"type": integrator, "max_depth": 1} if integrator != "ptracer"
            else {"type": "ptracer", "max_depth": 2},
            "sensor": {"type": "orthographic" if integrator != "ptracer" else "perspective",
                       "film": film_d, "sampler": samp,
                       "to_world": mi.ScalarTransform4f().look_at([0, 0, 2], [0, 0, 0],
                                                                  [0, 1, 0])},
            "plane": {"type": "rectangle",
                      "to_world": mi.ScalarTransform4f().scale([3, 3, 1]),
                      "emitter": {"type": "area", "radiance": {
                          "type": "bitmap", "bitmap": mi.Bitmap(_ramp()), "raw": True,
                          "filter_type": "bilinear"}}}}


def _render(d: dict, seed: int = 0) -> np.ndarray:
    return np.array(mi.render(mi.load_dict(d), seed=seed), dtype=np.float64)[..., :2]


@llvm_only
@pytest.mark.parametrize("case", ["non-square", "crop", "border", "two-passes"])
def test06_position_coded_render(llvm, case):
    """Film mode renders the ramp as the independent sampler does (same film, filter,
    crop, border, passes): a lane credited to the wrong pixel, a distorted or misplaced film
    set would be off by >= 1/W (here 0.02) across the image."""
    w, h, film = 48, 30, {}
    if case == "crop":
        film = {"crop_offset_x": 9, "crop_offset_y": 5, "crop_width": 30, "crop_height": 17}
    elif case == "border":
        film = {"sample_border": True}
    d_ref = _scene(w, h, 256, sampler="independent", film=film)
    d = _scene(w, h, 16, film=film)
    if case == "two-passes":
        d["integrator"]["samples_per_pass"] = 8
        mi.set_log_level(mi.LogLevel.Error)                 # 'samples_per_pass' deprecated
    try:
        ref = _render(d_ref, seed=1)
        img = _render(d, seed=2)
        sc = mi.load_dict(d)
        mi.render(sc, seed=3)
        text = str(sc.sensors()[0].sampler())
    finally:
        mi.set_log_level(mi.LogLevel.Warn)
    assert img.shape == ref.shape
    err = np.abs(img - ref)
    assert err.mean() < 0.0015 and err.max() < 0.01, (err.mean(), err.max())
    grid = {"crop": "30x17", "border": "52x34"}.get(case, "48x30")
    spw = 8 if case == "two-passes" else 16
    assert "mode='film (tiles " in text and f"film={grid}, samples_per_wavefront={spw}" in text


@llvm_only
def test07_seed_0_1_after_render_and_reproducible(llvm):
    d = _scene(24, 16, 8)
    sc = mi.load_dict(d)
    s = sc.sensors()[0].sampler()
    a = np.array(mi.render(sc, seed=4))
    assert s.wavefront_size() == 1 and s.fl_offset is None    # mi.render's seed(0, 1)
    v = np.array(s.next_2d())
    assert v.shape == (2, 1) and 0 <= v.min() and v.max() < 1
    b = np.array(mi.render(sc, seed=4))
    c = np.array(mi.render(sc, seed=5))
    # same seed: the same samples; a non-box filter's splats are summed in thread order, so
    # Mitsuba's image agrees only to float rounding (multijitter too), not bit for bit
    assert np.allclose(a, b, rtol=1e-5, atol=1e-6)
    assert np.abs(a - c).max() > 100 * max(np.abs(a - b).max(), 1e-6)
    assert "film=24x16, samples_per_wavefront=8" in str(s)


@llvm_only
def test08_box_filter_and_ptracer_fall_back_to_pixel_mode(llvm):
    """Film positions outside the pixel would bias a box-filtered image: film mode warns
    and renders the per-pixel sets; ptracer draws no camera ray from dimension 0."""
    box = _scene(16, 12, 8, rfilter="box")
    with pytest.warns(UserWarning, match="mode 'film' falls back to per-pixel sets for this "
                                         "render: the film's box filter"):
        img = _render(box, seed=1)
    box["sensor"]["sampler"]["mode"] = "pixel"
    assert np.array_equal(img, _render(box, seed=1))
    sc = mi.load_dict(_scene(16, 12, 8, integrator="ptracer"))
    with pytest.warns(UserWarning, match="adjoint integrator"):
        mi.render(sc, seed=1)
    assert "mode='film (per-pixel: adjoint integrator)'" in str(sc.sensors()[0].sampler())


@llvm_only
def test09_clone_prb_and_no_recompilation(llvm):
    """clone() reproduces the film draws; prb (which seeds a clone) finds the film; seeds
    change no kernel."""
    import warnings
    s = _sampler(8, 6, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s.seed(1, 8 * 6 * 4)
    c = s.clone()
    for _ in range(3):
        assert np.array_equal(np.array(s.next_2d()), np.array(c.next_2d()))
        assert np.array_equal(np.array(s.next_1d()), np.array(c.next_1d()))
    d = _scene(24, 16, 8)
    ref = _render(d, seed=1)
    d["integrator"] = {"type": "prb", "max_depth": 1}
    assert np.abs(_render(d, seed=1) - ref).mean() < 0.002
    sc = mi.load_dict(_scene(24, 16, 8))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        hashes = []
        for seed in range(3):
            dr.kernel_history()
            dr.eval(mi.render(sc, seed=seed))
            hashes.append(sorted(k["hash"] for k in dr.kernel_history()
                                 if k["type"] == dr.KernelType.JIT))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert hashes[1] == hashes[2]


def test10_scalar_film_mode_is_pixel_mode(scalar):
    vals = []
    for mode in ("pixel", "film"):
        s = mi.load_dict({"type": "trihex", "sample_count": 4, "mode": mode})
        s.seed(3)
        vals.append([tuple(s.next_2d()) for _ in range(5)])
    assert vals[0] == vals[1]
    assert "mode='film (scalar: per-pixel)'" in str(s)
