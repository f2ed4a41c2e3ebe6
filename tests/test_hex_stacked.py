"""fins.drop_stacked_hexes: of two hexes on one side of a quad that has three, the cap (more
boundary quads) goes; meshes without such a quad come back as they were."""

import numpy as np

from solver_lib.hexmesh.fins import drop_stacked_hexes
from solver_lib.hexmesh.quality import HEX_FACES, boundary_quads, scaled_jacobians

CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)


def _column():
    """Hexes A (z 0-1), B (z 1-2) and D (z 2-3) stacked, and a cap C on A's top face beside B
    (z 1-1.5): A's top quad has three hexes, B and C both above it."""
    vertices = np.concatenate([CUBE, CUBE[4:] + [0, 0, 1], CUBE[4:] + [0, 0, 2], CUBE[4:] + [0, 0, 0.5]])
    a, b = np.arange(8), np.r_[4:8, 8:12]
    d, c = np.r_[8:12, 12:16], np.r_[4:8, 16:20]
    return vertices, np.array([a, b, d, c])


def _crowded(hexes):
    return int(np.count_nonzero(np.unique(np.sort(hexes[:, HEX_FACES].reshape(-1, 4), axis=1), axis=0,
                                          return_counts=True)[1] > 2))


def test_the_cap_of_a_quad_of_three_hexes_goes():
    vertices, hexes = _column()
    assert _crowded(hexes) == 1 and scaled_jacobians(vertices, hexes).min() > 0
    V, H, dropped, kept = drop_stacked_hexes(vertices, hexes)
    assert dropped == 1 and _crowded(H) == 0 and len(H) == 3
    assert np.array_equal(kept, np.arange(16)) and np.array_equal(V, vertices[:16])  # C's top corners go
    assert np.array_equal(H, hexes[:3])  # A, B and D stay
    assert len(boundary_quads(H)[0]) == 14  # the column's surface


def test_a_mesh_without_a_quad_of_three_hexes_is_returned_as_it_is():
    vertices, hexes = _column()
    V, H, dropped, kept = drop_stacked_hexes(vertices, hexes[:3])
    assert dropped == 0 and np.array_equal(H, hexes[:3]) and np.array_equal(V, vertices)
    assert np.array_equal(kept, np.arange(len(vertices)))
