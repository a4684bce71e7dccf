"""The sampler's bank: built without a loop per set (the same sets as one sample_uniform call
per placement), cached on disk by configuration, rebuilt from a bad cache entry."""
import numpy as np
import pytest

from trihex.runtime import bank as bk
from trihex.runtime.lut import load_lut
from trihex.runtime.uniform import sample_uniform, sample_uniform_sets


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TRIHEX_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("TRIHEX_CACHE", raising=False)
    bk.point_bank.cache_clear()
    yield tmp_path / "c"
    bk.point_bank.cache_clear()


def _energy_reference(points, k_max):
    """The toroidal energy as first written (complex powers, full ky range, einsum): the
    real-arithmetic half-plane form must select the same sets."""
    kx = np.arange(0, k_max + 1)
    ky = np.arange(-k_max, k_max + 1)
    ex = np.exp(2j * np.pi * points[..., 0, None] * kx)
    ey = np.exp(2j * np.pi * points[..., 1, None] * ky)
    s = np.abs(np.einsum("cnk,cnl->ckl", ex, ey)) ** 2
    k2 = kx[:, None] ** 2 + ky[None, :] ** 2
    half = (kx[:, None] > 0) | ((kx[:, None] == 0) & (ky[None, :] > 0))
    w = np.where(half & (k2 <= k_max ** 2), np.maximum(k2, 1) ** -1.5, 0.0)
    return (s * w).sum(axis=(1, 2)) / points.shape[1] ** 2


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
        cand = cand[np.sort(np.argsort(_energy_reference(cand, k_max), kind="stable")[:sets])]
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
                                 ("blue-type", 64, 8, 7, "stratified"), ("blue", 1, 4, 0, "trihex"),
                                 ("blue", 3, 64, 1, "stratified"), ("blue", 100, 16, 2, "trihex"),
                                 ("blue", 256, 16, 0, "stratified")])
def test02_bank_equals_the_loop_build(cache, cfg):
    assert np.array_equal(bk.point_bank(*cfg), _loop_bank(*cfg))


@pytest.mark.parametrize("spp", [1, 2, 3, 5, 16, 50, 64, 256])
def test02b_energy_equals_the_complex_sum(spp):
    k_max = int(min(16, max(2, 2 * np.sqrt(spp))))
    rng = np.random.default_rng(spp)
    pts = rng.random((40, spp, 2))
    pts[:4] = bk.latinize(pts[:4])
    pts[4, :, 0] = 0.0                           # degenerate sets: all on one line
    pts[5] = 0.5
    ref = _energy_reference(pts, k_max)
    np.testing.assert_allclose(bk.toroidal_energy(pts, k_max), ref, rtol=1e-12, atol=0)
    for batch in (1, 7):                         # batch-independent
        e = np.concatenate([bk.toroidal_energy(pts[i:i + batch], k_max)
                            for i in range(0, len(pts), batch)])
        assert np.array_equal(e, bk.toroidal_energy(pts, k_max))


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


def test05_shipped_banks_are_the_built_ones(cache):
    """The banks shipped with the default table are the ones build_bank gives (bit for bit),
    keyed by the committed table: a table rebuilt without its banks fails here."""
    from trihex.runtime.lut import lut_identity
    metas = [m for _, m in bk._shipped_files()]
    assert [m["table"] for m in metas] == ["blue"]
    assert (metas[0]["table_checksum"], metas[0]["tiling_checksum"]) == lut_identity("blue")
    lut = load_lut("blue")
    for spp, sets in [(2, 256), (4, 256), (11, 64)]:
        key = {"table_checksum": metas[0]["table_checksum"],
               "tiling_checksum": metas[0]["tiling_checksum"], "spp": spp, "sets": sets,
               "seed": 0, "projections": "stratified", "bank_version": bk.BANK_VERSION}
        shipped = bk.shipped_bank(key)
        assert shipped is not None and shipped.dtype == np.float32
        assert np.array_equal(shipped, bk.build_bank(lut, spp, sets, 0, "stratified"))
    assert bk.shipped_bank(dict(key, seed=1)) is None
    assert bk.shipped_bank(dict(key, projections="trihex")) is None


def test06_default_configurations_read_no_table_member(cache, monkeypatch):
    """A default render's banks (pixel mode at power-of-two spp, film mode's per-pixel banks
    around them) come from the shipped file: the table's members are never read."""
    import trihex.runtime.lut as lm

    def no_members(*args, **kwargs):
        raise AssertionError("the table's members were read")

    monkeypatch.setattr(lm, "load_lut", no_members)
    for spp in (1, 16, 64, 256, 1024):
        assert bk.point_bank("blue", spp, 256, 0).shape == (256, spp, 2)
    lo, hi = bk.film_count_range(64)
    for n in range(lo, hi + 1):
        assert bk.point_bank("blue", n, bk.film_sets(256, hi), 0).shape == (64, n, 2)
    assert not cache.exists()                       # nothing built, nothing stored
    with pytest.raises(AssertionError, match="members were read"):
        bk.point_bank("blue", 100, 256, 0)          # not shipped: built from the table


def test07_ranks_round_trip_only_for_stratified_banks():
    rng = np.random.default_rng(1)
    ranks = np.argsort(rng.random((3, 300, 2)), axis=1)
    bank = bk.from_ranks(ranks)
    assert np.array_equal(bk.to_ranks(bank), ranks) and bk.to_ranks(bank).dtype == np.uint16
    with pytest.raises(ValueError, match="not a stratified"):
        bk.to_ranks(rng.random((3, 16, 2)).astype(np.float32))


def test08_a_corrupt_shipped_bank_is_rebuilt(cache, tmp_path, monkeypatch):
    """A shipped bank file with a damaged member gives the built bank, never its bytes."""
    import shutil
    import trihex.resources as res
    tables = tmp_path / "tables"
    shutil.copytree(res.tables_dir(), tables)
    path = tables / bk.SHIPPED_DIR / "blue.npz"
    data = bytearray(path.read_bytes())
    at = data.find(b"spp4_sets256.npy") + 200                   # inside that member's data
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    monkeypatch.setenv("TRIHEX_TABLES", str(tables))
    bk._shipped_files.cache_clear()
    try:
        built = bk.build_bank(load_lut("blue"), 4, 256, 0, "stratified")
        assert np.array_equal(bk.point_bank("blue", 4, 256, 0), built)
        assert len(list(cache.glob("bank-*.bin"))) == 1           # built and cached
    finally:
        bk._shipped_files.cache_clear()
