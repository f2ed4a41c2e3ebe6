"""Extraction: a cavity of exactly one missing cell (its six neighbours extracted, a cell skipped
next to a flipped tet) is filled with that cell (:func:`refill.fill_cavities`)."""

import numpy as np

from solver_lib.hexmesh.refill import fill_cavities as _fill_cavities
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, boundary_quads, scaled_jacobians


def _grid(k):
    """Vertices and hexes (VTK order) of the k x k x k unit grid, and each hex's lower corner."""
    idx = lambda p: (p[..., 0] * (k + 1) + p[..., 1]) * (k + 1) + p[..., 2]  # noqa: E731
    v = np.array([[i, j, l] for i in range(k + 1) for j in range(k + 1) for l in range(k + 1)], dtype=float)
    lower = np.array([[i, j, l] for i in range(k) for j in range(k) for l in range(k)])
    hexes = idx(lower[:, None, :] + HEX_CORNER_OFFSETS[None])
    return v, hexes, lower


def test_the_cell_of_a_one_cell_cavity_is_filled_and_nothing_else():
    v, hexes, lower = _grid(3)
    centre = np.flatnonzero(np.all(lower == 1, axis=1))[0]
    rest = np.delete(hexes, centre, axis=0)
    filled = _fill_cavities(v, rest)
    assert filled.shape == (1, 8)
    assert set(filled[0]) == set(hexes[centre])
    assert scaled_jacobians(v, filled).min() > 1 - 1e-12
    # and the mesh is then closed inside: only the grid's outer quads are boundary quads
    assert len(boundary_quads(np.concatenate([rest, filled]))[0]) == 6 * 9
    # with the full grid, or a lone hex, nothing is filled
    assert len(_fill_cavities(v, hexes)) == 0
    assert len(_fill_cavities(v, hexes[:1])) == 0


def test_the_fill_does_not_depend_on_the_neighbours_corner_order():
    v, hexes, lower = _grid(3)
    centre = np.flatnonzero(np.all(lower == 1, axis=1))[0]
    rest = np.delete(hexes, centre, axis=0)
    rng = np.random.default_rng(0)
    # the 24 rotations of a hex's VTK corner order, drawn per hex (orientation kept)
    x = np.array([1, 2, 3, 0, 5, 6, 7, 4])   # about the vertical axis
    y = np.array([3, 2, 6, 7, 0, 1, 5, 4])   # about a horizontal axis
    rots = [np.arange(8)]
    for _ in range(6):
        rots = np.unique(np.array([r[g] for r in rots for g in (np.arange(8), x, y)]), axis=0)
    assert len(rots) == 24
    shuffled = np.array([h[rots[rng.integers(24)]] for h in rest])
    assert scaled_jacobians(v, shuffled).min() > 1 - 1e-12
    filled = _fill_cavities(v, shuffled[rng.permutation(len(shuffled))])
    assert filled.shape == (1, 8) and set(filled[0]) == set(hexes[centre])
    assert scaled_jacobians(v, filled).min() > 1 - 1e-12


def test_a_cavity_of_two_cells_or_an_inverted_fill_is_left():
    v, hexes, lower = _grid(4)
    two = np.flatnonzero(np.all(lower == [1, 1, 1], axis=1) | np.all(lower == [2, 1, 1], axis=1))
    assert len(_fill_cavities(v, np.delete(hexes, two, axis=0))) == 0
    v3, hexes3, lower3 = _grid(3)
    centre = np.flatnonzero(np.all(lower3 == 1, axis=1))[0]
    folded = v3.copy()
    top = hexes3[centre, 6]
    folded[top] = v3[hexes3[centre, 0]] + 0.1  # the cavity's far corner pushed back past the near one
    assert len(_fill_cavities(folded, np.delete(hexes3, centre, axis=0))) == 0
