"""Corners extrapolated beyond the surface from a nearly flat tet (:mod:`solver_lib.hexmesh.extract`).

HexMe s16u_torus (fifth round): one corner whose walk left the domain through a tet the map
squashes to a smallest singular value of 1.5e-3 (det > DET_TOL, so "positive") was placed by that
tet's affine map at barycentric coordinates of about -360: 229 h off the surface, its hexes 72 h^3
each, coverage 1.011. part:cylinder_fillet the same, 6.2 h. The affine extrapolation amplifies
the corner's parameter offset by 1 / (the tet's smallest singular value), so it must be bounded.
"""

import numpy as np
import pytest

from solver_lib.hexmesh.extract import extract_hexes
from solver_lib.hexmesh.quality import hex_volumes, surface_distances
from solver_lib.mesh.tetmesh import TetMesh

#: the reach of an extrapolated corner from the point its walk left the domain, in h (a cell's
#: corner is at most sqrt(3) parameter units from any point of the cell)
REACH = 3.0


def flat_tet(delta):
    """One tet, h = 1, whose map squashes it to a slab 2 delta thick about u_z = 1/2 that holds
    cell centres at u_z = 1/2: their corners (u_z = 0 and 1) all lie beyond it."""
    world = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0], [1.0, 1.0, 1.0]])
    uv = np.array([[0.0, 0.0, 0.5 - delta], [3.0, 0.0, 0.5 - delta], [0.0, 3.0, 0.5 - delta],
                   [0.8, 0.8, 0.5 + delta]])
    mesh = TetMesh.from_arrays(world, np.array([[0, 1, 2, 3]]))
    F = len(mesh.faces)
    return mesh, uv[None], np.broadcast_to(np.eye(3), (F, 3, 3)).copy(), np.zeros((F, 3))


def test_the_flat_tet_holds_the_cell_centre_and_its_map_is_positive():
    # the premise of the test below: the cell is found, from a tet the extraction calls positive
    mesh, uv, R, t = flat_tet(1e-3)
    E = (uv[0, 1:] - uv[0, :1]).T
    assert np.linalg.det(E) > 1e-12
    ext = extract_hexes(mesh, uv, R, t, hex_size=1.0)
    # the slab holds the centres (1/2, 1/2, 1/2), (3/2, 1/2, 1/2) and (1/2, 3/2, 1/2); none of their
    # corners lies in it
    assert len(ext.hexes) == 3 and ext.extrapolated_vertices == len(ext.vertices) == 16


@pytest.mark.parametrize("delta", [1e-2, 1e-3, 1e-5])
def test_no_corner_is_extrapolated_farther_than_its_reach(delta):
    mesh, uv, R, t = flat_tet(delta)
    ext = extract_hexes(mesh, uv, R, t, hex_size=1.0)
    d = surface_distances(ext.vertices, mesh.vertices, mesh.boundary_faces)
    assert d.max() <= REACH
    # and no cell of more than a few h^3 from one tet of 1.5 h^3
    assert np.abs(hex_volumes(ext.vertices, ext.hexes)).max() <= REACH ** 3
