from pathlib import Path

import meshio
import numpy as np
import pytest

from solver_lib.core.validation import MeshWarning
from solver_lib.mesh import tetwild_process
from solver_lib.mesh.io import load_mesh, read_medit, read_tetgen, save_medit
from solver_lib.mesh.tetrahedralize import (TET_COUNT_PER_AREA, TET_COUNT_PER_VOLUME, enclosed_volume, estimate_tet_count,
                                            surface_topology, tetrahedralize)
from solver_lib.mesh.tetmesh import box_mesh

SPHERE = Path(__file__).parent / "data" / "arff" / "sphere_r0.17.mesh"

CUBE_VERTICES = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
CUBE_TRIANGLES = np.array([
    [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
    [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
])
CUBE_QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])

TINY_MEDIT = """# a comment line
MeshVersionFormatted 2

Dimension
3
Vertices   # count on the next line
5
0 0 0 1
1 0 0 1
0 1 0 1

0 0 1 1
1.5e0 1 1 0
Edges
1
1 2 0
Triangles
2
1 2 3 0
2 3 4 0
Tetrahedra
2
1 2 3 4 7
2 3 4 5 7
End
"""


def test_read_sphere():
    vertices, tets = read_medit(SPHERE)
    assert vertices.shape == (790, 3) and tets.shape == (3654, 4)
    np.testing.assert_array_equal(vertices[0], [-0.00036388531655804268, -0.59084100230366432, -0.80813289181909509])
    np.testing.assert_array_equal(tets[0], [135, 641, 341, 439])  # file row "136 642 342 440 1", 1-based
    assert tets.min() == 0 and tets.max() == 789
    mesh = load_mesh(SPHERE)
    assert mesh.n_vertices == 790 and mesh.n_tets == 3654
    assert mesh.total_volume == pytest.approx(4 / 3 * np.pi, rel=0.03)


def test_medit_comments_blank_lines_extra_sections(tmp_path):
    path = tmp_path / "tiny.mesh"
    path.write_text(TINY_MEDIT)
    vertices, tets = read_medit(path)
    np.testing.assert_array_equal(vertices[4], [1.5, 1, 1])
    np.testing.assert_array_equal(tets, [[0, 1, 2, 3], [1, 2, 3, 4]])
    mesh = load_mesh(path)
    assert mesh.n_tets == 2


@pytest.mark.parametrize(
    "text, message",
    [
        (TINY_MEDIT.replace("5\n0 0 0 1", "6\n0 0 0 1"), "Vertices section should hold 6 rows of 4 numbers"),
        (TINY_MEDIT.replace("Tetrahedra\n2", "Tetrahedra\n3"), "Tetrahedra section should hold 3 rows"),
        (TINY_MEDIT.replace("Tetrahedra", "Hexahedra"), "no Tetrahedra section"),
        (TINY_MEDIT.replace("Vertices", "Points"), "no Vertices section"),
        (TINY_MEDIT.replace("Dimension\n3", "Dimension\n2"), "only Dimension 3"),
        (TINY_MEDIT.replace("2 3 4 5 7", "2 3 4 5.0.1 7"), "non-numeric entry in Tetrahedra"),
        (TINY_MEDIT.replace("2 3 4 5 7", "2 3 4 9 7"), "outside [0, 5)"),
    ],
)
def test_medit_malformed(tmp_path, text, message):
    path = tmp_path / "bad.mesh"
    path.write_text(text)
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(")", r"\)").replace("(", r"\(")):
        load_mesh(path)


def test_medit_round_trip(tmp_path):
    mesh = load_mesh(SPHERE)
    path = tmp_path / "out.mesh"
    save_medit(mesh, path)
    again = load_mesh(path)
    np.testing.assert_array_equal(again.vertices, mesh.vertices)  # %.17g is exact
    np.testing.assert_array_equal(again.tets, mesh.tets)
    # The written Triangles section is the boundary; meshio's Medit reader agrees on all of it.
    other = meshio.read(path)
    np.testing.assert_array_equal(other.cells_dict["tetra"], mesh.tets)
    np.testing.assert_array_equal(other.cells_dict["triangle"], mesh.boundary_faces)


def _write_tetgen(stem, vertices, tets, base, comments=True):
    n = len(vertices)
    ids = np.arange(n) + base
    # 1 attribute per node and boundary markers on; 1 region attribute per tet.
    node_rows = "\n".join(f"{i} {x:.17g} {y:.17g} {z:.17g} 0.5 {i % 2}" for i, (x, y, z) in zip(ids, vertices))
    ele_rows = "\n".join(f"{k + base} " + " ".join(str(int(v) + base) for v in t) + " 3" for k, t in enumerate(tets))
    header = "# written by a test\n\n" if comments else ""
    Path(f"{stem}.node").write_text(f"{header}{n} 3 1 1\n{node_rows}\n# trailing comment\n")
    Path(f"{stem}.ele").write_text(f"{header}{len(tets)} 4 1\n{ele_rows}\n")


