"""Adaptive trihex sampling with an exactly known intensity (for unbiased estimators).

``sample_adaptive`` (paper Sec. 4.3) decides per tile from the density near the children's
centroids and interpolates offsets across rank columns, so the intensity of its points (the
expected number per unit area over random placements) is the density only up to a
tile-scale blur. An estimator sum f(x_i) / lambda(x_i) (Campbell) needs lambda exactly;
here every decision is a function of the candidate's own final position:

* candidates are the children of every tile of every level near the window; child i of a
  tile at level l sits at centroid + D[state, i, column i] (a fixed, structural offset), and
  rho_l(x) = n / mean * A_l * density(x) is its parent's expected kept count at that point;
* it is kept iff rho_l(x) is in the band (36/37, 36] (at the coarsest sampling level
  ``EXTRA_LEVELS`` [0, 36]; at the depth guard (36/37, inf) capped at 36) and its key i + (slot + (parentslot + u) / 37) / 37, u ~ U[0, 1), is below
  rho_l(x). Each x has exactly one level in the band, and under a uniformly random placement
  (root placed ``EXTRA_LEVELS`` above the coarsest sampling level, which only subdivides:
  uniform translation and rotation, and every sampling-level tile has a parent and a
  grandparent, so slot and parentslot are uniform) the key of the candidates at x is uniform
  on [0, 37), independent of x. Hence intensity(x) = rho_l(x) / A_l = n * density(x) / mean,
  except where the depth guard caps it (``intensity``).

Only image densities (max pyramids) are supported: the refinement bound must be a true
upper bound for the exactness argument. The price is a random count (expected n).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trihex.runtime import hexlattice as hx
from trihex.runtime.adaptive import MAX_LEVEL, _unit_xy
from trihex.runtime.density import Density, DensityError
from trihex.runtime.lut import COLUMNS, Lut
from trihex.runtime.tiling import TILE_REACH, _in_window, place
from trihex.runtime.uniform import _NEED, _SLACK

_LAM = hx.LAMBDA
EXTRA_LEVELS = 2            # root levels above the coarsest one: near-uniform window position
CHUNK = 1 << 15
BATCH = 256                 # placements processed together (bounds the working memory)
T_MAX = 2.0                 # largest global threshold scale of fixed-count sampling


@dataclass(frozen=True)
class ExactSampler:
    """Sampling plan for one density and expected count: points and their intensity."""
    n: float
    density: Density
    lut: Lut
    max_level: int = MAX_LEVEL
    backend: str | None = None      # 'llvm' / 'cuda': the candidates on that Dr.Jit backend

    def __post_init__(self):
        if not self.density.exact_bound:
            raise DensityError("exact adaptive sampling needs an image density (EXR, PNG, .npy "
                               "or an array); tabulate the callable on a grid first")
        if not np.isfinite(self.n) or self.n <= 0:
            raise DensityError(f"expected count must be > 0 (got {self.n})")

    @property
    def _s0(self) -> float:
        """Level-EXTRA_LEVELS cell spacing, scaled so that most points sit in full tiles."""
        cache = self.__dict__.setdefault("_cache", {})
        if "s0" not in cache:
            base = _SLACK * _NEED / self.lut.tiling.irregular.root_radius
            cache["s0"] = base * _LAM ** (-0.5 * self._phase(base))
        return cache["s0"]

    def _phase(self, base: float) -> float:
        """Scale exponent phi in [0, 1) (area / 37^phi) maximising the density-weighted
        fullness rho / 36 of the band level, over a 256^2 grid of the density."""
        img = self.density.evaluate(self._texel_grid())
        w = img / img.sum()
        a0 = 3 * hx.CELL_AREA * base ** 2
        rho = self.n * a0 * img[w > 0] / self.density.mean
        w = w[w > 0]
        phis = np.arange(64) / 64
        # the band's fill at phi: rho 37^-phi moved into (36/37, 36] is 37^(c + frac(g - phi))
        # with c = log_37 36 and g = log_37 rho - c (mod 1); summed over the sorted g as
        # 37^(c - phi) (sum_{g >= phi} w 37^g + 37 sum_{g < phi} w 37^g), one pass
        c = np.log(COLUMNS) / np.log(_LAM)
        g = np.mod(np.log(rho) / np.log(_LAM) - c, 1.0)
        order = np.argsort(g)
        g = g[order]
        cum = np.concatenate([[0.0], np.cumsum(w[order] * _LAM ** g)])
        below = cum[np.searchsorted(g, phis, side="left")]
        fullness = _LAM ** (c - phis) * ((cum[-1] - below) + _LAM * below) / COLUMNS
        return float(phis[np.argmax(fullness)])

    def _kernels(self):
        """The Dr.Jit candidate kernels of this plan (``trihex.runtime.jit.ExactKernels``)."""
        cache = self.__dict__.setdefault("_cache", {})
        if "kernels" not in cache:
            from trihex.runtime.jit import ExactKernels
            cache["kernels"] = ExactKernels(self.backend, self.lut, self.density,
                                            self.lut.tiling.irregular.child_position.reshape(-1))
        return cache["kernels"]

    def _texel_grid(self, k: int = 256) -> np.ndarray:
        g = (np.arange(k) + 0.5) / k
        return np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)

    def _area(self, level: int) -> float:
        """Unit-square area of a tile of ``level`` (level EXTRA_LEVELS covers the square)."""
        return 3 * hx.CELL_AREA * self._s0 ** 2 * _LAM ** float(EXTRA_LEVELS - level)

    @property
    def last_level(self) -> int:
        return EXTRA_LEVELS + self.max_level

    @property
    def intensity_cap(self) -> float:
        """The largest intensity: 36 children per tile of the depth guard."""
        return COLUMNS / self._area(self.last_level)

    def intensity(self, xy: np.ndarray) -> np.ndarray:
        """Expected points per unit area at ``xy`` (M, 2): n density / mean, capped."""
        rho = (self.n / self.density.mean) * self.density.evaluate(xy)
        return np.minimum(rho, self.intensity_cap)

    def sample_sets(self, sets: int, seed: int | np.random.Generator | None = 0,
                    fixed: bool = False, by_score: bool = True
                    ) -> tuple[np.ndarray, np.ndarray]:
        """``sets`` independent placements at once: (points (M, 2), set index (M,)),
        ordered by set, and within a set by score (``by_score=False``: in no particular
        order, which skips a sort of every point; ``fixed`` needs the score order).

        ``fixed=False``: keep score key / rho < 1, E[count] = n and the intensity is exact.
        ``fixed=True``: keep each set's round(n) smallest scores (a global threshold t ~ 1,
        capped at T_MAX): count = round(n) unless fewer candidates score below T_MAX (small
        n); the intensity is exact only up to the O(1/n) dependence between t and any one
        candidate.
        """
        rng = np.random.default_rng(seed)
        parts = [self._sets(min(BATCH, sets - b), rng, fixed, by_score or fixed)
                 for b in range(0, sets, BATCH)]
        offsets = np.cumsum([0] + [min(BATCH, sets - b) for b in range(0, sets, BATCH)])
        return (np.concatenate([p[0] for p in parts]),
                np.concatenate([p[1] + o for p, o in zip(parts, offsets)]))

    def _sets(self, sets: int, rng: np.random.Generator, fixed: bool, by_score: bool
              ) -> tuple[np.ndarray, np.ndarray]:
        """``sample_sets`` for one batch of placements."""
        lut, density = self.lut, self.density
        rules = lut.tiling.irregular
        s0 = self._s0
        rotation = 0.0 if lut.fixed_orientation else None
        pls = [place(rules, s0, rng, rotation, need=_NEED, level=EXTRA_LEVELS)
               for _ in range(sets)]
        pscale = np.array([pl.scale for pl in pls])
        pshift = np.array([pl.shift for pl in pls])

        def to_unit(z, owner, level):
            return pscale[owner] * (hx.ALPHA_C ** (EXTRA_LEVELS - level) * z) + pshift[owner]

        roots = np.array([pl.root_type for pl in pls])
        anchors = np.concatenate([rules.root_anchor(t) for t in roots])
        types = roots.copy()
        states = (lut.root_state[np.searchsorted(rules.root_types, roots)]
                  if lut.state_trans is not None else types.copy())
        owner = np.arange(sets)
        slot = np.zeros(sets, np.int64)
        pslot = np.zeros(sets, np.int64)
        scale = self.n / density.mean
        xys, scores, owners = [], [], []
        detail = by_score or sets > 1       # scores and owners needed
        full = np.int64(COLUMNS - 1)
        t_max = T_MAX if fixed else 1.0
        for level in range(self.last_level + 1):
            if len(types) == 0:
                break
            area = self._area(level)
            last = level == self.last_level
            low = 0.0 if level == EXTRA_LEVELS else COLUMNS / _LAM   # the band's lower end
            half = 0.5 * np.sqrt(area / _LAM)
            reach = TILE_REACH * s0 / 37.0 ** ((level - EXTRA_LEVELS) / 2)
            pu = to_unit(hx.to_complex(anchors) + rules.centroid[types], owner, level)
            cmax = (scale * area) * density.box_max(_unit_xy(pu), reach + half)
            # the root levels only subdivide: their keys would lack the uniform slot digits
            emit = np.nonzero(cmax > low)[0] if level >= EXTRA_LEVELS else np.zeros(0, np.int64)
            if self.backend is not None and len(emit):
                xy, score, t = self._kernels().level(
                    hx.ALPHA_C * hx.to_complex(anchors[emit]), types[emit],
                    lut.key_of_state[states[emit]],
                    pscale[owner[emit]] * hx.ALPHA_C ** (EXTRA_LEVELS - level - 1),
                    pshift[owner[emit]], slot[emit], pslot[emit],
                    np.minimum(np.ceil(cmax[emit] * t_max), COLUMNS), float(scale * area),
                    low, last, t_max, int(rng.integers(1 << 63)), detail=detail)
                xys.append(xy)
                scores.append(score if detail else np.zeros(0))
                owners.append(owner[emit][t] if detail else np.zeros(0, np.int64))
            else:
                for c in range(0, len(emit), CHUNK):
                    f = emit[c:c + CHUNK]
                    need = np.minimum(np.ceil(cmax[f] * t_max), COLUMNS).astype(np.int64)
                    ti = np.repeat(np.arange(len(f)), need)
                    si = np.arange(len(ti)) - np.repeat(np.cumsum(need) - need, need)
                    kz = ((hx.ALPHA_C * hx.to_complex(anchors[f]))[ti]
                          + rules.child_position[types[f][ti], si]
                          + lut.lookup(states[f[ti]], si, full))
                    u = to_unit(kz, owner[f][ti], level + 1)
                    inside = (u.real >= 0) & (u.real < 1) & (u.imag >= 0) & (u.imag < 1)
                    ti, si, u = ti[inside], si[inside], u[inside]
                    xy = _unit_xy(u)
                    rho = (scale * area) * density.evaluate(xy)
                    key = si + (slot[f][ti] + (pslot[f][ti] + rng.random(len(ti))) / _LAM) / _LAM
                    band = (rho > low) & (rho <= COLUMNS) if not last else rho > low
                    score = np.full(len(key), np.inf)
                    score[band] = key[band] / np.minimum(rho[band], COLUMNS)
                    keep = score < t_max
                    xys.append(xy[keep])
                    scores.append(score[keep])
                    owners.append(owner[f][ti][keep])
            if last:
                go = np.zeros(0, np.int64)
            else:
                go = np.nonzero(cmax > (COLUMNS if level >= EXTRA_LEVELS else 0.0))[0]
            if len(go) == 0:
                break
            kids, ktypes = rules.subdivide(anchors[go], types[go])
            kid_state = (lut.state_trans[states[go]].ravel() if lut.state_trans is not None
                         else ktypes)
            kid_owner = np.repeat(owner[go], _LAM)
            kreach = TILE_REACH * s0 / 37.0 ** ((level + 1 - EXTRA_LEVELS) / 2)
            alive = _in_window(to_unit(hx.to_complex(kids) + rules.centroid[ktypes], kid_owner,
                                       level + 1), kreach)
            anchors, types, states = kids[alive], ktypes[alive], kid_state[alive]
            owner = kid_owner[alive]
            pslot = np.repeat(slot[go], _LAM)[alive]
            slot = np.tile(np.arange(_LAM), len(go))[alive]
        if not xys:
            return np.zeros((0, 2)), np.zeros(0, np.int64)
        if not detail:                      # one set, in no particular order
            xy = xys[0] if len(xys) == 1 else np.concatenate(xys)
            return xy, np.zeros(len(xy), np.int64)
        xy, score, own = np.concatenate(xys), np.concatenate(scores), np.concatenate(owners)
        if by_score:
            order = np.lexsort((score, own))
        elif sets > 1:
            order = np.argsort(own.astype(np.uint16 if sets <= 1 << 16 else np.int64),
                               kind="stable")
        else:
            return xy, own
        xy, own = xy[order], own[order]
        if fixed:
            start = np.searchsorted(own, np.arange(sets))
            rank = np.arange(len(own)) - start[own]
            keep = rank < int(round(self.n))
            xy, own = xy[keep], own[keep]
        return xy, own
