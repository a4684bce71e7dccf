"""``trihex study stratasets``: film mode's later-dimension sets alone."""
import csv

import numpy as np
import pytest

from helpers import llvm_only, run
from trihex.studies.stratasets import _integrands, shifted, integration_mse

pytestmark = llvm_only


def test01_harness_matches_closed_forms():
    """Independent points: the MSE is Var f / n (the exact integrals are exact); the host
    twin of the shifts keeps one point per 1/n stratum of each projection."""
    rng = np.random.default_rng(2)
    c, nrm, off, bump, edge = _integrands(0)
    big = rng.random((1, 1 << 21, 2))
    x, y = big[0, :, 0], big[0, :, 1]
    assert np.allclose([np.exp(-((x - a) ** 2 + (y - b) ** 2) / 0.1).mean() for a, b in c],
                       bump, atol=2e-3)
    pts = rng.random((6000, 8, 2))
    smooth, step = integration_mse(pts)
    assert step == pytest.approx(float((edge * (1 - edge)).mean() / 8), rel=0.08)
    s = np.tile(np.arange(16), (5, 1))
    strata = np.stack([s, rng.permuted(s, axis=1)], -1).astype(np.float64)
    for c in range(2):
        got = np.sort(np.floor(shifted(strata, 16, rng)[..., c] * 16), axis=1)
        assert np.array_equal(got, np.tile(np.arange(16.0), (5, 1)))


def test02_tiny_study(tmp_path):
    """The bank matches multijitter where both have sets of n, and beats CMJ with uniform
    permutations; rank-1 lattices (not kept) beat the near-square sets on these
    integrands."""
    out = tmp_path / "s"
    res = run("study", "stratasets", "--sizes", "16,17", "--sets", "1500", "--quiet",
              "--out", str(out))
    assert res.returncode == 0, res.stderr[-2000:]
    rows = {(int(r["n"]), r["method"]): r for r in csv.DictReader(open(out / "stratasets.csv"))}
    assert set(rows) == {(16, "multijitter"), (16, "bank"), (16, "cmj-uniform"),
                         (16, "lattice"), (17, "bank"), (17, "lattice")}
    assert float(rows[16, "bank"]["smooth_vs_multijitter"]) < 1.12
    assert float(rows[16, "cmj-uniform"]["smooth_vs_multijitter"]) > 1.12
    assert float(rows[17, "lattice"]["smooth_vs_iid"]) < 0.8 * float(rows[17, "bank"]
                                                                    ["smooth_vs_iid"])
    assert (out / "stratasets.png").stat().st_size > 10_000
