import numpy as np

from trihex.runtime import hexlattice as hx


def test01_hextile_is_complete_residue_system():
    assert len(hx.HEXTILE) == 37
    assert sorted(hx.cell_class(hx.HEXTILE).tolist()) == list(range(37))


def test02_class_is_residue_mod_alpha(np_rng):
    cells = np_rng.integers(-500, 500, size=(2000, 2))
    # x - rep[class(x)] must be divisible by alpha, and alpha*y has class 0
    rep = hx.class_representatives()
    hx.div_alpha(cells - rep[hx.cell_class(cells)])
    assert (hx.cell_class(hx.mul_alpha(cells)) == 0).all()
    # class is additive
    other = np_rng.integers(-500, 500, size=(2000, 2))
    assert ((hx.cell_class(cells) + hx.cell_class(other)) % 37 == hx.cell_class(cells + other)).all()


def test03_alpha_is_the_similarity():
    assert abs(abs(hx.ALPHA_C) - np.sqrt(37)) < 1e-12
    assert abs(np.degrees(np.angle(hx.ALPHA_C)) - 25.2849) < 1e-3
    cells = np.array([[3, -2], [7, 11], [-5, 0]])
    z = hx.to_complex(hx.mul_alpha(cells))
    assert np.allclose(z, hx.to_complex(cells) * hx.ALPHA_C)
    assert (hx.div_alpha(hx.mul_alpha(cells)) == cells).all()


def test04_from_complex_rounds_to_nearest(np_rng):
    cells = np_rng.integers(-100, 100, size=(500, 2))
    jitter = 0.3 * np.exp(2j * np.pi * np_rng.random(500)) * np_rng.random(500)
    assert (hx.from_complex(hx.to_complex(cells) + jitter) == cells).all()
