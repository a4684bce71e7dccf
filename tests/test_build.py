"""The offline builder: deterministic bytes and a usable table (quick settings)."""
import subprocess
import sys

import numpy as np

from trihex import tiling as T


def test01_quick_build_is_deterministic_and_usable(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"t{i}.npz"
        res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "tiling", "--out", str(out),
                              "--seed", "4", "--solutions", "2", "--rank-level", "2",
                              "--rank-roots", "1", "--quiet"], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    pts = T.centroids("irregular-trihex", 1000, seed=0, table=tmp_path / "t0.npz")
    assert abs(len(pts) - 1000) < 60
    assert not list(tmp_path.glob("*.tmp"))


def test02_build_rejects_bad_output(tmp_path):
    res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "tiling", "--out",
                          str(tmp_path / "missing" / "t.npz")], capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr


def test03_quick_lut_build(tmp_path):
    out = tmp_path / "lut.npz"
    res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "lut", "--out", str(out),
                          "--patches", "1", "--iterations", "2", "--min-core", "200", "--quiet"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    from trihex.sampling import sample
    assert sample(500, seed=1, table=out).shape == (500, 2)


def test04_lut_for_another_tiling_is_refused(tmp_path):
    from trihex.lut import load_lut
    from trihex.tablefile import TableError, load_table, save_table
    from trihex.tiling import resolve_table
    arrays, meta = load_table(resolve_table("blue"))
    meta["tiling_checksum"] = "0" * 64
    meta.pop("checksum")
    save_table(tmp_path / "other.npz", arrays, meta)
    import pytest
    with pytest.raises(TableError, match="another tiling"):
        load_lut(tmp_path / "other.npz")
