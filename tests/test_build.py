"""The offline builder: deterministic bytes and a usable table (quick settings)."""
import subprocess
import sys

import numpy as np

from trihex import tiling as T


def test01_quick_build_is_deterministic_and_usable(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"t{i}.npz"
        res = subprocess.run([sys.executable, "-m", "trihex_builder.cli", "--out", str(out),
                              "tiling", "--seed", "4", "--solutions", "2", "--rank-level", "2",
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
