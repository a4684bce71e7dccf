"""Bi-periodic irregular hextiles: partition, area, topology, neighbours (paper Sec. 2.3, 3.2)."""
import numpy as np

from trihex.runtime import hexlattice as hx
from trihex_builder import modifiers as m
from trihex_builder import shuffle as s


def test01_biperiodic_gives_37_valid_hextiles(np_rng):
    mods = m.valid_modifiers()
    for _ in range(3):
        a = np_rng.choice(120, size=37, replace=False)
        shapes = s.irregular_hextiles(mods, a)
        assert shapes.shape == (37, 37, 2)
        for c in range(37):
            assert s.is_connected(shapes[c]) and s.is_simply_connected(shapes[c])
        # the shape of tile p depends only on class(p): check a large patch
        cells = s.patch_cells(6)
        owner = s.shuffled_owners(cells, s.biperiodic_words(mods, a))
        for p in hx.hexagon(4):
            mine = cells[(owner == p).all(axis=1)] - hx.mul_alpha(p)
            mine = mine[np.lexsort((mine[:, 0], mine[:, 1]))]
            assert (mine == shapes[hx.cell_class(p)]).all()


def test02_large_patch_random_modifiers_is_a_valid_tiling(np_rng):
    mods = m.valid_modifiers()
    cells = s.patch_cells(9)
    owner = s.shuffled_owners(cells, lambda t: mods[np_rng.integers(0, 120, len(t))])
    interior = hx.hexagon(8)
    assert s.check_tiling(cells, owner, interior) == []
    # partition: every cell has exactly one owner, and interior tiles hold 37 cells each
    counts = {}
    for o in owner.tolist():
        counts[tuple(o)] = counts.get(tuple(o), 0) + 1
    assert all(counts[tuple(p)] == 37 for p in interior.tolist())


def test03_each_modifier_uniformly_is_valid():
    mods = m.valid_modifiers()
    cells = s.patch_cells(3)
    for k in range(120):
        owner = s.shuffled_owners(cells, lambda t: np.broadcast_to(mods[k], (len(t), 3)))
        assert s.check_tiling(cells, owner, hx.hexagon(1)) == [], k


def test04_check_detects_broken_tiles():
    """The validator can fail: an invalid word (ending in 01) everywhere breaks tiles."""
    bad = np.array([0b1000, 0b1000, 0b1000])
    cells = s.patch_cells(3)
    owner = s.shuffled_owners(cells, lambda t: np.broadcast_to(bad, (len(t), 3)))
    assert s.check_tiling(cells, owner, hx.hexagon(1)) != []
