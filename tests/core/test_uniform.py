"""Uniform sampling: exact counts, range, determinism, blue-noise quality at test scale."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from trihex.analysis import spectrum as sp
from trihex.runtime.lut import load_lut
from trihex.sampling import sample
from trihex.runtime.uniform import sample_uniform


@pytest.mark.parametrize("n", [1, 2, 3, 7, 36, 37, 100, 999, 4096, 12345])
def test01_exact_count_in_unit_square(n):
    for table in ("raw", None):
        p = sample(n, seed=n, table=table)
        assert p.shape == (n, 2) and p.dtype == np.float64
        assert ((p >= 0) & (p < 1)).all()


def test02_deterministic_and_seeded():
    a, b, c = sample(3000, seed=5), sample(3000, seed=5), sample(3000, seed=6)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test03_reference_count_control_also_exact():
    lut = load_lut()
    for n in (100, 4096, 20000):      # c follows n as in the reference (no scale freedom)
        p = sample_uniform(n, lut, seed=1, c=None)
        assert len(p) == n


def test04_lut_improves_on_centroids():
    raw = [sample(1024, seed=s, table="raw") for s in range(4)]
    blue = [sample(1024, seed=s) for s in range(4)]
    b_raw = sp.band_power(sp.periodogram(raw, nu_max=0.6))
    b_blue = sp.band_power(sp.periodogram(blue, nu_max=0.6))
    assert b_blue < 0.8 * b_raw
    assert b_blue < 0.06


def test05_no_duplicates_and_well_spread():
    p = sample(4096, seed=2)
    d, _ = cKDTree(p).query(p, k=2)
    d_hex = np.sqrt(2 / (np.sqrt(3) * len(p)))
    assert d[:, 1].min() > 0.1 * d_hex
    assert d[:, 1].mean() > 0.8 * d_hex


def test06_bad_n():
    for n in (0, -1, 2.5, True):
        with pytest.raises(ValueError):
            sample(n)


def test07_state_propagation_matches_type_keys():
    """An automaton whose states are the types themselves reproduces the type-keyed sets."""
    from trihex.runtime.lut import Lut
    blue = load_lut("blue-type")
    rules = blue.tiling.irregular
    as_states = Lut(offsets=blue.offsets, key_of_state=blue.key_of_state,
                    state_trans=rules.child_type, root_state=rules.root_types,
                    tiling=blue.tiling, meta={})
    for n in (500, 4096):
        for seed in (0, 3):
            assert np.array_equal(sample(n, seed=seed, table=as_states), sample(n, seed=seed, table=blue))
            assert np.array_equal(sample(n, seed=seed, table=as_states, density=lambda xy: xy[:, 0]),
                                  sample(n, seed=seed, table=blue, density=lambda xy: xy[:, 0]))


@pytest.mark.parametrize("table", ["blue", "blue-type", "raw"])
def test08_blocks_and_threads_do_not_change_the_points(table, monkeypatch):
    """Uniform sets are computed in blocks of parents on threads: the same bits for any block
    size and thread count as one block of everything with no parent skipping the first pass
    (the unblocked computation)."""
    from trihex.runtime import parallel, uniform
    lut = load_lut(table)
    cases = [(3000, 0, 35.5), (12345, 4, 35.5), (20000, 1, None), (5, 2, 35.5)]
    monkeypatch.setattr(uniform, "BLOCK", 1 << 30)
    monkeypatch.setattr(parallel, "THREADS", 1)
    with monkeypatch.context() as m:             # no parent skips the first pass
        m.setattr(type(lut), "position_bound", lambda self, rules: np.inf)
        ref = [sample_uniform(n, lut, seed=s, c=c, entries=True) for n, s, c in cases]
    for block, threads in ((7, 3), (64, 2), (2048, 4)):
        monkeypatch.setattr(uniform, "BLOCK", block)
        monkeypatch.setattr(parallel, "THREADS", threads)
        for (n, s, c), (p, e, a) in zip(cases, ref):
            q, f, b = sample_uniform(n, lut, seed=s, c=c, entries=True)
            assert np.array_equal(q, p) and np.array_equal(f, e) and a == b
            assert np.array_equal(sample_uniform(n, lut, seed=s, c=c), p)


@pytest.mark.parametrize("table", ["blue", "blue-type", "raw"])
def test09_position_bound_bounds_every_entry(table):
    lut = load_lut(table)
    rules = lut.tiling.irregular
    pos, folded = lut.position_table(rules)
    if not folded:
        pos = pos + rules.child_position[:, None, :36][lut.row_type if lut.row_type is not None
                                                       else 0]
    bound = lut.position_bound(rules)
    assert np.abs(pos).max() <= bound < 2 * np.abs(pos).max() + 1e-6


@pytest.mark.parametrize("table", ["blue", "blue-type"])
def test10_column_table_is_part_of_the_position_table(table):
    """Uniform sets read their two columns from a small table built from the packed offsets:
    the very entries of the full position table."""
    from trihex.runtime.lut import Lut, _load
    from trihex.resources import resolve_table
    path = resolve_table(table)
    fresh = _load.__wrapped__(str(path), path.stat().st_mtime)       # nothing built yet
    assert isinstance(fresh, Lut)
    sub = fresh.column_table(fresh.tiling.irregular, 34, 36)
    full, folded = load_lut(table).position_table(load_lut(table).tiling.irregular)
    assert folded and np.array_equal(sub, full[:, 34:36])
