import re
from pathlib import Path

import numpy as np
import pytest

from solver_lib.mesh.io import read_medit
from solver_lib.mesh.tetmesh import (LOCAL_EDGES, LOCAL_FACES, TetMesh, box_mesh, flat_tets, min_dihedral_angles_deg)

SPHERE = Path(__file__).parent / "data" / "arff" / "sphere_r0.17.mesh"

UNIT_TET = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])


@pytest.fixture(scope="module")
def sphere():
    return TetMesh.from_arrays(*read_medit(SPHERE))


def test_single_tet_boundary_is_its_four_faces():
    mesh = TetMesh.from_arrays(UNIT_TET, [[0, 1, 2, 3]])
    assert len(mesh.faces) == 4 and len(mesh.edges) == 6
    assert np.all(mesh.face_tets[:, 1] == -1)
    expected = {tuple(sorted(f)) for f in mesh.tets[0][LOCAL_FACES]}
    assert {tuple(sorted(f)) for f in mesh.boundary_faces} == expected
    assert mesh.boundary_vertices.all()
    assert mesh.volumes[0] == pytest.approx(1 / 6)
    # Outward: each face normal points away from the opposite vertex.
    p = mesh.vertices[mesh.boundary_faces]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    opposite = [np.setdiff1d(mesh.tets[0], f)[0] for f in mesh.boundary_faces]
    assert np.all(np.einsum("ij,ij->i", normal, p[:, 0] - mesh.vertices[opposite]) > 0)


def test_inverted_tet_fixed_by_swap():
    vertices = np.vstack([UNIT_TET, [1.0, 1, 1]])
    mesh = TetMesh.from_arrays(vertices, [[0, 2, 1, 3], [1, 2, 3, 4]])
    assert mesh.n_flipped == 1
    p = mesh.vertices[mesh.tets]
    det = np.linalg.det(np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=1))
    assert np.all(det > 0)
    assert [sorted(t) for t in mesh.tets] == [[0, 1, 2, 3], [1, 2, 3, 4]]
    assert mesh.volumes == pytest.approx([1 / 6, 1 / 3])


def test_unreferenced_vertices_dropped_with_vertex_map():
    extra = np.vstack([[9.0, 9, 9], UNIT_TET[:2], [5.0, 5, 5], UNIT_TET[2:], [7.0, 7, 7]])
    mesh = TetMesh.from_arrays(extra, [[1, 2, 4, 5]])
    np.testing.assert_array_equal(mesh.vertex_map, [1, 2, 4, 5])
    np.testing.assert_array_equal(mesh.vertices, extra[mesh.vertex_map])
    np.testing.assert_array_equal(extra[mesh.vertex_map[mesh.tets]], mesh.vertices[mesh.tets])
    assert mesh.n_vertices == 4


