"""``trihex render``: real renders of the bundled scene and of plain Mitsuba scene files.

Bad input is in test_bad_input.py (its cases run with the work meter).
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from helpers import HAS_LLVM, run
from plainscene import write_plain_scene
from trihex.resources import scenes_dir

pytestmark = pytest.mark.skipif(not HAS_LLVM, reason="needs LLVM 19: run through `make test`")
SUMMARY = re.compile(r"rendered (\S+): (\d+)x(\d+), (\d+) spp \((\d+) pass(?:es)?\), sampler "
                     r"(.+?), ([\d.]+) s, peak memory (\d+) MB -> (\S+), (\S+)$")


def _summary(res) -> re.Match:
    assert res.returncode == 0, res.stderr
    m = next(filter(None, map(SUMMARY.search, res.stdout.strip().splitlines())), None)
    assert m, res.stdout
    return m


def _exr(path):
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        return {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}


def test01_no_scene_renders_the_bundled_scene(tmp_path):
    res = run("render", "--quiet", cwd=tmp_path)
    m = _summary(res)
    assert "no scene given: rendering the bundled scene path_box" in res.stdout
    assert m.group(1, 2, 3, 4) == ("path_box.xml", "256", "256", "64")
    assert m.group(6).startswith("trihex")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["path_box.exr", "path_box.png"]
    rgb = _exr(tmp_path / "path_box.exr")["RGB"]
    assert rgb.shape == (256, 256, 3) and np.isfinite(rgb).all() and rgb.mean() > 0.05


def test02_a_plain_scene_renders_with_trihex_at_its_film_size(tmp_path):
    scene = write_plain_scene(tmp_path, 40, 30)          # <sampler type="independent">
    res = run("render", str(scene), "--spp", "16", "-o", "x.exr", "--quiet", cwd=tmp_path)
    m = _summary(res)
    assert m.group(2, 3, 4) == ("40", "30", "16") and m.group(6).startswith("trihex")
    assert _exr(tmp_path / "x.exr")["RGB"].shape == (30, 40, 3)
    assert (tmp_path / "x.png").is_file()
    keep = run("render", str(scene), "--sampler", "keep", "-o", "k.exr", "--quiet", cwd=tmp_path)
    assert _summary(keep).group(4, 6) == ("64", "independent")     # the file's own sampler


def test03_defines_set_scene_parameters(tmp_path):
    scene = str(scenes_dir() / "direct_area.xml")
    res = run("render", scene, "-D", "spp=8", "-D", "res=32", "--quiet", cwd=tmp_path)
    assert _summary(res).group(2, 3, 4) == ("32", "32", "8")


def test04_passes_average_to_the_single_pass_image(tmp_path):
    """Four passes of 16 spp against one of 64: equal in the image mean within noise, and
    the passes are distinct renders (not one seed repeated)."""
    scene = str(scenes_dir() / "direct_area.xml")
    common = ("-D", "res=32", "--spp", "64", "--quiet")
    one = _summary(run("render", scene, *common, "-o", "one.exr", cwd=tmp_path))
    four = _summary(run("render", scene, *common, "--passes", "4", "-o", "four.exr",
                        cwd=tmp_path))
    assert one.group(5) == "1" and four.group(5) == "4"
    a, b = _exr(tmp_path / "one.exr")["RGB"], _exr(tmp_path / "four.exr")["RGB"]
    two = _summary(run("render", scene, "-D", "res=32", "--spp", "16", "--quiet", "-o",
                       "p.exr", cwd=tmp_path))
    assert two.group(5) == "1"
    single = _exr(tmp_path / "p.exr")["RGB"]
    # per-pixel spread of a 16-spp render around the 64-spp one bounds the mean's noise
    sigma = np.std(single - a) / np.sqrt(a.size)
    assert abs(a.mean() - b.mean()) < 6 * sigma + 1e-6
    assert not np.array_equal(a, b)
    # each pass rendered its 16 spp: four passes are as close to one 64-spp render as two
    # 64-spp renders are (about 2 v64), not as a 16-spp render is (about 5 v64)
    assert ((b - a) ** 2).mean() < 0.7 * ((single - a) ** 2).mean()


AOV_SCENE = """<scene version="3.0.0">
    <integrator type="aov">
        <string name="aovs" value="dd.y:depth,nn:sh_normal"/>
        <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    </integrator>
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
        <film type="hdrfilm"><integer name="width" value="20"/><integer name="height" value="10"/></film>
    </sensor>
    <shape type="sphere"><bsdf type="diffuse"/></shape>
    <emitter type="constant"/>
