"""boundary_fit.straddle_surface: boundary quads on a curved surface straddle it instead of lying
inscribed; on planes nothing moves."""

import numpy as np
import pytest

from solver_lib.hexmesh.boundary_fit import straddle_surface
from solver_lib.hexmesh.closest import closest_points_on_triangles
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, judge_validity, scaled_jacobians
from solver_lib.mesh.generation import ball_mesh
from solver_lib.mesh.tetmesh import box_mesh


def _grid(n, lo=0.0, hi=1.0):
    """Vertices ((n+1)^3, 3) and hexes (n^3, 8) VTK order of the n^3 grid of [lo, hi]^3."""
    idx = np.stack(np.meshgrid(*[np.arange(n + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    corners = cells[:, None, :] + HEX_CORNER_OFFSETS[None]
    hexes = (corners[..., 0] * (n + 1) + corners[..., 1]) * (n + 1) + corners[..., 2]
    return lo + (hi - lo) * idx / n, hexes


@pytest.fixture(scope="module")
def ball_case():
    """A 6^3 hex grid of [-1, 1]^3 mapped onto the ball as ball_mesh maps its cube, its boundary
    vertices on the tet surface of a finer ball: quads inscribed in the surface."""
    domain = ball_mesh(16)
    cube, hexes = _grid(6, -1.0, 1.0)
    inf, two = np.abs(cube).max(axis=1), np.linalg.norm(cube, axis=1)
    scale = np.ones(len(cube))
    scale[two > 0] = (inf[two > 0] / two[two > 0]) ** inf[two > 0]
    vertices = cube * scale[:, None]
    on_boundary = inf == 1.0
    vertices[on_boundary] = closest_points_on_triangles(vertices[on_boundary], domain.vertices,
                                                        domain.boundary_faces)[0]
    return domain, vertices, hexes, 2.0 / 6


def test_quads_inscribed_in_a_ball_come_to_straddle_it(ball_case):
    domain, vertices, hexes, h = ball_case
    before = judge_validity(vertices, hexes, domain, hex_size=h)
    moved_vertices, moved, max_move = straddle_surface(vertices, hexes, domain, hex_size=h)
    after = judge_validity(moved_vertices, hexes, domain, hex_size=h)
    assert before.coverage < 0.985  # inscribed: the middles of the quads lie inside
    assert moved > 0 and 0 < max_move <= 0.1 + 1e-12
    assert abs(after.coverage - 1) < 0.5 * abs(before.coverage - 1)
    assert after.max_boundary_distance < before.max_boundary_distance
    assert scaled_jacobians(moved_vertices, hexes).min() > 0
    # only boundary vertices move, and along the outward direction
    shift = moved_vertices - vertices
    interior = np.abs(_grid(6, -1.0, 1.0)[0]).max(axis=1) < 1.0
    assert np.all(shift[interior] == 0)
    outward = np.einsum("ij,ij->i", shift[~interior], vertices[~interior])
    assert np.all(outward >= -1e-12)


def test_quads_on_planes_do_not_move():
    domain = box_mesh(4)
    vertices, hexes = _grid(4)
    moved_vertices, moved, max_move = straddle_surface(vertices, hexes, domain, hex_size=0.25)
    assert moved == 0 and max_move == 0.0
    np.testing.assert_array_equal(moved_vertices, vertices)


def test_a_move_that_would_fold_a_hex_is_undone(ball_case):
    domain, vertices, hexes, h = ball_case
    # with a keep_quality above every hex's quality, every move that lowers a hex's SJ is undone
    sj_before = scaled_jacobians(vertices, hexes).min(axis=1)
    moved_vertices, _, _ = straddle_surface(vertices, hexes, domain, hex_size=h, keep_quality=2.0)
    sj_after = scaled_jacobians(moved_vertices, hexes).min(axis=1)
    assert np.all(sj_after >= sj_before - 1e-12)
