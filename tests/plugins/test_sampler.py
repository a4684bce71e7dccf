"""The Mitsuba sampler plugin 'trihex' in scalar_rgb and llvm_ad_rgb."""

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from trihex.plugins.filmsize import find_film  # noqa: E402
from trihex.plugins.registry import PluginError  # noqa: E402
from trihex.plugins.sampler import register, samples_per_wavefront  # noqa: E402

from helpers import VARIANTS, llvm_only  # noqa: E402


@pytest.fixture(params=VARIANTS)
def variant(request):
    mi.set_variant(request.param)
    register()
    return request.param


def _draw(sampler, spp: int, pixels: int, dims: int = 3):
    """(dims, pixels, spp, 2) next_2d values and (pixels, spp) next_1d values."""
    if dr.is_jit_v(mi.Float):
        sampler.seed(0, pixels * spp)
        pts = [np.array(sampler.next_2d()).T.reshape(pixels, spp, 2) for _ in range(dims)]
        one = np.array(sampler.next_1d()).reshape(pixels, spp)
        return np.stack(pts), one
    pts = np.zeros((dims, pixels, spp, 2))
    one = np.zeros((pixels, spp))
    for p in range(pixels):
        sampler.seed(p)
        for s in range(spp):
            for d in range(dims):
                pts[d, p, s] = list(sampler.next_2d())
            one[p, s] = sampler.next_1d()
            sampler.advance()
    return pts, one


def test01_values_in_unit_square_and_pixel_sets_differ(variant):
    spp = 16
    s = mi.load_dict({"type": "trihex", "sample_count": spp})
    pts, one = _draw(s, spp, pixels=8)
    assert pts.min() >= 0 and pts.max() < 1 and one.min() >= 0 and one.max() < 1
    assert not np.allclose(pts[0, 0], pts[0, 1])           # decorrelated across pixels
    assert not np.allclose(pts[0, 0], pts[1, 0])           # and across dimensions
    # next_1d is stratified: one value per 1/spp stratum in every pixel
    assert all(len(set(np.floor(row * spp).astype(int))) == spp for row in one)


def _one_per_stratum(x: np.ndarray, n: int) -> bool:
    """One value per 1/n stratum; a float32 value rounded up onto a stratum's lower edge
    (x n within 1e-5 above an integer that another value holds) counts as the stratum
    below, where it was drawn (multijitter rounds the same way)."""
    f = np.floor(x * n).astype(int)
    values, counts = np.unique(f, return_counts=True)
    for v in values[counts > 1]:
        f[(f == v) & (x * n - v < 1e-5)] -= 1
    return sorted(f) == list(range(n))


@llvm_only
def test02_pixel_histograms_stratified_like_multijitter():
    """Per-pixel 8x8 histograms of 64 samples: count variance of the default film position
    (``pixel_points='cmj'``: one point per cell and per 1/spp stratum, as multijitter's)
    and of the trihex bank sets (``pixel_points='trihex'``) vs independent (Poisson, ~1)
    and multijitter (0 on the cells it stratifies)."""
    mi.set_variant("llvm_ad_rgb")
    register()
    spp, pixels = 64, 512
    var, strata, exact = {}, {}, {}
    for name, props in (("independent", {}), ("multijitter", {}), ("trihex", {}),
                        ("trihex-bank", {"pixel_points": "trihex"})):
        s = mi.load_dict({"type": name.split("-")[0], "sample_count": spp, **props})
        s.set_samples_per_wavefront(spp) if name in ("independent", "multijitter") else None
        s.seed(0, pixels * spp)
        p = np.array(s.next_2d()).T.reshape(pixels, spp, 2)
        cell = np.floor(p[..., 0] * 8).astype(int) * 8 + np.floor(p[..., 1] * 8).astype(int)
        counts = np.stack([np.bincount(c, minlength=64) for c in cell])
        var[name] = counts.var()
        # 1D projections: distinct 1/spp strata (up to the toroidal shift of the strata)
        x = np.sort(p[..., 0], axis=1)
        gaps = np.diff(np.concatenate([x, x[:, :1] + 1], axis=1), axis=1)
        strata[name] = np.abs(gaps - 1 / spp).max()
        exact[name] = all(_one_per_stratum(p[i, :, c], spp)
                          for i in range(pixels) for c in range(2))
    assert var["multijitter"] < 0.05
    assert var["independent"] > 0.8
    assert var["trihex"] == 0 and exact["trihex"] and exact["multijitter"]
    assert var["trihex-bank"] < 0.35 * var["independent"]
    assert strata["trihex-bank"] < 1e-5       # exactly one x per shifted 1/spp stratum
    assert "pixel_points='cmj'" in str(mi.load_dict({"type": "trihex"}))


