"""The integrator ``trihex_adaptive``: exact constants, the density it asks for, the floor,
AOVs passed through, and one-line errors for every bad property."""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

from helpers import llvm_only  # noqa: E402
from trihex.plugins import adaptive_film as af  # noqa: E402
from trihex.plugins.allocation import allocate, error_weight, oracle_gain, smooth  # noqa: E402
from trihex.plugins.registry import PluginError  # noqa: E402


def _scene(nested=None, res=(24, 16), filt="gaussian", sampler="trihex", shape=True,
           light=None, **props):
    d = {"type": "scene",
         "integrator": {"type": "trihex_adaptive",
                        "nested": nested or {"type": "path", "max_depth": 3}, **props},
         "sensor": {"type": "perspective", "fov": 40,
                    "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3],
                                                               target=[0, 0, 0], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": res[0], "height": res[1],
                             "rfilter": {"type": filt}},
                    "sampler": {"type": sampler, "sample_count": 16}},
         "light": light or {"type": "constant", "radiance": {"type": "rgb",
                                                              "value": [0.3, 0.5, 0.7]}}}
    if shape:
        d["shape"] = {"type": "sphere", "radius": 0.6, "bsdf": {"type": "diffuse"}}
    return d


# -- the allocation (numpy) ----------------------------------------------------------------

def test01_allocation_spends_the_budget_and_follows_sqrt_v():
    rng = np.random.default_rng(3)
    v = rng.gamma(0.5, 1.0, (20, 30))
    lam = allocate(v, lam0=4.0, budget=12.0, floor=0.1)
    assert lam.mean() == pytest.approx(12.0, rel=1e-12)
    assert lam.min() >= 1.2 - 1e-9                                 # floor * budget
    above = lam > 1.2 + 1e-9
    c = (lam[above] + 4.0) / np.sqrt(v[above])                     # lam0 + lam1 = c sqrt(v)
    assert np.ptp(c) < 1e-9 * c.mean()
    assert (np.sqrt(v[~above]) * c.mean() <= 4.0 + 1.2 + 1e-6).all()


def test02_zero_variance_gets_the_floor_and_no_variance_is_uniform():
    v = np.zeros((8, 8))
    v[:, :4] = 1.0
    lam = allocate(v, lam0=2.0, budget=6.0, floor=0.25)
    assert np.allclose(lam[:, 4:], 1.5) and lam.mean() == pytest.approx(6.0)
    assert np.allclose(allocate(np.zeros((4, 4)), 2.0, 6.0, 0.1), 6.0)


def test03_metric_smoothing_and_oracle():
    mean = np.full((4, 4, 3), 0.5)
    var = np.full((4, 4, 3), 0.26)
    assert np.allclose(error_weight(mean, var, "mse"), 0.26)
    assert np.allclose(error_weight(mean, var, "relmse"), 1.0)
    with pytest.raises(ValueError, match="metric"):
        error_weight(mean, var, "l1")
    img = np.zeros((9, 9))
    img[4, 4] = 1.0
    s = smooth(img, 1.0)
    assert s.sum() == pytest.approx(1.0, rel=1e-2) and s[4, 4] < 0.2
    assert np.allclose(smooth(np.ones((5, 7)), 2.0), 1.0)          # edges not darkened
    assert oracle_gain(np.ones(10)) == pytest.approx(1.0)
    assert oracle_gain(np.r_[np.zeros(9), 1.0]) == pytest.approx(0.1)


def test04_lanes_and_chunks_keep_pixels_whole():
    pix = np.array([5, 1, 5, 0, 1, 5, 2])
    order, rank, count = af.lanes_of(pix, 6)
    assert pix[order].tolist() == [0, 1, 1, 2, 5, 5, 5]
    assert rank.tolist() == [0, 0, 1, 0, 0, 1, 2] and count.tolist() == [1, 2, 2, 1, 3, 3, 3]
    big = np.random.default_rng(1).integers(0, 1 << 21, 5000)          # two radix passes
    assert (af.pixel_order(big, 1 << 21) == np.argsort(big, kind="stable")).all()
    spans = af.chunks(pix[order], limit=2)
    assert spans[0][0] == 0 and spans[-1][1] == 7
    for a, b in spans:
        assert a == 0 or pix[order][a] != pix[order][a - 1]


def test05_pilot_split_refuses_small_budgets():
    assert af.pilot_split(16, 0.25) == (4, 12)
    assert af.pilot_split(8, 0.25) == (4, 4)                  # the least pilot: 2 x 2 spp
    assert af.pilot_split(64, 0.5) == (32, 32)
    with pytest.raises(PluginError, match=r"trihex_adaptive: a budget of 5 spp .* use >= 6 spp"):
        af.pilot_split(5, 0.25)


