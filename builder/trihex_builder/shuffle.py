"""Border shuffling: bi-periodic irregular hextiles (paper Sec. 2.2-2.3, 3.2).

The modifier owned by coarse tile p is ``modifiers[assignment[class(p)]]``: with the
period lattice alpha*Z[w] (the paper's g1 = 7u1 - 4u2, g2 = 4u1 + 3u2) there are exactly
37 irregular hextiles S_c, one per hex-index c. A cell x then subdivides into
alpha*x + S_class(x).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex_builder.modifiers import WORD_BITS, owner_tile, triple_point


def shuffled_owners(cells: np.ndarray, tile_words) -> np.ndarray:
    """Owner tile of each fine cell after border shuffling.

    Parameter ``cells`` (N, 2): fine cells of a patch. Parameter ``tile_words``: a
    callable mapping coarse tiles (M, 2) to their modifier words (M, 3).
    Rows reaching outside ``cells`` are ignored, so only tiles well inside are exact.
    """
    tp = triple_point()
    owner = owner_tile(cells)
    tiles = np.unique(owner, axis=0)
    words = tile_words(tiles)                                   # (M, 3)
    index = {k: i for i, k in enumerate(hx.cell_keys(cells).tolist())}
    base = hx.mul_alpha(tiles)
    for w in range(3):
        bits = (words[:, w, None] >> np.arange(WORD_BITS)) & 1  # (M, 4)
        moved = base[:, None, :] + tp.rows[w][None]              # (M, 4, 2)
        new_owner = tiles + tp.tiles[tp.receivers[w]]
        sel = np.nonzero(bits)
        keys = hx.cell_keys(moved[sel]).tolist()
        idx = np.array([index.get(k, -1) for k in keys], dtype=np.int64)
        ok = idx >= 0
        owner[idx[ok]] = new_owner[sel[0][ok]]
    return owner


def biperiodic_words(modifiers: np.ndarray, assignment: np.ndarray):
    """Tile -> words map of the bi-periodic construction."""
    def tile_words(tiles: np.ndarray) -> np.ndarray:
        return modifiers[assignment[hx.cell_class(tiles)]]
    return tile_words


def irregular_hextiles(modifiers: np.ndarray, assignment: np.ndarray) -> np.ndarray:
    """The 37 irregular hextiles S_c as (37, 37, 2) cell offsets from alpha*p, sorted by (r, q)."""
    cells = hx.mul_alpha(hx.hexagon(4))[:, None, :] + hx.HEXTILE[None]
    cells = cells.reshape(-1, 2)
    owner = shuffled_owners(cells, biperiodic_words(modifiers, assignment))
    shapes = np.zeros((hx.LAMBDA, hx.LAMBDA, 2), dtype=np.int64)
    for p in hx.hexagon(3):   # a complete residue system of coarse tiles
        mine = cells[(owner == p).all(axis=1)] - hx.mul_alpha(p)
        if len(mine) != hx.LAMBDA:
            raise RuntimeError(f"irregular hextile of tile {tuple(p)} has {len(mine)} cells")
        shapes[hx.cell_class(p)] = mine[np.lexsort((mine[:, 0], mine[:, 1]))]
    return shapes


def _reachable(allowed: set, start: list) -> set:
    """Cells of ``allowed`` reachable from ``start`` through edge neighbours (BFS)."""
    seen, queue = set(start), deque(start)
    while queue:
        q, r = queue.popleft()
        for dq, dr in hx.NEIGHBOURS.tolist():
            n = (q + dq, r + dr)
            if n in allowed and n not in seen:
                seen.add(n)
                queue.append(n)
    return seen


def is_connected(cells: np.ndarray) -> bool:
    """Edge-connectivity of a set of axial cells."""
    keys = {tuple(c) for c in cells.tolist()}
    return len(_reachable(keys, [next(iter(keys))])) == len(keys)


def is_simply_connected(cells: np.ndarray) -> bool:
    """True when the complement of the cell set has no bounded component (no holes)."""
    centre = hx.from_complex(hx.to_complex(cells).mean())
    rad = int(hx.hex_distance(cells - centre).max()) + 2
    box = hx.hexagon(rad) + centre
    comp = {tuple(c) for c in box.tolist()} - {tuple(c) for c in cells.tolist()}
    ring = [tuple(c) for c in (box[hx.hex_distance(box - centre) == rad]).tolist()]
    return len(_reachable(comp, ring)) == len(comp)


def check_tiling(cells: np.ndarray, owner: np.ndarray, tiles: np.ndarray) -> list[str]:
    """Problems found for the given tiles of a shuffled patch (empty list: all valid).

    Checks: 37 cells, connected, simply connected, the same 6 neighbour tiles as the
    regular original.
    """
    problems = []
    index = {k: i for i, k in enumerate(hx.cell_keys(cells).tolist())}
    for p in tiles:
        mine = cells[(owner == p).all(axis=1)]
        if len(mine) != hx.LAMBDA:
            problems.append(f"tile {tuple(p)}: {len(mine)} cells")
            continue
        if not is_connected(mine):
            problems.append(f"tile {tuple(p)}: not connected")
        if not is_simply_connected(mine):
            problems.append(f"tile {tuple(p)}: has a hole")
        nb = (mine[:, None, :] + hx.NEIGHBOURS[None]).reshape(-1, 2)
        idx = np.array([index.get(k, -1) for k in hx.cell_keys(nb).tolist()])
        if (idx < 0).any():
            problems.append(f"tile {tuple(p)}: too close to the patch edge")
            continue
        nbt = {tuple(t) for t in owner[idx].tolist()} - {tuple(p)}
        expected = {tuple(t) for t in (p + hx.NEIGHBOURS).tolist()}
        if nbt != expected:
            problems.append(f"tile {tuple(p)}: neighbours changed")
    return problems


def patch_cells(radius: int) -> np.ndarray:
    """Fine cells of the regular hextiles within coarse hex distance ``radius``."""
    return (hx.mul_alpha(hx.hexagon(radius))[:, None, :] + hx.HEXTILE[None]).reshape(-1, 2)


# ---------------------------------------------------------------- per-tile exhaustive check
def corner_pairs(words: list[int]) -> list[tuple[int, int]]:
    """(in-word, out-word) pairs of equal popcount that can meet at one corner of a tile."""
    return [(a, b) for a in words for b in words if bin(a).count("1") == bin(b).count("1")]


def tile0_rows() -> tuple[np.ndarray, np.ndarray]:
    """Tile 0's (receive, donate) rows at its three modifier corners: (3, 4, 2) each.

    Tile 0 is h_i at its own point (in A, out C), h_j at the point of tile -e1 (in B,
    out A) and h_k at the point of tile -e2 (in C, out B).
    """
    tp = triple_point()
    e1, e2 = tp.tiles[1], tp.tiles[2]
    shift = [np.zeros(2, np.int64), hx.mul_alpha(-e1), hx.mul_alpha(-e2)]
    ins, outs = (0, 1, 2), (2, 0, 1)
    recv = np.stack([tp.rows[w] + s for w, s in zip(ins, shift)])
    give = np.stack([tp.rows[w] + s for w, s in zip(outs, shift)])
    return recv, give


def shapes_valid(in_words: np.ndarray, out_words: np.ndarray) -> np.ndarray:
    """Validity (37 cells, connected, simply connected) of tile 0 for many word configurations.

    Parameters (M, 3): in- and out-words at tile 0's three corners. Vectorized flood fills
    over a radius-6 cell region.
    """
    region = hx.hexagon(6)
    key = {k: i for i, k in enumerate(hx.cell_keys(region).tolist())}
    nb = np.array([[key.get(k, -1) for k in hx.cell_keys(c + hx.NEIGHBOURS).tolist()]
                   for c in region])                                   # (R, 6)
    recv, give = tile0_rows()

    def idx(cells: np.ndarray) -> np.ndarray:
        flat = hx.cell_keys(cells.reshape(-1, 2)).tolist()
        return np.array([key[k] for k in flat]).reshape(cells.shape[:-1])

    recv_i, give_i = idx(recv), idx(give)                               # (3, 4)
    m = len(in_words)
    shape = np.zeros((m, len(region)), dtype=bool)
    shape[:, idx(hx.HEXTILE)] = True
    bits = np.arange(4)
    for c in range(3):
        on = (in_words[:, c, None] >> bits) & 1 == 1
        off = (out_words[:, c, None] >> bits) & 1 == 1
        rows = np.arange(m)[:, None].repeat(4, 1)
        shape[rows[off], np.broadcast_to(give_i[c], (m, 4))[off]] = False
        shape[rows[on], np.broadcast_to(recv_i[c], (m, 4))[on]] = True

    def flood(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:
        reach = seed & mask
        while True:
            padded = np.concatenate([reach, np.zeros((m, 1), bool)], 1)   # index -1 -> False
            grown = mask & (reach | padded[:, nb].any(2))
            if (grown == reach).all():
                return reach
            reach = grown

    count_ok = shape.sum(axis=1) == hx.LAMBDA
    seed = np.zeros_like(shape)
    seed[:, key[hx.cell_keys(np.zeros(2, np.int64)).item()]] = True   # centre stays in the tile
    connected = (flood(shape, seed) == shape).all(axis=1)
    hole_free = ~shape
    border = np.broadcast_to(hx.hex_distance(region) == 6, shape.shape)
    outside = flood(hole_free, border)
    simply = (outside == hole_free).all(axis=1)
    return count_ok & connected & simply
