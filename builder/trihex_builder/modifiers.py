"""Triple-edge modifiers (paper Sec. 2.2, Appendix A) and their geometry on the hextiling.

Convention (C1, verified exhaustively in tests): each tile owns the triple point at its
-124.7 deg corner. Around that point the three tiles (h_i, h_j, h_k) are listed
counter-clockwise starting with the owner; word A moves cells of h_j into h_i, B of h_k
into h_j, C of h_i into h_k. Bit b of a word is cell b of the donor's 4-cell border row,
counted from the donor's corner cell that touches the triple point.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np

from trihex.runtime import hexlattice as hx

WORD_BITS = 4


def word_is_valid(word: int) -> bool:
    """A word a0a1a2a3 (bit b = a_b) is valid unless it ends in "01" (a2 = 0, a3 = 1)."""
    return not ((word >> 3) & 1 and not (word >> 2) & 1)


def valid_words() -> list[int]:
    """The 12 valid 4-bit words."""
    return [w for w in range(1 << WORD_BITS) if word_is_valid(w)]


def valid_modifiers() -> np.ndarray:
    """All valid triple-edge modifiers (A, B, C): equal popcounts, no word ending in 01.

    Returns an int array of shape (120, 3), in lexicographic order.
    """
    words = valid_words()
    mods = [(a, b, c) for a, b, c in product(words, repeat=3)
            if bin(a).count("1") == bin(b).count("1") == bin(c).count("1")]
    return np.array(mods, dtype=np.int64)


def owner_tile(cells: np.ndarray) -> np.ndarray:
    """Regular hextile (coarse axial coordinates) that owns each fine cell."""
    rep = hx.class_representatives()
    return hx.div_alpha(cells - rep[hx.cell_class(cells)])


@dataclass(frozen=True)
class TriplePoint:
    """Geometry of tile 0's modifier point: tiles CCW and the three donor rows."""
    tiles: np.ndarray        # (3, 2) coarse offsets of (h_i, h_j, h_k); h_i = (0, 0)
    rows: np.ndarray         # (3, 4, 2) donor rows of words A, B, C, bit order
    donors: np.ndarray       # (3,) index into tiles of each word's donor
    receivers: np.ndarray    # (3,) index into tiles of each word's receiver
    position: complex        # the triple point (fine units)


def _triangles(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both triangles (vertex cell triples) whose first cell is each given cell."""
    up = np.stack([cells, cells + (1, 0), cells + (0, 1)], axis=1)
    down = np.stack([cells, cells + (0, 1), cells + (-1, 1)], axis=1)
    return up, down


@lru_cache(maxsize=1)
def triple_point() -> TriplePoint:
    """Locate tile 0's owned modifier point (the -124.7 deg corner) and its donor rows."""
    region = hx.hexagon(5)
    best = None
    for tri in _triangles(region):
        owners = owner_tile(tri.reshape(-1, 2)).reshape(tri.shape)
        for t, own in zip(tri, owners):
            keys = {tuple(o) for o in own}
            if len(keys) != 3 or (0, 0) not in keys:
                continue
            pos = hx.to_complex(t).mean()
            ang = np.degrees(np.angle(pos))
            if abs(ang + 124.7) < 1.0:
                best = (t, own, pos)
    if best is None:
        raise RuntimeError("modifier triple point not found")
    tri, own, pos = best
    # Order the three tiles counter-clockwise around the point, starting with tile 0.
    ang = np.angle(hx.to_complex(tri) - pos)
    order = np.argsort(ang)
    start = int(np.nonzero((own[order] == 0).all(axis=1))[0][0])
    order = np.roll(order, -start)
    tiles = own[order]
    donors = np.array([1, 2, 0])      # A: j -> i, B: k -> j, C: i -> k
    receivers = np.array([0, 1, 2])
    rows = np.zeros((3, WORD_BITS, 2), dtype=np.int64)
    big = hx.hexagon(12)
    big_own = owner_tile(big)
    for w in range(3):
        d, rcv = tiles[donors[w]], tiles[receivers[w]]
        donor_cells = big[(big_own == d).all(axis=1)]
        nb = donor_cells[:, None, :] + hx.NEIGHBOURS[None]
        nb_own = owner_tile(nb.reshape(-1, 2)).reshape(nb.shape)
        touches = (nb_own == rcv).all(axis=2).any(axis=1)
        row = donor_cells[touches]
        if len(row) != WORD_BITS:
            raise RuntimeError(f"border row has {len(row)} cells, expected {WORD_BITS}")
        dist = np.abs(hx.to_complex(row) - pos)
        rows[w] = row[np.argsort(dist)]
    return TriplePoint(tiles=tiles, rows=rows, donors=donors, receivers=receivers,
                       position=complex(pos))
