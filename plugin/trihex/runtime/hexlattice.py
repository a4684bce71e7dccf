"""Axial hexagonal lattice Z[w], w = exp(i*pi/3), and the lambda = 37 similarity.

Cells are integer pairs (q, r) at the complex position q + r*w. Subdivision multiplies
by the Eisenstein integer alpha = 4 + 3w (scale sqrt(37), rotation ~25.285 deg); a
cell's hex-index ("class") is its residue modulo alpha, (q + 11 r) mod 37.
"""
from __future__ import annotations

import numpy as np

LAMBDA = 37
#: alpha = 4 + 3w in axial coordinates.
ALPHA = (4, 3)
#: w is congruent to 11 modulo alpha (11^2 - 11 + 1 = 111 = 3 * 37).
W_RESIDUE = 11
#: Complex position of the second basis vector.
W = complex(0.5, np.sqrt(3.0) / 2.0)
ALPHA_C = ALPHA[0] + ALPHA[1] * W
#: Area of one hexagonal cell of unit spacing.
CELL_AREA = np.sqrt(3.0) / 2.0
#: The six edge neighbours, counter-clockwise from +x.
NEIGHBOURS = np.array([(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)], dtype=np.int64)


def to_complex(cells: np.ndarray) -> np.ndarray:
    """Complex positions of axial cells (..., 2)."""
    cells = np.asarray(cells)
    return cells[..., 0] + cells[..., 1] * W


def from_complex(z: np.ndarray) -> np.ndarray:
    """Nearest axial cell to each complex position (cube rounding)."""
    z = np.asarray(z, dtype=np.complex128)
    r = z.imag / W.imag
    q = z.real - 0.5 * r
    s = -q - r
    rq, rr, rs = np.rint(q), np.rint(r), np.rint(s)
    dq, dr, ds = np.abs(rq - q), np.abs(rr - r), np.abs(rs - s)
    fix_q = (dq > dr) & (dq > ds)
    fix_r = ~fix_q & (dr > ds)
    rq = np.where(fix_q, -rr - rs, rq)
    rr = np.where(fix_r, -rq - rs, rr)
    return np.stack([rq, rr], axis=-1).astype(np.int64)


def mul_alpha(cells: np.ndarray, power: int = 1) -> np.ndarray:
    """Multiply axial cells by alpha**power (exact integers)."""
    out = np.asarray(cells, dtype=np.int64)
    for _ in range(power):
        q, r = out[..., 0], out[..., 1]
        out = np.stack([4 * q - 3 * r, 3 * q + 7 * r], axis=-1)
    return out


def div_alpha(cells: np.ndarray) -> np.ndarray:
    """Exact division by alpha; raises if a cell is not a multiple of alpha."""
    c = np.asarray(cells, dtype=np.int64)
    q, r = c[..., 0], c[..., 1]
    nq, nr = 7 * q + 3 * r, 4 * r - 3 * q
    if np.any(nq % LAMBDA) or np.any(nr % LAMBDA):
        raise ValueError("cell is not divisible by alpha")
    return np.stack([nq // LAMBDA, nr // LAMBDA], axis=-1)


def cell_class(cells: np.ndarray) -> np.ndarray:
    """Hex-index in 0..36: the residue of the cell modulo alpha."""
    c = np.asarray(cells, dtype=np.int64)
    return (c[..., 0] + W_RESIDUE * c[..., 1]) % LAMBDA


def hex_distance(cells: np.ndarray) -> np.ndarray:
    """Hexagonal (graph) distance of axial cells to the origin."""
    c = np.asarray(cells, dtype=np.int64)
    q, r = c[..., 0], c[..., 1]
    return np.maximum(np.maximum(np.abs(q), np.abs(r)), np.abs(q + r))


def hexagon(radius: int) -> np.ndarray:
    """All cells at hex distance <= radius, sorted by (r, q)."""
    rng = np.arange(-radius, radius + 1)
    q, r = np.meshgrid(rng, rng, indexing="xy")
    cells = np.stack([q.ravel(), r.ravel()], axis=-1)
    cells = cells[hex_distance(cells) <= radius]
    return cells[np.lexsort((cells[:, 0], cells[:, 1]))]


#: The regular radius-3 hextile: 37 cells, a complete residue system modulo alpha.
HEXTILE = hexagon(3)


def class_representatives() -> np.ndarray:
    """rep[c] = the cell of the regular hextile whose class is c."""
    rep = np.zeros((LAMBDA, 2), dtype=np.int64)
    rep[cell_class(HEXTILE)] = HEXTILE
    return rep


def cell_keys(cells: np.ndarray, span: int = 1 << 24) -> np.ndarray:
    """Unique int64 keys of axial cells (|q|, |r| < span/2), for set operations."""
    c = np.asarray(cells, dtype=np.int64)
    return (c[..., 0] + span // 2) * span + (c[..., 1] + span // 2)
