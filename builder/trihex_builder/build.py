"""Build the tiling table: modifiers -> irregular hextiles -> trihex rules -> ranks."""
from __future__ import annotations

import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from trihex.runtime import hexlattice as hx
from trihex.tablefile import save_table
from trihex.runtime.tiling import RuleSet
from trihex_builder import __version__
from trihex_builder.centroids import hextile_centroids, subdivide_cells
from trihex_builder.modifiers import valid_modifiers
from trihex_builder.ranking import rank_children
from trihex_builder.rules import canonical, decompose, orientation_index, orientations, phasors, \
    select_balanced, stationary, type_region
from trihex_builder.shuffle import biperiodic_words, check_tiling, irregular_hextiles, patch_cells, \
    shuffled_owners

#: Orientation indices (in ``orientations()`` order) of the two triangles: the root tiles.
TRIANGLES = (2, 5)


def _decompose_job(args):
    o_cells, cls, shapes, seed, n_solutions = args
    rng = np.random.default_rng(seed)
    return decompose(type_region(o_cells, cls, shapes), rng, n_solutions=n_solutions)


def build_ruleset(shapes: np.ndarray, h: np.ndarray, classes: int, seed: int, n_solutions: int,
                  workers: int, label: str, progress: bool) -> tuple[RuleSet, dict]:
    """Decompose every type's region into 37 trihexes and pick balanced partitions.

    Children are in search order here; ``finish_ruleset`` ranks them.
    """
    orients = orientations()
    n_types = len(orients) * classes
    type_orient = np.arange(n_types) // classes
    type_class = np.arange(n_types) % classes
    cells = orients[type_orient]
    cell_cls = (type_class[:, None] + hx.cell_class(cells)) % hx.LAMBDA
    centroid = (hx.to_complex(cells) + (h[cell_cls] if classes > 1 else 0)).mean(axis=1)

    seeds = np.random.SeedSequence([seed, classes]).spawn(n_types)
    jobs = [(orients[t // classes], t % classes, shapes, seeds[t], n_solutions)
            for t in range(n_types)]
    bar = dict(total=n_types, desc=f"{label} rules", disable=not progress, leave=False)
    if workers > 1:
        with mp.get_context("fork").Pool(workers) as pool:
            results = list(tqdm(pool.imap(_decompose_job, jobs, chunksize=2), **bar))
    else:
        results = [_decompose_job(j) for j in tqdm(jobs, **bar)]

    offsets, kid_types, phasor = [], [], []
    for parts, _ in results:
        kids = np.stack(parts)                                       # (K, 37, 3, 2)
        anchor, pattern = canonical(kids)
        c_orient = orientation_index(pattern, orients)
        c_class = hx.cell_class(anchor) if classes > 1 else np.zeros_like(c_orient)
        c_type = c_orient * classes + c_class
        offsets.append(anchor)
        kid_types.append(c_type)
        phasor.append(phasors(hx.to_complex(anchor) + centroid[c_type]))
    rng = np.random.default_rng(np.random.SeedSequence([seed, classes, 1]))
    choice = select_balanced(phasor, kid_types, rng)
    child_type = np.stack([kid_types[t][choice[t]] for t in range(n_types)])
    child_offset = np.stack([offsets[t][choice[t]] for t in range(n_types)])
    rules = RuleSet(child_type=child_type, child_offset=child_offset, centroid=centroid, cells=cells,
                    type_class=type_class, root_types=np.zeros(0, dtype=np.int64), root_radius=0.0)
    w = stationary(child_type, n_types)
    glob = sum(w[t] * phasor[t][choice[t]] for t in range(n_types)) / hx.LAMBDA
    local = [np.abs(phasor[t][choice[t]]).max() / hx.LAMBDA for t in range(n_types)]
    stats = {"types": n_types, "child_types_used": int(len(np.unique(child_type))),
             "types_recurrent": int((w > 1e-12).sum()),
             "partitions_per_rule": float(np.mean([len(p) for p, _ in results])),
             "rule_imbalance_mean": float(np.mean(local)),
             "global_imbalance": float(np.abs(glob).max()),
             "exact_cover_tries": int(sum(r[1] for r in results))}
    return rules, stats


def safe_radius(rules: RuleSet, shapes: np.ndarray, t: int, depth: int = 2) -> float:
    """Radius (own units) of a disc around type t's centroid inside its limit region."""
    anchor = rules.root_anchor(t)
    cells = anchor + rules.cells[t]
    fine = subdivide_cells(cells, shapes, depth)
    keys = set(hx.cell_keys(fine).tolist())
    ring = (fine[:, None, :] + hx.NEIGHBOURS[None]).reshape(-1, 2)
    outside = ring[~np.isin(hx.cell_keys(ring), list(keys))]
    c = (hx.to_complex(anchor[0]) + rules.centroid[t]) * hx.ALPHA_C ** depth
    # Depth-`depth` cells still grow by < 0.5 cell (radius) + 0.4 cell (finer shuffling).
    return float((np.abs(hx.to_complex(outside) - c).min() - 1.0) / 37.0 ** (depth / 2))


def ranking_patch(rules: RuleSet, root_types: np.ndarray, radius: float, level: int):
    """Parents at ``level`` under a few roots, with the interior ones flagged."""
    all_a, all_t, all_i = [], [], []
    for root in root_types:
        a, t = rules.root_anchor(root), np.array([root])
        for _ in range(level):
            a, t = rules.subdivide(a, t)
        c0 = (hx.to_complex(rules.root_anchor(root)[0]) + rules.centroid[root]) * hx.ALPHA_C ** level
        dist = np.abs(rules.centroids(a, t) - c0)
        interior = dist < radius * 37.0 ** (level / 2) - 4.0
        all_a.append(a + np.array([len(all_a) * 10 ** 6, 0]))   # keep patches apart
        all_t.append(t)
        all_i.append(interior)
    return np.concatenate(all_a), np.concatenate(all_t), np.concatenate(all_i)


def finish_ruleset(rules: RuleSet, shapes: np.ndarray, seed: int, level: int, n_roots: int,
                   progress: bool) -> tuple[RuleSet, dict]:
    """Root types and safe radius, then ranks (children reordered by rank)."""
    orient_of = np.arange(rules.n_types) // (rules.n_types // len(orientations()))
    roots = np.nonzero(np.isin(orient_of, TRIANGLES))[0]
    radii = np.array([safe_radius(rules, shapes, int(t)) for t in roots])
    rules = RuleSet(**{**rules.__dict__, "root_types": roots, "root_radius": float(radii.min())})
    rng = np.random.default_rng(np.random.SeedSequence([seed, rules.n_types, 7]))
    patch_roots = rng.choice(roots, size=n_roots, replace=False)
    a, t, interior = ranking_patch(rules, patch_roots, rules.root_radius, level)
    order = rank_children(rules, a, t, interior, rng, progress=progress)
    rows = np.arange(rules.n_types)[:, None]
    ranked = RuleSet(**{**rules.__dict__, "child_type": rules.child_type[rows, order],
                        "child_offset": rules.child_offset[rows, order]})
    return ranked, {"root_radius": float(radii.min()), "ranking_parents": int(len(t)),
                    "ranking_interior": int(interior.sum())}


#: Valid partitions generated per trihex rule before the global balancing.
SOLUTIONS = 16


def build_tiling(out: str | os.PathLike, seed: int = 0, n_solutions: int = SOLUTIONS,
                 workers: int | None = None, rank_level: int = 3, rank_roots: int = 2,
                 progress: bool = True) -> dict:
    """Build and write the tiling table; returns the build report."""
    t0 = time.perf_counter()
    workers = workers or min(2, os.cpu_count() or 1)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 37]))
    mods = valid_modifiers()
    assignment = rng.choice(len(mods), size=hx.LAMBDA, replace=False)
    shapes = irregular_hextiles(mods, assignment)
    cells = patch_cells(5)
    owner = shuffled_owners(cells, biperiodic_words(mods, assignment))
    problems = check_tiling(cells, owner, hx.hexagon(3))
    if problems:
        raise RuntimeError(f"invalid irregular hextiling: {problems[:3]}")
    h = hextile_centroids(shapes)
    regular_shapes = np.broadcast_to(hx.HEXTILE, shapes.shape).copy()

    report: dict = {"seed": seed, "modifiers_valid": int(len(mods)),
                    "modifier_assignment": assignment.tolist()}
    arrays: dict[str, np.ndarray] = {}
    for label, shp, hh, classes in (("irregular", shapes, h, hx.LAMBDA),
                                    ("regular", regular_shapes, np.zeros(hx.LAMBDA, complex), 1)):
        rules, stats = build_ruleset(shp, hh, classes, seed, n_solutions, workers, label, progress)
        rules, rstats = finish_ruleset(rules, shp, seed, rank_level, rank_roots, progress)
        report[label] = {**stats, **rstats}
        arrays.update({f"{label}_child_type": rules.child_type.astype(np.int16),
                       f"{label}_child_offset": rules.child_offset.astype(np.int16),
                       f"{label}_centroid": rules.centroid.astype(np.complex128),
                       f"{label}_cells": rules.cells.astype(np.int8),
                       f"{label}_type_class": rules.type_class.astype(np.int8),
                       f"{label}_root_types": rules.root_types.astype(np.int16),
                       f"{label}_root_radius": np.float64(rules.root_radius)})
    arrays.update({"hextile_shapes": shapes.astype(np.int8), "hextile_centroid": h,
                   "modifiers": mods[assignment].astype(np.int8)})
    report["seconds"] = round(time.perf_counter() - t0, 1)
    meta = {"kind": "tiling", "lambda": hx.LAMBDA, "alpha": list(hx.ALPHA),
            "builder_version": __version__, "seed": seed, "n_solutions": n_solutions,
            "rank_level": rank_level, "rank_roots": rank_roots,
            "report": {k: v for k, v in report.items() if k != "seconds"}}
    save_table(Path(out), arrays, meta)
    report["python"] = platform.python_version()
    return report
