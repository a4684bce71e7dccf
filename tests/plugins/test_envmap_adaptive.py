"""Method (b): exact-intensity adaptive sampling and the ``trihex_envmap`` emitter."""
import numpy as np
import pytest
from scipy import stats

from trihex.runtime.adaptive_exact import ExactSampler
from trihex.runtime.density import DensityError, from_callable, from_image
from trihex.plugins.lightpool import bilinear, cell_density, latlong, map_luminance, warp_tables
from trihex.runtime.lut import load_lut


@pytest.fixture(scope="module")
def lut():
    return load_lut("blue")


def blob(h: int = 32, w: int = 64) -> np.ndarray:
    """A smooth sky with a bright blob (peak/mean ~ 60) and a black lower band."""
    y, x = np.mgrid[0:h, 0:w]
    img = 0.2 + 40.0 * np.exp(-((x - 40) ** 2 + (y - 9) ** 2) / 6.0)
    img[y > 0.8 * h] = 0.0
    return img


def binned_chi2(pts: np.ndarray, expected: np.ndarray) -> float:
    """p-value of the (H, W) histogram of pts against expected counts (cells >= 5)."""
    h, w = expected.shape
    hist = np.histogram2d(pts[:, 1], pts[:, 0], bins=(h, w), range=[[0, 1], [0, 1]])[0]
    m = expected > 5
    chi = ((hist[m] - expected[m]) ** 2 / expected[m]).sum()
    return float(stats.chi2.sf(chi, m.sum() - 1))


@pytest.mark.parametrize("fixed", [False, True])
def test01_intensity_is_the_density(lut, fixed):
    """Histogram of 600 placements x 64 points against n * density (8 x 16 bins)."""
    img = blob()
    plan = ExactSampler(64.0, from_image(img), lut)
    pts, owner = plan.sample_sets(600, seed=3, fixed=fixed)
    counts = np.bincount(owner, minlength=600)
    if fixed:
        assert (counts == 64).all()
    else:
        assert abs(counts.mean() - 64) < 1.0
    cell = img.reshape(8, 4, 16, 4).mean(axis=(1, 3))
    expected = cell / cell.sum() * len(pts)
    assert binned_chi2(pts, expected) > 1e-3
    # zero density: no point in the black band (rows 26..31 of 32)
    assert (pts[:, 1] < 26 / 32).all()


def test01b_intensity_at_tiny_counts(lut):
    """n = 4 with a left half at 1e-6 of the right (0.08 points expected there over 20,000
    placements): so dim that a root level above the sampling levels would hold it in its
    band, where the keys lack uniform slot digits (that kept hundreds)."""
    img = np.ones((32, 64))
    img[:, :32] = 1e-6
    plan = ExactSampler(4.0, from_image(img), lut)
    pts, _ = plan.sample_sets(20000, seed=9)
    assert np.count_nonzero(pts[:, 0] < 0.5) <= 3
    assert abs(len(pts) / 20000 - 4.0) < 0.05


def test02_exact_needs_an_image_and_a_positive_count(lut):
    with pytest.raises(DensityError, match="image density"):
        ExactSampler(10.0, from_callable(lambda p: p[:, 0] + 0.1, grid=16), lut)
    with pytest.raises(DensityError, match="count"):
        ExactSampler(0.0, from_image(blob()), lut)


