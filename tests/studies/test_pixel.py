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
