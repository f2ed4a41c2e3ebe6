"""refill.fill_lost_cells: a lost cell at the boundary (one corner unknown, a notch whose quads
face into the domain) is put back with its known corners and the vertex its neighbours' quads
name; nothing else is added."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import judge_validity, scaled_jacobians
from solver_lib.hexmesh.refill import fill_lost_cells
from solver_lib.mesh.tetmesh import box_mesh
from tests.hex_grids import grid_cells, unit_grid


@pytest.mark.parametrize("cell, slot", [((3, 1, 3), 0), ((3, 1, 3), 6), ((3, 3, 3), 2), ((1, 1, 3), 5), ((1, 2, 2), 3)])
def test_a_lost_cell_with_one_corner_unknown_is_put_back(cell, slot):
    vertices, hexes = unit_grid()
    cells = grid_cells(4)
    i = np.flatnonzero(np.all(cells == cell, axis=1))[0]
    rest = np.delete(hexes, i, axis=0)
    lost = hexes[i].copy()
    lost[slot] = -1  # that corner's walk was blocked and no other walk found it
    filled = fill_lost_cells(vertices, rest, lost[None])
    assert np.array_equal(filled, hexes[i][None])  # the same cell, in its own corner order
    whole = np.concatenate([rest, filled])
    assert scaled_jacobians(vertices, whole).min() > 1 - 1e-12
    assert judge_validity(vertices, whole, box_mesh(4), hex_size=0.25).valid


def test_nothing_is_filled_where_the_corners_are_not_known_or_the_cell_is_there():
    vertices, hexes = unit_grid()
    cells = grid_cells(4)
    i = np.flatnonzero(np.all(cells == (3, 1, 3), axis=1))[0]
    rest = np.delete(hexes, i, axis=0)
    two = hexes[i].copy()
    two[[0, 6]] = -1  # two corners unknown
    assert len(fill_lost_cells(vertices, rest, two[None])) == 0
    one = hexes[i].copy()
    one[0] = -1
    assert len(fill_lost_cells(vertices, hexes, one[None])) == 0  # the cell is there already
    # a lone corner cell of the grid whose neighbours are gone: no quad names the missing corner
    corner = np.flatnonzero(np.all(cells == (3, 3, 3), axis=1))[0]
    lone = hexes[corner].copy()
    lone[6] = -1
    far = np.flatnonzero(np.all(cells <= 1, axis=1))
    assert len(fill_lost_cells(vertices, hexes[far], lone[None])) == 0
    assert len(fill_lost_cells(vertices, rest, np.zeros((0, 8), dtype=np.int64))) == 0


def test_an_inverted_cell_is_not_put_back():
    vertices, hexes = unit_grid()
    cells = grid_cells(4)
    i = np.flatnonzero(np.all(cells == (3, 1, 3), axis=1))[0]
    rest = np.delete(hexes, i, axis=0)
    lost = hexes[i][[4, 5, 6, 7, 0, 1, 2, 3]].copy()  # top and bottom swapped: inside out
    lost[0] = -1
    assert len(fill_lost_cells(vertices, rest, lost[None])) == 0
