"""Void-and-cluster ranks of the 37 children of every rule (paper Sec. 3.2).

Rank 0 is the child nearest the parent centroid, so "next level, rank 0" reproduces the
parent centroids. Ranks 1..36 come from a joint greedy on a large patch: at step r every
rule takes the unranked child of lowest Gaussian energy summed over all interior
occurrences of the rule, where the energy includes the already-ranked children of every
neighbouring parent (whatever its rule). Rules go in random batches; each batch sees
the picks of the earlier ones.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from trihex.runtime import hexlattice as hx
from trihex.runtime.tiling import RuleSet

PARENT_CELLS = 3 * hx.LAMBDA


def _xy(z: np.ndarray) -> np.ndarray:
    return np.stack([z.real, z.imag], axis=-1)


def _energy(points: list[cKDTree], query: np.ndarray, sigma: float, k: int = 16) -> np.ndarray:
    out = np.zeros(len(query))
    for tree in points:
        if tree is None or tree.n == 0:
            continue
        d, _ = tree.query(query, k=min(k, tree.n), distance_upper_bound=3 * sigma, workers=-1)
        d = d.reshape(len(query), -1)
        out += np.exp(-0.5 * (d / sigma) ** 2).sum(axis=1)   # inf distances give 0
    return out


def rank_children(rules: RuleSet, anchors: np.ndarray, types: np.ndarray, interior: np.ndarray,
                  rng: np.random.Generator, batches: int = 8, progress: bool = True) -> np.ndarray:
    """Rank order of every rule's children: order[t] lists slots by increasing rank.

    Parameter ``anchors``/``types``: a patch of parent tiles; ``interior``: parents whose
    neighbourhood is complete (their occurrences drive the energy).
    """
    n_types, lam = rules.child_type.shape
    kid_c = (hx.to_complex(hx.mul_alpha(anchors))[:, None] + hx.to_complex(rules.child_offset[types])
             + rules.centroid[rules.child_type[types]])                      # (M, 37)
    rank = np.full((n_types, lam), -1, dtype=np.int64)
    # Rank 0: nearest the parent centroid (rule-intrinsic geometry).
    own = hx.to_complex(rules.child_offset) + rules.centroid[rules.child_type]
    rank[np.arange(n_types), np.argmin(np.abs(own - rules.centroid[:, None] * hx.ALPHA_C), axis=1)] = 0
    present = np.bincount(types[interior], minlength=n_types) > 0
    area = PARENT_CELLS * hx.CELL_AREA
    steps = range(1, lam)
    for r in tqdm(steps, desc="ranks", disable=not progress, leave=False):
        sigma = 0.6 * np.sqrt(area / (r + 1))
        ranked = rank[types] >= 0
        base = cKDTree(_xy(kid_c[ranked]))
        order = rng.permutation(n_types)
        new_pts: list[np.ndarray] = []
        for batch in np.array_split(order, batches):
            in_batch = np.zeros(n_types, dtype=bool)
            in_batch[batch] = True
            extra = cKDTree(_xy(np.concatenate(new_pts))) if new_pts else None
            energy = np.zeros((n_types, lam))
            occ = np.nonzero(interior & in_batch[types])[0]
            if len(occ):
                m_idx, slot = np.nonzero(rank[types[occ]] < 0)
                m_idx = occ[m_idx]
                e = _energy([base, extra], _xy(kid_c[m_idx, slot]), sigma)
                np.add.at(energy, (types[m_idx], slot), e)
            # Rules with no interior occurrence: energy within their own tile.
            for t in batch[~present[batch]]:
                mine = own[t]
                done = rank[t] >= 0
                d = np.abs(mine[:, None] - mine[None, done])
                energy[t] = np.exp(-0.5 * (d / sigma) ** 2).sum(axis=1)
            energy[rank >= 0] = np.inf
            pick = np.argmin(energy[batch], axis=1)
            rank[batch, pick] = r
            slot_of = np.full(n_types, -1, dtype=np.int64)
            slot_of[batch] = pick
            sel = np.nonzero(in_batch[types])[0]
            new_pts.append(kid_c[sel, slot_of[types[sel]]])
    if (rank < 0).any():
        raise RuntimeError("ranking left children unranked")
    return np.argsort(rank, axis=1)
