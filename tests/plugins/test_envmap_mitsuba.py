"""Mitsuba's own envmap tests, run against ``trihex_envmap`` (a drop-in for ``envmap``).

Adapted from mitsuba-renderer/mitsuba3, src/emitters/tests/test_envmap.py at commit
b45b0a930 (v3.9.1-12). Edits: the plugin name; JIT variants only (trihex_envmap refuses
scalar variants by design, test12 of test_envmap_adaptive.py); where a test cannot pass by
design, the adapted test asserts the documented property instead and says why.
"""
import os
import tempfile

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from helpers import llvm_only  # noqa: E402

pytestmark = llvm_only


@pytest.fixture(autouse=True)
def _variant(llvm):
    return llvm


def _sparse_map():
    img = dr.zeros(mi.TensorXf, [100, 10, 1])
    img[40, 5] = 1
    return img


@pytest.mark.parametrize("iteration", [0, 1, 2])
def test01_chi2(iteration):
    """Upstream test01_chi2, unchanged but for the plugin name: one-channel (Y) maps, a
    single lit pixel, a high- and a low-resolution constant map."""
    tempdir = tempfile.TemporaryDirectory()
    fname = os.path.join(tempdir.name, 'out.exr')
    if iteration == 0:
        img = _sparse_map()
    elif iteration == 1:
        img = dr.full(mi.TensorXf, 1, [100, 100, 1])
    else:
        img = dr.full(mi.TensorXf, 1, [3, 2, 1])
    mi.Bitmap(img).write(fname)
    xml = f'<string name="filename" value="{fname}"/>' \
          '<boolean name="mis_compensation" value="false"/>'
    sample_func, pdf_func = mi.chi2.EmitterAdapter("trihex_envmap", xml)
    chi2 = mi.chi2.ChiSquareTest(domain=mi.chi2.SphericalDomain(), sample_func=sample_func,
                                 pdf_func=pdf_func, sample_dim=2, ires=32)
    assert chi2.run()


def test02_sampling_weights():
    """Upstream test02_sampling_weights. Kept: sample_direction's weight equals
    eval / pdf_direction and eval_direction / ds.pdf, and sample_ray's weight matches
    (sample_ray is envmap's own). By design: upstream bounds the weights to [0.018, 0.02]
    because envmap's warp follows the bilinear radiance; trihex_envmap's density is piecewise
    constant on equal-area cells, an overflowing set (n > S points) scales its weights
    by n / S and every set by S / (the pool's mean count). Asserted instead: every weight is
    eval / pdf x S / mean count times a factor in [1, 2] that is 1 for most samples, and weights stay bounded (< 0.2). eval and eval_direction agree to
    1e-3 or 1e-4 of the largest weight (upstream's rtol alone fails on envmap's own rounding
    where the radiance nearly vanishes, which our piecewise-constant density samples)."""
    rng = mi.PCG32(size=102400)
    sample = mi.Point2f(rng.next_float32(), rng.next_float32())
    sample_2 = mi.Point2f(rng.next_float32(), rng.next_float32())
    tempdir = tempfile.TemporaryDirectory()
    fname = os.path.join(tempdir.name, 'out.exr')
    mi.Bitmap(_sparse_map()).write(fname)
    emitter = mi.load_dict({"type": "trihex_envmap", "filename": fname})
    si = dr.zeros(mi.SurfaceInteraction3f)
    ds, w = emitter.sample_direction(si, sample)
    si.wi = -ds.d
    w2 = emitter.eval(si) / emitter.pdf_direction(si, ds)
    w3 = emitter.eval_direction(si, ds) / ds.pdf
    w, w2, w3 = (np.array(v)[0] for v in (w, w2, w3))
    filled = np.array(ds.pdf) > 0
    assert filled.mean() > 0.8
    # eval and eval_direction are envmap's own two lookups (they differ by float rounding)
    assert np.allclose(w2[filled], w3[filled], rtol=1e-3, atol=1e-4 * w.max())
    lit = filled & (w2 > 0)
    factor = w[lit] / w2[lit] / (emitter.S / emitter.stats["mean_count"])
    assert np.all((factor > 1 - 1e-3) & (factor < 2 + 1e-3))
    assert np.mean(np.abs(factor - 1) < 1e-3) > 0.5
    assert np.all(w[~filled] == 0) and w.max() < 0.2
    ray, w = emitter.sample_ray(0, 0, sample, sample_2)
    si.wi = ray.d
    ds.d = -ray.d
    inner = mi.load_dict({"type": "envmap", "filename": fname})
    w4 = emitter.eval(si) / inner.pdf_direction(si, ds) * dr.pi
    assert dr.allclose(w4, w, rtol=1e-3)


def test03_load_bitmap():
    """Upstream test03_load_bitmap: 'filename' and 'bitmap' give the same radiance."""
    rng = mi.PCG32(size=102400)
    sample = mi.Point2f(rng.next_float32(), rng.next_float32())
    tempdir = tempfile.TemporaryDirectory()
    fname = os.path.join(tempdir.name, 'out.exr')
    bmp = mi.Bitmap(_sparse_map())
    bmp.write(fname)
    emitter_1 = mi.load_dict({"type": "trihex_envmap", "filename": fname})
    emitter_2 = mi.load_dict({"type": "trihex_envmap", "bitmap": bmp})
    si = dr.zeros(mi.SurfaceInteraction3f)
    ds, w = emitter_1.sample_direction(si, sample)
    si.wi = -ds.d
    assert dr.allclose(emitter_1.eval(si), emitter_2.eval(si), rtol=1e-3)
    _, w_2 = emitter_2.sample_direction(si, sample)
    assert dr.allclose(w, w_2, rtol=1e-3)                   # the same pool, too


