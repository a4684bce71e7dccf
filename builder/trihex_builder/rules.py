"""Trihex production rules (paper Sec. 3, Appendix B).

A trihex type is (orientation o, class c of its anchor cell); the anchor is the
lexicographically smallest (q, r) cell. Its subdivision covers the 111 cells
alpha*d_j + S_class(d_j) of its three cells, partitioned into 37 connected trihexes by a
randomized exact cover. Among several valid partitions per rule we keep the most
*balanced* one: the smallest max_k |sum_i exp(-2 pi i k.c_i)| / 37 over the first two
rings of the cell reciprocal lattice, which removes the fine-lattice peak (nu ~ 1.86)
that compact decompositions leave.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex_builder.shuffle import is_connected


def orientations() -> np.ndarray:
    """The 11 fixed trihex orientations as (11, 3, 2) cells, anchor (0, 0) first."""
    near = hx.hexagon(2)
    shapes = set()
    for a, b in combinations(near.tolist(), 2):
        cells = np.array([(0, 0), a, b])
        if len({tuple(c) for c in cells.tolist()}) < 3 or not is_connected(cells):
            continue
        anchor = cells[np.lexsort((cells[:, 1], cells[:, 0]))[0]]
        rel = cells - anchor
        rel = rel[np.lexsort((rel[:, 1], rel[:, 0]))]
        shapes.add(tuple(map(tuple, rel.tolist())))
    return np.array(sorted(shapes), dtype=np.int64)


def canonical(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Anchor (lexicographically smallest cell) and its offset pattern, for (..., 3, 2) trihexes."""
    order = np.lexsort((cells[..., 1], cells[..., 0]), axis=-1)
    srt = np.take_along_axis(cells, order[..., None], axis=-2)
    anchor = srt[..., 0, :]
    return anchor, srt - anchor[..., None, :]


def orientation_index(patterns: np.ndarray, orients: np.ndarray) -> np.ndarray:
    """Index of each canonical offset pattern (..., 3, 2) among ``orients``."""
    flat = patterns.reshape(-1, 6)
    table = orients.reshape(len(orients), 6)
    match = (flat[:, None, :] == table[None]).all(axis=2)
    if not match.any(axis=1).all():
        raise ValueError("not a trihex")
    return match.argmax(axis=1).reshape(patterns.shape[:-2])


def type_region(o_cells: np.ndarray, cls: int, shapes: np.ndarray) -> np.ndarray:
    """The 111 child cells of a trihex type (anchor at the origin with class ``cls``)."""
    classes = (cls + hx.cell_class(o_cells)) % hx.LAMBDA
    return (hx.mul_alpha(o_cells)[:, None, :] + shapes[classes]).reshape(-1, 2)


# ----------------------------------------------------------------------------- exact cover
class _Cover:
    """Precomputed triples of a region, as bitmasks over cells in scan order."""

    def __init__(self, cells: np.ndarray):
        pos = hx.to_complex(cells)
        order = np.lexsort((pos.real, pos.imag))           # y then x
        self.cells = cells[order]
        pos = pos[order]
        key = {tuple(c): i for i, c in enumerate(self.cells.tolist())}
        n = len(self.cells)
        nbrs = [[key[t] for t in ((q + dq, r + dr) for dq, dr in hx.NEIGHBOURS.tolist())
                 if t in key] for q, r in self.cells.tolist()]
        self.nbrs = nbrs
        triples = set()
        for a in range(n):
            for b, c in combinations(nbrs[a], 2):
                triples.add(tuple(sorted((a, b, c))))
        self.triples = sorted(triples)
        cen = np.array([pos[list(t)].mean() for t in self.triples])
        self.energy = np.array([np.sum(np.abs(pos[list(t)] - m) ** 2)
                                for t, m in zip(self.triples, cen)])
        self.mask = [sum(1 << i for i in t) for t in self.triples]
        _, pattern = canonical(self.cells[np.array(self.triples)])
        self.orient = orientation_index(pattern, orientations())
        self.by_min = [[] for _ in range(n)]
        self.by_cell = [[] for _ in range(n)]
        for j, t in enumerate(self.triples):
            self.by_min[t[0]].append(j)
            for i in t:
                self.by_cell[i].append(self.mask[j])
        self.full = (1 << n) - 1

    def solve(self, rng: np.random.Generator, noise: float, bias: float, max_nodes: int
              ) -> list[int] | None:
        """One randomized depth-first exact cover; triple indices or None when capped.

        Candidates are tried by compactness energy + noise + a per-try random preference
        per orientation (``bias``), so that tries differ in their mix of orientations.
        """
        pref = bias * rng.random(len(orientations()))
        key = self.energy + noise * rng.random(len(self.energy)) + pref[self.orient]
        cand = [sorted(lst, key=lambda j: key[j]) for lst in self.by_min]
        nodes = 0
        chosen: list[int] = []

        def fits(cell: int, covered: int) -> bool:
            return any(not (m & covered) for m in self.by_cell[cell])

        def rec(covered: int) -> bool:
            nonlocal nodes
            if covered == self.full:
                return True
            nodes += 1
            if nodes > max_nodes:
                return False
            i = (~covered & (covered + 1)).bit_length() - 1
            for j in cand[i]:
                m = self.mask[j]
                if m & covered:
                    continue
                cov = covered | m
                ok = True
                for c in self.triples[j]:
                    for nb in self.nbrs[c]:
                        if not (cov >> nb) & 1 and not fits(nb, cov):
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    continue
                chosen.append(j)
                if rec(cov):
                    return True
                chosen.pop()
                if nodes > max_nodes:
                    return False
            return False

        return list(chosen) if rec(0) else None


