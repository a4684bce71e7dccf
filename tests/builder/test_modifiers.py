"""Triple-edge modifiers (paper Sec. 2.2, Appendix A)."""
import itertools

import numpy as np

from trihex_builder import modifiers as m
from trihex_builder import shuffle as s


def test01_exactly_120_valid_modifiers():
    mods = m.valid_modifiers()
    assert len(mods) == 120
    assert len({tuple(x) for x in mods.tolist()}) == 120
    for a, b, c in mods.tolist():
        assert bin(a).count("1") == bin(b).count("1") == bin(c).count("1")
        assert all(m.word_is_valid(w) for w in (a, b, c))


def test02_valid_words_are_those_not_ending_in_01():
    assert len(m.valid_words()) == 12
    # a word a0a1a2a3 "ends in 01" when a2 = 0 and a3 = 1 (bit b = a_b)
    bad = [w for w in range(16) if not m.word_is_valid(w)]
    assert sorted(bad) == sorted([0b1000, 0b1010, 0b1001, 0b1011])


def test03_triple_point_geometry():
    tp = m.triple_point()
    assert abs(np.degrees(np.angle(tp.position)) + 124.7) < 0.1
    assert abs(abs(tp.position) - 3.51) < 0.01
    # each donor row starts at the donor's corner cell touching the point
    for w in range(3):
        d = np.abs(tp.rows[w][:, 0] + 0.5 * tp.rows[w][:, 1] + 1j * np.sqrt(3) / 2 * tp.rows[w][:, 1]
                   - tp.position)
        assert np.all(np.diff(d) > 0)


def _all_configs(words):
    pairs = np.array(s.corner_pairs(words))
    combo = np.array(list(itertools.product(range(len(pairs)), repeat=3)))
    return pairs[combo, 0], pairs[combo, 1]


def test04_every_tile_configuration_of_valid_words_is_valid():
    inw, outw = _all_configs(m.valid_words())
    assert len(inw) == 36 ** 3
    assert s.shapes_valid(inw, outw).all()


def test05_rule_is_tight_each_invalid_word_breaks_some_tile():
    for bad in (0b1000, 0b1010, 0b1001, 0b1011):
        inw, outw = _all_configs(m.valid_words() + [bad])
        assert not s.shapes_valid(inw, outw).all(), bin(bad)


def test06_wrong_bit_order_fails():
    """The check can fail: reversing the bit order of the rows breaks many tiles."""
    inw, outw = _all_configs(m.valid_words())
    rev = lambda w: sum(((w >> b) & 1) << (3 - b) for b in range(4))
    rv = np.vectorize(rev)
    assert s.shapes_valid(rv(inw), rv(outw)).mean() < 0.8
