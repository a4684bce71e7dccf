"""Table files: versioned, checksummed, atomic, deterministic; clear errors."""
import json
import zipfile

import numpy as np
import pytest

from trihex.tablefile import FORMAT_VERSION, TableError, load_table, save_table
from trihex.runtime.lut import load_lut
from trihex.runtime.tiling import load_tiling
from trihex.resources import resolve_table


def _arrays():
    return {"a": np.arange(10, dtype=np.int16), "b": np.linspace(0, 1, 7), "c": np.float64(2.5)}


def test01_roundtrip_and_deterministic_bytes(tmp_path):
    p1, p2 = tmp_path / "t1.npz", tmp_path / "t2.npz"
    save_table(p1, _arrays(), {"kind": "test"})
    save_table(p2, _arrays(), {"kind": "test"})
    assert p1.read_bytes() == p2.read_bytes()
    arrays, meta = load_table(p1, kind="test")
    assert meta["format_version"] == FORMAT_VERSION
    assert np.array_equal(arrays["a"], np.arange(10))
    assert float(arrays["c"]) == 2.5
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(TableError, match="is a directory; give a .npz file name"):
        save_table(tmp_path, _arrays(), {"kind": "test"})


def test02_missing_file(tmp_path):
    with pytest.raises(TableError, match="not found"):
        load_table(tmp_path / "nope.npz")
    with pytest.raises(TableError, match="is a directory"):
        load_table(tmp_path)


def test03_truncated_and_corrupt(tmp_path):
    p = tmp_path / "t.npz"
    save_table(p, _arrays(), {"kind": "test"})
    data = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(TableError, match="truncated or corrupt"):
        load_table(tmp_path / "trunc.npz")
    # same structure, one array changed: the checksum catches it
    with zipfile.ZipFile(p) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    q = tmp_path / "tampered.npz"
    with zipfile.ZipFile(q, "w") as zf:
        for n, b in members.items():
            if n == "b.npy":
                b = b[:-8] + np.float64(9.0).tobytes()
            zf.writestr(n, b)
    with pytest.raises(TableError, match="checksum"):
        load_table(q)