@pytest.mark.parametrize(
    "vertices, tets, message",
    [
        (np.vstack([UNIT_TET[:3], [np.nan, 0, 1]]), [[0, 1, 2, 3]], "NaN or infinite"),
        (np.vstack([UNIT_TET[:3], [np.inf, 0, 1]]), [[0, 1, 2, 3]], "NaN or infinite"),
        (UNIT_TET[:, :2], [[0, 1, 2, 3]], "shape"),
        (UNIT_TET, [[0, 1, 2]], "shape (m, 4)"),
        (UNIT_TET, [[0, 1, 2, 3.5]], "integer indices; 1 entries"),
        (UNIT_TET, [["a", "b", "c", "d"]], "integer array"),
        (UNIT_TET, [[0, 1, 2, 4], [0, 1, 2, -1]], "2 vertex indices outside [0, 4)"),
        (UNIT_TET, np.zeros((0, 4), int), "no tetrahedra"),
        (UNIT_TET, [[0, 1, 1, 3], [0, 1, 2, 3]], "1 tets repeat a vertex"),
        (np.vstack([UNIT_TET, [0.5, 0.5, 0]]), [[0, 1, 2, 3], [0, 1, 2, 4]], "1 of 2 tets are flat (volume <= 1e-12 x longest edge^3)"),
    ],
)
def test_bad_input_messages(vertices, tets, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        TetMesh.from_arrays(vertices, tets)


def test_face_shared_by_three_tets_rejected():
    vertices = np.vstack([UNIT_TET, [0.2, 0.2, 2.0], [0.1, 0.3, 3.0]])
    with pytest.raises(ValueError, match="1 faces are shared by more than two tets"):
        TetMesh.from_arrays(vertices, [[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 5]])


def test_float_integral_indices_accepted():
    mesh = TetMesh.from_arrays(UNIT_TET, np.array([[0.0, 1.0, 2.0, 3.0]]))
    assert mesh.tets.dtype == np.int64


def test_faces_edges_consistent_on_sphere(sphere):
    mesh = sphere
    n, m = mesh.n_vertices, mesh.n_tets
    f, e = len(mesh.faces), len(mesh.edges)
    assert n - e + f - m == 1  # Euler characteristic of a ball
    assert 2 * f - len(mesh.boundary_faces) == 4 * m
    # tet_faces / face_tets agree
    t = mesh.face_tets[:, 0]
    assert np.all(np.any(mesh.tet_faces[t] == np.arange(f)[:, None], axis=1))
    inner = mesh.face_tets[:, 1] >= 0
    assert np.all(np.any(mesh.tet_faces[mesh.face_tets[inner, 1]] == np.flatnonzero(inner)[:, None], axis=1))
    np.testing.assert_array_equal(np.sort(mesh.edges[mesh.tet_edges[:, 0]], axis=1), np.sort(mesh.tets[:, :2], axis=1))
    # The closed boundary surface: every boundary edge is used once in each direction.
    bf = mesh.boundary_faces
    half = bf[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    assert {tuple(h) for h in half} == {tuple(h) for h in half[:, ::-1]}


def test_sphere_normals_point_outward(sphere):
    mesh = sphere
    b = mesh.boundary_vertices
    x = mesh.vertices
    assert b.sum() == 352 and mesh.n_vertices == 790
    nrm = mesh.vertex_normals
    np.testing.assert_allclose(np.linalg.norm(nrm[b], axis=1), 1.0)
    assert np.all(nrm[~b] == 0)
    radial = x[b] / np.linalg.norm(x[b], axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", nrm[b], radial) > 0.97)
    # Divergence theorem on the oriented boundary: (1/3) sum centroid . area_normal = volume.
    p = x[mesh.boundary_faces]
    flux = np.einsum("ij,ij->", p.mean(1), np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) / 2) / 3
    assert flux == pytest.approx(mesh.total_volume, rel=1e-12)
    assert mesh.bbox_diagonal == pytest.approx(2 * np.sqrt(3), rel=0.05)


def test_sphere_has_no_creases(sphere):
    assert len(sphere.crease_edges()) == 0
    constrained, directions = sphere.alignment(crease_mode="tangent")
    np.testing.assert_array_equal(constrained, sphere.boundary_vertices)
    np.testing.assert_array_equal(directions, sphere.vertex_normals)


def test_two_components_are_fine():
    cube = box_mesh(1)
    v, t = cube.vertices, cube.tets
    mesh = TetMesh.from_arrays(np.vstack([v, v + [3.0, 0, 0]]), np.vstack([t, t + len(v)]))
    assert mesh.connected_components[0] == 2
    assert mesh.total_volume == pytest.approx(2.0)
    assert len(mesh.boundary_faces) == 24


def test_single_cube_creases_and_corners():
    mesh = box_mesh(1)
    assert len(mesh.boundary_faces) == 12
    creases = mesh.crease_edges()
    assert len(creases) == 12
    d = np.abs(mesh.vertices[creases[:, 1]] - mesh.vertices[creases[:, 0]])
    assert np.all(np.sort(d, axis=1) == [0, 0, 1])  # exactly the cube edges, not face diagonals
    for mode in ("exclude", "tangent"):
        constrained, directions = mesh.alignment(crease_mode=mode)
        assert not constrained.any()  # all 8 vertices are corners
        assert np.all(directions == 0)
    constrained, directions = mesh.alignment(crease_mode="none")
    assert constrained.all()
    # Area-weighted normals at a corner lie strictly inside its outward octant.
    np.testing.assert_array_equal(np.sign(directions), np.sign(mesh.vertices - 0.5))


@pytest.fixture(scope="module")
def cube3():
    return box_mesh(3)


def _classify(x):
    """Number of coordinates of each vertex on the cube's faces {0, 1}: 3 corner, 2 edge, 1 face."""
    return np.count_nonzero(np.isclose(x, 0) | np.isclose(x, 1), axis=1)


def test_cube_grid_crease_alignment(cube3):
    mesh = cube3
    x = mesh.vertices
    kind = _classify(x)
    creases = mesh.crease_edges(angle_deg=45)
    assert len(creases) == 12 * 3
    assert np.all(_classify(x[creases[:, 0]]) >= 2) and np.all(_classify(x[creases[:, 1]]) >= 2)
    # The threshold matters: nothing is sharper than 90 degrees, everything else is flat.
    assert len(mesh.crease_edges(angle_deg=89.0)) == 36 and len(mesh.crease_edges(angle_deg=91.0)) == 0

    constrained, directions = mesh.alignment(crease_mode="exclude")
    np.testing.assert_array_equal(constrained, kind == 1)
    face = kind == 1
    # Face interiors: normal = the face's axis, pointing out.
    outward = np.where(np.isclose(x, 1), 1.0, 0.0) - np.where(np.isclose(x, 0), 1.0, 0.0)
    np.testing.assert_allclose(directions[face], outward[face], atol=1e-12)
    assert np.all(directions[~constrained] == 0)

    constrained, directions = mesh.alignment(crease_mode="tangent")
    edge = kind == 2
    np.testing.assert_array_equal(constrained, face | edge)
    assert edge.sum() == 12 * 2
    # Crease tangent is parallel to the cube edge: the one axis along which the vertex is not on a face.
    on_face = np.isclose(x, 0) | np.isclose(x, 1)
    np.testing.assert_allclose(np.abs(directions[edge]), (~on_face[edge]).astype(float), atol=1e-12)
    assert not constrained[kind == 3].any()


def test_crease_angle_validated(cube3):
    with pytest.raises(ValueError, match="crease angle"):
        cube3.crease_edges(angle_deg=200)
    with pytest.raises(ValueError, match="crease_mode"):
        cube3.alignment(crease_mode="snap")


def test_repr(sphere):
    assert repr(sphere) == "TetMesh(790 vertices, 3654 tets, 700 boundary faces, volume 4.112)"


def test_arrays_read_only(sphere):
    with pytest.raises(ValueError):
        sphere.vertices[0, 0] = 1.0


def test_box_mesh():
    mesh = box_mesh((2, 3, 1), lower=(-1, 0, 0), upper=(1, 3, 0.5))
    assert mesh.n_vertices == 3 * 4 * 2 and mesh.n_tets == 6 * 6
    assert mesh.total_volume == pytest.approx(3.0)
    np.testing.assert_allclose(mesh.vertices.min(0), [-1, 0, 0])
    np.testing.assert_allclose(mesh.vertices.max(0), [1, 3, 0.5])
    # Conforming: the boundary is closed and is exactly the 6 faces' cells split in two.
    assert len(mesh.boundary_faces) == 2 * 2 * (2 * 3 + 2 * 1 + 3 * 1)
    with pytest.raises(ValueError, match="divisions"):
        box_mesh(0)


def _dihedral_reference(p):
    """Smallest dihedral angle of one tet (4, 3), edge by edge: the angle between the other two
    corners seen along the edge (projected onto the plane normal to it)."""
    angles = []
    for a, b in LOCAL_EDGES:
        c, d = [k for k in range(4) if k not in (a, b)]
        axis = (p[b] - p[a]) / np.linalg.norm(p[b] - p[a])
        u, v = (p[k] - p[a] for k in (c, d))
        u, v = u - (u @ axis) * axis, v - (v @ axis) * axis
        angles.append(np.degrees(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))))
    return min(angles)


