"""State-keyed offset LUT (paper Sec. 4.1): offsets per structural index (state, slot, r).

For every structural state with a complete 1-ring, a small patch is built around it: the
state's tile and its ring neighbours (parent level), subdivided once. For rank column r the
kept children (rank <= r) of the ring tiles sit at their type-keyed positions (centroid +
the type-keyed LUT offset) and stay fixed; the state's own kept children are relaxed by
Lloyd's method (exact Voronoi centroids) against them. The relaxed displacement, added to
the type-keyed offset, is the state's entry. All patches of a column are laid out side by
side and relaxed together, with the Delaunay triangulation recomputed every few steps.
States are taken by decreasing stationary frequency (``top``); the others, and states whose
ring is partial (root borders), fall back to their type's row (counted in the report).

Compression (``compress_lut``): keep the rows of the most frequent states, map every other
optimized state to the nearest kept row of its type (L2 over its offsets), and store only
the entries the runtime reads (slot <= r: 666 of 37 x 36) in float16.
"""
from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from trihex.runtime import hexlattice as hx
from trihex.runtime.lut import COLUMNS, load_lut
from trihex.errors import TrihexError
from trihex.tablefile import load_table, save_table
from trihex.runtime.tiling import DEFAULT_TABLE, load_tiling
from trihex.resources import resolve_table
from trihex.analysis.voronoi import cell_centroids, delaunay
from trihex_builder import __version__
from trihex_builder.parts import parts_dir, run_columns
from trihex_builder.states import closure

PARENT_SPACING = float(np.sqrt(3 * hx.LAMBDA * hx.CELL_AREA))   # child units
GRID = 64.0                     # spacing of the patch layout (child units) >> patch size
BATCH_POINTS = 4_000            # points per Delaunay batch (whole patches: Qhull is ~3x
                                # faster per point on many small batches than on one large one)