def test04_wrong_version_and_kind(tmp_path):
    p = tmp_path / "t.npz"
    save_table(p, _arrays(), {"kind": "test"})
    with zipfile.ZipFile(p) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(members["meta.json"])
    meta["format_version"] = 99
    members["meta.json"] = json.dumps(meta).encode()
    q = tmp_path / "v99.npz"
    with zipfile.ZipFile(q, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    with pytest.raises(TableError, match="format version 99"):
        load_table(q)
    with pytest.raises(TableError, match="expected 'tiling'"):
        load_table(p, kind="tiling")


def test05_committed_table_loads():
    assert resolve_table("tiling").is_file()
    til = load_tiling()
    assert til.meta["lambda"] == 37
    assert til.irregular.n_types == 407 and til.regular.n_types == 11


# ----------------------------------------------------------------- array checks at load
def _copy(src: str, out, **arrays) -> str:
    """The installed table ``src`` with some arrays replaced or (value None) removed."""
    old, meta = load_table(resolve_table(src))
    new = {k: v for k, v in {**old, **arrays}.items() if v is not None}
    save_table(out, new, meta)
    return str(out)


@pytest.fixture(scope="module")
def type_lut():
    return load_table(resolve_table("blue-type"))[0]


@pytest.mark.parametrize("change, message", [
    (lambda a: {"offsets": a["offsets"][:, :, :35]},
     r"'offsets' has shape \(407, 37, 35, 2\), expected \(407, 37, 36, 2\) \(tile types x slots"),
    (lambda a: {"offsets": a["offsets"][:400]}, r"has shape \(400, 37, 36, 2\), expected \(407,"),
    (lambda a: {"offsets": a["offsets"].astype(np.int16)},
     r"'offsets' has dtype int16, expected a float"),
    (lambda a: {"key_of_state": a["key_of_state"][:10]},
     r"'key_of_state' has shape \(10,\), expected \(407,\)"),
    (lambda a: {"key_of_state": a["key_of_state"] + 1},
     r"'key_of_state' holds values outside \[0, 407\)"),
    (lambda a: {"offsets": None}, r"lacks the array 'offsets'"),
], ids=["columns", "rows", "dtype", "keys", "key-range", "missing"])
def test06_lut_array_shapes_are_checked(tmp_path, type_lut, change, message):
    path = _copy("blue-type", tmp_path / "bad.npz", **change(type_lut))
    with pytest.raises(TableError, match=message) as info:
        load_lut(path)
    assert str(tmp_path / "bad.npz") in str(info.value) and "trihex build lut" in str(info.value)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test07_non_finite_offsets_are_refused_at_load(tmp_path, type_lut, value):
    off = type_lut["offsets"].copy()
    off[5, 3, 20, 1] = value
    path = _copy("blue-type", tmp_path / "nan.npz", offsets=off)
    with pytest.raises(TableError, match=r"nan.npz: array 'offsets' holds 1 NaN or infinite"):
        load_lut(path)


def _state_table(path, n_states: int = 12, **changes) -> str:
    """A small state-keyed LUT (4 type rows + 8 state rows) for the committed tiling."""
    rng = np.random.default_rng(0)
    arrays = {"offsets_packed": rng.normal(size=(12, 666, 2)).astype(np.float32) * 0.1,
              "key_of_state": np.arange(n_states, dtype=np.int32) % 12,
              "state_trans": rng.integers(0, n_states, (n_states, 37)).astype(np.int32),
              "root_state": np.arange(2, dtype=np.int32),
              "state_type": (np.arange(n_states) % 4).astype(np.int16)}
    arrays.update(changes)
    meta = {"kind": "lut", "keying": "state", "tiling_checksum": load_tiling().meta["checksum"]}
    save_table(path, arrays, meta)
    return str(path)


def test08_state_keyed_tables_are_checked(tmp_path):
    lut = load_lut(_state_table(tmp_path / "ok.npz"))
    assert lut.offsets.shape == (12, 37, 36) and lut.state_trans.shape == (12, 37)
    bad = {"offsets_packed": np.zeros((12, 600, 2), np.float32),
           "state_trans": np.full((12, 37), 12, np.int32),
           "root_state": np.array([0, 99], np.int32),
           "state_type": np.full(12, 407, np.int16),
           "key_of_state": np.zeros((12, 2), np.int32)}
    messages = {"offsets_packed": r"shape \(12, 600, 2\), expected \(rows, 666, 2\)",
                "state_trans": r"'state_trans' holds values outside \[0, 12\)",
                "root_state": r"'root_state' holds values outside \[0, 12\)",
                "state_type": r"'state_type' holds values outside \[0, 407\)",
                "key_of_state": r"'key_of_state' has shape \(12, 2\), expected \(states,\)"}
    for name, value in bad.items():
        with pytest.raises(TableError, match=messages[name]):
            load_lut(_state_table(tmp_path / f"{name}.npz", **{name: value}))


@pytest.mark.parametrize("name, value, message", [
    ("irregular_child_offset", lambda a: a[:, :36],
     r"has shape \(407, 36, 2\), expected \(407, 37, 2\)"),
    ("irregular_centroid", lambda a: a.real,
     r"'irregular_centroid' has dtype float64, expected a complex"),
    ("regular_child_type", lambda a: a + 5, r"'regular_child_type' holds values outside \[0, 11\)"),
    ("hextile_centroid", lambda a: a * np.nan, r"'hextile_centroid' holds 37 NaN or infinite"),
    ("irregular_root_radius", lambda a: np.array([a]), r"has shape \(1,\), expected \(\)"),
    ("hextile_shapes", lambda a: None, r"lacks the array 'hextile_shapes'"),
], ids=["shape", "dtype", "range", "nan", "scalar", "missing"])
def test09_tiling_array_shapes_are_checked(tmp_path, name, value, message):
    arrays = load_table(resolve_table("tiling"))[0]
    path = _copy("tiling", tmp_path / "til.npz", **{name: value(arrays[name])})
    with pytest.raises(TableError, match=message) as info:
        load_tiling(path)
    assert "til.npz" in str(info.value) and "trihex build tiling" in str(info.value)
