"""The transition-prism class: the two faces of an acute crease hold different map axes.

HexMe's transition prism meets its bottom along acute creases (15-50 degrees); with each face
holding the coordinate of the frame axis nearest its normal, both faces of such a crease hold the
same one, the map cannot open the wedge between them and collapses (no hex cell).
:mod:`solver_lib.hexmesh.crease_axes` gives one of them another axis, or frees it.
"""

import numpy as np
import pytest

from solver_lib.hexmesh import hex_mesh
from solver_lib.hexmesh import parametrization
from solver_lib.hexmesh.crease_axes import boundary_axes
from solver_lib.mesh.tetmesh import TetMesh, box_mesh
from test_hex_validity import _nearest_axes, _wedge  # the truncated wedge, the former boundary rule


def _triangle_prism(n=(8, 8, 3)):
    """The cross-section triangle apex (0, 0), bottom corners (1, -+3.73), extruded to z in [0, 2],
    as the bilinear image of a box: its corners go to the apex, the two bottom corners and a point
    by the middle of the left side (pushed out by 0.05 so no tet is flat there)."""
    b = box_mesh(n)
    s, t, z = b.vertices.T
    apex, right, left = np.array([0.0, 0.0]), np.array([1.0, -3.73]), np.array([1.0, 3.73])
    out = np.array([-3.73, 1.0]) / np.hypot(3.73, 1.0)
    mid = 0.5 * (apex + left) + 0.05 * out
    p = ((1 - s) * (1 - t))[:, None] * apex + (s * (1 - t))[:, None] * right + (s * t)[:, None] * left + \
        ((1 - s) * t)[:, None] * mid
    return TetMesh.from_arrays(np.column_stack([p, 2 * z]), b.tets)


def _constant_frames(mesh):
    return np.broadcast_to(np.eye(3), (mesh.n_vertices, 3, 3))


def _sharp_pairs(mesh, axis, free):
    """(same axis, total) counts over boundary edges between two constrained faces whose interior
    dihedral is below 135 degrees."""
    _, pair = mesh.boundary_edge_faces
    pair = pair[pair[:, 1] >= 0]
    n = mesh.boundary_face_normals
    sharp = np.einsum("ij,ij->i", n[pair[:, 0]], n[pair[:, 1]]) < np.cos(np.radians(45))
    both = ~free[pair[:, 0]] & ~free[pair[:, 1]]
    same = axis[pair[:, 0]] == axis[pair[:, 1]]
    return int(np.count_nonzero(sharp & both & same)), int(np.count_nonzero(sharp & both))


def test_box_keeps_the_nearest_axes():
    box = box_mesh(3)
    k = len(box.boundary_faces)
    frames = np.broadcast_to(np.eye(3), (k, 3, 3))
    axis, free = boundary_axes(box, np.arange(k), frames, hex_size=0.25)
    assert np.array_equal(axis, np.argmax(np.abs(box.boundary_face_normals), axis=1)) and not free.any()


def test_acute_wedge_gets_different_axes_on_both_faces_of_each_crease():
    wedge = _wedge()
    k = len(wedge.boundary_faces)
    n = wedge.boundary_face_normals
    frames = np.broadcast_to(np.eye(3), (k, 3, 3))
    nearest, _ = _nearest_axes(wedge, np.arange(k), frames)
    assert _sharp_pairs(wedge, nearest, np.zeros(k, bool))[0] > 0  # the old rule: one axis on both faces
    axis, free = boundary_axes(wedge, np.arange(k), frames, hex_size=0.25)
    assert not free.any()
    same, total = _sharp_pairs(wedge, axis, free)
    assert total > 0 and same == 0
    sides = np.abs(n[:, 1]) > 0.2
    assert np.all(axis[sides] == 1)  # the sides hold y: the cheaper of the two faces to turn
    assert np.array_equal(axis[~sides], nearest[~sides])  # bottom, top and ends keep theirs


def test_acute_wedge_gives_a_valid_hex_mesh(monkeypatch):
    """The fixed behaviour on the constructed wedge: a valid mesh filling it; with the former
    nearest-axis rule the map collapses and gives no cell."""
    wedge = _wedge()
    result = hex_mesh(wedge, _constant_frames(wedge), hex_size=0.25)
    v = result.report.validity
    assert v.valid and v.coverage == pytest.approx(1.0, abs=1e-6) and v.min_scaled_jacobian > 0.2
    monkeypatch.setattr(parametrization, "boundary_axes", _nearest_axes)
    old = hex_mesh(wedge, _constant_frames(wedge), hex_size=0.25)
    assert len(old.hexes) == 0 and old.report.validity.criterion == "cells"