def test04_parameters_changed():
    """Upstream test04_parameters_changed (JIT variants only): 'data' through mi.traverse;
    here also: the update rebuilds the pool (a black map starts to emit)."""
    n_channels = dr.size_v(mi.Spectrum)
    bitmap = mi.Bitmap(np.zeros((191, 23, n_channels), dtype=np.float32))
    emitter = mi.load_dict({"type": "trihex_envmap", "bitmap": bitmap, "sample_count": 4,
                            "sets": 16})
    params = mi.traverse(emitter)
    shape = dr.shape(params['data'])
    params['data'] = dr.ones(mi.TensorXf, shape=shape)
    params.update()
    params = mi.traverse(emitter)
    assert dr.allclose(params['data'], 1)
    si = dr.zeros(mi.Interaction3f, 64)
    _, w = emitter.sample_direction(si, mi.Point2f(dr.arange(mi.Float, 64) / 64, 0.3))
    assert np.allclose(np.array(w)[:, np.array(w)[0] > 0], 4 * np.pi, rtol=1e-3)


def test05_parameters_check_invalid_update():
    """Upstream test05: envmap's own check of the channel count, through our update."""
    n_channels = dr.size_v(mi.Spectrum)
    bitmap = mi.Bitmap(np.zeros((191, 23, n_channels), dtype=np.float32))
    emitter = mi.load_dict({"type": "trihex_envmap", "bitmap": bitmap})
    with pytest.raises(RuntimeError) as excinfo:
        params = mi.traverse(emitter)
        params['data'] = dr.ones(mi.TensorXf, shape=(191, 23, n_channels + 1))
        params.update()
    assert (f"Environment map data has {n_channels + 1} channels, expected {n_channels}"
            in str(excinfo.value))


def make_envmap(array):
    return mi.load_dict({"type": "trihex_envmap",
                         "bitmap": mi.Bitmap(np.asarray(array, dtype=np.float32)),
                         "sample_count": 4, "sets": 4})


def eval_envmap(emitter, u, v):
    """Radiance at lat-long (u, v) as an (N, channels) array (upstream helper)."""
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    phi, theta = u * 2 * np.pi, v * np.pi
    st, ct = np.sin(theta), np.cos(theta)
    d = np.stack([np.sin(phi) * st, ct, -np.cos(phi) * st], axis=1)
    si = dr.zeros(mi.SurfaceInteraction3f, len(u))
    si.wi = mi.Vector3f(mi.Float(-d[:, 0]), mi.Float(-d[:, 1]), mi.Float(-d[:, 2]))
    out = np.array(emitter.eval(si))
    return out.reshape(out.shape[0], -1).T


@pytest.mark.parametrize("axis", ["u", "v"])
def test06_pixel_shift(axis):
    """Upstream test06_pixel_shift: texel-centre u, align-corners v."""
    if axis == "u":
        W, H = 16, 8
        img = np.broadcast_to(np.arange(W, dtype=np.float32)[None, :, None], (H, W, 3)).copy()
        t = np.linspace(1.0 / W, 1.0 - 1.0 / W, 50)
        u, v, expected = t, np.full_like(t, 0.5), t * W - 0.5
    else:
        W, H = 8, 16
        img = np.broadcast_to(np.arange(H, dtype=np.float32)[:, None, None], (H, W, 3)).copy()
        t = np.linspace(1.0 / H, 1.0 - 1.0 / H, 50)
        u, v, expected = np.zeros_like(t), t, t * (H - 1)
    got = eval_envmap(make_envmap(img + 0.01), u, v)[:, 0] - 0.01
    assert np.max(np.abs(got - expected)) < 1e-4


def test07_phi_seam_continuity():
    """Upstream test07 (offset by +2 so that the map is a valid, positive light)."""
    W, H = 64, 8
    col = np.cos(2 * np.pi * np.arange(W) / W).astype(np.float32) + 2
    img = np.broadcast_to(col[None, :, None], (H, W, 3)).copy()
    u = np.linspace(-0.1, 0.1, 201)
    got = eval_envmap(make_envmap(img), u, np.full_like(u, 0.5))[:, 0]
    expected = np.cos(2 * np.pi * ((u - np.floor(u)) * W - 0.5) / W) + 2
    assert np.max(np.abs(got - expected)) < 5e-3


def test08_theta_pole_clamp():
    """Upstream test08_theta_pole_clamp."""
    W, H = 8, 16
    img = np.zeros((H, W, 3), dtype=np.float32)
    img[0], img[H - 1] = 10.0, 20.0
    emitter = make_envmap(img)
    assert abs(eval_envmap(emitter, 0.0, 0.0)[0, 0] - 10.0) < 1e-3
    assert abs(eval_envmap(emitter, 0.0, 1.0)[0, 0] - 20.0) < 1e-3


def test10_pad_to():
    """Upstream test10_pad_to: a 2 x 1 map is padded like envmap's."""
    bitmap = mi.Bitmap(np.ones((2, 1, 3), dtype=np.float32))
    emitter = mi.load_dict({"type": "trihex_envmap", "bitmap": bitmap, "sample_count": 4,
                            "sets": 4})
    assert mi.traverse(emitter)['data'].shape[:2] == (3, 4)
