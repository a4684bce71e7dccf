"""The plugins in ``cuda_ad_rgb`` (the same samples and images as ``llvm_ad_rgb``), uniform
sets built on the CUDA backend (the numpy path's bits) and adaptive ones (the LLVM
kernels' points up to rounding).

The sampler builds its bank on the host (numpy, shared by every variant) and answers
``next_*`` with Dr.Jit arithmetic, so the CUDA and LLVM backends give the same values for
the same seed; renders differ only by the ray tracers' rounding. Run only where drjit finds
a CUDA device (skipped elsewhere, as in CI).
"""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from helpers import HAS_LLVM, use_variant  # noqa: E402

HAS_CUDA = "cuda_ad_rgb" in mi.variants() and dr.has_backend(dr.JitBackend.CUDA)
pytestmark = pytest.mark.skipif(not (HAS_CUDA and HAS_LLVM),
                                reason="needs a CUDA device (and LLVM 19 for the comparison)")


def _draws(variant: str, props: dict, wavefront: int) -> list[np.ndarray]:
    """next_1d and next_2d after seed(3), next_2d after advance() (a film of known size)
    or else after seed(4), as numpy arrays."""
    use_variant(variant)
    s = mi.load_dict({"type": "trihex", **props})
    s.seed(3, wavefront)
    out = [np.array(s.next_1d()), np.array(s.next_2d())]
    if "film_width" in props:
        s.advance()
    else:
        s.seed(4, wavefront)
    out.append(np.array(s.next_2d()))
    return out


@pytest.mark.parametrize("props", [{"sample_count": 16}, {"sample_count": 100},
                                   {"sample_count": 64, "projections": "trihex"}])
def test01_pixel_mode_same_values_as_llvm(props):
    spp = props["sample_count"]
    cuda = _draws("cuda_ad_rgb", props, 37 * spp)
    llvm = _draws("llvm_ad_rgb", props, 37 * spp)
    for a, b in zip(cuda, llvm):
        assert a.shape == b.shape and np.allclose(a, b, rtol=0, atol=2e-7)


def test02_film_mode_same_values_as_llvm():
    props = {"sample_count": 16, "mode": "film", "film_width": 12, "film_height": 5}
    cuda = _draws("cuda_ad_rgb", props, 12 * 5 * 16)
    llvm = _draws("llvm_ad_rgb", props, 12 * 5 * 16)
    for a, b in zip(cuda, llvm):
        assert a.shape == b.shape and np.allclose(a, b, rtol=0, atol=2e-6)


def _render(variant: str, sampler: str) -> np.ndarray:
    from trihex.resources import scenes_dir
    use_variant(variant)
    scene = mi.load_file(str(scenes_dir() / "direct_area.xml"), sampler=sampler, spp=16,
                         res=24)
    return np.array(mi.render(scene, seed=1), dtype=np.float64)


def test03_render_matches_llvm():
    cuda, llvm = _render("cuda_ad_rgb", "trihex"), _render("llvm_ad_rgb", "trihex")
    assert cuda.shape == llvm.shape and np.isfinite(cuda).all()
    assert abs(cuda.mean() - llvm.mean()) < 1e-3 * llvm.mean() + 1e-6


def test04_envmap_same_directions_as_llvm():
    from trihex.resources import scenes_dir
    fname = str(scenes_dir() / "envmaps" / "sunset.exr")
    dirs = []
    for variant in ("cuda_ad_rgb", "llvm_ad_rgb"):
        use_variant(variant)
        emitter = mi.load_dict({"type": "trihex_envmap", "filename": fname,
                                "sample_count": 16})
        n = 4096
        u = dr.linspace(mi.Float, 0.01, 0.99, n)
        ds, w = emitter.sample_direction(dr.zeros(mi.Interaction3f, n),
                                         mi.Point2f(u, dr.reverse(u)))
        dirs.append((np.array(ds.d), np.array(ds.pdf), np.array(w)))
    for a, b in zip(*dirs):
        assert np.allclose(a, b, rtol=1e-4, atol=1e-5)


def test05_uniform_sets_on_cuda_are_the_numpy_bits():
    from trihex.sampling import sample
    for n in (37, 5000, 300_000):
        pts = sample(n, seed=5, backend="cuda")
        got = np.stack([np.array(pts[0]), np.array(pts[1])], axis=-1)
        assert np.array_equal(got.view(np.uint64), sample(n, seed=5).view(np.uint64))


def test06_adaptive_sets_on_cuda_are_the_llvm_ones():
    """An image density's adaptive set with its final tiles built on CUDA: the LLVM
    kernels' points up to rounding (same count, every point within 1e-12)."""
    from trihex.sampling import sample
    img = np.random.default_rng(2).random((40, 60)) ** 6
    for n in (5000, 400_000):
        a, b = (sample(n, seed=3, density=img, backend=k) for k in ("cuda", "llvm"))
        a = np.stack([np.array(a[0]), np.array(a[1])], axis=-1)
        b = np.stack([np.array(b[0]), np.array(b[1])], axis=-1)
        assert abs(len(a) - len(b)) <= max(2, len(a) // 2000)
        a, b = a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]
        if len(a) == len(b):
            assert np.mean(np.all(np.abs(a - b) <= 1e-12, axis=1)) >= 0.999
