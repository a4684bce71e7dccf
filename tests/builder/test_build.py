"""The offline builder: deterministic bytes and a usable table (quick settings)."""
import subprocess
import sys

import numpy as np
import pytest

from trihex.runtime import tiling as T


def test01_quick_build_is_deterministic_and_usable(tmp_path):
    """Two builds of one seed (run side by side, one worker each) give the same bytes."""
    procs = [subprocess.Popen([sys.executable, "-m", "trihex_builder.cli", "tiling", "--out",
                               str(tmp_path / f"t{i}.npz"), "--seed", "4", "--solutions", "2",
                               "--rank-level", "2", "--rank-roots", "1", "--workers", "1",
                               "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True) for i in range(2)]
    for proc in procs:
        _, err = proc.communicate()
        assert proc.returncode == 0, err
    outs = [(tmp_path / f"t{i}.npz").read_bytes() for i in range(2)]
    assert outs[0] == outs[1]
    pts = T.centroids("irregular-trihex", 1000, seed=0, table=tmp_path / "t0.npz")
    assert abs(len(pts) - 1000) < 60
    assert not list(tmp_path.glob("*.tmp"))


def test02_build_rejects_bad_output(tmp_path):
    res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "tiling", "--out",
                          str(tmp_path / "missing" / "t.npz")], capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr


def test03_quick_lut_build_resumes(tmp_path):
    """A quick LUT build; a rerun after an interrupt reuses the finished columns: same bytes."""
    from trihex.sampling import sample
    from trihex_builder import lut as L
    kw = dict(patches=1, iterations=2, min_core=200, workers=2, progress=False)
    out = tmp_path / "lut.npz"
    L.build_lut(out, keep_parts=True, **kw)
    ref = out.read_bytes()
    assert sample(500, seed=1, table=out).shape == (500, 2)
    parts = sorted((tmp_path / ".lut.npz.parts").glob("*.npz"))
    assert len(parts) == 36
    # an interrupted build: no table yet, only some columns finished
    out.unlink()
    for p in parts[::2]:
        p.unlink()
    L.build_lut(out, **kw)
    assert out.read_bytes() == ref
    assert not (tmp_path / ".lut.npz.parts").exists()


def test04_lut_for_another_tiling_is_refused(tmp_path):
    from trihex.runtime.lut import load_lut
    from trihex.tablefile import TableError, load_table, save_table
    from trihex.resources import resolve_table
    arrays, meta = load_table(resolve_table("blue-type"))
    meta["tiling_checksum"] = "0" * 64
    meta.pop("checksum")
    save_table(tmp_path / "other.npz", arrays, meta)
    with pytest.raises(TableError, match="another tiling"):
        load_lut(tmp_path / "other.npz")


def test05_smoothing_across_columns():
    from trihex_builder.lut import smooth_columns
    off = np.zeros((1, 37, 36), complex)
    off[0, 0, :] = np.arange(36)                 # linear in r: unchanged inside
    off[0, 5, 10] = 1.0
    valid = np.arange(37)[None, :, None] <= np.arange(36)[None, None, :]
    out = smooth_columns(off, valid, 1.5)
    assert np.allclose(out[0, 0, 8:28], np.arange(8, 28), atol=1e-6)
    assert out[0, 5, 10].real < 1.0 and out[0, 5, 11].real > 0      # spread to neighbours
    assert np.all(out[0, 5, :5] == 0)                                  # unused entries untouched


def test06_state_builds_refuse_bad_sources(tmp_path):
    out = tmp_path / "c.npz"
    res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "lut", "--states", "compressed",
                          "--from", str(tmp_path / "missing.npz"), "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "missing.npz" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not out.exists()
    res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "lut", "--states", "full",
                          "--base", "blue", "--top", "10", "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "state-keyed" in res.stderr and not out.exists()


def test07_general_target_lut_build(tmp_path):
    """A tiny tied PCF-matching build: the table carries its target and samples."""
    from trihex.runtime.lut import load_lut
    from trihex.sampling import sample
    from trihex.studies.targets import table_target
    from trihex_builder import lut as L
    out = tmp_path / "step.npz"
    rep = L.build_lut(out, target="step:nu0=0.4", patches=1, iterations=3, core=2000,
                      min_core=100, workers=2, progress=False)
    assert rep["pcf_energy_ratio_median"] < 1.0              # accepted steps only lower E
    lut = load_lut(out)
    assert lut.meta["target"] == "step:nu0=0.4" and "pcf" in lut.meta["optimizer"]
    assert table_target(str(out)).power_at(np.array([0.3, 0.5])).tolist() == [0.0, 1.0]
    pts = sample(777, seed=2, table=out)
    assert pts.shape == (777, 2) and pts.min() >= 0 and pts.max() < 1


def test08_general_target_cli_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("nu,P\n0,0\n0.5,-1\n1,1\n2,1\n")
    cases = [(["--target", "step:nu0=0.7"], "packing limit"),
             (["--target", f"radial:{tmp_path}/none.csv"], "not found"),
             (["--target", f"radial:{bad}"], "negative power"),
             (["--target", "step", "--states", "full"], "--states type")]
    for extra, words in cases:
        res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "lut", "--out",
                              str(tmp_path / "x.npz"), "--quiet"] + extra,
                             capture_output=True, text=True)
        assert res.returncode == 2 and words in res.stderr and "Traceback" not in res.stderr
        assert not (tmp_path / "x.npz").exists()


def test09_anisotropic_tables_keep_their_orientation(tmp_path):
    """An aniso table is sampled without random rotation; adaptive sampling refuses it."""
    from trihex.runtime.lut import load_lut
    from trihex.sampling import sample
    from trihex_builder import lut as L
    out = tmp_path / "aniso.npz"
    L.build_lut(out, target="aniso:ratio=1.5,angle=30,nu0=0.4", patches=1, iterations=2,
                core=2000, min_core=100, workers=2, progress=False)
    assert load_lut(out).fixed_orientation and not load_lut("step").fixed_orientation
    a, b = sample(500, seed=1, table=out), sample(500, seed=2, table=out)
    assert a.shape == b.shape == (500, 2) and not np.array_equal(a, b)
    with pytest.raises(ValueError, match="uniform sampling only"):
        sample(500, seed=1, table=out, density=lambda xy: xy[:, 0])


def test10_shipped_banks_build(tmp_path):
    """`trihex build banks` writes the banks of a table's default configurations as exact
    ranks, deterministically; the runtime reads them for that table only."""
    from trihex.runtime import bank as bk
    from trihex.runtime.lut import load_lut
    from trihex.tablefile import load_table
    from trihex_builder.banks import build_banks, shipped_configs
    configs = shipped_configs(max_spp=4, film_max_spw=1)
    assert configs == [(1, 64), (1, 256), (2, 64), (2, 256), (3, 64), (4, 64), (4, 256),
                       (5, 64), (6, 64)]
    outs = []
    for i in range(2):
        out = tmp_path / f"b{i}.npz"
        report = build_banks("blue-type", out, max_spp=4, film_max_spw=1, progress=False)
        assert report["banks"] == len(configs)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    arrays, meta = load_table(tmp_path / "b0.npz", kind="bank")
    assert meta["table"] == "blue-type" and meta["entries"] == [list(c) for c in configs]
    assert np.array_equal(bk.from_ranks(arrays[bk.shipped_name(4, 256)]),
                          bk.build_bank(load_lut("blue-type"), 4, 256, 0, "stratified"))
