"""``trihex study pixel --scene FILE``: a plain Mitsuba scene studied end to end, resumed,
extended; the XML edit, the cell ledger and the verdict; one-line errors for bad scenes."""
import csv
import json
import xml.etree.ElementTree as ET

import pytest

from helpers import llvm_only, one_line_error, run
from plainscene import write_plain_scene
from trihex.studies import cells, scenefile
from trihex.studies.pixel import time_to_mse, verdict

USER_SCENE = """<scene version="3.0.0">
  <sensor type="perspective" id="left"><sampler type="stratified">
      <integer name="sample_count" value="9"/><boolean name="jitter" value="false"/>
      <integer name="seed" value="3"/></sampler>
    <film type="hdrfilm"><integer name="width" value="8"/></film></sensor>
  <sensor type="perspective" id="right"/>
  <shape type="sphere"/>
</scene>"""


def _sampler(xml: str) -> ET.Element:
    return next(ET.fromstring(xml).iter("sampler"))


def test01_sampler_edit_keeps_the_users_properties_only_for_the_same_type(tmp_path):
    path = tmp_path / "two.xml"
    path.write_text(USER_SCENE)
    root = scenefile._parse(path)
    with pytest.raises(scenefile.SceneError, match="2 sensors .*'left'.*choose one with --sensor"):
        scenefile.choose_sensor(root, path, None)
    scenefile.choose_sensor(root, path, "left")
    assert [s.get("id") for s in root.iter("sensor")] == ["left"]
    xml = ET.tostring(root, encoding="unicode")
    same = _sampler(scenefile.with_sampler(xml, "stratified", 16))
    props = {c.get("name"): c.get("value") for c in same}
    assert props == {"sample_count": "16", "seed": "0", "jitter": "false"}
    other = _sampler(scenefile.with_sampler(xml, "trihex:step", 4, (8, 6), film_props=True))
    props = {c.get("name"): c.get("value") for c in other}
    assert other.get("type") == "trihex" and props == {
        "sample_count": "4", "seed": "0", "table": "step", "film_width": "8", "film_height": "6"}
    film = _sampler(scenefile.with_sampler(xml, "trihex-film", 4))
    props = {c.get("name"): c.get("value") for c in film}
    assert film.get("type") == "trihex" and props["mode"] == "film"
    back = _sampler(scenefile.with_sampler(scenefile.with_sampler(xml, "trihex-film", 4),
                                           "trihex", 4))
    assert "mode" not in {c.get("name") for c in back}       # the label sets the mode
    root = scenefile._parse(path)
    assert scenefile.choose_sensor(root, path, "1").get("id") == "right"


def test02_ledger_ignores_and_cuts_a_partial_last_line(tmp_path):
    path = tmp_path / "cells.jsonl"
    path.write_bytes(b'{"key":"a","mse":1}\n{"key":"b","ms')       # killed mid-write
    led = cells.Ledger(path)
    assert set(led.records) == {"a"}
    led.append({"key": "c", "mse": 2})
    led.close()
    lines = path.read_text().splitlines()
    assert [json.loads(ln)["key"] for ln in lines] == ["a", "c"]


def test03_verdict_interpolates_the_time_to_a_given_mse():
    assert time_to_mse([(1.0, 1.0), (4.0, 0.25)], 0.5) == pytest.approx(2.0)
    assert time_to_mse([(1.0, 1.0)], 0.5) is None
    summ = {"s|a|4": {"mse": 1.0, "seconds": 1.0}, "s|a|16": {"mse": 0.25, "seconds": 4.0},
            "s|b|4": {"mse": 0.5, "seconds": 1.0}, "s|b|16": {"mse": 0.1, "seconds": 4.0}}
    v = verdict(summ, "s")
    assert v["best"] == "b" and v["target"] == 0.25 and v["text"].startswith("s: b reaches")


