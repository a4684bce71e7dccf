"""Environment lighting where methods fail: (a) trihex through envmap, (b) trihex_envmap."""

import re

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")

from helpers import llvm_only, one_line_error, run  # noqa: E402



def _scene(bitmap, sampler="trihex", spp=16, res=8, bsdf_samples=0, adaptive_dir=None):
    """The floor under a map; ``adaptive_dir``: method (b), the map written there as EXR and
    lit by trihex_envmap (sample_count = spp) fed slot codes by the trihex sampler."""
    t = mi.ScalarTransform4f()
    emitter = {"type": "envmap", "bitmap": mi.Bitmap(np.asarray(bitmap, np.float32))}
    sampler_props = {"type": sampler, "sample_count": spp}
    if adaptive_dir is not None:
        path = str(adaptive_dir / f"map{np.asarray(bitmap).shape[:2]}.exr")
        mi.Bitmap(np.asarray(bitmap, np.float32)).write(path)
        emitter = {"type": "trihex_envmap", "filename": path, "sample_count": spp,
                   "sets": 4096 if spp < 64 else 64}
        sampler_props = {"type": "trihex", "sample_count": spp, "emitter_slots": "1"}
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": bsdf_samples},
        "sensor": {"type": "orthographic", "to_world": t.look_at([0, 1, 0], [0, 0, 0], [0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}},
                   "sampler": sampler_props},
        "emitter": emitter,
        "floor": {"type": "rectangle", "to_world": t.rotate([1, 0, 0], -90).scale(10),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}}})


@pytest.fixture
def llvm():
    mi.set_variant("llvm_ad_rgb")
    from trihex.plugins import envmap
    from trihex.plugins import sampler
    sampler.register()
    envmap.register()


@llvm_only
@pytest.mark.parametrize("spp", [1, 1024])
@pytest.mark.parametrize("shape", [(8, 16), (2, 4)])
def test01_constant_map_closed_form(llvm, spp, shape):
    """A diffuse floor (albedo 0.5) under a constant map L = 0.7 has radiance 0.35. At 1 spp
    the pixels share the light pool, so one render's mean is noisy (sd 0.05-0.07 over
    seeds): the mean of 16 renders, within about 3 standard errors."""
    scene = _scene(np.full(shape + (3,), 0.7), spp=spp)
    renders = [np.array(mi.render(scene, seed=k)) for k in range(16 if spp == 1 else 1)]
    img = np.mean(renders, axis=0)
    assert all(np.isfinite(r).all() and r.min() >= 0 for r in renders)
    tol = 0.05 if spp == 1 else 0.002
    assert abs(img.mean() - 0.35) < tol


@llvm_only
@pytest.mark.parametrize("spp", [1, 1024])
@pytest.mark.parametrize("shape", [(8, 16), (2, 4)])
def test01b_constant_map_closed_form_adaptive(llvm, tmp_path, spp, shape):
    """The same with method (b): trihex_envmap at 1 and 1024 spp, also on a 4 x 2 map."""
    img = np.array(mi.render(_scene(np.full(shape + (3,), 0.7), spp=spp, res=32 if spp == 1 else 8,
                                    adaptive_dir=tmp_path)))
    assert np.isfinite(img).all() and img.min() >= 0
    tol = 0.05 if spp == 1 else 0.003             # 1 spp: 1024 pixels, 0, 1 or 2 light points
    assert abs(img.mean() - 0.35) < tol


@llvm_only
@pytest.mark.parametrize("adaptive", [False, True])
def test02_black_map_gives_a_zero_image(llvm, tmp_path, adaptive):
    img = np.array(mi.render(_scene(np.zeros((8, 16, 3)), bsdf_samples=1,
                                    adaptive_dir=tmp_path if adaptive else None)))
    assert np.isfinite(img).all() and img.max() == 0


@llvm_only
def test03_sun_of_ten_thousand_times_the_mean(llvm, tmp_path):
    sun = np.full((64, 128, 3), 0.1)
    sun[10, 40] = 0.1 * 1e4 * 64 * 128 / 100
    means = {s: np.array(mi.render(_scene(sun, sampler=s, spp=256, res=16))).mean()
             for s in ("independent", "trihex")}
    means["b"] = np.array(mi.render(_scene(sun, spp=256, res=16, adaptive_dir=tmp_path))).mean()
    assert np.isfinite(list(means.values())).all()
    assert abs(means["trihex"] / means["independent"] - 1) < 0.02
    assert abs(means["b"] / means["independent"] - 1) < 0.02


def test04_bad_texels_are_counted(tmp_path):
    mi.set_variant("scalar_rgb")
    arr = np.full((8, 16, 3), 0.7, np.float32)
    arr[1, 2, 0] = np.nan
    arr[3, 4] = np.inf
    arr[5, 6, 1] = -1.0
    path = tmp_path / "bad.exr"
    mi.Bitmap(arr).write(str(path))
    res = run("study", "envmap", "--maps", str(path), "--out", str(tmp_path / "o"))
    one_line_error(res)
    assert "1 NaN" in res.stderr and "1 infinite" in res.stderr and "1 negative" in res.stderr
    assert not (tmp_path / "o" / "envmap.csv").exists()


def test05_unknown_map_name(tmp_path):
    res = run("study", "envmap", "--maps", "moon", "--out", str(tmp_path / "o"))
    one_line_error(res)
    assert "unknown environment map 'moon'" in res.stderr


@llvm_only
def test06_tiny_envmap_study(tmp_path):
    import csv
    import json
    out = tmp_path / "o"
    res = run("study", "envmap", "--maps", "studio", "--spp", "4", "--seeds", "1", "--res", "16",
              "--samplers", "independent,trihex,trihex_envmap", "--bias-renders", "4",
              "--chi2-sets", "256", "--quiet",
              "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    rows = list(csv.DictReader(open(out / "envmap.csv")))
    assert len(rows) == 3 * 2 * 2 and all(float(r["mse"]) > 0 for r in rows)
    summary = json.loads((out / "envmap_summary.json").read_text())
    assert summary["maps"]["studio"]["tiny_negative_texels"] == 3
    assert set(summary["bias"]) == {f"{m}|studio/{o}/{s}|16" for m in ("trihex", "trihex_envmap")
                                    for o in ("diffuse", "glossy") for s in ("emitter", "mis")}
    assert (out / "envmap_study.png").stat().st_size > 10_000
    assert summary["chi2"]["studio"]["passed"] and summary["chi2"]["studio"]["sets"] == 256
    page = (out / "report.html").read_text()                 # the report, on by default
    assert page.count("<h2>studio/") == 4 and "trihex_envmap" in page
    assert all((out / src).is_file() for src in re.findall(r"<img src='([^']+)'", page))