@pytest.mark.parametrize("base", [0, 1])
def test_tetgen_read(tmp_path, base):
    box = box_mesh(1)
    stem = tmp_path / "tiny"
    _write_tetgen(stem, box.vertices, box.tets, base)
    for path in (stem, tmp_path / "tiny.node", tmp_path / "tiny.ele"):
        mesh = load_mesh(path)
        np.testing.assert_array_equal(mesh.vertices, box.vertices)
        np.testing.assert_array_equal(mesh.tets, box.tets)
    vertices, tets = read_tetgen(stem)
    assert tets.min() == 0 and tets.max() == 7


def test_tetgen_errors(tmp_path):
    box = box_mesh(1)
    _write_tetgen(tmp_path / "a", box.vertices, box.tets, 1)
    (tmp_path / "a.ele").unlink()
    with pytest.raises(ValueError, match="need both .node and .ele"):
        load_mesh(tmp_path / "a.node")
    _write_tetgen(tmp_path / "b", box.vertices, box.tets, 1)
    text = (tmp_path / "b.node").read_text().replace("8 3 1 1", "9 3 1 1")
    (tmp_path / "b.node").write_text(text)
    with pytest.raises(ValueError, match="expected 9 rows of 6 numbers"):
        load_mesh(tmp_path / "b")


@pytest.mark.parametrize("suffix", [".vtu", ".vtk", ".msh"])
def test_meshio_round_trip(tmp_path, suffix):
    mesh = load_mesh(SPHERE)
    path = tmp_path / f"sphere{suffix}"
    kwargs = {"file_format": "gmsh22", "binary": False} if suffix == ".msh" else {}
    meshio.write(path, meshio.Mesh(mesh.vertices, [("tetra", mesh.tets)]), **kwargs)
    again = load_mesh(path)
    np.testing.assert_allclose(again.vertices, mesh.vertices, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(again.tets, mesh.tets)


def test_missing_and_unknown(tmp_path):
    with pytest.raises(ValueError, match="mesh file not found"):
        load_mesh(tmp_path / "nothing.mesh")
    path = tmp_path / "mesh.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(ValueError, match=r"unsupported mesh format '\.xyz'.*supported: \.mesh"):
        load_mesh(path)
    with pytest.raises(ValueError, match="not a file"):
        load_mesh(tmp_path)


def test_surface_input_errors():
    with pytest.raises(ValueError, match="no vertices"):
        tetrahedralize(np.zeros((0, 3)), CUBE_TRIANGLES)
    with pytest.raises(ValueError, match="shape"):
        tetrahedralize(CUBE_VERTICES, np.zeros((0, 3), int))
    with pytest.raises(ValueError, match="9 indices outside"):
        tetrahedralize(CUBE_VERTICES[:4], CUBE_TRIANGLES[:6])
    flat = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    with pytest.raises(ValueError, match="flat"):
        tetrahedralize(flat, [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(ValueError, match="tet_size"):
        tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0)


# fTetWild on the cube surface without optimization: the quick case, shared by the tests below.
@pytest.fixture(scope="module")
def tetwild_cube():
    return tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0.1, optimize=False)


def test_tetrahedralize_leaves_no_files_in_working_directory(tmp_path, monkeypatch):
    # fTetWild writes __tracked_surface.stl to the current directory; we run it in a scratch dir
    monkeypatch.chdir(tmp_path)
    tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0.2, optimize=False)
    assert list(tmp_path.iterdir()) == []
    assert Path.cwd() == tmp_path


def test_tetwild_cube_volume(tetwild_cube):
    mesh = tetwild_cube
    assert mesh.total_volume == pytest.approx(1.0, rel=1e-3)
    np.testing.assert_allclose(mesh.vertices.min(0), 0, atol=2e-3)
    np.testing.assert_allclose(mesh.vertices.max(0), 1, atol=2e-3)
    b = mesh.boundary_vertices
    on_face = np.isclose(mesh.vertices, 0, atol=2e-3) | np.isclose(mesh.vertices, 1, atol=2e-3)
    assert np.all(on_face[b].any(axis=1)) and not np.any(on_face[~b].all(axis=1))