def test03_cell_density_and_warp_tables():
    rgb = np.random.default_rng(1).random((6, 10, 3))
    lum = map_luminance(rgb)
    # texel centres reproduce the texels (u = (x + 1/2) / W; v = y / (H - 1))
    centres = np.array([[(3 + 0.5) / 10, 2 / 5], [(9 + 0.5) / 10, 4 / 5]])
    assert np.allclose(bilinear(lum, centres), [lum[2, 3], lum[4, 9]])
    # each equal-area cell holds the mean of the interpolant over it
    d = cell_density(lum, supersample=64, shape=lum.shape)
    g = (np.arange(600) + 0.5) / 600
    st = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    vals = bilinear(lum, latlong(st)).reshape(600, 600)
    assert np.allclose(d, vals.reshape(6, 100, 10, 60).mean(axis=(1, 3)), rtol=2e-3)
    # the separable mean equals bilinear() at every midpoint averaged per cell (a grid
    # finer than the map, odd sizes, k = 3)
    e = cell_density(lum, supersample=3, shape=(7, 13))
    gs, gt = (np.arange(39) + 0.5) / 39, (np.arange(21) + 0.5) / 21
    pts = np.stack(np.meshgrid(gs, gt), -1).reshape(-1, 2)
    direct = bilinear(lum, latlong(pts)).reshape(7, 3, 13, 3).mean(axis=(1, 3))
    assert np.allclose(e, direct, rtol=1e-13, atol=0)
    # support is kept where the sampled mean vanishes but the interpolant does not
    spike = np.zeros((8, 16))
    spike[0, 3] = 1.0
    ds = cell_density(spike, supersample=1, shape=spike.shape)
    assert ds[0, 3] > 0 and ds[0].sum() > 0 and ds[4:].max() == 0
    # (s, t) = (phi / 2 pi, (1 - cos theta) / 2): the equator is t = 1/2, v = 1/2
    assert np.allclose(latlong(np.array([[0.3, 0.5]])), [[0.3, 0.5]])
    rows, cols = warp_tables(d)
    assert rows[0] == 0 and rows[-1] == 1 and np.all(np.diff(rows) >= 0)
    assert np.allclose(np.diff(rows), d.sum(axis=1) / d.sum(), atol=1e-6)
    assert np.all(cols[:, 0] == 0) and np.all(cols[:, -1] == 1)


def test03b_map_luminance_channels():
    """One-channel (Y), (H, W) and RGBA maps: luminance of what envmap shows."""
    y = np.random.default_rng(3).random((4, 8))
    assert np.allclose(map_luminance(y), y)
    assert np.allclose(map_luminance(y[..., None]), y)
    rgba = np.concatenate([np.repeat(y[..., None], 3, -1), np.ones((4, 8, 1))], -1)
    assert np.allclose(map_luminance(rgba), y)


@pytest.fixture(scope="module")
def mi():
    from trihex.studies import render as rd
    return rd.use_variant()


def write_map(path, rgb):
    import mitsuba as mi_
    mi_.Bitmap(np.ascontiguousarray(rgb, dtype=np.float32)).write(str(path))
    return path


def pool_estimates(mi, em):
    """Every slot of every set once: directions, weights (3, Q, S), pdfs."""
    import drjit as dr
    q = np.repeat(np.arange(em.Q), em.S)
    j = np.tile(np.arange(em.S), em.Q)
    codes = mi.Point2f(((j + 0.5) / em.S).astype(np.float32), ((q + 0.5) / em.Q).astype(np.float32))
    it = dr.zeros(mi.Interaction3f, len(q))
    ds, w = em.sample_direction(it, codes)
    return ds, np.array(w).reshape(3, em.Q, em.S), it


def test04_emitter_integrates_maps(mi, tmp_path):
    """A constant map (integral 4 pi c, closed form) and the blob map (against envmap's own
    estimate): the mean over all sets of each set's estimate is the integral."""
    import drjit as dr
    const = write_map(tmp_path / "const.exr", np.full((16, 32, 3), 0.7))
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(const), "sample_count": 16,
                       "sets": 256})
    ds, weight, it = pool_estimates(mi, em)
    assert np.allclose(weight.mean(axis=(1, 2)), 4 * np.pi * 0.7, rtol=5e-3)
    path = write_map(tmp_path / "blob.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.01)
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(path), "sample_count": 16,
                       "sets": 1024})
    ds, weight, it = pool_estimates(mi, em)
    per_set = weight[1].mean(axis=1)
    ref = mi.load_dict({"type": "envmap", "filename": str(path)})
    n = 1 << 20
    rng = np.random.default_rng(4)
    u = mi.Point2f(rng.random(n).astype(np.float32), rng.random(n).astype(np.float32))
    w_ref = np.array(ref.sample_direction(dr.zeros(mi.Interaction3f, n), u)[1])[1]
    se = np.hypot(per_set.std() / np.sqrt(em.Q), w_ref.std() / np.sqrt(n))
    assert abs(per_set.mean() - w_ref.mean()) < 4 * se
    # pdf_direction returns what sample_direction reported
    pdf = np.array(em.pdf_direction(it, ds))
    reported = np.array(ds.pdf)
    filled = reported > 0                                     # exact count: some slots empty
    assert 0.9 < filled.mean() < 1 and np.all(weight.reshape(3, -1)[:, ~filled] == 0)
    assert np.allclose(pdf[filled], reported[filled], rtol=2e-3)