MOVE_LIMIT = 0.75               # largest accepted move, in point spacings of the column
_TRI = np.array([r * (r + 1) // 2 for r in range(COLUMNS + 1)])
PACKED = int(_TRI[-1])          # 666 entries (slot <= r) per row
_G: dict = {}                   # fork-shared inputs of the column jobs


def pack(offsets: np.ndarray) -> np.ndarray:
    """(K, 37, 36) -> (K, 666): entries slot <= r, column-major (column r at _TRI[r])."""
    return np.concatenate([offsets[:, :r + 1, r] for r in range(COLUMNS)], axis=1)


def stationary(trans: np.ndarray, start: np.ndarray, steps: int = 40) -> np.ndarray:
    """Share of tiles in each state after ``steps`` subdivisions from the root states."""
    pi = np.zeros(len(trans))
    pi[start] = 1.0 / len(start)
    w = np.full(trans.shape[1], 1.0 / trans.shape[1])
    for _ in range(steps):
        pi = np.bincount(trans.ravel(), weights=(pi[:, None] * w).ravel(), minlength=len(trans))
    return pi


def limit_moves(delta: np.ndarray, limit: float = MOVE_LIMIT) -> tuple[np.ndarray, int]:
    """Revert (state, column) entries whose largest move exceeds ``limit`` point spacings
    (patches that drifted into a gap of a partial neighbourhood) to the type-keyed offsets."""
    sp = PARENT_SPACING / np.sqrt(np.arange(1, COLUMNS + 1))
    bad = np.abs(delta).max(axis=1) > limit * sp                         # (S, 36)
    out = np.where(bad[:, None, :], 0, delta)
    return out, int(bad.sum())


def _geometry(rules, state) -> tuple[np.ndarray, np.ndarray, bool]:
    """Parent-level anchors and types of a state's tile (first) and ring; ring complete?"""
    t, ring = state
    a0 = rules.root_anchor(t)[0]
    anchors = np.array([a0] + [a0 + (dq, dr) for _, dq, dr in ring], dtype=np.int64)
    types = np.array([t] + [nt for nt, _, _ in ring], dtype=np.int64)
    owned = set(hx.cell_keys((anchors[:, None, :] + rules.cells[types]).reshape(-1, 2)).tolist())
    around = (anchors[0] + rules.cells[t])[:, None, :] + hx.NEIGHBOURS[None]
    complete = all(k in owned for k in hx.cell_keys(around.reshape(-1, 2)).tolist())
    return anchors, types, complete


def set_column_inputs(rules, base_offsets: np.ndarray, geometry: list, iterations: int,
                      retriangulate: int) -> None:
    """Fill the fork-shared inputs of ``_relax_column``: ``geometry`` lists the (anchors,
    types) of each optimized state's patch (its tile first, then its ring)."""
    _G.clear()
    _G.update(
        child_position=rules.child_position, base=base_offsets[:rules.n_types],
        parent_z=np.concatenate([hx.to_complex(hx.mul_alpha(a)) for a, _ in geometry]),
        parent_type=np.concatenate([t for _, t in geometry]),
        parent_state=np.repeat(np.arange(len(geometry)), [len(t) for _, t in geometry]),
        n_states=len(geometry), iterations=iterations, retriangulate=retriangulate)
    _G["parent_center"] = np.r_[True, _G["parent_state"][1:] != _G["parent_state"][:-1]]


def _relax_column(r: int) -> tuple[int, dict[str, np.ndarray]]:
    """Relaxed displacements (S, r+1) of every optimized state's kept children."""
    g = _G
    k = r + 1
    sp = PARENT_SPACING / np.sqrt(k)
    pos = g["child_position"][:, :k] + g["base"][:, :k, r]                # (T, k)
    z = g["parent_z"][:, None] + pos[g["parent_type"]]                    # (P, k)
    owner, center = g["parent_state"], g["parent_center"]
    n_states = g["n_states"]
    c0 = z[center].mean(axis=1)                                           # (S,) patch centres
    rad = np.abs(z[center] - c0[:, None]).max(axis=1) + 3.0 * sp        # patch radius
    dz = z - c0[owner][:, None]
    keep = (np.abs(dz) <= rad[owner][:, None]) | center[:, None]
    grid = (np.arange(n_states) % 512) * GRID + 1j * (np.arange(n_states) // 512) * GRID
    out = np.zeros((n_states, k), np.complex128)
    per_state = np.bincount(owner, weights=keep.sum(axis=1), minlength=n_states)
    bounds = np.searchsorted(np.cumsum(per_state), np.arange(1, 1 + int(per_state.sum())
                                                             // BATCH_POINTS + 1) * BATCH_POINTS)
    edges = np.unique(np.concatenate([[0], np.minimum(bounds + 1, n_states), [n_states]]))
    # fixed guard points (spacing sp) on a circle two spacings beyond the state's farthest
    # kept child fill the gaps a ring leaves (3-tile rings at low r): kept only where no ring
    # point lies within 0.8 sp, so they bound cells without adding density elsewhere
    r_own = rad - 2.0 * sp
    n_guard = int(np.ceil(2 * np.pi * (r_own.max() + sp) / sp))
    ring = np.exp(2j * np.pi * np.arange(n_guard) / n_guard)
    p_edges = np.searchsorted(owner, edges)                               # owner is sorted
    for s_lo, s_hi, p_lo, p_hi in zip(edges[:-1], edges[1:], p_edges[:-1], p_edges[1:]):
        ps = slice(p_lo, p_hi)
        zz = (dz[ps] + grid[owner[ps]][:, None])[keep[ps]]
        free = np.broadcast_to(center[ps][:, None], keep[ps].shape)[keep[ps]]
        guard = (grid[s_lo:s_hi, None] + (r_own[s_lo:s_hi, None] + sp) * ring[None]).ravel()
        near = cKDTree(np.stack([zz.real, zz.imag], -1)).query(
            np.stack([guard.real, guard.imag], -1), distance_upper_bound=0.8 * sp)[0]
        guard = guard[~np.isfinite(near)]
        zz = np.concatenate([zz, guard])
        free = np.concatenate([free, np.zeros(len(guard), bool)])
        z0 = zz.copy()
        tri = None
        for it in range(g["iterations"]):
            if it % g["retriangulate"] == 0:
                tri = delaunay(zz)
            c = cell_centroids(zz, tri)
            m = free & np.isfinite(c)
            zz[m] = c[m]
        disp = (zz - z0)[free].reshape(-1, k)                             # centre rows, slot order
        out[s_lo:s_hi] = disp
    return r, {"delta": out}


def build_state_lut(out: str | Path, tiling: str | Path | None = None, base: str = "blue-type",
                    top: int | None = None, iterations: int = 6, retriangulate: int = 3,
                    workers: int = 2, dtype: str = "float16", progress: bool = True,
                    keep_parts: bool = False) -> dict:
    """Build a state-keyed LUT over the ``top`` most frequent complete-ring states (None: all)."""
    t0 = time.perf_counter()
    tiling_path = str(resolve_table(tiling or DEFAULT_TABLE))
    til = load_tiling(tiling_path)
    rules = til.irregular
    base_lut = load_lut(base)
    if base_lut.state_trans is not None:
        raise TrihexError(f"base table '{base}' is state-keyed; give a type-keyed table")
    states, trans = closure(rules, workers=workers, progress=progress)
    index = {s: i for i, s in enumerate(states)}
    root_state = np.array([index[(int(t), ())] for t in rules.root_types], dtype=np.int32)
    pi = stationary(trans, root_state)
    order = np.argsort(-pi, kind="stable")
    geo = {}
    for s in tqdm(order, desc="ring patches", disable=not progress, leave=False):
        if top is not None and len(geo) >= top:
            break
        a, t, ok = _geometry(rules, states[s])
        if ok:
            geo[int(s)] = (a, t)
    chosen = np.array(list(geo), dtype=np.int64)
    set_column_inputs(rules, base_lut.offsets, [geo[s] for s in chosen], iterations,
                      retriangulate)
    delta = np.zeros((len(chosen), hx.LAMBDA, COLUMNS), np.complex128)
    fingerprint = hashlib.sha256(repr((til.meta["checksum"], base_lut.meta.get("checksum"), top,
                                       iterations, retriangulate, __version__)).encode()
                                 ).hexdigest()[:16]
    parts = parts_dir(out)
    results = run_columns({r: r for r in range(COLUMNS)}, _relax_column, parts, fingerprint,
                          workers, "state columns", progress)
    for r, res in results.items():
        delta[:, :r + 1, r] = res["delta"]
    delta, reverted = limit_moves(delta)
    spacing = PARENT_SPACING / np.sqrt(np.arange(1, COLUMNS + 1))
    moves = [np.abs(delta[:, :r + 1, r]).mean() / spacing[r] for r in range(COLUMNS)]
    n_types = rules.n_types
    rows = np.concatenate([base_lut.offsets[:n_types],
                           base_lut.offsets[_G["parent_type"][_G["parent_center"]]] + delta])
    key_of_state = np.array([s[0] for s in states], dtype=np.int32)
    key_of_state[chosen] = n_types + np.arange(len(chosen), dtype=np.int32)
    report = {"keying": "state", "states": len(states), "optimized_states": len(chosen),
              "coverage": float(pi[chosen].sum()),
              "fallback_states": int(len(states) - len(chosen)),
              "reverted_state_columns": reverted,
              "mean_move_spacings": float(np.mean(moves)),   # after the reverts
              "seconds": round(time.perf_counter() - t0, 1)}
    meta = {"kind": "lut", "target": base_lut.meta.get("target", "blue"),
            "optimizer": "per-state ring-patch Lloyd", "keying": "state",
            "parameters": {"top": top, "iterations": iterations, "retriangulate": retriangulate,
                           "dtype": dtype, "base": base},
            "base_checksum": base_lut.meta.get("checksum"), "builder_version": __version__,
            "tiling_checksum": til.meta["checksum"],
            "fallback": "states not optimized (rare, or partial rings at root borders) read "
                        "their tile type's row of the type-keyed table",
            "report": {k: v for k, v in report.items() if k != "seconds"}}
    meta["type_rows"] = n_types
    _save(out, rows, key_of_state, trans, root_state, pi,
          np.array([s[0] for s in states]), meta, dtype)
    if not keep_parts:
        shutil.rmtree(parts, ignore_errors=True)
    return report


def _save(out, rows, key_of_state, trans, root_state, pi, state_type, meta, dtype,
          packed_rows: bool = False) -> None:
    packed = rows if packed_rows else pack(rows)
    arr = np.stack([packed.real, packed.imag], axis=-1).astype(dtype)
    if packed_rows:            # rows already rounded: report the rounding bound instead
        if dtype == "float16":
            meta["report"]["float16_error_bound"] = float(np.abs(packed).max() * 2 ** -11)
    else:
        err = np.abs(arr[..., 0].astype(np.float64) + 1j * arr[..., 1] - packed).max()
        meta["report"][f"max_{dtype}_error"] = float(err)
    save_table(out, {"offsets_packed": arr, "key_of_state": key_of_state.astype(np.int32),
                     "state_trans": trans.astype(np.int32), "root_state": root_state,
                     "state_weight": pi.astype(np.float32),
                     "state_type": state_type.astype(np.int16)}, meta)


def compress_lut(full: str | Path, out: str | Path, rows: int, dtype: str = "float16",
                 mapping: str = "type") -> dict:
    """Keep the ``rows`` most frequent optimized states' rows; map the other optimized states
    to the nearest kept row of their type (``mapping='nearest'``) or to their type's row
    (``'type'``); type rows stay the fallback of the never-optimized states."""
    t0 = time.perf_counter()
    arrays, meta = load_table(resolve_table(full), kind="lut")
    packed = arrays["offsets_packed"].astype(np.float64)
    off = packed[..., 0] + 1j * packed[..., 1]                  # (K, 666)
    key = arrays["key_of_state"].astype(np.int64)
    pi = arrays["state_weight"].astype(np.float64)
    state_type = arrays["state_type"].astype(np.int64)
    n_types = int(meta["type_rows"])
    opt = np.flatnonzero(key >= n_types)
    opt = opt[np.argsort(-pi[opt], kind="stable")]
    kept, rest = opt[:rows], opt[rows:]
    new_key = np.where(key < n_types, key, -1)
    new_key[kept] = n_types + np.arange(len(kept))
    kept_rows = off[key[kept]]
    for t in np.unique(state_type[rest]):
        cand = np.flatnonzero(state_type[kept] == t)
        sel = rest[state_type[rest] == t]
        if len(cand) == 0 or mapping == "type":
            new_key[sel] = t
            continue
        a, b = off[key[sel]], kept_rows[cand]
        d = ((np.abs(a) ** 2).sum(1)[:, None] + (np.abs(b) ** 2).sum(1)[None]
             - 2 * np.real(a @ b.conj().T))
        new_key[sel] = n_types + cand[np.argmin(d, axis=1)]
    new_rows = np.concatenate([off[:n_types], kept_rows])
    meta = dict(meta)
    meta["keying"] = "state (compressed)"
    meta["parameters"] = {**meta["parameters"], "rows": rows, "mapping": mapping,
                          "from": Path(full).name}
    rep = dict(meta["report"])
    rep.update({"kept_states": int(len(kept)), "mapped_states": int(len(rest)),
                "kept_coverage": float(pi[kept].sum()),
                "mapped_coverage": float(pi[rest].sum())})
    meta["report"] = rep
    _save(out, new_rows, new_key, arrays["state_trans"], arrays["root_state"], pi, state_type,
          meta, dtype, packed_rows=True)
    rep["seconds"] = round(time.perf_counter() - t0, 1)
    return rep
