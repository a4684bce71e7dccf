"""The self-similar trihex tiling at runtime: rule sets from a table, vectorized subdivision.

A tile is (integer anchor cell at its level, type). Level-l coordinates z map to the root
frame as z / alpha**l, so positions stay exact integers down to any level; a single
complex affine map takes the final level to the unit square.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.errors import TrihexError
from trihex.resources import resolve_table
from trihex.tablefile import load_table, table_array

TILINGS = ("hexagon", "irregular-hextile", "trihex", "irregular-trihex")
#: Bound on the distance from a tile's centroid to any point of its limit region (own units).
TILE_REACH = 2.5
DEFAULT_TABLE = "tiling"
#: Largest count (points or tiles) one call produces: 2**28 points are 4 GiB of float64.
MAX_POINTS = 2 ** 28
_FIX = "rebuild it with 'trihex build tiling'"


@dataclass(frozen=True)
class RuleSet:
    """Production rules of one trihex tiling; children listed in rank order."""
    child_type: np.ndarray      # (T, 37) int32
    child_offset: np.ndarray    # (T, 37, 2) int64, child anchor - alpha * parent anchor
    centroid: np.ndarray        # (T,) complex128, limit centroid - anchor (own units)
    cells: np.ndarray           # (T, 3, 2) int64, cells - anchor
    type_class: np.ndarray      # (T,) hex-index of the anchor cell (0 for the regular set)
    root_types: np.ndarray      # types whose limit region safely contains a disc
    root_radius: float          # radius of that disc around the centroid (own units)

    @property
    def n_types(self) -> int:
        return len(self.child_type)

    @cached_property
    def child_position(self) -> np.ndarray:
        """(T, 37) complex: child anchor offset + child limit centroid, per parent type."""
        return hx.to_complex(self.child_offset) + self.centroid[self.child_type]

    def subdivide(self, anchors: np.ndarray, types: np.ndarray, keep: int = hx.LAMBDA
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Children (first ``keep`` ranks) of every tile, flattened tile-major."""
        off = self.child_offset[types, :keep]
        kids = hx.mul_alpha(anchors)[:, None, :] + off
        return kids.reshape(-1, 2), self.child_type[types, :keep].reshape(-1)

    @cached_property
    def root_centroid(self) -> np.ndarray:
        """(T,) complex: the limit centroid of every type placed at ``root_anchor``."""
        return hx.to_complex(hx.class_representatives()[self.type_class]) + self.centroid

    def root_anchor(self, root_type: int) -> np.ndarray:
        """A level-0 anchor cell whose hex-index matches the type's, shape (1, 2)."""
        return hx.class_representatives()[self.type_class[root_type]][None]

    def centroids(self, anchors: np.ndarray, types: np.ndarray) -> np.ndarray:
        """Complex limit centroids of tiles, in their level's units."""
        return hx.to_complex(anchors) + self.centroid[types]


@dataclass(frozen=True)
class Tiling:
    """Everything the runtime needs from a tiling table."""
    irregular: RuleSet
    regular: RuleSet
    hextile_shapes: np.ndarray       # (37, 37, 2) irregular hextiles S_c
    hextile_centroid: np.ndarray     # (37,) complex limit offsets h_c
    meta: dict

    def rules(self, name: str) -> RuleSet:
        return self.irregular if name == "irregular-trihex" else self.regular


def _ruleset(path: str, a: dict[str, np.ndarray], prefix: str) -> RuleSet:
    """The rule set ``prefix`` ('irregular', 'regular') of a tiling table, every array checked."""
    def get(name: str, shape: tuple, kind: str, below: int | None = None) -> np.ndarray:
        return table_array(path, a, f"{prefix}_{name}", shape, kind, _FIX, below=below)

    centroid = get("centroid", ("types",), "c")
    n = len(centroid)
    return RuleSet(child_type=get("child_type", (n, hx.LAMBDA), "i", below=n).astype(np.int64),
                   child_offset=get("child_offset", (n, hx.LAMBDA, 2), "i").astype(np.int64),
                   centroid=centroid.astype(np.complex128),
                   cells=get("cells", (n, 3, 2), "i").astype(np.int64),
                   type_class=get("type_class", (n,), "i", below=hx.LAMBDA).astype(np.int64),
                   root_types=get("root_types", ("roots",), "i", below=n).astype(np.int64),
                   root_radius=float(get("root_radius", (), "f")))