</scene>
"""


def test05_aovs_keep_their_channels(tmp_path):
    """The nested integrator's AOVs reach the EXR under the film's channel names, in two
    passes as in one."""
    (tmp_path / "aov.xml").write_text(AOV_SCENE)
    for passes in ("1", "2"):
        res = run("render", "aov.xml", "--passes", passes, "-o", f"a{passes}.exr", "--quiet",
                  cwd=tmp_path)
        assert _summary(res).group(2, 3, 5) == ("20", "10", passes)
        import OpenEXR
        with OpenEXR.File(str(tmp_path / f"a{passes}.exr")) as f:
            names = set(f.channels())
        assert {"RGB", "dd.y.T", "nn.X", "nn.Y", "nn.Z"} <= names, names  # as the film's
        d = _exr(tmp_path / f"a{passes}.exr")["dd.y.T"]
        assert np.isfinite(d).all() and d.max() > 1.0          # the sphere's distance, not colour


def test06_a_sampler_error_at_render_time_is_one_line(tmp_path):
    """The file's own trihex sampler with film properties that the new --res contradicts:
    the sampler refuses in seed(), inside mi.render; the CLI says so in one line, exit 2,
    and writes nothing."""
    from helpers import one_line_error
    xml = (scenes_dir() / "direct_area.xml").read_text().replace(
        '<sampler type="$sampler">', '<sampler type="trihex"><integer name="film_width" '
        'value="128"/><integer name="film_height" value="128"/>')
    (tmp_path / "s.xml").write_text(xml)
    res = run("render", "s.xml", "--res", "5x5", "-D", "filter=gaussian", "-o", "x.exr",
              cwd=tmp_path)
    one_line_error(res)
    assert "do not match the sensor's sample grid" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.xml"]


def test07_adaptive_renders_with_its_density_channel(tmp_path):
    scene = str(scenes_dir() / "sky_object.xml")
    res = run("render", scene, "--adaptive", "-D", "filter=gaussian", "-D", "res=32",
              "--spp", "16", "-o", "a.exr", "--quiet", cwd=tmp_path)
    assert _summary(res).group(2, 3, 4, 5) == ("32", "32", "16", "1")
    assert re.search(r"trihex_adaptive: pilot 4096 samples, adaptive pass \d+ samples",
                     res.stdout)
    ch = _exr(tmp_path / "a.exr")
    density = ch["sample_density"]
    assert ch["RGB"].shape == (32, 32, 3) and density.shape[:2] == (32, 32)
    assert abs(density.mean() / 16 - 1) < 0.25 and density.max() > 2 * density.min()


def test08_adaptive_in_passes_adds_the_passes_densities(tmp_path):
    """Two passes of 8 spp (each its own pilot and adaptive set): the density channel
    counts both passes' samples."""
    scene = str(scenes_dir() / "sky_object.xml")
    res = run("render", scene, "--adaptive", "-D", "filter=gaussian", "-D", "res=24",
              "--spp", "16", "--passes", "2", "-o", "a.exr", "--quiet", cwd=tmp_path)
    assert _summary(res).group(2, 3, 4, 5) == ("24", "24", "16", "2")
    density = _exr(tmp_path / "a.exr")["sample_density"]
    assert abs(density.mean() / 16 - 1) < 0.25
