"""untangle_hexes with sliding surface vertices: a poor hex next to the surface is repaired by moving
its surface vertex along the surface, and every sliding vertex stays on it."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import scaled_jacobians
from solver_lib.hexmesh.untangle import boundary_quad_vertices, untangle_hexes
from tests.hex_grids import unit_grid, vertex_at


def test_a_surface_vertex_slides_along_the_surface_and_untangles_its_hexes():
    vertices, hexes = unit_grid(2)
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


#: the unit cube as 12 triangles (outward normals)
_BOX_V = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
_BOX_T = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def _onto_box(p):
    from solver_lib.hexmesh.closest import closest_points_on_triangles

    return closest_points_on_triangles(p, _BOX_V, _BOX_T)[0]


@pytest.mark.parametrize("shift", [0.2, 0.22, 0.24])
def test_a_vertex_on_a_rim_slides_without_taking_its_quads_off_the_surface(shift):
    from solver_lib.hexmesh.quality import boundary_quads
    from solver_lib.hexmesh.quality import quad_surface_distances

    vertices, hexes = unit_grid(4)
    h = 0.25
    rim = vertex_at(vertices, [1.0, 0.5, 1.0])
    vertices[rim, 1] += shift  # along the rim x = z = 1, towards its neighbour
    fixed = boundary_quad_vertices(hexes, len(vertices))
    quads = boundary_quads(hexes)[0]
    assert quad_surface_distances(vertices, quads, _BOX_V, _BOX_T).max() == 0
    before = scaled_jacobians(vertices, hexes).min()
    # the neighbours' mean lies inside, off the rim: projected onto one face, the rim's quads cut
    # across the crease by more than the judge's 0.1 h
    free, _, _ = untangle_hexes(vertices, hexes, fixed=fixed, slide=fixed, project=_onto_box, target=0.9)
    assert quad_surface_distances(free, quads, _BOX_V, _BOX_T).max() > 0.1 * h
    kept, moved, _ = untangle_hexes(vertices, hexes, fixed=fixed, slide=fixed, project=_onto_box, target=0.9,
                                    surface=(_BOX_V, _BOX_T), tolerance=0.1 * h)
    assert moved >= 1
    assert quad_surface_distances(kept, quads, _BOX_V, _BOX_T).max() <= 0.1 * h
    assert scaled_jacobians(kept, hexes).min() > before


def test_surface_and_tolerance_go_together():
    vertices, hexes = unit_grid(2)
    with pytest.raises(ValueError, match="together"):
        untangle_hexes(vertices, hexes, surface=(_BOX_V, _BOX_T))


def test_a_free_vertex_on_a_boundary_quad_keeps_its_quads_on_the_surface():
    from solver_lib.hexmesh.quality import boundary_quads
    from solver_lib.hexmesh.quality import quad_surface_distances

    vertices, hexes = unit_grid(4)
    h = 0.25
    v = vertex_at(vertices, [0.5, 0.5, 1.0])
    # a fitted corner a little below the top face (so not on the surface: a free vertex) and
    # pushed along it towards its neighbour: its neighbours' mean lies 0.2 h below the face
    vertices[v] += [0.2, 0.0, -0.001]
    fixed = boundary_quad_vertices(hexes, len(vertices))
    fixed[v] = False
    quads = boundary_quads(hexes)[0]
    assert quad_surface_distances(vertices, quads, _BOX_V, _BOX_T).max() <= 0.01 * h
    before = scaled_jacobians(vertices, hexes).min()
    free, _, _ = untangle_hexes(vertices, hexes, fixed=fixed, target=0.9)
    assert quad_surface_distances(free, quads, _BOX_V, _BOX_T).max() > 0.1 * h
    kept, moved, _ = untangle_hexes(vertices, hexes, fixed=fixed, target=0.9, surface=(_BOX_V, _BOX_T),
                                    tolerance=0.1 * h)
    assert moved >= 1 and kept[v, 2] < vertices[v, 2]  # it moves, less far
    assert quad_surface_distances(kept, quads, _BOX_V, _BOX_T).max() <= 0.1 * h
    assert scaled_jacobians(kept, hexes).min() > before