@llvm_only
def test03_marginally_uniform():
    """Sample s of every pixel is uniform over [0,1)^2 across pixels (chi^2, 8x8 cells)."""
    from scipy.stats import chi2
    mi.set_variant("llvm_ad_rgb")
    register()
    spp, pixels = 16, 8192
    s = mi.load_dict({"type": "trihex", "sample_count": spp})
    s.seed(3, pixels * spp)
    p = np.array(s.next_2d()).T.reshape(pixels, spp, 2)[:, 5]
    cell = np.floor(p[:, 0] * 8).astype(int) * 8 + np.floor(p[:, 1] * 8).astype(int)
    counts = np.bincount(cell, minlength=64)
    stat = ((counts - pixels / 64) ** 2 / (pixels / 64)).sum()
    assert stat < chi2.ppf(0.999, 63)


def test04_clone_reproduces(variant):
    spp = 4
    s = mi.load_dict({"type": "trihex", "sample_count": spp, "film_width": 4, "film_height": 4})
    jit = dr.is_jit_v(mi.Float)
    s.seed(7, 16 * spp) if jit else s.seed(7)
    s.next_2d()
    s.next_1d()
    c = s.clone()
    for _ in range(3):
        assert np.array_equal(np.array(s.next_2d()), np.array(c.next_2d()))
        assert np.array_equal(np.array(s.next_1d()), np.array(c.next_1d()))
        s.advance()
        c.advance()
    f = s.fork()
    assert f.sample_count() == spp


@llvm_only
def test05_reseeding_does_not_recompile():
    mi.set_variant("llvm_ad_rgb")
    register()
    s = mi.load_dict({"type": "trihex", "sample_count": 8})
    hashes = []
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        for seed in range(3):
            dr.kernel_history()
            s.seed(mi.UInt32(seed), 64)
            dr.eval(s.next_2d(), s.next_1d())
            h = [k["hash"] for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]
            hashes.append(tuple(h))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert hashes[1] == hashes[2]
    assert all(hashes[1])


def _scene(integrator: str, spp: int, res: int = 16):
    return {"type": "scene", "integrator": {"type": integrator},
            "sensor": {"type": "perspective",
                       "film": {"type": "hdrfilm", "width": res, "height": res,
                                "rfilter": {"type": "box"}},
                       "sampler": {"type": "trihex", "sample_count": spp}},
            "emitter": {"type": "constant"},
            "rect": {"type": "rectangle", "bsdf": {"type": "diffuse"},
                     "to_world": mi.ScalarTransform4f().translate([0, 0, 5]).rotate([0, 1, 0], 180).scale(1.5)}}


