"""The derived-data cache (trihex.tablefile): keyed, checked, atomic, movable, optional;
tables memory-mapped from it with the same content, and lazily unpacked offsets."""
import numpy as np
import pytest

from trihex import cache as tc
from trihex import tablefile as tf
from trihex.runtime.lut import COLUMNS, load_lut


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("TRIHEX_CACHE", raising=False)
    return tmp_path / "c"


def test01_roundtrip_mmap_and_memory(cache):
    a = np.arange(1000, dtype=np.float32).reshape(10, 100)
    path = tc.cache_store("t", {"x": 1}, a)
    assert path is not None and path.parent == cache
    for mmap in (False, True):
        b = tc.cache_load("t", {"x": 1}, mmap=mmap)
        assert b.dtype == a.dtype and np.array_equal(a, b)
    assert not list(cache.glob("*.tmp"))


def test02_foreign_or_corrupt_entries_are_never_used(cache):
    a = np.arange(100, dtype=np.int64)
    path = tc.cache_store("t", {"x": 1}, a)
    assert tc.cache_load("t", {"x": 2}) is None                 # other key
    assert tc.cache_load("u", {"x": 1}) is None                 # other kind
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF                                            # one flipped byte
    path.write_bytes(bytes(data))
    assert tc.cache_load("t", {"x": 1}) is None and tc.cache_load("t", {"x": 1}, mmap=True) is None
    path.write_bytes(bytes(data[:-8]))                          # truncated
    assert tc.cache_load("t", {"x": 1}) is None
    path.write_bytes(b"garbage")
    assert tc.cache_load("t", {"x": 1}) is None
    tc.cache_store("t", {"x": 1}, a)                            # rebuilt entry replaces it
    assert np.array_equal(tc.cache_load("t", {"x": 1}), a)


def test03_location_and_off_switch(tmp_path, monkeypatch):
    monkeypatch.delenv("TRIHEX_CACHE_DIR", raising=False)
    monkeypatch.delenv("TRIHEX_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert tc.cache_dir() == tmp_path / "xdg" / "trihex"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert tc.cache_dir() == tmp_path / "home" / ".cache" / "trihex"
    monkeypatch.setenv("TRIHEX_CACHE", "0")
    assert tc.cache_dir() is None
    assert tc.cache_store("t", {"x": 1}, np.zeros(3)) is None
    assert tc.cache_load("t", {"x": 1}) is None


def test04_unwritable_cache_is_silent(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(blocker / "sub"))
    assert tc.cache_store("t", {"x": 1}, np.zeros(3)) is None


def test05_mapped_table_equals_the_zip(cache):
    from trihex.resources import resolve_table
    path = resolve_table("blue-type")
    arrays, meta = tf.load_table(path, kind="lut")
    first, meta1, cached1 = tf.load_table_mapped(path, kind="lut")
    second, meta2, cached2 = tf.load_table_mapped(path, kind="lut")
    assert not cached1 and cached2 and meta1 == meta2 == meta
    assert sorted(second) == sorted(arrays)
    for name, a in arrays.items():
        assert second[name].dtype == a.dtype and np.array_equal(second[name], a)


def test06_packed_lut_reads_the_same_entries():
    """The default table keeps its offsets packed: positions and lookups read the same
    values as the unpacked offsets and the folded position table."""
    lut = load_lut("blue")
    rules = lut.tiling.irregular
    rng = np.random.default_rng(1)
    rows = rng.integers(0, len(lut.packed), 500)
    col = rng.integers(0, COLUMNS, 500)
    packed_pos = lut.positions(rules, rows, col, rules.child_type[0, :1].repeat(500))
    keys = rng.integers(0, len(lut.key_of_state), 500)
    slot = rng.integers(0, 37, 500)
    packed_look = lut.lookup(keys, slot, col)
    full = lut.offsets                                          # unpacked on demand
    flat = lut.key_of_state[keys] * (37 * COLUMNS) + slot * COLUMNS + col
    assert np.array_equal(packed_look, full.reshape(-1)[flat])
    by_col = full[:, :COLUMNS, :].transpose(0, 2, 1) + rules.child_position[lut.row_type][:, None, :COLUMNS]
    assert np.array_equal(packed_pos, by_col[rows, col])


def test07_first_load_streams_into_the_cache_and_checks_the_table(cache, tmp_path,
                                                                  monkeypatch):
    """A fresh cache is filled member by member from the zip; a table that fails its
    checksum is refused and leaves no entries (nor temp files) behind."""
    import zipfile
    from trihex.resources import resolve_table
    path = resolve_table("blue-type")
    arrays, meta = tf.load_table(path, kind="lut")
    first, _, cached = tf.load_table_mapped(path, kind="lut")
    assert not cached and sorted(first) == sorted(arrays)
    for name, a in arrays.items():
        assert isinstance(first[name], np.memmap) and np.array_equal(first[name], a)
        assert first[name].dtype == a.dtype
    entries = sorted(cache.glob("member-*.bin"))
    assert len(entries) == len(arrays) and not list(cache.glob(".*"))
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    bad = tmp_path / "tampered.npz"
    with zipfile.ZipFile(bad, "w") as zf:
        for n, b in members.items():
            if n == "offsets.npy":
                b = b[:-8] + np.float64(0.25).tobytes()
            zf.writestr(n, b)
    fresh = tmp_path / "c2"                       # entries are keyed by the claimed checksum
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(fresh))
    with pytest.raises(tf.TableError, match="checksum"):
        tf.load_table_mapped(bad, kind="lut")
    assert not fresh.exists() or not list(fresh.iterdir())
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    with pytest.raises(tf.TableError, match="truncated or corrupt"):
        tf.load_table_mapped(trunc, kind="lut")
    assert not list(fresh.iterdir())


def _mapped_rss_kb(path) -> int | None:
    """Resident kB of this process's mappings of ``path`` (/proc/self/smaps), None off Linux."""
    try:
        text = open("/proc/self/smaps").read()
    except OSError:
        return None
    total, inside = 0, False
    for line in text.splitlines():
        if line[:1].isdigit() or line[:1] in "abcdef" and "-" in line.split()[0]:
            inside = line.rstrip().endswith(str(path))
        elif inside and line.startswith("Rss:"):
            total += int(line.split()[1])
    return total


def test10_release_pages_after_a_full_read(cache):
    """A full read makes a mapped member resident; release_pages hands those pages back and
    the member still reads the same values (a first load_lut does this after its checks)."""
    a = np.arange(1 << 20, dtype=np.float64)                     # 8 MiB
    path = tc.cache_store("t", {"x": 2}, a)
    m = tc.cache_load("t", {"x": 2}, mmap=True)
    plain = np.ones(3)
    assert float(m.sum()) == float(a.sum())                      # touches every page
    before = _mapped_rss_kb(path)
    if before is None:
        pytest.skip("needs /proc/self/smaps")
    assert before > 6000
    tf.release_pages({"m": m, "plain": plain})
    assert _mapped_rss_kb(path) < before / 4
    assert np.array_equal(m, a) and np.array_equal(plain, np.ones(3))
