"""State-keyed offset tables: ring patches, per-state relaxation, packing, compression."""
import numpy as np

from trihex.runtime.lut import COLUMNS, load_lut, unpack_offsets
from trihex.runtime.tiling import load_tiling
from trihex_builder import state_lut as sl
from trihex_builder.states import child_states


def _interior_states(n=60):
    rules = load_tiling().irregular
    wave = [(int(t), ()) for t in rules.root_types[:2]]
    for _ in range(2):
        wave = sorted({c for s in wave for c in child_states(rules, s)})
    full = [s for s in wave if sl._geometry(rules, s)[2]]
    return rules, full[:n]


def test01_pack_roundtrip():
    rng = np.random.default_rng(0)
    off = rng.normal(size=(3, 37, COLUMNS)) + 1j * rng.normal(size=(3, 37, COLUMNS))
    off[:, np.arange(37)[:, None] > np.arange(COLUMNS)[None, :]] = 0
    packed = sl.pack(off)
    assert packed.shape == (3, sl.PACKED) and sl.PACKED == 666
    assert np.array_equal(unpack_offsets(packed), off)


def test02_relaxation_spreads_the_state_children(monkeypatch):
    rules, states = _interior_states()
    assert len(states) >= 20
    base = load_lut("blue-type")
    geo = [sl._geometry(rules, s)[:2] for s in states]
    sl.set_column_inputs(rules, base.offsets, geo, iterations=6, retriangulate=3)
    for r in (0, 8, 35):
        k = r + 1
        _, res = sl._relax_column(r)
        disp = res["delta"]
        assert disp.shape == (len(geo), k) and np.isfinite(disp).all()
        sp = sl.PARENT_SPACING / np.sqrt(k)
        assert 0 < np.abs(disp).mean() < 0.5 * sp and np.abs(disp).max() < 1.5 * sp
        # patches are independent: one Delaunay batch for all or many small ones agree
        monkeypatch.setattr(sl, "BATCH_POINTS", 10 ** 7)
        assert np.abs(sl._relax_column(r)[1]["delta"] - disp).max() < 1e-6 * sp
        monkeypatch.setattr(sl, "BATCH_POINTS", 4_000)
        # the relaxed centre children are farther from their nearest neighbour on average
        g = sl._G
        z = g["parent_z"][:, None] + (rules.child_position[:, :k] + base.offsets[:, :k, r])[g["parent_type"]]
        before, after = [], []
        for s in range(len(geo)):
            rows = np.flatnonzero(g["parent_state"] == s)
            pts = z[rows].ravel()
            for out, zc in ((before, z[rows[0]]), (after, z[rows[0]] + disp[s])):
                others = np.concatenate([zc, pts[k:]])
                d = np.abs(zc[:, None] - others[None, :])
                d[d == 0] = np.inf
                out.append(d.min(axis=1).mean())
        assert np.mean(after) > np.mean(before)


def test03_compress_keeps_frequent_rows_and_maps_the_rest(tmp_path):
    rng = np.random.default_rng(1)
    n_types, n_states = 4, 12
    rows = np.zeros((n_types + 8, 37, COLUMNS), np.complex128)
    rows[:, :, :] = rng.normal(size=rows.shape) * 0.1
    rows[:, np.arange(37)[:, None] > np.arange(COLUMNS)[None, :]] = 0
    state_type = np.arange(n_states) % n_types
    key = state_type.copy()
    key[:8] = n_types + np.arange(8)                    # states 0..7 optimized
    pi = np.linspace(1, 0.1, n_states) / 10
    meta = {"kind": "lut", "keying": "state", "parameters": {}, "report": {},
            "type_rows": n_types, "tiling_checksum": load_tiling().meta["checksum"]}
    trans = rng.integers(0, n_states, (n_states, 37))
    full = tmp_path / "full.npz"
    sl._save(full, rows, key, trans, np.arange(2), pi, state_type, dict(meta), "float32")
    rep = sl.compress_lut(full, tmp_path / "c.npz", rows=3, dtype="float32")
    assert rep["kept_states"] == 3 and rep["mapped_states"] == 5
    lut = load_lut(tmp_path / "c.npz")
    assert lut.offsets.shape[0] == n_types + 3
    k = lut.key_of_state
    assert np.array_equal(k[:3], n_types + np.arange(3))        # most frequent kept
    assert (k[8:] == state_type[8:]).all()                      # never optimized: type rows
    mapped = k[3:8] - n_types
    assert (state_type[mapped] == state_type[3:8]).all()        # nearest row of the same type
    assert np.allclose(lut.offsets[:3 + n_types], rows[:n_types + 3], atol=1e-6)