@pytest.mark.parametrize("integrator", ["path", "direct", "prb"])
def test06_renders(variant, integrator):
    if variant == "scalar_rgb" and integrator == "prb":
        pytest.skip("prb is a JIT (AD) integrator")
    res = 16 if variant != "scalar_rgb" else 6
    img = np.array(mi.render(mi.load_dict(_scene(integrator, 8, res))))
    assert img.shape == (res, res, 3) and np.isfinite(img).all()
    # a diffuse white plane under a unit constant environment: radiance ~ 0.5 (albedo)
    assert 0.3 < img[res // 2, res // 2].mean() < 0.7


@pytest.mark.parametrize("props,message", [
    ({"sample_count": 0}, "sample_count"),
    ({"sample_count": 4, "table": "no_such_table"}, "table"),
    ({"sample_count": 4, "colour": 3}, "unknown property 'colour'"),
    ({"sample_count": 4, "sets": 0}, "sets"),
    ({"sets": 2 ** 40}, "property 'sets' must be in [1, 16384]"),
    ({"sets": "many"}, "property 'sets' must be an integer"),
    ({"sample_count": 2 ** 31}, "property 'sample_count' must be in [1, 1048576]"),
    ({"sample_count": "x"}, "property 'sample_count' must be an integer"),
    ({"seed": -1}, "property 'seed'"),
    ({"projections": "grid"}, "property 'projections' must be one of"),
    ({"film_width": 32}, "'film_width' and 'film_height' go together"),
    ({"film_width": 0, "film_height": 4}, "property 'film_width' must be >= 1"),
])
def test07_bad_properties(variant, props, message):
    """Every bad property fails at once, the last line naming the property and the limit."""
    with pytest.raises(Exception) as exc:
        mi.load_dict({"type": "trihex", **props})
    last = str(exc.value).splitlines()[-1]
    assert "[trihex sampler]" in last and message in last, str(exc.value)


def test08_sample_count_limit_in_set_sample_count(variant):
    s = mi.load_dict({"type": "trihex"})
    with pytest.raises(PluginError, match=r"'sample_count' must be in \[1, 1048576\]"):
        s.set_sample_count(2 ** 21)
    assert s.sample_count() == 4


@llvm_only
def test09_unseeded_jit_sampler_refuses_to_draw():
    mi.set_variant("llvm_ad_rgb")
    register()
    with pytest.raises(PluginError, match="seed"):
        mi.load_dict({"type": "trihex"}).next_2d()


def test10_str_shows_real_set_count_before_seeding(variant):
    with pytest.warns(UserWarning, match="adjusted to 64"):
        s = mi.load_dict({"type": "trihex", "sample_count": 2 ** 16})
    assert "sets=64" in str(s) and "film=" not in str(s)
    s = mi.load_dict({"type": "trihex", "film_width": 8, "film_height": 2})
    assert "film=8x2" in str(s)


# -- passes (samples_per_pass) ---------------------------------------------------------

@pytest.mark.parametrize("wavefront,spp,film,spw", [
    (1, 16, None, 1), (1, 16, (32, 32), 1),            # mi.render's re-seed with one lane
    (8, 16, None, 8), (64, 16, None, 16),              # one pixel per wavefront / spp lanes
    (1024 * 4, 16, (32, 32), 4), (1024 * 16, 16, (32, 32), 16)])
def test11_samples_per_wavefront(wavefront, spp, film, spw):
    assert samples_per_wavefront(wavefront, spp, film) == spw


@pytest.mark.parametrize("wavefront,spp,film,message", [
    (100, 16, (4, 4), "not a multiple of the 4x4 film's 16 pixels"),
    (48, 16, (4, 4), "sample_count = 16 is not a multiple of the 3 samples"),
    (16 * 32, 16, (4, 4), "sample_count = 16 is not a multiple of the 32 samples"),
    (40, 16, None, "not a multiple of sample_count = 16 and the film is unknown"),
    (6, 16, None, "sample_count = 16 is not a multiple of the 6 samples")])
def test12_unsupported_layouts_refused(wavefront, spp, film, message):
    with pytest.raises(PluginError, match=r"^\[trihex sampler\] ") as exc:
        samples_per_wavefront(wavefront, spp, film)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def _passes(sampler, pixels: int, spp: int, spw: int, dims: int = 3) -> np.ndarray:
    """(pixels, spp, dims, 3) next_2d and next_1d values drawn in spp/spw passes of spw lanes
    per pixel, reassembled by sample index."""
    sampler.seed(5, pixels * spw)
    out = np.zeros((pixels, spp, dims, 3))
    for p in range(spp // spw):
        vals = [np.column_stack([np.array(sampler.next_2d()).T, np.array(sampler.next_1d())])
                for _ in range(dims)]
        out[:, p * spw:(p + 1) * spw] = np.stack(vals, axis=1).reshape(pixels, spw, dims, 3)
        sampler.advance()
    return out


@llvm_only
@pytest.mark.parametrize("slots", ["", "1"])
def test13_passes_visit_the_single_pass_samples(slots):
    """With the film known, spp/spw passes give every pixel exactly the samples of one pass."""
    mi.set_variant("llvm_ad_rgb")
    register()
    spp, props = 16, {"film_width": 4, "film_height": 2, "emitter_slots": slots}
    s = mi.load_dict({"type": "trihex", "sample_count": spp, **props})
    whole = _passes(s, 8, spp, spp)
    for spw in (1, 4, 8):
        assert np.array_equal(_passes(s, 8, spp, spw), whole), spw
    assert "samples_per_wavefront=8" in str(s)


@llvm_only
def test14_scalar_matches_one_lane_jit():
    """The scalar path (seed per pixel, advance per sample) is the JIT one-lane path."""
    vals = {}
    for v in ("scalar_rgb", "llvm_ad_rgb"):
        mi.set_variant(v)
        register()
        s = mi.load_dict({"type": "trihex", "sample_count": 4})
        s.seed(3, 1) if v != "scalar_rgb" else s.seed(3)
        rows = []
        for _ in range(9):                                  # past one full set
            rows.append([*np.ravel(s.next_2d()), *np.ravel(s.next_1d()), *np.ravel(s.next_2d())])
            s.advance()
        vals[v] = np.array(rows, dtype=np.float64)
    assert np.allclose(vals["scalar_rgb"], vals["llvm_ad_rgb"], atol=1e-6)
    assert len({tuple(r) for r in vals["scalar_rgb"]}) == 9


def _cornell(spp: int, samples_per_pass: int | None = None, res: int = 32, **props) -> dict:
    d = mi.cornell_box()
    d["sensor"]["film"].update(width=res, height=res, rfilter={"type": "box"})
    d["sensor"]["sampler"] = {"type": "trihex", "sample_count": spp, **props}
    if samples_per_pass:
        d["integrator"]["samples_per_pass"] = samples_per_pass
    return d


@pytest.fixture
def quiet():
    """llvm_ad_rgb with Mitsuba's warnings ('samples_per_pass' is deprecated) muted."""
    mi.set_variant("llvm_ad_rgb")
    register()
    level = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)
    yield
    mi.set_log_level(level)


@llvm_only
def test15_samples_per_pass_renders_like_one_pass(quiet):
    """Cornell box 32x32, 16 spp, box filter: samples_per_pass=4 gives the single-pass image
    (the old lane mapping assigned samples to the wrong pixels: 4x the MSE)."""
    d = _cornell(1024)
    d["sensor"]["sampler"] = {"type": "independent", "sample_count": 1024}
    ref = np.array(mi.render(mi.load_dict(d), seed=99))
    one = mi.load_dict(_cornell(16))
    img_one = np.array(mi.render(one, seed=0))
    four = mi.load_dict(_cornell(16, samples_per_pass=4))
    img_four = np.array(mi.render(four, seed=0))
    mse_one, mse_four = ((img_one - ref) ** 2).mean(), ((img_four - ref) ** 2).mean()
    print(f"MSE vs 1024 spp reference: single pass {mse_one:.6g}, samples_per_pass=4 "
          f"{mse_four:.6g} (ratio {mse_four / mse_one:.4f})")
    assert mse_four <= 1.2 * mse_one
    assert np.abs(img_four - img_one).max() < 1e-4
    assert "film=32x32, samples_per_wavefront=4" in str(four.sensors()[0].sampler())


@llvm_only
def test16_samples_per_pass_with_sample_border(quiet):
    """Gaussian filter with sample_border, per-pixel mode: the grid is the crop plus twice
    the filter border."""
    def scene(samples_per_pass=None):
        d = _cornell(16, samples_per_pass, res=12)
        d["sensor"]["film"].update(rfilter={"type": "gaussian"}, sample_border=True)
        d["sensor"]["sampler"]["mode"] = "pixel"     # film mode: a fresh film set a pass
        return mi.load_dict(d)
    one = np.array(mi.render(scene(), seed=1))
    sc = scene(8)
    two = np.array(mi.render(sc, seed=1))
    assert np.abs(two - one).max() < 1e-4
    assert "film=16x16, samples_per_wavefront=8" in str(sc.sensors()[0].sampler())


@llvm_only
def test17_ptracer_samples_the_full_film(quiet):
    """An adjoint integrator (ptracer) seeds the full film size, not the crop."""
    def render(samples_per_pass=None):
        d = _cornell(4, samples_per_pass, res=16)
        d["sensor"]["film"].update(crop_width=8, crop_height=8)
        d["integrator"]["type"] = "ptracer"
        sc = mi.load_dict(d)
        return np.array(mi.render(sc, seed=2)), str(sc.sensors()[0].sampler())
    (one, _), (two, text) = render(), render(2)
    assert np.abs(two - one).max() < 1e-4
    assert "film=16x16, samples_per_wavefront=2" in text


def _render_blind(d: dict, spp: int):
    """integrator.render with the sensor given by index: no Python frame holds the scene or
    the sensor, so the sampler cannot find its film."""
    return mi.load_dict(d["integrator"]).render(mi.load_dict(d), 0, 0, spp)


@llvm_only
def test18_multi_pass_without_film_refused(quiet):
    with pytest.raises(PluginError, match="samples_per_pass.*'film_width' and 'film_height'"):
        _render_blind(_cornell(16, samples_per_pass=4, res=8), 16)
    ref = np.array(mi.render(mi.load_dict(_cornell(16, res=8)), seed=0))
    fixed = np.array(_render_blind(_cornell(16, 4, res=8, film_width=8, film_height=8), 16))
    assert np.abs(fixed - ref).max() < 1e-4
    single = np.array(_render_blind(_cornell(16, res=8), 16))     # one pass needs no film
    assert np.abs(single - ref).max() < 1e-4


@llvm_only
def test19_wrong_wavefront_for_the_found_film_refused():
    mi.set_variant("llvm_ad_rgb")
    register()
    sensor = mi.load_dict(_cornell(16, res=8)).sensors()[0]
    with pytest.raises(PluginError, match="not a multiple of the 8x8 film's 64 pixels"):
        sensor.sampler().seed(0, 100)


def test20_find_film(variant):
    """The sensor's sample grid from a frame holding the scene or the sensor; identity only."""
    d = {"type": "scene", "sensor": {
        "type": "perspective", "sampler": {"type": "trihex"},
        "film": {"type": "hdrfilm", "width": 40, "height": 30, "crop_width": 20,
                 "crop_height": 10, "rfilter": {"type": "gaussian"}, "sample_border": True}}}
    scene = mi.load_dict(d)
    sampler = scene.sensors()[0].sampler()
    assert sampler is scene.sensors()[0].sampler()     # nanobind: the same Python object
    assert find_film(sampler) == (24, 14)              # crop + 2 * gaussian border (2)
    del scene
    assert find_film(sampler) is None                  # no frame holds the scene now
    sensor = mi.load_dict(d["sensor"])
    sampler = sensor.sampler()
    assert find_film(sampler) == (24, 14)
    ptracer = mi.load_dict({"type": "ptracer"})        # a local adjoint integrator:
    assert isinstance(ptracer, mi.AdjointIntegrator)
    assert find_film(sampler) == (40, 30)              # the full film
    assert find_film(mi.load_dict({"type": "trihex"})) is None