@llvm_only
def test04_plain_scene_end_to_end_then_resumed_then_more_seeds(tmp_path):
    scene = write_plain_scene(tmp_path / "user", width=24, height=18)
    out = tmp_path / "o"
    base = ["study", "pixel", "--scene", str(scene), "--samplers", "independent,trihex",
            "--spp", "4,16", "--bias-renders", "0", "--quiet", "--out", str(out)]

    def study(seeds):
        res = run(*base, "--seeds", str(seeds))
        assert res.returncode == 0, res.stderr[-3000:]
        summary = json.loads((out / "pixel_summary.json").read_text())
        return res.stdout, summary, list(csv.DictReader(open(out / "pixel.csv")))

    text, summary, rows = study(2)
    assert summary["cells"]["rendered"] == 8 and summary["cells"]["done"] == 0
    assert len(rows) == 8 and {r["scene"] for r in rows} == {"room"}
    assert {(r["filter"], r["res"]) for r in rows} == {("gaussian", "24x18")}  # the file's own
    ref = summary["references"]["room"]
    assert ref["auto"] and ref["spp"] >= 4096 and ref["noise_ratio"] < 0.02
    assert "verdict room:" in text and "reaches MSE" in text
    first = {(r["sampler"], r["spp"], r["seed"]): r["mse"] for r in rows}

    text, summary, rows = study(2)                      # the same command: nothing rendered
    c = summary["cells"]
    assert c["rendered"] == 0 and c["done"] == 8
    assert c["pilot renders"] == c["reference renders"] == 0
    assert {(r["sampler"], r["spp"], r["seed"]): r["mse"] for r in rows} == first

    text, summary, rows = study(3)                      # one more seed: only it is rendered
    assert summary["cells"]["rendered"] == 4 and summary["cells"]["done"] == 8
    assert len(rows) == 12 and {r["seed"] for r in rows} == {"0", "1", "2"}
    assert len((out / "pixel_cells.jsonl").read_text().splitlines()) == 12
    assert (out / "pixel_study.png").stat().st_size > 10_000


