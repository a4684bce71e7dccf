"""The d_min repair (builder/repair.py) and the runtime's entry introspection it relies on."""
import dataclasses
import hashlib

import numpy as np

from trihex.runtime.lut import load_lut
from trihex.runtime.uniform import sample_uniform


def test01_entries_say_which_offset_placed_each_point():
    lut = load_lut("blue")
    pts, entry, scale = sample_uniform(2000, lut, seed=5, entries=True)
    assert np.array_equal(pts, sample_uniform(2000, lut, seed=5))
    target = np.bincount(entry).argmax()
    off = lut.offsets.copy()
    off.reshape(-1)[target] += 0.01 + 0.02j
    moved = sample_uniform(2000, dataclasses.replace(lut, offsets=off), seed=5)
    delta = (moved - pts) @ np.array([1, 1j])
    hit = entry == target
    assert np.allclose(delta[hit], scale * (0.01 + 0.02j)) and np.allclose(delta[~hit], 0)


def test02_repair_writes_a_valid_deterministic_table(tmp_path):
    from trihex_builder.repair import repair_lut
    out = [tmp_path / "a.npz", tmp_path / "b.npz"]
    reports = [repair_lut("blue-type", p, n=1024, batch=4, schedule=((0.7, 2),), seed=3,
                          progress=False) for p in out]
    assert hashlib.sha256(out[0].read_bytes()).digest() == \
        hashlib.sha256(out[1].read_bytes()).digest()
    rep = reports[0]
    assert rep["changed_entries"] > 0
    assert rep["after"]["dmin_mean"] >= rep["before"]["dmin_mean"] - 0.01
    lut = load_lut(out[0])
    assert lut.meta["report"]["repair"]["changed_entries"] == rep["changed_entries"]
    assert lut.offsets.shape == load_lut("blue-type").offsets.shape


def test03_committed_default_keeps_its_distance():
    """The repaired default at N = 4096 on seeds it never saw: d_min/d_hex >= 0.6, blue."""
    from trihex.analysis.metrics import point_metrics
    lut = load_lut("blue")
    assert "repair" in lut.meta["report"]
    m = point_metrics([sample_uniform(4096, lut, seed=s) for s in range(40, 45)])
    assert m["dmin_mean"] >= 0.6
    assert m["band_0_0.5"] <= 0.05 and m["low_k_le_4"] <= 0.05 and m["radial_peak"] > 1