@lru_cache(maxsize=8)
def _load_cached(path: str, mtime: float) -> Tiling:
    arrays, meta = load_table(path, kind="tiling")
    lam = hx.LAMBDA
    return Tiling(irregular=_ruleset(path, arrays, "irregular"),
                  regular=_ruleset(path, arrays, "regular"),
                  hextile_shapes=table_array(path, arrays, "hextile_shapes", (lam, lam, 2), "i",
                                             _FIX).astype(np.int64),
                  hextile_centroid=table_array(path, arrays, "hextile_centroid", (lam,), "c",
                                               _FIX).astype(np.complex128),
                  meta=meta)


def load_tiling(table: str | os.PathLike | None = None) -> Tiling:
    """Load (and cache) a tiling table by name or path."""
    path = resolve_table(DEFAULT_TABLE if table is None else table)
    try:
        mtime = path.stat().st_mtime
    except OSError:
        mtime = -1.0
    return _load_cached(str(path), mtime)


# ------------------------------------------------------------------------------ placement
@dataclass(frozen=True)
class Placement:
    """Affine map unit = scale * z_L + shift from level-L coordinates to the unit square."""
    level: int
    scale: complex
    shift: complex
    root_type: int

    def to_unit(self, z: np.ndarray, level: int | None = None) -> np.ndarray:
        """Map complex positions of a level (default: the final one) to unit coordinates."""
        lev = self.level if level is None else level
        out = (self.scale * hx.ALPHA_C ** (self.level - lev)) * z
        out += self.shift
        return out

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        return (np.asarray(u) - self.shift) / self.scale


def tile_spacing(n: int, cells_per_tile: int) -> float:
    """Level-L cell spacing (unit-square units) so that a tile has area 1/n."""
    return float(np.sqrt(1.0 / (n * cells_per_tile * hx.CELL_AREA)))


def place(rules: RuleSet, spacing: float, rng: np.random.Generator,
          rotation: float | None = None, need: float = np.sqrt(0.5) * 1.02,
          level: int | None = None) -> Placement:
    """Random rigid placement of a root tile that covers the unit square.

    The final level L (cell spacing ``spacing``) is given or else the smallest whose
    root's safe disc (radius root_radius, root units) covers the square's circumscribed
    circle; the remaining slack is used for a random translation. ``rotation`` in radians
    (None: uniform random).
    """
    if level is None:
        level = 0
        while rules.root_radius * 37.0 ** (level / 2) * spacing < need:
            level += 1
    if rules.root_radius * 37.0 ** (level / 2) * spacing < need:
        raise ValueError("the root tile does not cover the unit square")
    root = int(rules.root_types[rng.integers(0, len(rules.root_types))])   # = rng.choice
    phi = rng.uniform(0.0, 2.0 * np.pi) if rotation is None else rotation
    scale = spacing * np.exp(1j * phi)
    slack = rules.root_radius * 37.0 ** (level / 2) * spacing - need
    rad, ang = slack * np.sqrt(rng.random()), rng.uniform(0.0, 2.0 * np.pi)
    centre = complex(0.5, 0.5) + rad * np.exp(1j * ang)
    root_c = rules.root_centroid[root] * hx.ALPHA_C ** level
    return Placement(level=level, scale=scale, shift=centre - scale * root_c, root_type=root)


def _in_window(u: np.ndarray, margin: float | np.ndarray) -> np.ndarray:
    return ((u.real > -margin) & (u.real < 1 + margin) &
            (u.imag > -margin) & (u.imag < 1 + margin))


@dataclass
class Descent:
    """Tiles of one level near the window, with what samplers need about them."""
    anchors: np.ndarray      # (M, 2) int64 anchors
    types: np.ndarray        # (M,) tile types
    states: np.ndarray       # (M,) structural states (tile types when no automaton is given)
    slot: np.ndarray         # (M,) rank of the tile in its parent's rule
    parent_slot: np.ndarray  # (M,) rank of the parent in the grandparent's rule


