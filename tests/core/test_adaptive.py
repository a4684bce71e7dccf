"""Adaptive sampling: expected count, density match, zero density, bad densities."""
import numpy as np
import pytest

from trihex.runtime.density import DensityError, read_image
from trihex.sampling import sample


def ramp(xy):
    return xy[:, 0] ** 2


def test01_expected_count_within_one_percent():
    counts = [len(sample(20000, seed=s, density=ramp)) for s in range(4)]
    assert abs(np.mean(counts) / 20000 - 1) < 0.01


def test02_binned_counts_follow_the_density():
    p = np.concatenate([sample(20000, seed=s, density=ramp) for s in range(3)])
    h, _ = np.histogram(p[:, 0], bins=10, range=(0, 1))
    edges = np.arange(11) / 10
    expected = 60000 * (edges[1:] ** 3 - edges[:-1] ** 3)
    assert np.all(np.abs(h - expected) < 0.05 * expected + 4 * np.sqrt(expected))


def test03_zero_density_regions_get_no_points():
    disk = lambda xy: (np.hypot(xy[:, 0] - 0.5, xy[:, 1] - 0.5) < 0.3).astype(float)
    p = sample(5000, seed=1, density=disk)
    assert (np.hypot(p[:, 0] - 0.5, p[:, 1] - 0.5) < 0.3).all()
    assert abs(len(p) / 5000 - 1) < 0.05


def test04b_small_interior_feature_is_not_missed():
    img = np.zeros((4, 8))
    img[1, 3] = 1.0
    counts = [len(sample(300, seed=s, density=img)) for s in range(6)]
    assert abs(np.mean(counts) / 300 - 1) < 0.05


def test04_image_density_and_orientation(tmp_path):
    img = np.zeros((4, 8))
    img[0, 7] = 1.0            # top-right pixel: x in [7/8, 1), y in [0, 1/4)
    np.save(tmp_path / "d.npy", img)
    p = sample(300, seed=2, density=tmp_path / "d.npy")
    assert len(p) > 250
    assert (p[:, 0] >= 7 / 8).all() and (p[:, 1] < 0.25).all()


def test05_envmap_density_is_followed():
    from trihex.resources import scenes_dir
    path = scenes_dir() / "envmaps" / "sunset.exr"
    img = read_image(path)
    p = sample(50000, seed=0, density=img)
    h, _, _ = np.histogram2d(p[:, 1], p[:, 0], bins=(8, 16), range=[[0, 1], [0, 1]])
    expect = img.reshape(8, img.shape[0] // 8, 16, img.shape[1] // 16).mean(axis=(1, 3))
    expect = expect / expect.sum() * len(p)
    big = expect > 200
    assert np.all(np.abs(h[big] - expect[big]) < 0.15 * expect[big])


@pytest.mark.parametrize("bad,match", [
    (np.full((4, 4), -1.0), "negative"),
    (np.array([[1.0, np.nan], [1.0, 1.0]]), "NaN"),
    (np.array([[1.0, np.inf], [1.0, 1.0]]), "infinite"),
    (np.zeros((4, 4)), "zero everywhere"),
])
def test06_bad_densities_are_clear_errors(bad, match):
    with pytest.raises(DensityError, match=match):
        sample(100, density=bad)


def test07_bad_callable_and_file(tmp_path):
    with pytest.raises(DensityError, match="zero everywhere"):
        sample(100, density=lambda xy: np.zeros(len(xy)))
    with pytest.raises(DensityError, match="not found"):
        sample(100, density=tmp_path / "none.exr")
    (tmp_path / "x.exr").write_bytes(b"not an exr")
    with pytest.raises(DensityError, match="cannot be read"):
        sample(100, density=tmp_path / "x.exr")


CASES = ((20000, 0), (3000, 5), (200000, 1))


@pytest.mark.parametrize("density", ["image", "callable"])
def test08_blocks_and_threads_do_not_change_the_points(density, monkeypatch):
    """Adaptive sets are computed in blocks of tiles on threads: the same bits for any block
    size and thread count (200,000 points: blocks past numpy's 256 KB temporary-elision
    threshold, where scalar x array products would round as array x scalar ones)."""
    from trihex.runtime import adaptive, parallel
    from trihex.runtime.density import as_density
    from trihex.runtime.lut import load_lut
    lut = load_lut()
    yy, xx = np.mgrid[0:64, 0:96] / 64.0
    dens = as_density(np.where(xx > 0.4, 0.2 + yy, 0.0) if density == "image"
                      else (lambda xy: 0.05 + xy[:, 0] ** 2))
    monkeypatch.setattr(parallel, "THREADS", 1)
    ref = [adaptive.sample_adaptive(n, dens, lut, seed=s) for n, s in CASES]
    for chunk, threads in ((512, 3), (4096, 2)):
        monkeypatch.setattr(adaptive, "CHUNK", chunk)
        monkeypatch.setattr(parallel, "THREADS", threads)
        for (n, s), p in zip(CASES, ref):
            assert np.array_equal(adaptive.sample_adaptive(n, dens, lut, seed=s), p)


def test09_callables_run_on_the_calling_thread_only():
    """A user's density callable is called from the calling thread only, while the tile
    work around it runs on the threads."""
    import threading
    from trihex.runtime import parallel
    seen = set()

    def dens(xy):
        seen.add(threading.get_ident())
        return 0.05 + xy[:, 0] ** 2

    pts = sample(300000, seed=2, density=dens)
    assert seen == {threading.get_ident()}
    assert parallel.threads(8, 1) == 1 or len(threading.enumerate()) > 1     # threads ran
    assert abs(len(pts) - 300000) < 3000
