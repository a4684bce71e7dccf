"""``trihex study adaptive``: a small real run (counts near n, binned counts near the density)."""
import csv

from helpers import run
from trihex.resources import scenes_dir
from trihex.studies.adaptive import adaptive_study


def test01_small_study(tmp_path):
    rows = adaptive_study(tmp_path, scenes_dir() / "envmaps" / "sunset.exr", n_ramp=400,
                          n_sky=4000, seeds_ramp=4, seeds_sky=2, progress=False)
    assert [r["expected"] for r in rows] == [400, 4000]
    for r in rows:
        assert abs(r["mean_count"] / r["expected"] - 1) < 0.02
        assert r["mean_abs_dev"] < 3 * r["poisson"]
    assert (tmp_path / "adaptive.png").stat().st_size > 10_000
    with open(tmp_path / "adaptive.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2


def test02_unknown_map_is_one_line(tmp_path):
    res = run("study", "adaptive", "--map", "nosuch", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "unknown environment map" in res.stderr
    assert not (tmp_path / "o").exists()