def test_min_dihedral_angles_against_reference():
    rng = np.random.default_rng(4)
    p = rng.normal(size=(50, 4, 3))
    vertices, tets = p.reshape(-1, 3), np.arange(200).reshape(-1, 4)
    fast = min_dihedral_angles_deg(vertices, tets)
    np.testing.assert_allclose(fast, [_dihedral_reference(q) for q in p], atol=1e-9)
    corner = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    assert min_dihedral_angles_deg(corner, [[0, 1, 2, 3]])[0] == pytest.approx(np.degrees(np.arccos(1 / np.sqrt(3))))
    regular = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    assert min_dihedral_angles_deg(regular, [[0, 2, 1, 3]])[0] == pytest.approx(np.degrees(np.arccos(1 / 3)))


def test_flat_tets_judged_by_own_size():
    tiny = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 1e-8
    assert not flat_tets(tiny, [[0, 1, 2, 3]])[0]  # small, but a perfectly good tet
    flat = tiny.copy()
    flat[3] = [3e-9, 3e-9, 1e-21]
    assert flat_tets(flat, [[0, 1, 2, 3]])[0]


def test_similar_copy_shares_connectivity():
    mesh = box_mesh((2, 1, 1))
    copy = mesh.similar(4.0, (1.0, 0.0, -2.0))
    np.testing.assert_allclose(copy.vertices, (mesh.vertices - [1, 0, -2]) * 4)
    np.testing.assert_allclose(copy.volumes, mesh.volumes * 64)
    assert copy.faces is mesh.faces and copy.tets is mesh.tets
    np.testing.assert_allclose(copy.vertex_normals, mesh.vertex_normals)
    np.testing.assert_array_equal(copy.crease_edges(), mesh.crease_edges())
    with pytest.raises(ValueError, match="scale must be positive"):
        mesh.similar(0.0)


