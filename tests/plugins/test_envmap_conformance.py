"""``trihex_envmap`` as a drop-in for ``envmap``: inputs envmap takes, convergence across render
seeds, bounded work and one-line errors (each test failed before its fix)."""
import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from helpers import llvm_only  # noqa: E402

pytestmark = llvm_only


@pytest.fixture(autouse=True)
def _variant(llvm):
    return llvm


def blob(h=16, w=32):
    y, x = np.mgrid[0:h, 0:w]
    return 0.1 + 20.0 * np.exp(-((x - 20) ** 2 + (y - 5) ** 2) / 4.0)


def test01_one_channel_map_loads_and_matches_envmap(tmp_path):
    """A Y (one-channel) EXR: envmap loads it, and so does trihex_envmap, with equal radiance."""
    path = str(tmp_path / "y.exr")
    mi.Bitmap(blob()[..., None].astype(np.float32)).write(path)
    em = mi.load_dict({"type": "trihex_envmap", "filename": path, "sample_count": 16,
                       "sets": 64})
    ref = mi.load_dict({"type": "envmap", "filename": path})
    ds, w = em.sample_direction(dr.zeros(mi.Interaction3f, 4096),
                                mi.Point2f(np.random.default_rng(0).random((2, 4096))
                                           .astype(np.float32)))
    si = dr.zeros(mi.SurfaceInteraction3f, 4096)
    si.wi = -ds.d
    assert np.allclose(np.array(em.eval(si)), np.array(ref.eval(si)))
    assert np.array(w).max() > 0


def test02_shifted_sets_converge_to_the_integral(tmp_path):
    """One pool set seen through many shifts (as distinct pixels and render seeds see it)
    averages to its count's share of the true integral, n / mean n; the shifts differ."""
    rgb = np.repeat(blob()[..., None], 3, axis=-1).astype(np.float32)
    em = mi.load_dict({"type": "trihex_envmap", "bitmap": mi.Bitmap(rgb), "sample_count": 16,
                       "sets": 4})
    ref = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(rgb)})
    n = 1 << 21
    u = np.random.default_rng(1).random((2, n)).astype(np.float32)
    truth = np.array(ref.sample_direction(dr.zeros(mi.Interaction3f, n), mi.Point2f(u))[1])[1]
    truth_mean, truth_se = truth.mean(), truth.std() / np.sqrt(n)
    k = 4096                                                # shifts of set 0
    j = np.tile(np.arange(16), k)
    y = np.repeat((np.arange(k) + 0.5) / k / 4, 16)         # all in set 0: y < 1/4
    _, w = em.sample_direction(dr.zeros(mi.Interaction3f, 16 * k),
                               mi.Point2f(((j + 0.5) / 16).astype(np.float32),
                                          y.astype(np.float32)))
    per_shift = np.array(w)[1].reshape(k, 16).mean(axis=1)
    se = per_shift.std() / np.sqrt(k)
    share = em.stats["counts"][0] / np.mean(em.stats["counts"])
    assert abs(per_shift.mean() - share * truth_mean) < 4 * np.hypot(se, share * truth_se)
    assert per_shift.std() > 10 * se                         # the shifts really differ


def test03_bitmap_and_mis_compensation_properties(tmp_path):
    """envmap's 'bitmap' and 'mis_compensation': accepted, with envmap's meaning (the
    compensated density is zero below the mean luminance, yet the estimate stays unbiased
    where it is positive)."""
    rgb = np.repeat(blob()[..., None], 3, axis=-1).astype(np.float32)
    em = mi.load_dict({"type": "trihex_envmap", "bitmap": mi.Bitmap(rgb), "sample_count": 16,
                       "sets": 64, "mis_compensation": True})
    plain = mi.load_dict({"type": "trihex_envmap", "bitmap": mi.Bitmap(rgb),
                          "sample_count": 16, "sets": 64})
    ds = dr.zeros(mi.DirectionSample3f)
    ds.d = mi.Vector3f(0, -1, 0)                             # the dark south pole
    it = dr.zeros(mi.Interaction3f)
    assert np.array(em.pdf_direction(it, ds))[0] == 0
    assert np.array(plain.pdf_direction(it, ds))[0] > 0
    assert "mis_compensation=True" in str(em)