def test_triangle_with_no_separating_axes_frees_a_face_instead_of_collapsing():
    """A thin triangular prism (bottom x = 1, sides meeting at an apex line x = 0, 15 deg at the
    bottom creases): bottom and sides cannot all hold different axes of the cross-section, and
    sides holding the same axis with their normals on opposite sides of it fold at the apex. The
    faces that would clash lose their planes; the map keeps its rank."""
    tri = _triangle_prism()
    k = len(tri.boundary_faces)
    frames = np.broadcast_to(np.eye(3), (k, 3, 3))
    axis, free = boundary_axes(tri, np.arange(k), frames, hex_size=0.25)
    assert free.any() and _sharp_pairs(tri, axis, free)[0] == 0
    result = hex_mesh(tri, _constant_frames(tri), hex_size=0.25)
    assert result.report["parametrization"].flipped_tets < 0.05 * tri.n_tets
    v = result.report.validity
    assert len(result.hexes) > 0 and v.coverage > 0.9
    assert v.min_scaled_jacobian > -1e-9  # degenerate corners where the freed side bends, none inverted


def test_axes_do_not_depend_on_the_world_orientation():
    """Rotating the wedge and its frames together gives every face the same axis (the rule reads
    world directions only through the frames and normals)."""
    from scipy.spatial.transform import Rotation

    wedge = _wedge()
    R = Rotation.from_rotvec([0.3, -0.7, 0.5]).as_matrix()
    turned = TetMesh.from_arrays(wedge.vertices @ R.T, wedge.tets)
    k = len(wedge.boundary_faces)
    axis, free = boundary_axes(wedge, np.arange(k), np.broadcast_to(np.eye(3), (k, 3, 3)), hex_size=0.25)
    axis_r, free_r = boundary_axes(turned, np.arange(k), np.broadcast_to(R, (k, 3, 3)), hex_size=0.25)
    assert np.array_equal(axis, axis_r) and np.array_equal(free, free_r)


@pytest.mark.parametrize("folded", ["with", "without"])
def test_the_crease_rule_is_kept_only_where_its_map_folds_no_more(monkeypatch, folded):
    # a box whose boundary axes one side of the choice spoils (the faces of x hold y and those of
    # y hold x, a mirror the map can only meet by folding): build_problem keeps the axes whose
    # continuous map flips fewer tets, and says so
    from solver_lib.hexmesh import mesher

    box = box_mesh(3)
    run = mesher._Run(box, _constant_frames(box), hex_size=1 / 3, batch_fraction=0.5, straighten=True,
                      align=True, free_singular_ends=True, untangle=True)
    for name in ("frames", "cut"):
        mesher.STAGES[name].run(run)
    true_axes = parametrization.boundary_axes

    def spoilt(mesh, faces, frames, *, hex_size, min_alignment):
        axis, free = true_axes(mesh, faces, frames, hex_size=hex_size, min_alignment=min_alignment)
        if (min_alignment > 0) == (folded == "with"):
            axis = np.array([1, 0, 2])[axis]
        return axis, free

    monkeypatch.setattr(parametrization, "boundary_axes", spoilt)
    P = parametrization.build_problem(box, run.combed, run.cut, hex_size=1 / 3)
    rule = P.crease_rule
    assert rule["faces"] > 0 and rule["kept"] == (folded == "without")
    assert min(rule["flipped_with"], rule["flipped_without"]) == 0 < max(rule["flipped_with"], rule["flipped_without"])
    x = P.solve().x
    assert np.count_nonzero(np.linalg.det(P.jacobians(x)) <= 0) == 0
    monkeypatch.setattr(parametrization, "boundary_axes", true_axes)
    plain = parametrization.build_problem(box, run.combed, run.cut, hex_size=1 / 3)
    assert plain.crease_rule is None  # the rule changes no axis of a box: one problem, no solve
    assert (P.C != plain.C).nnz == 0 and np.array_equal(P.d, plain.d)