@pytest.mark.parametrize("count", ["exact", "fixed"])
def test04b_pool_counts(mi, tmp_path, count):
    path = write_map(tmp_path / "b.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.01)
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(path), "sample_count": 32,
                       "sets": 256, "count": count})
    assert abs(em.stats["mean_count"] - 32) < (0.5 if count == "exact" else 1e-9)
    assert (em.stats["overflow_sets"] > 0) == (count == "exact")


def test05_pdf_integrates_to_one(mi, tmp_path):
    import drjit as dr
    path = write_map(tmp_path / "b.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.01)
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(path), "sample_count": 8,
                       "sets": 8})
    n = 512
    g = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(g, g)
    th, ph = v.ravel() * np.pi, u.ravel() * 2 * np.pi
    d = np.stack([np.sin(ph) * np.sin(th), np.cos(th), -np.cos(ph) * np.sin(th)])
    ds = dr.zeros(mi.DirectionSample3f, n * n)
    ds.d = mi.Vector3f(d.astype(np.float32))
    pdf = np.array(em.pdf_direction(dr.zeros(mi.Interaction3f, n * n), ds))
    integral = (pdf * 2 * np.pi ** 2 * np.sin(th)).mean()
    assert abs(integral - 1) < 5e-3


def test06_black_and_tiny_maps(mi, tmp_path):
    import drjit as dr
    black = write_map(tmp_path / "black.exr", np.zeros((8, 16, 3)))
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(black), "sample_count": 4,
                       "sets": 4})
    ds, weight, _ = pool_estimates(mi, em)
    assert np.all(weight == 0) and np.all(np.array(ds.pdf) == 0)
    tiny = write_map(tmp_path / "tiny.exr", np.random.default_rng(2).random((2, 4, 3)) + 0.1)
    em = mi.load_dict({"type": "trihex_envmap", "filename": str(tiny), "sample_count": 4,
                       "sets": 16})
    ds, weight, _ = pool_estimates(mi, em)
    assert np.isfinite(weight).all() and (weight >= 0).all()
    assert dr.width(ds.d) == 64


def test07_bad_properties(mi, tmp_path):
    with pytest.raises(RuntimeError, match="filename"):
        mi.load_dict({"type": "trihex_envmap"})
    with pytest.raises(RuntimeError, match="not found"):
        mi.load_dict({"type": "trihex_envmap", "filename": str(tmp_path / "none.exr")})
    path = write_map(tmp_path / "c.exr", np.ones((4, 8, 3)))
    with pytest.raises(RuntimeError, match="sample_count"):
        mi.load_dict({"type": "trihex_envmap", "filename": str(path), "sample_count": 0})
    with pytest.raises(RuntimeError, match="unknown property"):
        mi.load_dict({"type": "trihex_envmap", "filename": str(path), "bogus": 1})
    with pytest.raises(RuntimeError, match="count"):
        mi.load_dict({"type": "trihex_envmap", "filename": str(path), "count": "some"})
    rgb = np.ones((4, 8, 3))
    rgb[1, 2, 0], rgb[2, 3] = np.nan, np.inf
    bad = write_map(tmp_path / "bad.exr", rgb)
    with pytest.raises(RuntimeError, match="1 NaN, 1 infinite texels"):
        mi.load_dict({"type": "trihex_envmap", "filename": str(bad)})