def test04_traverse_exposes_and_updates_like_envmap(tmp_path):
    """mi.traverse: the same keys as envmap (data, scale, to_world, sampling_weight); a scale
    update scales the weights, a data update rebuilds the density."""
    rgb = np.repeat(blob()[..., None], 3, axis=-1).astype(np.float32)
    em = mi.load_dict({"type": "trihex_envmap", "bitmap": mi.Bitmap(rgb), "sample_count": 8,
                       "sets": 16})
    ref = mi.traverse(mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(rgb)}))
    params = mi.traverse(em)
    assert set(params.keys()) == set(ref.keys()) == {"data", "scale", "to_world",
                                                     "sampling_weight"}
    assert dr.shape(params["data"]) == dr.shape(ref["data"])
    codes = mi.Point2f(((np.arange(128) % 8 + 0.5) / 8).astype(np.float32),
                       ((np.arange(128) // 8 + 0.5) / 16).astype(np.float32))
    it = dr.zeros(mi.Interaction3f, 128)
    _, w0 = em.sample_direction(it, codes)
    params["scale"] = 3.0
    params.update()
    _, w1 = em.sample_direction(it, codes)
    assert np.allclose(np.array(w1), 3 * np.array(w0), rtol=1e-5)
    ds = dr.zeros(mi.DirectionSample3f)
    ds.d = mi.Vector3f(0, -1, 0)
    before = np.array(em.pdf_direction(dr.zeros(mi.Interaction3f), ds))[0]
    params["data"] = dr.ones(mi.TensorXf, shape=dr.shape(params["data"]))
    params.update()
    after = np.array(em.pdf_direction(dr.zeros(mi.Interaction3f), ds))[0]
    assert before < 0.5 / (4 * np.pi) and np.isclose(after, 1 / (4 * np.pi), rtol=1e-4)


def test05_empty_slots_return_directions_that_follow_the_pdf(tmp_path):
    """Empty slots (weight 0) no longer pile up at a pole: their directions cover the map
    like the density."""
    const = mi.Bitmap(np.ones((16, 32, 3), np.float32))
    em = mi.load_dict({"type": "trihex_envmap", "bitmap": const, "sample_count": 4,
                       "sets": 256})
    n = 1 << 16
    u = np.random.default_rng(2).random((2, n)).astype(np.float32)
    ds, _ = em.sample_direction(dr.zeros(mi.Interaction3f, n), mi.Point2f(u))
    empty = np.array(ds.pdf) == 0
    d = np.array(ds.d)[:, empty]
    assert empty.sum() > 100
    assert np.abs(d[1]).max() < 1                              # not all at the pole
    assert abs(d[1].mean()) < 0.1 and np.abs(d[1]).mean() > 0.3   # spread like uniform


@pytest.mark.parametrize("props,message", [
    ({"sample_count": 1 << 20}, "'sample_count' must be in [1, 65536]"),
    ({"sets": 1 << 40}, "'sets' must be in [1, 16384]"),
    ({"sets": "many"}, "'sets' must be an integer"),
    ({"scale": "abc"}, "'scale' must be a finite number"),
    ({"count": "some"}, "'count' must be one of exact, fixed"),
    ({"table": "nope"}, "property 'table'"),
    ({"bitmap": "x"}, "exactly one of"),
])
def test06_bad_properties_fail_fast_with_one_line(tmp_path, props, message):
    path = str(tmp_path / "c.exr")
    mi.Bitmap(np.ones((4, 8, 3), np.float32)).write(path)
    with pytest.raises(RuntimeError) as exc:
        mi.load_dict({"type": "trihex_envmap", "filename": path, **props})
    line = str(exc.value).strip().splitlines()[-1]
    assert "[trihex_envmap]" in line and message in line
