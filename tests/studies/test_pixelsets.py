"""``trihex study pixelsets``: per-pixel sets on step edges, against closed forms."""
import csv

import numpy as np
import pytest

from helpers import llvm_only, run
from trihex.studies.pixelsets import EDGE_SPREAD, edge_mse
from trihex.studies.points import random_edges

pytestmark = llvm_only


def test01_harness_matches_closed_forms():
    """Independent points: E(est - a)^2 = a (1 - a) / N; the exact areas are the areas."""
    rng = np.random.default_rng(3)
    nrm, off, area = random_edges(64, rng, EDGE_SPREAD)
    grid = (np.arange(400) + 0.5) / 400
    g = np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 2)
    assert np.allclose((g @ nrm.T < off).mean(axis=0), area, atol=3e-3)
    pts = rng.random((4000, 8, 2))
    expect = float((area * (1 - area)).mean() / 8)
    assert edge_mse(pts, nrm, off, area) == pytest.approx(expect, rel=0.08)


def test02_tiny_study(tmp_path):
    out = tmp_path / "p"
    res = run("study", "pixelsets", "--spp", "4,16", "--sets", "256", "--edges", "64",
              "--quiet", "--out", str(out))
    assert res.returncode == 0, res.stderr[-2000:]
    rows = list(csv.DictReader(open(out / "pixelsets.csv")))
    assert len(rows) == 2 * 6
    by = {(r["method"], int(r["spp"])): float(r["mse"]) for r in rows}
    for spp in (4, 16):
        assert by[("trihex", spp)] < 0.5 * by[("independent", spp)]
    assert by[("trihex", 16)] < by[("stratified", 16)]
    assert {float(r["vs_multijitter"]) for r in rows if r["method"] == "multijitter"} == {1.0}
    assert (out / "pixelsets.png").stat().st_size > 10_000
