"""trihex_envmap's light pools in the per-user disk cache: the same pool in a later process,
keyed by the map's content and every parameter; a damaged entry is rebuilt."""
import numpy as np
import pytest

from trihex.plugins import lightpool as LP


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("TRIHEX_CACHE", raising=False)
    monkeypatch.setattr(LP, "_CACHE", {})
    return tmp_path / "c"


def _lum():
    y, x = np.mgrid[0:32, 0:64]
    return 0.2 + np.exp(-((x - 20) ** 2 + (y - 10) ** 2) / 20.0)


def _same(a: LP.LightPool, b: LP.LightPool) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype
               == getattr(b, f).dtype for f in LP.LightPool.__dataclass_fields__)


def test01_stored_pool_is_the_built_pool(cache, monkeypatch):
    built = LP.light_pool(_lum(), 16, 64, 3, "blue")
    assert len(list(cache.glob("lightpool-*.bin"))) == 1
    LP._CACHE.clear()
    monkeypatch.setattr(LP, "_build_pool", lambda *a: pytest.fail("rebuilt a stored pool"))
    assert _same(LP.light_pool(_lum(), 16, 64, 3, "blue"), built)


def test02_other_inputs_other_entries(cache):
    LP.light_pool(_lum(), 16, 64, 3, "blue")
    LP.light_pool(_lum(), 16, 64, 4, "blue")                    # seed
    LP.light_pool(_lum() * 2 + 0.1, 16, 64, 3, "blue")          # another map
    LP.light_pool(_lum(), 16, 64, 3, "blue", count="fixed")
    assert len(list(cache.glob("lightpool-*.bin"))) == 4


def test03_a_damaged_entry_is_rebuilt(cache):
    built = LP.light_pool(_lum(), 16, 64, 3, "blue")
    (entry,) = cache.glob("lightpool-*.bin")
    data = bytearray(entry.read_bytes())
    data[-100] ^= 0xFF
    entry.write_bytes(bytes(data))
    LP._CACHE.clear()
    assert _same(LP.light_pool(_lum(), 16, 64, 3, "blue"), built)
    assert LP._unpack(np.zeros(10, np.uint8)) is None


def test04_an_updated_map_is_not_stored(cache, tmp_path, llvm):
    """An optimisation loop updates ``data`` every step: those pools stay in the process."""
    import drjit as dr
    mi = llvm
    path = str(tmp_path / "m.exr")
    mi.Bitmap(np.repeat(_lum()[..., None], 3, axis=2).astype(np.float32)).write(path)
    em = mi.load_dict({"type": "trihex_envmap", "filename": path, "sample_count": 8,
                       "sets": 16})
    assert len(list(cache.glob("lightpool-*.bin"))) == 1
    params = mi.traverse(em)
    params["data"] = params["data"] * 1.5 + 0.1
    params.update()
    assert len(list(cache.glob("lightpool-*.bin"))) == 1
    w = em.sample_direction(dr.zeros(mi.Interaction3f, 4),
                            mi.Point2f(dr.linspace(mi.Float, 0.1, 0.9, 4), 0.5))[1]
    assert dr.width(w) == 4 and np.isfinite(np.array(w)).all()     # the updated pool
