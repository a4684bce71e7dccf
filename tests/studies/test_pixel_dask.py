"""``trihex study pixel --workers 2``: a tiny study on a local Dask cluster of 2 workers has
the in-process run's numbers; the in-process run never imports Dask."""
import csv
import json
import subprocess
import sys

import pytest

from helpers import llvm_only, run
from plainscene import write_plain_scene

pytest.importorskip("distributed")

IN_PROCESS = """import sys
from trihex.cli.main import main
code = main(sys.argv[1:])
assert not [m for m in sys.modules if m.split(".")[0] in ("dask", "distributed")], "Dask imported"
sys.exit(code)
"""


def _numbers(out):
    rows = list(csv.DictReader(open(out / "pixel.csv")))
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


@llvm_only
def test01_two_workers_give_the_in_process_numbers(tmp_path):
    scene = write_plain_scene(tmp_path / "user", width=16, height=12)
    args = ["study", "pixel", "--scene", str(scene), "--filter", "box",
            "--samplers", "independent,trihex", "--spp", "4,16", "--seeds", "2",
            "--ref-spp", "2048", "--bias-renders", "0", "--quiet"]
    local = subprocess.run([sys.executable, "-c", IN_PROCESS, *args, "--out",
                            str(tmp_path / "a")], capture_output=True, text=True)
    assert local.returncode == 0, local.stderr[-3000:]
    res = run(*args, "--workers", "2", "--out", str(tmp_path / "b"))
    assert res.returncode == 0, res.stderr[-3000:]
    assert "local Dask cluster, 2 workers" in res.stdout
    a, b = _numbers(tmp_path / "a"), _numbers(tmp_path / "b")
    assert len(a) == 8 and a == b
    assert {r["filter"] for r in a} == {"box"}
    summary = json.loads((tmp_path / "b" / "pixel_summary.json").read_text())
    assert summary["cells"]["rendered"] == 8 and summary["references"]["room"]["spp"] == 2048
    ref_a = next((tmp_path / "a" / "reference").glob("*.exr")).read_bytes()
    ref_b = next((tmp_path / "b" / "reference").glob("*.exr")).read_bytes()
    assert ref_a == ref_b
