"""Runtime tiling generation: counts, coverage, determinism, exactness."""
from fractions import Fraction

import numpy as np
import pytest

from trihex.runtime import hexlattice as hx
from trihex.runtime import tiling as T


@pytest.mark.parametrize("name", T.TILINGS)
def test01_counts_and_range(name):
    for n in (50, 4096):
        pts = T.centroids(name, n, seed=3)
        assert pts.dtype == np.float64 and pts.shape[1] == 2
        assert ((pts >= 0) & (pts < 1)).all()
        assert abs(len(pts) - n) < 0.03 * n + 8, (name, n, len(pts))


@pytest.mark.parametrize("name", ["trihex", "irregular-trihex"])
def test02_window_is_fully_covered(name):
    """No hole anywhere: every cell of a 24x24 grid holds about 4096/576 = 7 points."""
    for seed in range(6):
        pts = T.centroids(name, 4096, seed=seed)
        h, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=24, range=[[0, 1], [0, 1]])
        assert h.min() >= 3, (seed, h.min())


def test03_deterministic_and_seed_dependent():
    a = T.centroids("irregular-trihex", 2000, seed=11)
    b = T.centroids("irregular-trihex", 2000, seed=11)
    c = T.centroids("irregular-trihex", 2000, seed=12)
    assert np.array_equal(a, b)
    assert len(a) != len(c) or not np.allclose(a, c)


def test04_positions_exact_at_level_8(tiling):
    """Integer anchors through 8 levels match exact Python integers; the float map is exact to 1e-15."""
    rules = tiling.irregular
    rng = np.random.default_rng(5)
    root = int(rules.root_types[0])
    a, t = rules.root_anchor(root), np.array([root])
    q, r = int(a[0, 0]), int(a[0, 1])
    ty = root
    for _ in range(8):
        slot = int(rng.integers(37))
        kids, kt = rules.subdivide(a, t)
        a, t = kids[slot:slot + 1], kt[slot:slot + 1]
        dq, dr = (int(v) for v in rules.child_offset[ty, slot])
        q, r = 4 * q - 3 * r + dq, 3 * q + 7 * r + dr
        ty = int(rules.child_type[ty, slot])
    assert (int(a[0, 0]), int(a[0, 1])) == (q, r) and int(t[0]) == ty
    scale = 1.0 / 37 ** 4
    pl = T.Placement(level=8, scale=complex(scale), shift=0j, root_type=root)
    u = pl.to_unit(hx.to_complex(a))[0]
    exact_x = (Fraction(q) + Fraction(r) / 2) * Fraction(scale)
    assert abs(u.real - float(exact_x)) < 1e-15


def test05_bad_input():
    with pytest.raises(ValueError, match="unknown tiling"):
        T.centroids("penrose", 100)
    for n in (0, -5, 2.5):
        with pytest.raises(ValueError, match="positive integer"):
            T.centroids("trihex", n)