#: First three rings of the reciprocal lattice of Z[w] (one of each +-k pair).
_B1 = np.array([1.0, -1.0 / np.sqrt(3.0)])
_B2 = np.array([0.0, 2.0 / np.sqrt(3.0)])
RECIPROCAL_RINGS = np.array([_B1, _B2, _B1 + _B2,
                             _B1 + 2 * _B2, 2 * _B1 + _B2, _B2 - _B1,
                             2 * _B1, 2 * _B2, 2 * (_B1 + _B2)])


def phasors(centroids: np.ndarray) -> np.ndarray:
    """sum_i exp(-2 pi i k.c_i) over the last axis of complex centroids, for each ring k."""
    xy = np.stack([centroids.real, centroids.imag], axis=-1)
    return np.exp(-2j * np.pi * xy @ RECIPROCAL_RINGS.T).sum(axis=-2)


def decompose(region: np.ndarray, rng: np.random.Generator, n_solutions: int = 12,
              noise: float = 1.5, bias: float = 3.0, max_nodes: int = 1000, max_tries: int = 20000
              ) -> tuple[list[np.ndarray], int]:
    """Several distinct randomized exact covers of a 111-cell region.

    Returns (partitions, tries); each partition is (37, 3, 2) child trihex cells.
    """
    cover = _Cover(region)
    found: dict[frozenset, np.ndarray] = {}
    tries = 0
    while len(found) < n_solutions and tries < max_tries:
        tries += 1
        sol = cover.solve(rng, noise, bias, max_nodes)
        if sol is not None:
            found.setdefault(frozenset(sol), cover.cells[np.array([cover.triples[j] for j in sol])])
    if not found:
        raise RuntimeError(f"no trihex decomposition found in {tries} tries")
    return list(found.values()), tries


def stationary(child_type: np.ndarray, n_types: int, iters: int = 200) -> np.ndarray:
    """Limit frequency of each type under repeated subdivision (Perron vector)."""
    w = np.full(n_types, 1.0 / n_types)
    for _ in range(iters):
        w = np.bincount(child_type.ravel(), weights=np.repeat(w, child_type.shape[1]),
                        minlength=n_types)
        w /= w.sum()
    return w


def select_balanced(phasor: list[np.ndarray], child_types: list[np.ndarray], rng: np.random.Generator,
                    passes: int = 6, local_weight: float = 0.05) -> np.ndarray:
    """Choose one partition per rule so that lattice phases cancel over the whole tiling.

    Parameter ``phasor[t]`` (K_t, R): children phasor sums of rule t's candidates;
    ``child_types[t]`` (K_t, 37). Coordinate descent on
    max_k |sum_t w_t Phi_t(k)| / 37 + local_weight * (rule imbalance), with the
    stationary type frequencies w refreshed after every pass. Returns the choice per rule.
    """
    n_types = len(phasor)
    local = [np.abs(p).max(axis=1) / 37 for p in phasor]
    choice = np.array([int(np.argmin(l)) for l in local])
    for _ in range(passes):
        kids = np.stack([child_types[t][choice[t]] for t in range(n_types)])
        w = stationary(kids, n_types)
        total = sum(w[t] * phasor[t][choice[t]] for t in range(n_types))
        for t in rng.permutation(n_types):
            rest = total - w[t] * phasor[t][choice[t]]
            score = np.abs(rest[None] + w[t] * phasor[t]).max(axis=1) / 37 + local_weight * local[t]
            choice[t] = int(np.argmin(score))
            total = rest + w[t] * phasor[t][choice[t]]
    return choice
