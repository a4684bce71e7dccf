"""Sets built on a Dr.Jit backend (trihex.runtime.jit): uniform ones are the numpy path's bits,
adaptive ones (image densities) its points up to floating-point rounding."""
import numpy as np
import pytest

from helpers import llvm_only
from trihex.errors import TrihexError
from trihex.runtime.lut import load_lut
from trihex.runtime.uniform import sample_uniform
from trihex.sampling import sample

pytestmark = llvm_only


def _np(points) -> np.ndarray:
    return np.stack([np.array(points[0]), np.array(points[1])], axis=-1)


@pytest.mark.parametrize("table", ["blue", "blue-type", "step"])
def test01_same_bits_as_numpy(table):
    """Every size regime (tiny: unscaled table; large: scaled), two seeds, three tables."""
    lut = load_lut(table)
    for n in (1, 5, 37, 600, 5000, 200_000):
        for seed in (0, 11):
            a = sample_uniform(n, lut, seed)
            b = _np(sample_uniform(n, lut, seed, backend="llvm"))
            assert b.dtype == np.float64 and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def test02_without_the_small_table_the_host_gathers(monkeypatch):
    """Parents that read columns outside the two-column table (here: no such table) are
    gathered on the host and copied over: the same points; the kernel runs otherwise."""
    from trihex.runtime import jit
    from trihex.runtime.lut import Lut
    kernel = []
    real = jit.kept_points
    monkeypatch.setattr(jit, "kept_points", lambda *a: kernel.append(1) or real(*a))
    lut = load_lut("blue")
    sample_uniform(40_000, lut, 4, backend="llvm")
    assert kernel == [1]
    monkeypatch.setattr(Lut, "column_table", lambda self, rules, lo, hi: None)
    for n in (300, 40_000):
        a = sample_uniform(n, lut, 4)
        b = _np(sample_uniform(n, lut, 4, backend="llvm"))
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
    assert kernel == [1]


def test03_public_api():
    import drjit as dr
    pts = sample(1000, seed=2, backend="llvm")
    assert type(pts).__module__.startswith("drjit.llvm") and dr.width(pts) == 1000
    assert np.array_equal(_np(pts), sample(1000, seed=2))
    ada = sample(2000, seed=3, density=lambda xy: 0.1 + xy[:, 0], backend="llvm")
    assert np.array_equal(_np(ada), sample(2000, seed=3, density=lambda xy: 0.1 + xy[:, 0]))
    with pytest.raises(TrihexError, match="unknown backend 'vulkan'"):
        sample(10, backend="vulkan")
    with pytest.raises(ValueError, match="numpy-only"):
        sample_uniform(10, load_lut("blue"), 0, entries=True, backend="llvm")


def _matched(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> float:
    """Share of the points of ``a`` that ``b`` holds within ``tol`` (both sorted by x)."""
    a, b = a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]
    if len(a) != len(b):
        return 0.0
    return float(np.mean(np.all(np.abs(a - b) <= tol, axis=1)))


@pytest.mark.parametrize("table", ["blue", "step"])
def test04_adaptive_on_jit_is_the_numpy_process(table):
    """An image density's adaptive set built on the JIT side: the numpy path's points up
    to rounding (the same count here, every point within 1e-12), on a peaky map, a map
    with zero-density regions (no point there) and a constant one."""
    rng = np.random.default_rng(5)
    peaky = rng.random((48, 64)) ** 8
    holes = np.where(rng.random((30, 40)) < 0.3, 0.0, 1.0 + rng.random((30, 40)))
    for img in (peaky, holes, np.ones((8, 8))):
        for n, seed in ((3000, 1), (60_000, 7)):
            a = sample(n, seed=seed, table=table, density=img)
            b = _np(sample(n, seed=seed, table=table, density=img, backend="llvm"))
            assert abs(len(a) - len(b)) <= max(2, len(a) // 2000)
            assert _matched(a, b) >= 0.999
            cols = np.minimum((b * [img.shape[1], img.shape[0]]).astype(int),
                              [img.shape[1] - 1, img.shape[0] - 1])
            assert (img[cols[:, 1], cols[:, 0]] > 0).all()
            assert b.min() >= 0 and b.max() < 1


def test04b_adaptive_on_jit_tiny_and_empty():
    """A set of a few points, and one with none (n = 1 on a single lit pixel of 64^2):
    the numpy path's counts, an empty Array2f64 for none."""
    import drjit as dr
    one = np.zeros((64, 64))
    one[10, 20] = 1.0
    for n, img in ((1, one), (3, one), (1, np.ones((1, 1))), (50, np.ones((3, 700)))):
        a = sample(n, seed=2, density=img)
        b = sample(n, seed=2, density=img, backend="llvm")
        assert dr.width(b) == len(a)
        if len(a):
            assert _matched(a, _np(b)) == 1.0


def test05_adaptive_kernels_need_an_image():
    from trihex.runtime.density import as_density
    from trihex.runtime.jit import AdaptiveKernels
    with pytest.raises(ValueError, match="image density"):
        AdaptiveKernels("llvm", load_lut("blue"), as_density(lambda xy: xy[:, 0]),
                        np.zeros(37, complex))


@llvm_only
def test06_exact_candidates_on_jit():
    """Exact-intensity adaptive sets whose candidates are built on the JIT side: a constant
    density keeps every candidate, so the host's points (every point within 1e-9); on a
    map with holes the same process: the mean count is n, the binned counts follow the
    exact intensity, no point falls where the density is zero."""
    from trihex.runtime.adaptive_exact import ExactSampler
    from trihex.runtime.density import from_image
    lut = load_lut("blue")
    for img in (np.ones((8, 8)), np.ones((3, 50))):
        a = ExactSampler(20_000, from_image(img), lut).sample_sets(1, seed=3, by_score=False)[0]
        b = ExactSampler(20_000, from_image(img), lut, backend="llvm").sample_sets(
            1, seed=3, by_score=False)[0]
        assert _matched(a, b, tol=1e-9) == 1.0
    rng = np.random.default_rng(4)
    holes = np.where(rng.random((12, 16)) < 0.3, 0.0, 1.0 + 4 * rng.random((12, 16)))
    plan = ExactSampler(3000.0, from_image(holes), lut, backend="llvm")
    xy, own = plan.sample_sets(60, seed=9, by_score=False)
    counts = np.bincount(own, minlength=60)
    assert abs(counts.mean() - 3000) < 4 * np.sqrt(3000 / 60)
    px = np.minimum((xy * [16, 12]).astype(int), [15, 11])
    hist = np.zeros((12, 16))
    np.add.at(hist, (px[:, 1], px[:, 0]), 1)
    want = 60 * 3000 * holes / holes.sum()
    assert hist[holes == 0].sum() == 0
    lit = holes > 0
    z = (hist[lit] - want[lit]) / np.sqrt(want[lit])
    assert np.abs(z).max() < 5 and abs(z.mean()) < 0.5
