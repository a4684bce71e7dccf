"""The sampler's bank: built without a loop per set (the same sets as one sample_uniform call
per placement), cached on disk by configuration, rebuilt from a bad cache entry."""
import numpy as np
import pytest

from trihex.plugins import bank as bk
from trihex.runtime.lut import load_lut
from trihex.runtime.uniform import sample_uniform, sample_uniform_sets


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("TRIHEX_CACHE", raising=False)
    bk.point_bank.cache_clear()
    yield tmp_path / "c"
    bk.point_bank.cache_clear()


def _loop_bank(table, spp, sets, seed, projections):
    """The bank as it was built before batching: one sample_uniform call per placement."""
    lut = load_lut(table)
    factor = bk.candidates(spp)
    cand = np.stack([sample_uniform(spp, lut, seed=np.random.default_rng(c))
                     for c in np.random.SeedSequence([seed, spp, 0x7A1E]).spawn(sets * factor)])
    if projections == "stratified":
        cand = bk.latinize(cand)
    if factor > 1:
        k_max = int(min(16, max(2, 2 * np.sqrt(spp))))
        cand = cand[np.sort(np.argsort(bk.toroidal_energy(cand, k_max), kind="stable")[:sets])]
    return np.minimum(cand.astype(np.float32), np.float32(1) - np.float32(2.0 ** -24))


@pytest.mark.parametrize("table", ["blue", "blue-type"])
@pytest.mark.parametrize("n", [1, 2, 5, 16, 64, 300, 1500])
def test01_batched_sets_equal_one_call_per_seed(table, n):
    lut = load_lut(table)
    seeds = np.random.SeedSequence([3, n]).spawn(24)
    batched = sample_uniform_sets(n, lut, seeds)
    assert batched.shape == (24, n, 2)
    for s, pts in zip(seeds, batched):
        assert np.array_equal(pts, sample_uniform(n, lut, seed=np.random.default_rng(s)))


@pytest.mark.parametrize("cfg", [("blue", 16, 32, 0, "stratified"), ("blue", 2, 16, 3, "trihex"),
                                 ("blue-type", 64, 8, 7, "stratified"), ("blue", 1, 4, 0, "trihex")])
def test02_bank_equals_the_loop_build(cache, cfg):
    assert np.array_equal(bk.point_bank(*cfg), _loop_bank(*cfg))


def test03_cached_on_disk_and_rebuilt_when_bad(cache):
    cfg = ("blue", 16, 32, 5, "stratified")
    first = bk.point_bank(*cfg)
    assert first.dtype == np.float32 and first.shape == (32, 16, 2) and not first.flags.writeable
    entries = list(cache.glob("bank-*.bin"))
    assert len(entries) == 1
    bk.point_bank.cache_clear()
    assert np.array_equal(bk.point_bank(*cfg), first)            # from the disk entry
    data = bytearray(entries[0].read_bytes())
    data[-5] ^= 0x40
    entries[0].write_bytes(bytes(data))                          # corrupt: rebuilt
    bk.point_bank.cache_clear()
    assert np.array_equal(bk.point_bank(*cfg), first)
    bk.point_bank.cache_clear()
    assert np.array_equal(bk.point_bank(*cfg), first)
    bk.point_bank.cache_clear()
    other = bk.point_bank("blue", 16, 32, 6, "stratified")       # another key: its own entry
    assert not np.array_equal(other, first) and len(list(cache.glob("bank-*.bin"))) == 2


def test04_cache_off(cache, monkeypatch):
    monkeypatch.setenv("TRIHEX_CACHE", "0")
    bk.point_bank("blue", 4, 8, 0, "stratified")
    assert not cache.exists()