# -- renders -------------------------------------------------------------------------------

@llvm_only
def test06_constant_radiance_renders_exactly_constant(llvm):
    sc = mi.load_dict(_scene(shape=False))
    img = np.array(mi.render(sc, spp=16, seed=2))
    assert np.abs(img[..., :3] - [0.3, 0.5, 0.7]).max() < 1e-5
    integ = sc.integrator()
    assert "pilot 1536 samples" in str(integ)        # 24 x 16 x 4 exactly
    assert integ.last[1] > 0


@llvm_only
def test07_density_follows_the_request_and_keeps_the_floor(llvm):
    """The sphere's pixels (variance) get more than the constant background (none), the
    background keeps S0 + floor S1, and the realised counts match the request."""
    sc = mi.load_dict(_scene(res=(32, 32), floor=0.2))
    img = np.array(mi.render(sc, spp=32, seed=4))
    integ = sc.integrator()
    lam = integ.density                                  # expected samples per pixel
    assert lam.mean() == pytest.approx(32.0, rel=1e-6)
    assert lam.min() == pytest.approx(8 + 0.2 * 24, rel=1e-6)
    assert lam.max() > 3 * lam.min()
    # the film's density channel is the same map
    assert np.allclose(img[..., -1], lam, rtol=1e-5)
    # realised counts of the adaptive pass per region: within 5 sigma of the request
    lam1 = lam - 8
    assert (integ.counts[0] >= 1).all()
    cnt = integ.counts[1]
    for mask in (lam1 > 2 * lam1.min(), lam1 <= 1.0001 * lam1.min()):
        want = lam1[mask].sum()
        assert abs(cnt[mask].sum() - want) < 5 * np.sqrt(want), (cnt[mask].sum(), want)


@llvm_only
def test08_aovs_pass_through(llvm):
    nested = {"type": "aov", "aovs": "dd.y:depth"}
    sc = mi.load_dict(_scene(nested=nested))
    img = np.array(mi.render(sc, spp=16, seed=1))
    ref = mi.load_dict({**_scene(), "integrator": nested,
                        "sensor": {**_scene()["sensor"],
                                   "sampler": {"type": "multijitter", "sample_count": 64}}})
    plain = np.array(mi.render(ref, seed=1))
    assert img.shape[-1] == 5                     # RGB, the nested AOV, sample_density
    depth = img[..., 3]
    assert depth.max() > 2.0 and np.abs(depth - plain[..., -1]).mean() < 0.02 * depth.mean()


@llvm_only
@pytest.mark.parametrize("props, match", [
    (dict(pilot=0.0), r"property 'pilot' must be in \(0, 1\)"),
    (dict(pilot=1.0), r"property 'pilot' must be in \(0, 1\)"),
    (dict(metric="l2"), r"property 'metric' must be one of relmse, mse"),
    (dict(floor=0.0), r"property 'floor' must be in \(0, 1\]"),
    (dict(smoothing=-1.0), r"property 'smoothing' must be >= 0"),
    (dict(spread=2.0), r"unknown property 'spread'"),
])
def test09_bad_properties_are_one_line_errors(llvm, props, match):
    with pytest.raises(Exception, match=match) as err:
        mi.load_dict(_scene(**props))
    assert "\n" not in str(err.value).strip() or "trihex_adaptive:" in str(err.value)


@llvm_only
@pytest.mark.parametrize("change, match", [
    (dict(filt="box"), "a box filter credits every sample to one pixel"),
    (dict(sampler="independent"), "needs the sampler 'trihex'"),
])
def test10_bad_set_ups_are_one_line_errors(llvm, change, match):
    def cause_of(scene, spp):
        with pytest.raises(RuntimeError) as err:      # Mitsuba wraps a plugin's error
            mi.render(scene, spp=spp)
        cause = err.value.__cause__ or err.value.__context__
        assert isinstance(cause, PluginError) and "\n" not in str(cause)
        return str(cause)

    assert match in cause_of(mi.load_dict(_scene(**change)), 16)
    assert "a budget of 4 spp" in cause_of(mi.load_dict(_scene()), 4)


@llvm_only
def test11_no_nested_integrator(llvm):
    d = _scene()
    del d["integrator"]["nested"]
    with pytest.raises(Exception, match="needs a nested integrator"):
        mi.load_dict(d)


def test12_scalar_variant_is_refused(scalar):
    with pytest.raises(Exception, match="trihex_adaptive: variant 'scalar_rgb' is scalar"):
        scalar.load_dict(_scene())
