"""fins.zip_folded_quads: two copies of one boundary grid point (a fin: two boundary quads folded
onto each other, sharing three corners) are joined back into the grid; copies far apart, and the
corners of one hex, are not."""

import numpy as np

from solver_lib.hexmesh.fins import zip_folded_quads
from solver_lib.hexmesh.quality import boundary_quads, judge_validity, scaled_jacobians
from solver_lib.mesh.tetmesh import box_mesh
from tests.hex_grids import unit_grid, vertex_at

H = 0.25


def _split(offset):
    """The grid with its top-face vertex (0.5, 0.5, 1) copied for the hexes on the x > 0.5 side:
    the two faces at x = 0.5 under it become two pairs of boundary quads folded onto each other."""
    vertices, hexes = unit_grid()
    v = vertex_at(vertices, [0.5, 0.5, 1.0])
    copy = len(vertices)
    vertices = np.concatenate([vertices, vertices[v][None] + offset])
    right = vertices[hexes].mean(axis=1)[:, 0] > 0.5
    hexes = hexes.copy()
    hexes[right] = np.where(hexes[right] == v, copy, hexes[right])
    return vertices, hexes


def test_the_copies_of_a_fin_are_joined_back_into_the_grid():
    grid_v, grid_h = unit_grid()
    vertices, hexes = _split([0.01, 0.0, 0.0])
    domain = box_mesh(4)
    assert len(boundary_quads(hexes)[0]) == len(boundary_quads(grid_h)[0]) + 4  # two folded pairs
    out_v, out_h, joined, kept = zip_folded_quads(vertices, hexes, hex_size=H)
    assert joined == 1 and len(out_v) == len(grid_v) and np.array_equal(kept, np.arange(len(grid_v)))
    assert np.array_equal(out_h, grid_h)
    v = vertex_at(grid_v, [0.5, 0.5, 1.0])
    assert np.allclose(out_v[v], [0.505, 0.5, 1.0])  # the mean of the two copies
    assert np.array_equal(np.delete(out_v, v, axis=0), np.delete(grid_v, v, axis=0))
    assert len(boundary_quads(out_h)[0]) == len(boundary_quads(grid_h)[0])
    assert scaled_jacobians(out_v, out_h).min() > 0.9
    assert judge_validity(out_v, out_h, domain, hex_size=H).valid


def test_copies_far_apart_stay_and_a_grid_without_fins_is_unchanged():
    vertices, hexes = _split([0.0, 0.0, 2.0 * H])  # farther than the reach (1.6 h)
    out_v, out_h, joined, kept = zip_folded_quads(vertices, hexes, hex_size=H)
    assert joined == 0 and np.array_equal(out_v, vertices) and np.array_equal(out_h, hexes)
    grid_v, grid_h = unit_grid()
    out_v, out_h, joined, _ = zip_folded_quads(grid_v, grid_h, hex_size=H)
    assert joined == 0 and np.array_equal(out_v, grid_v) and np.array_equal(out_h, grid_h)


def test_two_corners_of_one_hex_are_never_joined():
    # a lone hex squashed so that two top corners nearly meet: no fold, nothing joined
    v, h = unit_grid(1)
    v = v.copy()
    v[h[0, 6]] = v[h[0, 7]] + [0.01, 0, 0]
    out_v, out_h, joined, _ = zip_folded_quads(v, h, hex_size=1.0)
    assert joined == 0 and np.array_equal(out_h, h)
