"""untangle_hexes with sliding surface vertices: a poor hex next to the surface is repaired by moving
its surface vertex along the surface, and every sliding vertex stays on it."""

import numpy as np

from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, scaled_jacobians
from solver_lib.hexmesh.untangle import boundary_quad_vertices, untangle_hexes


def _grid(k):
    """(k+1)^3 vertices of the unit cube's grid and its k^3 hexes in VTK order."""
    axis = np.linspace(0.0, 1.0, k + 1)
    vertices = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    cells = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    corners = cells[:, None, :] + HEX_CORNER_OFFSETS[None]
    hexes = (corners[..., 0] * (k + 1) + corners[..., 1]) * (k + 1) + corners[..., 2]
    return vertices, hexes


def test_a_surface_vertex_slides_along_the_surface_and_untangles_its_hexes():
    vertices, hexes = _grid(2)
    top = np.isclose(vertices[:, 2], 1.0)
    centre = np.flatnonzero(top & np.all(np.isclose(vertices[:, :2], 0.5), axis=1))[0]
    vertices[centre, :2] = (0.97, 0.97)  # pushed along the top face, almost onto the corner
    before = scaled_jacobians(vertices, hexes).min()
    assert before < 0.2
    fixed = boundary_quad_vertices(hexes, len(vertices))
    onto_top = lambda p: np.c_[p[:, :2], np.ones(len(p))]  # noqa: E731 - the top face's closest points

    stuck, moved, _ = untangle_hexes(vertices, hexes, fixed=fixed)
    assert moved == 0 and np.array_equal(stuck, vertices)  # without sliding nothing may move
    slid, moved, _ = untangle_hexes(vertices, hexes, fixed=fixed, slide=fixed & top, project=onto_top)
    assert moved >= 1
    assert np.all(slid[top, 2] == 1.0)  # sliding vertices stay on the surface
    assert np.array_equal(slid[fixed & ~top], vertices[fixed & ~top])  # the other fixed vertices stay
    assert scaled_jacobians(slid, hexes).min() > max(before, 0.2 - 1e-9)
