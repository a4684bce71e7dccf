"""The Mitsuba sampler plugin 'trihex' in scalar_rgb and llvm_ad_rgb."""

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from trihex.plugins.sampler import register  # noqa: E402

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


@llvm_only
def test02_pixel_histograms_stratified_like_multijitter():
    """Per-pixel 8x8 histograms of 64 samples: count variance of trihex vs independent
    (Poisson, ~1) and multijitter (0 on the cells it stratifies)."""
    mi.set_variant("llvm_ad_rgb")
    register()
    spp, pixels = 64, 512
    var, strata = {}, {}
    for name in ("independent", "multijitter", "trihex"):
        s = mi.load_dict({"type": name, "sample_count": spp})
        s.set_samples_per_wavefront(spp) if name != "trihex" else None
        s.seed(0, pixels * spp)
        p = np.array(s.next_2d()).T.reshape(pixels, spp, 2)
        cell = np.floor(p[..., 0] * 8).astype(int) * 8 + np.floor(p[..., 1] * 8).astype(int)
        counts = np.stack([np.bincount(c, minlength=64) for c in cell])
        var[name] = counts.var()
        # 1D projections: distinct 1/spp strata (up to the toroidal shift of the strata)
        x = np.sort(p[..., 0], axis=1)
        gaps = np.diff(np.concatenate([x, x[:, :1] + 1], axis=1), axis=1)
        strata[name] = np.abs(gaps - 1 / spp).max()
    assert var["multijitter"] < 0.05
    assert var["independent"] > 0.8
    assert var["trihex"] < 0.35 * var["independent"]
    assert strata["trihex"] < 1e-5            # exactly one x per shifted 1/spp stratum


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
    s = mi.load_dict({"type": "trihex", "sample_count": spp})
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
])
def test07_bad_properties(variant, props, message):
    with pytest.raises(Exception) as exc:
        mi.load_dict({"type": "trihex", **props})
    assert "trihex" in str(exc.value) and message in str(exc.value)