def test_tetwild_cube_creases(tetwild_cube):
    mesh = tetwild_cube
    x = mesh.vertices
    near = np.count_nonzero(np.isclose(x, 0, atol=2e-3) | np.isclose(x, 1, atol=2e-3), axis=1)
    creases = mesh.crease_edges()
    assert len(creases) >= 12
    assert np.all(near[creases] >= 2)  # every crease edge lies on a cube edge
    # Every cube edge is covered: its crease segments add up to length 12 in total.
    assert np.linalg.norm(x[creases[:, 1]] - x[creases[:, 0]], axis=1).sum() == pytest.approx(12.0, rel=1e-3)
    constrained, directions = mesh.alignment(crease_mode="tangent")
    corners = near == 3
    assert corners.sum() == 8 and not constrained[corners].any()
    edge = near == 2
    axis = ~(np.isclose(x, 0, atol=2e-3) | np.isclose(x, 1, atol=2e-3))
    np.testing.assert_allclose(np.abs(directions[edge]), axis[edge].astype(float), atol=1e-3)


@pytest.mark.filterwarnings("ignore:.*slivers:solver_lib.core.validation.MeshWarning")  # unoptimized fTetWild
def test_open_sheet_rejected():
    folded = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0]], float)
    with pytest.raises(ValueError, match="open and encloses no volume"), pytest.warns(MeshWarning):
        tetrahedralize(folded, [[0, 1, 2], [0, 2, 3]], optimize=False)
    # A cube with one face missing still bounds the cube (winding number): accepted, with a warning.
    with pytest.warns(MeshWarning, match=r"surface is open \(4 boundary edges\): it is filled by fTetWild's winding number"):
        holed = tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES[2:], tet_size=0.2, optimize=False)
    assert holed.total_volume == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off"])
@pytest.mark.filterwarnings("ignore::solver_lib.core.validation.MeshWarning")  # unoptimized fTetWild: a few slivers
def test_surface_file_tetrahedralized(tmp_path, suffix):
    path = tmp_path / f"cube{suffix}"
    # Quads for .obj exercise the fan triangulation.
    cells = [("quad", CUBE_QUADS)] if suffix == ".obj" else [("triangle", CUBE_TRIANGLES)]
    kwargs = {"binary": False} if suffix in (".stl", ".ply") else {}
    meshio.write(path, meshio.Mesh(CUBE_VERTICES, cells), **kwargs)
    mesh = load_mesh(path, tet_size=0.2, optimize=False)
    assert mesh.total_volume == pytest.approx(1.0, rel=1e-3)


def test_tetwild_optimized_sphere_surface():
    # Optimized fTetWild run from a TetMesh's (read-only) arrays.
    sphere = load_mesh(SPHERE)
    mesh = tetrahedralize(sphere.vertices, sphere.boundary_faces, tet_size=0.05, optimize=True)
    assert mesh.total_volume == pytest.approx(sphere.total_volume, rel=1e-2)
    estimate = estimate_tet_count(sphere.vertices, sphere.boundary_faces, tet_size=0.05)
    assert 0.6 < estimate / mesh.n_tets < 1.6
    assert np.all(np.einsum("ij,ij->i", mesh.vertex_normals, mesh.vertices)[mesh.boundary_vertices] > 0)


def test_enclosed_volume_closed_and_open():
    assert enclosed_volume(CUBE_VERTICES + 1e7, CUBE_TRIANGLES) == pytest.approx(1.0, rel=1e-9)
    # the winding-number volume of the cube without its top face is still (about) the cube
    assert enclosed_volume(CUBE_VERTICES, CUBE_TRIANGLES[2:]) == pytest.approx(1.0, rel=0.05)
    topo = surface_topology(np.vstack([CUBE_TRIANGLES, CUBE_TRIANGLES + 8]), 16)
    assert topo == {"boundary_edges": 0, "nonmanifold_edges": 0, "shells": 2}


def test_estimate_is_similarity_invariant():
    n = estimate_tet_count(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0.05)
    # unit cube, edge 0.05 * sqrt(3): volume over a regular tet's, area over an equilateral triangle's
    edge = 0.05 * np.sqrt(3)
    expected = (TET_COUNT_PER_VOLUME / (edge ** 3 / (6 * np.sqrt(2)))
                + TET_COUNT_PER_AREA * 6.0 / (np.sqrt(3) / 4 * edge ** 2))
    assert n == int(np.ceil(expected))
    assert estimate_tet_count(CUBE_VERTICES * 1e-6 + 3, CUBE_TRIANGLES, tet_size=0.05) == n


def test_tet_budget_refused_before_tetwild(monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("fTetWild must not run")

    monkeypatch.setattr(tetwild_process, "run_tetwild", never)
    with pytest.raises(ValueError, match=r"tet size 0.005 of the diagonal would make about 13,655,786 tets "
                                         r"\(about .* GiB\), above the limit of 2,000,000: .*--max-tets"):
        tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0.005)
    with pytest.raises(ValueError, match="above the limit of 100"):
        tetrahedralize(CUBE_VERTICES, CUBE_TRIANGLES, tet_size=0.2, max_tets=100)
