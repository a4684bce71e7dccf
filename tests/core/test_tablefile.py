"""Table files: versioned, checksummed, atomic, deterministic; clear errors."""
import json
import zipfile

import numpy as np
import pytest

from trihex.tablefile import FORMAT_VERSION, TableError, load_table, save_table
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


def test02_missing_file(tmp_path):
    with pytest.raises(TableError, match="not found"):
        load_table(tmp_path / "nope.npz")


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
