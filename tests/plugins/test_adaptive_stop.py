"""The integrator ``adaptive_stop`` (the stopping-rule baseline): Cycles' error, the
threshold that spends the budget, an exact budget, and one-line errors."""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

from helpers import llvm_only  # noqa: E402
from trihex.plugins import adaptive_stop as st  # noqa: E402


def _scene(res=(24, 16), spp=36, **props):
    return {"type": "scene",
            "integrator": {"type": "adaptive_stop",
                           "nested": {"type": "path", "max_depth": 3}, **props},
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3],
                                                                  target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": res[0], "height": res[1]},
                       "sampler": {"type": "multijitter", "sample_count": spp}},
            "shape": {"type": "sphere", "radius": 0.6, "bsdf": {"type": "diffuse"}},
            "light": {"type": "constant"}}


def test01_cycles_error_and_the_budget_threshold():
    mean = np.array([[0.25, 0.25, 0.5], [2.0, 2.0, 2.0]])
    even = mean + [[0.1, 0.0, 0.0], [0.6, 0.0, 0.0]]
    e = st.pixel_error(mean, even)
    assert e[0] == pytest.approx(0.1 / (1e-4 + 1.0))            # sqrt(R + G + B) = 1
    assert e[1] == pytest.approx(0.6 / (1e-4 + 6.0))            # above 1: R + G + B
    rng = np.random.default_rng(2)
    err = rng.gamma(1.0, 1.0, 1000)
    t = st.threshold(err, 4, 16.0 * 1000, 256.0)
    assert np.clip(4 * (err / t) ** 2, 4, 256).sum() == pytest.approx(16000, rel=1e-6)
    assert st.threshold(err, 4, 300.0 * 1000, 256.0) == 0.0     # even t -> 0 cannot spend it
    m = np.zeros((5, 5), bool)
    m[2, 2] = True
    assert st.dilate(m).sum() == 9


@llvm_only
def test02_spends_exactly_the_budget_where_the_error_is(llvm):
    sc = mi.load_dict(_scene())
    img = np.array(mi.render(sc, seed=3))
    integ = sc.integrator()
    assert integ.counts.sum() == 36 * 24 * 16                     # multijitter makes 36
    assert integ.counts.min() >= 9       # the pilot: a quarter of 36 (3 x 3)
    assert np.isfinite(img).all() and img.shape == (16, 24, 3)
    # the constant background converges at once: the sphere's pixels get more
    assert integ.counts[8, 12] > np.median(integ.counts[:, :3])
    assert "passes" in str(integ)


@llvm_only
@pytest.mark.parametrize("props, match", [
    (dict(pilot=1.0), r"property 'pilot' must be in \(0, 1\)"),
    (dict(pass_spp=0), r"property 'pass_spp' must be in \[1, 65536\]"),
    (dict(max_factor=0.5), r"property 'max_factor' must be >= 1.0"),
    (dict(rate=2), r"unknown property 'rate'"),
])
def test03_bad_properties_are_one_line_errors(llvm, props, match):
    with pytest.raises(Exception, match=match) as err:
        mi.load_dict(_scene(**props))
    assert "adaptive_stop:" in str(err.value)