@llvm_only
def test05_bad_scenes_are_one_line_and_leave_no_row(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    (d / "broken.xml").write_text('<scene version="3.0.0">\n  <shape type="sphere">\n</scene>\n')
    (d / "nosensor.xml").write_text('<scene version="3.0.0"><shape type="sphere"/></scene>\n')
    (d / "plugin.xml").write_text('<scene version="3.0.0"><sensor type="perspective"/>\n'
                                  '<shape type="sphere"><bsdf type="nosuch"/></shape></scene>\n')
    good = write_plain_scene(d / "good", width=8, height=6)
    cases = [
        (["--scene", str(d / "missing.xml")], "scene file"),
        (["--scene", str(d / "broken.xml")], "cannot parse scene"),
        (["--scene", str(d / "nosensor.xml")], "has no sensor"),
        (["--scene", str(d / "plugin.xml")], 'plugin of type "nosuch"'),
        (["--scene", str(good), "--samplers", "sobol"], "unknown sampler 'sobol'"),
        (["--scene", str(good), "--samplers", "trihex:nosuch"], "nosuch"),
    ]
    for i, (args, message) in enumerate(cases):
        out = tmp_path / f"o{i}"
        res = run("study", "pixel", *args, "--quiet", "--out", str(out))
        one_line_error(res)
        assert message in res.stderr, res.stderr
        assert not [p for p in out.rglob("*") if p.is_file()], args


@llvm_only
def test06_an_interrupted_study_keeps_its_finished_cells(tmp_path, monkeypatch):
    from trihex.studies import pixel
    scene = write_plain_scene(tmp_path / "user", width=16, height=12)
    specs = pixel.scene_specs(files=[str(scene)], filt="box")
    real, calls = cells.render_cell, []

    def interrupted(task, ref):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(task)
        return real(task, ref)

    out = tmp_path / "o"
    kw = dict(samplers=["independent"], spps=[4, 16], seeds=3, ref_spp=2048, bias_renders=0,
              progress=False)
    monkeypatch.setattr(cells, "render_cell", interrupted)
    with pytest.raises(KeyboardInterrupt):
        pixel.run_study(out, specs, **kw)
    assert len((out / "pixel_cells.jsonl").read_text().splitlines()) == 3
    assert not (out / "pixel.csv").exists()
    monkeypatch.setattr(cells, "render_cell", real)
    st = pixel.run_study(out, specs, **kw)
    assert st.cells["rendered"] == 3 and st.cells["done"] == 3 and len(st.rows) == 6


def test07_adaptive_labels_wrap_the_integrator():
    """'trihex-adaptive+...' is the trihex sampler under trihex_adaptive (the '+' properties
    are the integrator's), 'adaptive-stop' multijitter under adaptive_stop; a scene without
    an integrator gets Mitsuba's default path inside the wrapper."""
    from trihex.studies import pixel
    xml = ('<scene version="3.0.0"><integrator type="direct"/><sensor type="perspective">'
           '<sampler type="independent"/><film type="hdrfilm"/></sensor></scene>')
    root = ET.fromstring(scenefile.with_sampler(xml, "trihex-adaptive+metric=mse+floor=0.2", 32))
    outer = root.find("integrator")
    assert outer.get("type") == "trihex_adaptive"
    assert {(c.tag, c.get("name"), c.get("value")) for c in outer if c.tag != "integrator"} == \
        {("string", "metric", "mse"), ("float", "floor", "0.2")}
    assert outer.find("integrator").get("type") == "direct"
    assert root.find("sensor/sampler").get("type") == "trihex"
    bare = xml.replace('<integrator type="direct"/>', "")
    root = ET.fromstring(scenefile.with_sampler(bare, "adaptive-stop+pass_spp=4", 32))
    outer = root.find("integrator")
    assert outer.get("type") == "adaptive_stop" and outer.find("integrator").get("type") == "path"
    assert outer.find("integer").get("value") == "4"
    assert root.find("sensor/sampler").get("type") == "multijitter"

    class Spec:
        filter = "gaussian"
    assert pixel.adaptive_fits(Spec, "trihex-adaptive", 16)
    assert pixel.adaptive_fits(Spec, "trihex-adaptive", 8)           # the least pilot: 4
    assert not pixel.adaptive_fits(Spec, "trihex-adaptive", 4)       # nothing left
    assert not pixel.adaptive_fits(Spec, "trihex-adaptive+pilot=0.95", 16)
    Spec.filter = "box"
    assert not pixel.adaptive_fits(Spec, "adaptive-stop", 64)
    assert pixel.adaptive_fits(Spec, "multijitter", 64)


def test08_the_held_out_oracle_sees_through_isolated_outliers():
    """A variance concentrated where it really is gives the same gain in sample and held
    out; outliers that fall in other pixels in every half (rare bright paths) give the
    in-sample oracle a large gain and the held-out one none."""
    import numpy as np
    from trihex.plugins.allocation import oracle_gain
    from trihex.studies.pixel import heldout_gain, oracle_stats
    v = np.full((32, 32), 0.01)
    v[8:16, 8:16] = 1.0
    assert heldout_gain(v, v, sigma=0.5) == pytest.approx(oracle_gain(v), rel=0.1)
    assert heldout_gain(np.ones((8, 8)), np.ones((8, 8))) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    ref = np.full((32, 32, 3), 0.5)
    imgs = ref + 0.01 * rng.standard_normal((16, 32, 32, 3))
    spikes = rng.random((16, 32, 32)) < 0.01                 # a firefly anywhere, rarely
    imgs[spikes] += 50.0
    st = oracle_stats(imgs, ref)
    assert st["oracle_relmse"] < 0.4 and st["oracle_heldout_relmse"] > 0.8


def test09_bias_seeds_are_distinct_32_bit_seeds():
    """More than 128 bias renders once overflowed Mitsuba's 32-bit seed (a traceback)."""
    from trihex.studies.pixel import BIAS_SEED, bias_seed
    from trihex.studies.cells import SEED_STRIDE
    seeds = [bias_seed(k) for k in range(4096)]
    assert len(set(seeds)) == 4096 and max(seeds) < 1 << 32
    assert seeds[:128] == [BIAS_SEED + SEED_STRIDE * k for k in range(128)]