def descend(rules: RuleSet, placement: Placement, level: int | None = None,
            trans: np.ndarray | None = None, root_state: int | None = None) -> Descent:
    """Subdivide from the placement's root down to ``level``, culling tiles that cannot
    reach the unit square. With a state transition table ``trans`` (R, 37), structural
    states propagate top-down: child state = trans[parent state, slot].
    """
    level = placement.level if level is None else level
    anchors = rules.root_anchor(placement.root_type)
    types = np.array([placement.root_type], dtype=np.int64)
    states = np.array([placement.root_type if root_state is None else root_state], dtype=np.int64)
    slot = pslot = np.zeros(1, dtype=np.int64)
    step = abs(placement.scale)
    for lev in range(1, level + 1):
        pslot = np.repeat(slot, hx.LAMBDA)
        slot = np.tile(np.arange(hx.LAMBDA), len(types))
        parent_states = np.repeat(states, hx.LAMBDA)
        anchors, types = rules.subdivide(anchors, types)
        states = trans[parent_states, slot] if trans is not None else types
        u = placement.to_unit(rules.centroids(anchors, types), lev)
        reach = TILE_REACH * step * 37.0 ** ((placement.level - lev) / 2)
        k = _in_window(u, reach)
        anchors, types, states, slot, pslot = anchors[k], types[k], states[k], slot[k], pslot[k]
    return Descent(anchors=anchors, types=types, states=states, slot=slot, parent_slot=pslot)


def descend_many(rules: RuleSet, placements: list[Placement], level: int,
                 trans: np.ndarray | None = None, root_states: np.ndarray | None = None
                 ) -> tuple[Descent, np.ndarray]:
    """:func:`descend` for many placements of one final level at once: (descent, owner).

    ``owner`` (M,) gives each tile's placement; tiles are grouped by owner in placement
    order and, within a placement, in :func:`descend`'s order, with the same floating-point
    operations per element, so each group equals ``descend`` of its placement.
    """
    s = len(placements)
    lev_l = placements[0].level
    types = np.array([p.root_type for p in placements], dtype=np.int64)
    anchors = hx.class_representatives()[rules.type_class[types]].astype(np.int64)
    states = types.copy() if root_states is None else np.asarray(root_states, np.int64)
    slot = pslot = np.zeros(s, dtype=np.int64)
    owner = np.arange(s)
    reach0 = TILE_REACH * np.array([abs(p.scale) for p in placements])
    for lev in range(1, level + 1):
        pslot = np.repeat(slot, hx.LAMBDA)
        slot = np.tile(np.arange(hx.LAMBDA), len(types))
        parent_states = np.repeat(states, hx.LAMBDA)
        owner = np.repeat(owner, hx.LAMBDA)
        anchors, types = rules.subdivide(anchors, types)
        states = trans[parent_states, slot] if trans is not None else types
        z = rules.centroids(anchors, types)
        u = np.empty_like(z)
        # per placement with a scalar factor, as descend does (numpy's complex product of
        # two arrays rounds differently from array x scalar)
        cut = np.searchsorted(owner, np.arange(s + 1))
        for i, p in enumerate(placements):
            if cut[i] < cut[i + 1]:
                u[cut[i]:cut[i + 1]] = p.to_unit(z[cut[i]:cut[i + 1]], lev)
        k = _in_window(u, (reach0 * 37.0 ** ((lev_l - lev) / 2))[owner])
        anchors, types, states, slot, pslot, owner = (anchors[k], types[k], states[k], slot[k],
                                                      pslot[k], owner[k])
    return Descent(anchors=anchors, types=types, states=states, slot=slot,
                   parent_slot=pslot), owner


