"""Structural states (paper Sec. 3.3, l = 1): a tile's type plus its 1-ring configuration.

A state is (type, sorted ring) where the ring lists (neighbour type, neighbour anchor -
tile anchor) over the edge-adjacent trihexes of the same level. Irregular hextiles keep
the hexagonal adjacency, so a child's ring lies among the children of its parent and of
the parent's ring: the child state is a function of (parent state, child slot), found by
subdividing the ring configuration once. The closure from the root states (empty rings)
gives every state the runtime can meet; rings of tiles along the root's border are
partial, all others complete.
"""
from __future__ import annotations

import multiprocessing as mp

import numpy as np
from tqdm import tqdm

from trihex.runtime import hexlattice as hx
from trihex.runtime.tiling import RuleSet

State = tuple  # (type, ((ntype, dq, dr), ...)) with the ring sorted


def rings(rules: RuleSet, anchors: np.ndarray, types: np.ndarray, which: np.ndarray
          ) -> list[tuple]:
    """Ring of each tile ``which`` among the tiles (anchors, types) of one level."""
    cells = anchors[:, None, :] + rules.cells[types]                     # (M, 3, 2)
    owner = {k: i for i, k in enumerate(hx.cell_keys(cells.reshape(-1, 2)).tolist())}
    tile_of = np.repeat(np.arange(len(types)), 3)
    out = []
    for i in which.tolist():
        nb = hx.cell_keys((cells[i][:, None, :] + hx.NEIGHBOURS[None]).reshape(-1, 2)).tolist()
        ids = {tile_of[owner[k]] for k in nb if k in owner} - {i}
        ring = sorted((int(types[j]), int(anchors[j, 0] - anchors[i, 0]), int(anchors[j, 1] - anchors[i, 1]))
                      for j in ids)
        out.append((int(types[i]), tuple(ring)))
    return out


def child_states(rules: RuleSet, state: State) -> list[State]:
    """States of the 37 children (in rank order) of a tile in ``state``."""
    t, ring = state
    anchor = rules.root_anchor(t)[0]
    anchors = np.array([anchor] + [anchor + (dq, dr) for _, dq, dr in ring], dtype=np.int64)
    types = np.array([t] + [nt for nt, _, _ in ring], dtype=np.int64)
    kids, kt = rules.subdivide(anchors, types)
    return rings(rules, kids, kt, np.arange(hx.LAMBDA))


def _children_job(args):
    rules, batch = args
    return [child_states(rules, s) for s in batch]


def closure(rules: RuleSet, workers: int = 2, progress: bool = True, max_states: int = 2_000_000
            ) -> tuple[list[State], np.ndarray]:
    """All states reachable from the root states, and the transition table (R, 37).

    State ids are assigned in breadth-first order from the roots (types with empty rings),
    processing each wave sorted, so ids are deterministic.
    """
    roots = sorted((int(t), ()) for t in rules.root_types)
    index: dict[State, int] = {s: i for i, s in enumerate(roots)}
    states = list(roots)
    trans: list[list[int]] = []
    frontier = list(roots)
    bar = tqdm(desc="states", unit="state", disable=not progress, leave=False)
    ctx = mp.get_context("fork")
    with ctx.Pool(workers) as pool:
        while frontier:
            chunks = [frontier[i:i + 256] for i in range(0, len(frontier), 256)]
            results = [c for batch in pool.imap(_children_job, [(rules, ch) for ch in chunks])
                       for c in batch]
            new: list[State] = []
            for kids in results:
                row = []
                for s in kids:
                    if s not in index:
                        index[s] = -1
                        new.append(s)
                    row.append(s)
                trans.append(row)
            new.sort()
            for s in new:
                index[s] = len(states)
                states.append(s)
            bar.update(len(frontier))
            if len(states) > max_states:
                raise RuntimeError(f"state closure exceeds {max_states} states")
            frontier = new
    bar.close()
    table = np.array([[index[s] for s in row] for row in trans], dtype=np.int32)
    return states, table


def build_states(out, tiling=None, workers: int = 2, progress: bool = True) -> dict:
    """Run the closure for the tiling's irregular rules and write a 'states' table."""
    import time

    from trihex.tablefile import save_table
    from trihex.runtime.tiling import DEFAULT_TABLE, load_tiling
    from trihex.resources import resolve_table
    from trihex_builder import __version__
    t0 = time.perf_counter()
    til = load_tiling(resolve_table(tiling or DEFAULT_TABLE))
    rules = til.irregular
    states, trans = closure(rules, workers=workers, progress=progress)
    index = {s: i for i, s in enumerate(states)}
    root_state = np.array([index[(int(t), ())] for t in rules.root_types], dtype=np.int32)
    ring = np.array([len(s[1]) for s in states], dtype=np.int8)
    state_type = np.array([s[0] for s in states], dtype=np.int16)
    report = {"states": len(states), "indices": len(states) * hx.LAMBDA,
              "per_type_mean": round(len(states) / rules.n_types, 1),
              "ring_size_counts": np.bincount(ring).tolist(),
              "seconds": round(time.perf_counter() - t0, 1)}
    meta = {"kind": "states", "l": 1, "builder_version": __version__,
            "tiling_checksum": til.meta["checksum"],
            "report": {k: v for k, v in report.items() if k != "seconds"}}
    save_table(out, {"state_trans": trans, "state_type": state_type, "root_state": root_state,
                     "ring_size": ring}, meta)
    return report
