"""boundary_fit.pull_quads_to_surface: boundary quads a little off the surface (a rim vertex slid
off its crease onto a face, so the quads on the other face cut across the crease) come back onto
it; exact grids and the quads of holes stay."""

import numpy as np
import pytest

from solver_lib.hexmesh.boundary_fit import pull_quads_to_surface
from solver_lib.hexmesh.quality import boundary_quads, judge_validity, scaled_jacobians
from solver_lib.hexmesh.quality import quad_surface_distances
from solver_lib.mesh.tetmesh import box_mesh
from tests.hex_grids import unit_grid, vertex_at

H = 0.25


@pytest.fixture(scope="module")
def domain():
    return box_mesh(4)  # the unit cube


def _distances(vertices, hexes, domain):
    return quad_surface_distances(vertices, boundary_quads(hexes)[0], domain.vertices, domain.boundary_faces) / H


@pytest.mark.parametrize("where, shift", [([1, 0.5, 1], [-0.1, 0, 0]), ([1, 0.5, 1], [-0.2, 0, 0]),
                                          ([1, 0.5, 1], [-0.05, 0, -0.05]), ([1, 1, 1], [-0.08, -0.08, 0])])
def test_a_vertex_off_a_rim_or_corner_comes_back(domain, where, shift):
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, where)
    moved_in = vertices.copy()
    moved_in[i] += shift  # inside the cube, on its top face: the quads on the other face cut the rim
    before = _distances(moved_in, hexes, domain)
    assert before.max() > 0.1  # the judge's tolerance
    out, moved, off_before, off_after = pull_quads_to_surface(moved_in, hexes, domain, hex_size=H)
    after = _distances(out, hexes, domain)
    assert (off_before, off_after) == (int(np.count_nonzero(before > 0.1)), 0)
    assert after.max() < 0.5 * before.max() and moved >= 1
    assert judge_validity(out, hexes, domain, hex_size=H).valid
    assert scaled_jacobians(out, hexes).min() > scaled_jacobians(moved_in, hexes).min()
    # only corners of the quads that were off moved
    near = np.zeros(len(vertices), dtype=bool)
    quads = boundary_quads(hexes)[0]
    near[quads[before > 0.05].ravel()] = True
    assert np.array_equal(out[~near], moved_in[~near])


def test_an_exact_grid_does_not_move(domain):
    vertices, hexes = unit_grid()
    out, moved, off_before, off_after = pull_quads_to_surface(vertices, hexes, domain, hex_size=H)
    assert (moved, off_before, off_after) == (0, 0, 0) and np.array_equal(out, vertices)


def test_the_quads_of_a_hole_stay(domain):
    vertices, hexes = unit_grid()
    corner = np.flatnonzero(np.all(vertices[hexes].max(axis=1) == 1.0, axis=1))[0]
    hexes = np.delete(hexes, corner, axis=0)  # a missing corner cell: its inner quads lie 1 h off
    out, moved, off_before, off_after = pull_quads_to_surface(vertices, hexes, domain, hex_size=H)
    assert moved == 0 and off_before == off_after == 3


def test_quads_within_the_tolerance_stay(domain):
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, [1, 0.5, 1])
    vertices[i] += [-0.045, 0, 0]  # the x = 1 quads' edge midpoints 0.09 h off: a pass, if not an exact one
    assert 0.05 < _distances(vertices, hexes, domain).max() <= 0.1
    out, moved, off_before, off_after = pull_quads_to_surface(vertices, hexes, domain, hex_size=H)
    assert (moved, off_before, off_after) == (0, 0, 0) and np.array_equal(out, vertices)