def tiles_in_window(rules: RuleSet, placement: Placement, level: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """All tiles of ``level`` (default: the placement's) whose region may meet the square."""
    d = descend(rules, placement, level)
    return d.anchors, d.types


def _cells_in_window(placement: Placement, reach: float) -> np.ndarray:
    """All level-L cells whose centre maps within ``reach`` of the unit square."""
    corners = placement.from_unit(np.array([-reach - reach * 1j, 1 + reach - reach * 1j,
                                            1 + reach + (1 + reach) * 1j, -reach + (1 + reach) * 1j]))
    r_c = corners.imag / hx.W.imag
    q_c = corners.real - 0.5 * r_c          # linear map: the corners bound the parallelogram
    q = np.arange(int(np.floor(q_c.min())) - 1, int(np.ceil(q_c.max())) + 2)
    r = np.arange(int(np.floor(r_c.min())) - 1, int(np.ceil(r_c.max())) + 2)
    out = []
    for rr in np.array_split(r, max(1, len(r) // 256)):
        qq, rg = np.meshgrid(q, rr, indexing="xy")
        cells = np.stack([qq.ravel(), rg.ravel()], axis=-1)
        u = placement.to_unit(hx.to_complex(cells))
        out.append(cells[_in_window(u, reach)])
    return np.concatenate(out)


def check_count(n, what: str = "points") -> int:
    """``n`` as an int: a positive integer at most MAX_POINTS, else a TrihexError."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise TrihexError(f"n must be a positive integer, got {n!r}")
    if n > MAX_POINTS:
        raise TrihexError(f"n = {n} exceeds the limit of {MAX_POINTS} (2**28) {what} per call; "
                          "use a smaller n (or several calls with different seeds)")
    return int(n)


def _validate(tiling: str, n) -> None:
    if tiling not in TILINGS:
        raise TrihexError(f"unknown tiling '{tiling}'; choose one of {', '.join(TILINGS)}")
    check_count(n, "tiles")


def window_tiles(tiling: str, n: int, seed: int | None = 0, table: str | os.PathLike | None = None,
                 rotation: float | None = None) -> tuple[Placement, np.ndarray, np.ndarray]:
    """Tiles of one of the four tilings near the unit square, scaled to area 1/n.

    Returns (placement, cells, z): each tile's level-L cells (M, k, 2) (k = 1 for hextile
    tilings, 3 for trihexes) and its limit centroid z (M,) in level-L units. The
    placement is a random rigid motion drawn from ``seed`` (``rotation`` in radians
    fixes the angle).
    """
    _validate(tiling, n)
    rng = np.random.default_rng(seed)
    til = load_tiling(table)
    if tiling in ("hexagon", "irregular-hextile"):
        spacing = tile_spacing(n, 1)
        phi = rng.uniform(0.0, 2.0 * np.pi) if rotation is None else rotation
        shift = complex(rng.random(), rng.random())
        pl = Placement(level=0, scale=spacing * np.exp(1j * phi), shift=shift, root_type=-1)
        cells = _cells_in_window(pl, 2 * spacing)
        z = hx.to_complex(cells)
        if tiling == "irregular-hextile":
            z = z + til.hextile_centroid[hx.cell_class(cells)]
        return pl, cells[:, None, :], z
    rules = til.rules(tiling)
    pl = place(rules, tile_spacing(n, 3), rng, rotation)
    anchors, types = tiles_in_window(rules, pl)
    return pl, anchors[:, None, :] + rules.cells[types], rules.centroids(anchors, types)


def centroids(tiling: str, n: int, seed: int | None = 0, table: str | os.PathLike | None = None,
              rotation: float | None = None) -> np.ndarray:
    """Tile centroids of one of the four tilings in [0,1)^2, about n (<= MAX_POINTS) of them.

    The tiling is scaled so that one tile has area 1/n and placed by a random rigid
    motion drawn from ``seed``. Returns float64 (M, 2); M ~ n fluctuates with the
    placement (it is not forced to n).
    """
    pl, _, z = window_tiles(tiling, n, seed, table, rotation)
    u = pl.to_unit(z)
    inside = (u.real >= 0) & (u.real < 1) & (u.imag >= 0) & (u.imag < 1)
    return np.stack([u.real[inside], u.imag[inside]], axis=-1)