def test08_sampler_slot_codes(mi):
    """With emitter_slots='1', a pixel's dimension-1 samples address distinct slots of one set."""
    import drjit as dr
    spp = 16
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "emitter_slots": "1"})
    s.seed(7, 4 * spp)                                      # four pixels
    first = np.array(s.next_2d())
    code = np.array(s.next_2d())
    after = np.array(s.next_2d())
    slots = np.floor(code[0] * spp).astype(int).reshape(4, spp)
    assert all(sorted(row) == list(range(spp)) for row in slots)
    ys = code[1].reshape(4, spp)
    assert np.all(ys == ys[:, :1]) and len(np.unique(ys[:, 0])) == 4
    for other in (first, after):                              # other dimensions: points
        assert len(np.unique(other[1])) > spp
    with pytest.raises(RuntimeError, match="emitter_slots"):
        mi.load_dict({"type": "trihex", "emitter_slots": "a"})
    dr.eval()


def test09_render_unbiased_against_envmap(mi, tmp_path):
    """env_diffuse at 24^2: mean of 6 renders (b) vs a high-spp envmap reference."""
    from trihex.studies import render as rd
    path = write_map(tmp_path / "s.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.05)
    params = {"envmap": str(path), "bsdf_samples": 1}
    ref, _ = rd.render(rd.load_scene("env_diffuse", "multijitter", 1024, 24, **params), 1024, 5)
    scene = rd.load_scene("env_diffuse", "trihex_envmap", 16, 24, **params)
    means = np.array([rd.render(scene, 16, 1 + k)[0].mean() for k in range(6)])
    assert np.isfinite(means).all()
    se = means.std(ddof=1) / np.sqrt(len(means))
    assert abs(means.mean() - ref.mean()) < 4 * se + 2e-3 * ref.mean()


def test10_chi2_of_the_pool(mi, tmp_path):
    """mitsuba.chi2 of the pool's directions against pdf_direction (study helper)."""
    from trihex.studies.envmap import chi2_pool
    path = write_map(tmp_path / "b.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.02)
    res = chi2_pool(path, sample_count=16, sets=1024, res=16, ires=32)
    assert res["passed"] and res["points"] > 0.9 * res["slots"]


def test11_scale_and_to_world_follow_envmap(mi, tmp_path):
    """scale multiplies the weights; under to_world the pdf, the radiance and envmap agree."""
    import drjit as dr
    path = write_map(tmp_path / "b.exr", np.repeat(blob()[..., None], 3, axis=-1) + 0.05)
    rot = mi.ScalarTransform4f().rotate([0.6, 0, 0.8], 40)
    base = {"type": "trihex_envmap", "filename": str(path), "sample_count": 16, "sets": 64}
    plain = mi.load_dict(base)
    em = mi.load_dict({**base, "scale": 2.0, "to_world": rot})
    ref = mi.load_dict({"type": "envmap", "filename": str(path), "scale": 2.0, "to_world": rot})
    ds0, w0, _ = pool_estimates(mi, plain)
    ds, w, it = pool_estimates(mi, em)
    assert np.allclose(w, 2 * w0, rtol=1e-4)
    assert np.allclose(np.array(ds.d), np.array(mi.Transform4f(rot) @ ds0.d), atol=1e-5)
    filled = np.array(ds.pdf) > 0
    assert np.allclose(np.array(em.pdf_direction(it, ds))[filled], np.array(ds.pdf)[filled],
                       rtol=2e-3)
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(ds.d))
    si.wi = -ds.d
    assert np.allclose(np.array(em.eval(si)), np.array(ref.eval(si)))


def test12_scalar_variant_is_refused_with_one_line():
    """In a fresh process: scalar_rgb gives a clear error, not a traceback from numpy."""
    import subprocess
    import sys
    code = ("import mitsuba as mi; mi.set_variant('scalar_rgb'); import trihex\n"
            "try:\n mi.load_dict({'type': 'trihex_envmap', 'filename': 'x.exr'})\n"
            "except RuntimeError as e:\n print(str(e).splitlines()[-1])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120).stdout
    assert "needs a JIT variant" in out
