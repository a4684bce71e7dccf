"""``trihex study pixel``: a tiny real run, and one-line errors for bad input."""
import csv
import json

import pytest

from helpers import llvm_only, one_line_error, run



@pytest.mark.parametrize("args,message", [
    (["--scenes", "teapot"], "unknown scene"),
    (["--samplers", "sobol"], "unknown sampler"),
    (["--spp", "4,x"], "--spp"),
    (["--spp", "0"], "--spp"),
    (["--samplers", "trihex:"], "unknown sampler"),
    (["--samplers", "trihex-film:"], "unknown sampler"),
    (["--filter", "box,tent"], "unknown filter 'tent'"),
])
def test01_bad_arguments(tmp_path, args, message):
    res = run("study", "pixel", *args, "--out", str(tmp_path / "o"))
    one_line_error(res)
    assert message in res.stderr


@llvm_only
def test02_tiny_study_writes_csv_chart_and_bias(tmp_path):
    out = tmp_path / "o"
    res = run("study", "pixel", "--scenes", "aa_checker", "--samplers", "independent,trihex",
              "--spp", "4,16", "--seeds", "2", "--res", "16", "--bias-renders", "4", "--quiet",
              "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    rows = list(csv.DictReader(open(out / "pixel.csv")))
    assert {r["sampler"] for r in rows} == {"independent", "trihex"} and len(rows) == 8
    assert all(float(r["mse"]) > 0 and float(r["seconds"]) > 0 for r in rows)
    assert (out / "pixel_study.png").stat().st_size > 10_000
    assert list((out / "reference").glob("aa_checker_16_*.exr"))
    bias = json.loads((out / "pixel_summary.json").read_text())["bias"]["aa_checker"]
    assert abs(bias["z_image"]) < 5
    mse = {(r["sampler"], r["spp"]): float(r["mse"]) for r in rows if r["seed"] == "0"}
    assert mse[("trihex", "16")] < mse[("independent", "16")]


@llvm_only
def test03_trihex_with_another_table(tmp_path):
    """'trihex:TABLE' renders with that table; only trihex takes one; a missing table is named."""
    from trihex.studies import render as rd
    rd.use_variant()
    scene = rd.load_scene("aa_checker", "trihex:step", 4, 16)
    assert "table='step'" in str(scene.sensors()[0].sampler())
    img, _ = rd.render(scene, 4, seed=1)
    assert 0.3 < img.mean() < 0.7
    with pytest.raises(rd.RenderError, match="only trihex takes a table"):
        rd.load_scene("aa_checker", "independent:step", 4, 16)
    with pytest.raises(Exception, match="nosuch"):
        rd.load_scene("aa_checker", "trihex:nosuch", 4, 16)


@llvm_only
def test04_film_mode_next_to_trihex_under_both_filters(tmp_path):
    """--filter box,gaussian: every scene once per filter (SCENE_FILTER); trihex-film runs
    only under the gaussian (under a box it would repeat trihex) and there beats per-pixel
    trihex on anti-aliasing; its bias check is keyed SCENE|trihex-film."""
    out = tmp_path / "o"
    res = run("study", "pixel", "--scenes", "aa_checker", "--samplers",
              "trihex,trihex-film,trihex-pixel",
              "--spp", "16", "--seeds", "2", "--res", "32", "--filter", "box,gaussian",
              "--ref-spp", "1024", "--bias-renders", "2", "--quiet", "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    assert "2 skipped" in res.stdout
    rows = list(csv.DictReader(open(out / "pixel.csv")))
    cells = {(r["scene"], r["sampler"], r["filter"]) for r in rows}
    assert cells == {("aa_checker_box", "trihex", "box"),
                     ("aa_checker_box", "trihex-pixel", "box"),
                     ("aa_checker_gaussian", "trihex", "gaussian"),
                     ("aa_checker_gaussian", "trihex-pixel", "gaussian"),
                     ("aa_checker_gaussian", "trihex-film", "gaussian")}
    mse = {(s, f): sum(float(r["mse"]) for r in rows if r["sampler"] == s and r["filter"] == f)
           for s in ("trihex", "trihex-film", "trihex-pixel") for f in ("box", "gaussian")}
    assert mse["trihex-film", "gaussian"] < 0.9 * mse["trihex-pixel", "gaussian"]
    # the default (mode auto) is film mode under the gaussian, per-pixel under the box
    # (equal up to Mitsuba's thread-order rounding of the gaussian splat, ~1e-4 relative)
    assert mse["trihex", "gaussian"] == pytest.approx(mse["trihex-film", "gaussian"], rel=1e-3)
    assert mse["trihex", "box"] == mse["trihex-pixel", "box"]
    bias = json.loads((out / "pixel_summary.json").read_text())["bias"]
    assert set(bias) == {"aa_checker_box", "aa_checker_gaussian", "aa_checker_box|trihex-pixel",
                         "aa_checker_gaussian|trihex-film", "aa_checker_gaussian|trihex-pixel"}
