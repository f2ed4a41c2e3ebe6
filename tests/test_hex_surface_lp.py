"""surface_lp.lp_pull_quads: near-miss boundary quads (a crease along their diagonal, where the
least-squares pull stalls) come within the judge's tolerance; quads already within it, exact grids
and the quads of holes stay."""

import numpy as np
import pytest

from solver_lib.hexmesh.boundary_fit import pull_quads_to_surface
from solver_lib.hexmesh.quality import boundary_quads, judge_validity, quad_surface_distances
from solver_lib.hexmesh.quality import scaled_jacobians
from solver_lib.hexmesh.surface_lp import lp_pull_quads
from solver_lib.mesh.tetmesh import TetMesh, box_mesh
from tests.hex_grids import unit_grid, vertex_at

H = 0.25


def _roof(points, rise):
    """The unit cube with its top raised into a roof whose ridge runs along the diagonal x = y."""
    p = np.array(points, dtype=np.float64)
    p[:, 2] *= 1 + rise * (1 - np.abs(p[:, 0] - p[:, 1]))
    return p


def _distances(vertices, hexes, domain):
    return quad_surface_distances(vertices, boundary_quads(hexes)[0], domain.vertices, domain.boundary_faces) / H


@pytest.mark.parametrize("rise", [0.3, 0.4, 0.6])
def test_quads_folded_along_their_diagonal_come_within_the_tolerance(rise):
    box = box_mesh(4)
    domain = TetMesh.from_arrays(_roof(box.vertices, rise), box.tets)
    vertices, hexes = unit_grid()
    vertices = _roof(vertices, rise)  # corners on the roof; the quads the ridge crosses fold along a diagonal
    before = _distances(vertices, hexes, domain)
    assert before.max() > 0.1
    # the least-squares pull alone leaves them off (each quad's wish is averaged at shared corners)
    stalled = pull_quads_to_surface(vertices, hexes, domain, hex_size=H, programme=False)
    assert stalled[3] > 0
    out, moved = lp_pull_quads(stalled[0], hexes, domain, hex_size=H)
    after = _distances(out, hexes, domain)
    assert after.max() <= 0.1 and moved > 0
    assert judge_validity(out, hexes, domain, hex_size=H).valid
    assert scaled_jacobians(out, hexes).min() > 0.2
    # only corners of the quads that were off moved
    off = np.zeros(len(vertices), dtype=bool)
    quads = boundary_quads(hexes)[0]
    off[quads[_distances(stalled[0], hexes, domain) > 0.1].ravel()] = True
    assert np.array_equal(out[~off], stalled[0][~off])
    # and the whole pull, programme included, says so
    assert pull_quads_to_surface(vertices, hexes, domain, hex_size=H)[3] == 0


def test_an_exact_grid_and_quads_within_the_tolerance_do_not_move():
    domain = box_mesh(4)
    vertices, hexes = unit_grid()
    out, moved = lp_pull_quads(vertices, hexes, domain, hex_size=H)
    assert moved == 0 and np.array_equal(out, vertices)
    i = vertex_at(vertices, [1, 0.5, 1])
    vertices[i] += [-0.045, 0, 0]  # 0.09 h off: within the tolerance
    out, moved = lp_pull_quads(vertices, hexes, domain, hex_size=H)
    assert moved == 0 and np.array_equal(out, vertices)


def test_the_quads_of_a_hole_stay():
    domain = box_mesh(4)
    vertices, hexes = unit_grid()
    corner = np.flatnonzero(np.all(vertices[hexes].max(axis=1) == 1.0, axis=1))[0]
    hexes = np.delete(hexes, corner, axis=0)  # a missing corner cell: its inner quads lie 1 h off
    out, moved = lp_pull_quads(vertices, hexes, domain, hex_size=H)
    assert moved == 0 and np.array_equal(out, vertices)
