"""Trihex production rules in the committed table (paper Sec. 3, Appendix B)."""
import numpy as np
import pytest

from trihex.runtime import hexlattice as hx
from trihex_builder import centroids as cen
from trihex_builder import rules as R
from trihex_builder import shuffle as s


def test01_eleven_orientations():
    o = R.orientations()
    assert len(o) == 11
    energy = [np.sum(np.abs(hx.to_complex(c) - hx.to_complex(c).mean()) ** 2) for c in o]
    # 3 straight (2.0), 6 bent (5/3), 2 triangles (1.0)
    assert sorted(np.round(energy, 2).tolist()) == [1.0] * 2 + [1.67] * 6 + [2.0] * 3


@pytest.mark.parametrize("label,classes", [("irregular", 37), ("regular", 1)])
def test02_rules_partition_the_subdivided_region(tiling, label, classes):
    rules = tiling.irregular if label == "irregular" else tiling.regular
    shapes = tiling.hextile_shapes if classes > 1 else np.broadcast_to(hx.HEXTILE, (37, 37, 2))
    orients = R.orientations()
    assert rules.n_types == 11 * classes
    assert rules.child_type.min() >= 0 and rules.child_type.max() < rules.n_types   # closed
    for t in range(rules.n_types):
        region = R.type_region(orients[t // classes], t % classes, shapes)
        kids = rules.child_offset[t][:, None, :] + rules.cells[rules.child_type[t]]   # (37, 3, 2)
        got = hx.cell_keys(kids.reshape(-1, 2))
        assert len(np.unique(got)) == 111
        assert set(got.tolist()) == set(hx.cell_keys(region).tolist())
        for k in kids:
            assert s.is_connected(k)
        if classes > 1:   # child type class = class of its anchor cell
            assert (rules.type_class[rules.child_type[t]] == hx.cell_class(rules.child_offset[t])).all()


def test03_irregular_rules_use_all_types(tiling):
    used = np.unique(tiling.irregular.child_type)
    assert len(used) >= 400


def test04_hextile_centroids_match_deep_subdivision(tiling):
    h = tiling.hextile_centroid
    shapes = tiling.hextile_shapes
    assert np.allclose(h, cen.hextile_centroids(shapes), atol=1e-12)
    for c in range(0, 37, 4):
        cell = hx.class_representatives()[c]
        deep = cen.explicit_centroid(cell, shapes, 3)
        assert abs(deep - (hx.to_complex(cell) + h[c])) < 1e-6


def test05_trihex_centroid_is_mean_of_children(tiling):
    """Self-similarity: a type's limit centroid equals its 37 children's, scaled by 1/alpha."""
    for rules in (tiling.irregular, tiling.regular):
        kids = hx.to_complex(rules.child_offset) + rules.centroid[rules.child_type]
        assert np.allclose(kids.mean(axis=1) / hx.ALPHA_C, rules.centroid, atol=1e-9)


def test06_rank0_is_nearest_parent_centroid(tiling):
    r = tiling.irregular
    kids = hx.to_complex(r.child_offset) + r.centroid[r.child_type]
    d = np.abs(kids - r.centroid[:, None] * hx.ALPHA_C)
    assert (np.argmin(d, axis=1) == 0).all()


def test07_rank_prefixes_are_well_spread(tiling):
    """Mean nearest-neighbour distance of rank prefixes beats a random order (void-and-cluster)."""
    from scipy.spatial import cKDTree
    from trihex.runtime.tiling import Placement, tiles_in_window
    r = tiling.irregular
    pl = Placement(level=3, scale=1 / 37 ** 1.5, shift=0.5 + 0.5j, root_type=int(r.root_types[0]))
    root_c = r.centroids(r.root_anchor(pl.root_type), np.array([pl.root_type]))[0] * hx.ALPHA_C ** 3
    pl = Placement(level=3, scale=pl.scale, shift=0.5 + 0.5j - pl.scale * root_c, root_type=pl.root_type)
    a, t = tiles_in_window(r, pl)
    kids = (hx.to_complex(hx.mul_alpha(a))[:, None] + hx.to_complex(r.child_offset[t])
            + r.centroid[r.child_type[t]])
    centre = pl.from_unit(0.5 + 0.5j) * hx.ALPHA_C
    inner = np.abs(kids[:, 0] - centre) < 0.25 * 37 ** 2
    rng = np.random.default_rng(0)
    perm = np.argsort(rng.random(kids.shape), axis=1)
    for k in (2, 4, 9, 16):
        for order, name in ((None, "ranked"), (perm, "random")):
            pts = kids[:, :k] if order is None else np.take_along_axis(kids, order, 1)[:, :k]
            pts = pts.ravel()
            d, _ = cKDTree(np.stack([pts.real, pts.imag], -1)).query(
                np.stack([pts.real, pts.imag], -1), k=2)
            mask = np.repeat(inner, k)
            spacing = np.sqrt(111 * hx.CELL_AREA / k)
            if name == "ranked":
                ranked = d[mask, 1].mean() / spacing
            else:
                rand = d[mask, 1].mean() / spacing
        assert ranked > rand + 0.08, (k, ranked, rand)