def test_topology_of_raw_arrays_is_the_meshs(sphere):
    from solver_lib.mesh import topology

    T = np.array(sphere.tets)
    faces, face_tets, tet_faces = topology.face_topology(T, sphere.n_vertices)
    np.testing.assert_array_equal(faces, sphere.faces)
    np.testing.assert_array_equal(face_tets, sphere.face_tets)
    np.testing.assert_array_equal(tet_faces, sphere.tet_faces)
    edges, tet_edges = topology.edge_topology(T, sphere.n_vertices)
    np.testing.assert_array_equal(edges, sphere.edges)
    np.testing.assert_array_equal(tet_edges, sphere.tet_edges)
    # the faces' edges are the tets' edges, and each face's ids name its own three edges
    face_edges_, face_edge_ids = topology.face_edge_topology(faces, sphere.n_vertices)
    np.testing.assert_array_equal(face_edges_, edges)
    np.testing.assert_array_equal(face_edge_ids, sphere.face_edges)
    np.testing.assert_array_equal(edges[face_edge_ids], faces[:, [[0, 1], [1, 2], [0, 2]]])
    # each unique edge once, against a slow set of vertex pairs
    pairs = {tuple(sorted((int(t[a]), int(t[b])))) for t in T for a, b in LOCAL_EDGES}
    slow = np.mean([np.linalg.norm(sphere.vertices[a] - sphere.vertices[b]) for a, b in pairs])
    assert topology.mean_edge_length(sphere.vertices, T) == pytest.approx(slow, rel=1e-12)
    assert sphere.mean_edge_length == topology.mean_edge_length(sphere.vertices, T)
    # the tet (not the mesh) is validated the same way as by TetMesh
    with pytest.raises(ValueError, match=re.escape("1 tets repeat a vertex")):
        topology.check_tets([[0, 1, 1, 2]], 3)


@pytest.mark.parametrize("rows", [
    np.random.default_rng(1).integers(0, 5, (200, 3)),  # many duplicates
    np.random.default_rng(2).integers(-3, 3, (50, 1)),  # negative values, one column
    np.random.default_rng(3).integers(0, 2 ** 30, (300, 4)),  # the partial key is re-ranked
    np.random.default_rng(4).integers(0, 3, (100, 8)).astype(np.int32),
    np.random.default_rng(5).integers(-2 ** 30, 2 ** 30, (500, 5)),
    np.random.default_rng(6).integers(0, 2 ** 40, (30, 2)),  # spans beyond a key: numpy's own path
    np.random.default_rng(7).integers(0, 2, (40, 2)).astype(bool),
    np.zeros((0, 4), dtype=np.int64),
])
def test_unique_integer_rows_is_numpys_unique_of_rows(rows):
    import itertools

    from solver_lib.mesh.topology import unique_integer_rows

    for flags in itertools.product([False, True], repeat=3):
        asked = dict(zip(["return_index", "return_inverse", "return_counts"], flags))
        expected, got = np.unique(rows, axis=0, **asked), unique_integer_rows(rows, **asked)
        expected = expected if isinstance(expected, tuple) else (expected,)
        got = got if isinstance(got, tuple) else (got,)
        assert len(got) == len(expected)
        for a, b in zip(expected, got):
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def test_unique_integer_rows_rejects_floats():
    from solver_lib.mesh.topology import unique_integer_rows

    with pytest.raises(ValueError, match="integer"):
        unique_integer_rows(np.zeros((3, 2)))
