"""The judge of a valid hex mesh (hexmesh.quality.judge_validity) on constructed hex grids of a box."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import (HEX_CORNER_OFFSETS, hex_volumes, judge_validity, point_triangle_distances,
                                        surface_distances)
from solver_lib.mesh.tetmesh import box_mesh

N = 4  # cells per side of the unit cube
H = 1.0 / N


def grid_hexes(n=N):
    """Vertices ((n+1)^3, 3) and hexes (n^3, 8) VTK order of the unit cube's n^3 grid."""
    idx = np.stack(np.meshgrid(*[np.arange(n + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    corners = cells[:, None, :] + HEX_CORNER_OFFSETS[None]
    hexes = (corners[..., 0] * (n + 1) + corners[..., 1]) * (n + 1) + corners[..., 2]
    return idx / n, hexes


@pytest.fixture(scope="module")
def box():
    return box_mesh(N)


def judge(vertices, hexes, box):
    return judge_validity(vertices, hexes, box, hex_size=H)


def test_perfect_grid_is_valid(box):
    v, h = grid_hexes()
    verdict = judge(v, h, box)
    assert verdict.valid and verdict.reason == "" and verdict.criterion == ""
    assert verdict.coverage == pytest.approx(1.0, abs=1e-12)
    assert verdict.inverted_hexes == verdict.non_manifold_faces == verdict.duplicate_hexes == 0
    assert verdict.boundary_faces == 6 * N * N and verdict.boundary_faces_off_surface == 0
    assert verdict.max_boundary_distance < 1e-12
    assert verdict.min_scaled_jacobian == pytest.approx(1.0)


def test_finer_and_coarser_grids_of_the_same_box_are_valid(box):
    for n in (2, 8):  # the tet mesh need not match the hex grid
        v, h = grid_hexes(n)
        assert judge_validity(v, h, box, hex_size=1.0 / n).valid


@pytest.mark.parametrize("cell", [0, (N * N + N + 1) * 1])  # a corner cell, an interior cell
def test_one_cell_removed_is_a_hole(box, cell):
    v, h = grid_hexes()
    verdict = judge(v, np.delete(h, cell, axis=0), box)
    assert not verdict.valid and verdict.criterion == "boundary"
    assert verdict.boundary_faces_off_surface >= 3
    # the farthest sample is the exposed corner opposite the box: h deep for the corner cell,
    # 2 h for the cell at (1, 1, 1)
    assert verdict.max_boundary_distance == pytest.approx(2.0 if cell else 1.0, abs=1e-9)
    assert verdict.coverage == pytest.approx(1 - 1 / N ** 3)
    assert "boundary quads lie off the surface" in verdict.reason


def test_one_cell_inverted(box):
    v, h = grid_hexes()
    v = v.copy()
    inner = (N // 2 * (N + 1) + N // 2) * (N + 1) + N // 2  # an interior grid vertex
    v[inner] += 0.9 * H  # pushed through the opposite faces of the cells around it
    verdict = judge(v, h, box)
    assert not verdict.valid and verdict.criterion == "inverted"
    assert verdict.inverted_hexes >= 1 and verdict.min_scaled_jacobian <= 0
    assert np.allclose(verdict.where, np.round(np.asarray(verdict.where) * N * 2) / (N * 2), atol=H)


def test_one_cell_mirrored_is_inverted(box):
    v, h = grid_hexes()
    h = h.copy()
    h[5] = h[5][[4, 5, 6, 7, 0, 1, 2, 3]]  # same cell, inside out
    verdict = judge(v, h, box)
    assert verdict.criterion == "inverted" and verdict.inverted_hexes == 1


def test_one_cell_duplicated(box):
    v, h = grid_hexes()
    verdict = judge(v, np.vstack([h, h[7:8]]), box)
    assert not verdict.valid and verdict.criterion == "non_manifold"
    assert verdict.duplicate_hexes == 1 and verdict.non_manifold_faces >= 1
    assert verdict.coverage == pytest.approx(1 + 1 / N ** 3)


def test_shrunk_grid_fails_on_coverage_only_when_boundary_is_tolerated(box):
    v, h = grid_hexes()
    shrunk = 0.5 + (v - 0.5) * 0.99  # 0.005 inside the surface = 0.02 h, within the tolerance
    verdict = judge(shrunk, h, box)
    assert verdict.criterion == "coverage" and verdict.coverage == pytest.approx(0.99 ** 3)
    assert verdict.max_boundary_distance == pytest.approx(0.02, rel=1e-6)


def test_no_cells(box):
    verdict = judge(np.zeros((0, 3)), np.zeros((0, 8), dtype=int), box)
    assert not verdict.valid and verdict.criterion == "cells" and verdict.coverage == 0


def test_hex_volume_is_exact_for_a_trilinear_hex():
    rng = np.random.default_rng(0)
    p = HEX_CORNER_OFFSETS + 0.2 * rng.standard_normal((8, 3))
    # reference: det J integrated by a fine midpoint rule of the trilinear map
    m = 40
    q = (np.arange(m) + 0.5) / m
    X, Y, Z = np.meshgrid(q, q, q, indexing="ij")
    o = HEX_CORNER_OFFSETS
    w = [np.where(o[:, None, None, None, k] == 1, g, 1 - g) for k, g in enumerate((X, Y, Z))]
    dw = np.where(o == 1, 1.0, -1.0)
    grads = np.stack([dw[:, 0, None, None, None] * w[1] * w[2], dw[:, 1, None, None, None] * w[0] * w[2],
                      dw[:, 2, None, None, None] * w[0] * w[1]], -1)  # (8, m, m, m, 3)
    jac = np.einsum("ci,cxyzk->xyzik", p, grads)
    assert hex_volumes(p, np.arange(8)[None])[0] == pytest.approx(np.linalg.det(jac).mean(), rel=1e-3)
    assert hex_volumes(HEX_CORNER_OFFSETS * 2.0, np.arange(8)[None])[0] == pytest.approx(8.0)


def test_point_triangle_distance_against_dense_sampling():
    rng = np.random.default_rng(1)
    tri = rng.standard_normal((3, 3))
    pts = 2 * rng.standard_normal((200, 3))
    d = point_triangle_distances(pts, *[np.broadcast_to(t, pts.shape) for t in tri])
    m = 300
    a, b = np.meshgrid(np.linspace(0, 1, m), np.linspace(0, 1, m))
    keep = a + b <= 1
    samples = tri[0] + a[keep, None] * (tri[1] - tri[0]) + b[keep, None] * (tri[2] - tri[0])
    ref = np.array([np.linalg.norm(samples - p, axis=1).min() for p in pts])
    assert np.all(d <= ref + 1e-12) and np.allclose(d, ref, atol=1e-2)


def test_surface_distances_match_brute_force(box):
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.5, 1.5, (300, 3))
    tri = box.vertices[box.boundary_faces]
    brute = point_triangle_distances(np.repeat(pts, len(tri), 0), *[np.tile(tri[:, i], (len(pts), 1))
                                                                     for i in range(3)])
    brute = brute.reshape(len(pts), len(tri)).min(axis=1)
    fast = surface_distances(pts, box.vertices, box.boundary_faces, k=2)
    assert np.allclose(fast, brute, atol=1e-14)
    # against the box's distance field
    inside = np.all((pts > 0) & (pts < 1), axis=1)
    box_d = np.minimum(pts, 1 - pts).min(axis=1)
    assert np.allclose(fast[inside], box_d[inside])


# ------------------------------------------------------------------- the mesher's validity stage
def _wedge(n=(4, 8, 4)):
    """A flat truncated wedge like HexMe's transition prism: bottom face x = 1, two sides 16 deg
    from it (acute creases), a narrow top face x = 0, ends z = 0 and z = 2."""
    from solver_lib.mesh.tetmesh import TetMesh

    b = box_mesh(n)
    x, y, z = b.vertices.T
    return TetMesh.from_arrays(np.stack([x, (2 * y - 1) * (0.3 + 3.43 * x), 2 * z], 1), b.tets)


def _nearest_axes(mesh, faces, frames, **_):
    """The parametrization's former boundary rule (every face holds the axis nearest its normal),
    under which the wedge's acute creases collapse the map; stands in for
    ``parametrization.boundary_axes`` where a test needs a map that gives no cell."""
    normals = mesh.boundary_face_normals[faces]
    return np.argmax(np.abs(np.einsum("fji,fj->fi", frames, normals)), axis=1), np.zeros(len(faces), bool)


def test_mesher_reports_the_verdict_of_a_valid_box():
    from solver_lib.hexmesh import hex_mesh

    box = box_mesh(3)
    result = hex_mesh(box, np.broadcast_to(np.eye(3), (box.n_vertices, 3, 3)), hex_size=0.25)
    v = result.report.validity
    assert v.valid and v.verdict == "valid" and v.failed_stage == "" and len(result.hexes) == 64
    d = result.report.as_dict()["validity"]
    assert {"valid", "reason", "coverage", "inverted_hexes", "max_boundary_distance"} <= set(d)
    assert d["valid"] is True and d["coverage"] == pytest.approx(1.0)
    assert not result.cell_flags["inverted"].any() and not result.cell_flags["off_surface"].any()


def test_collapsed_map_of_an_acute_wedge_is_blamed_on_the_parametrization(monkeypatch):
    """The transition-prism failure: with the two faces of an acute crease holding the same map
    coordinate, that coordinate is one constant on the boundary and the map collapses (the
    former boundary rule; ``crease_axes`` now separates them, tests/test_hex_crease.py)."""
    from solver_lib.hexmesh import hex_mesh, parametrization

    monkeypatch.setattr(parametrization, "boundary_axes", _nearest_axes)

    wedge = _wedge()
    result = hex_mesh(wedge, np.broadcast_to(np.eye(3), (wedge.n_vertices, 3, 3)), hex_size=0.25)
    v = result.report.validity
    assert len(result.hexes) == 0 and not v.valid and v.criterion == "cells"
    assert v.failed_stage == "parametrization"
    assert "collapse to rank 2" in v.cause and "acute creases" in v.cause and "axis u" in v.cause


def test_hexmesh_command_prints_the_verdict_and_stores_it(tmp_path, capsys, monkeypatch):
    import json

    from solver_lib import fieldio
    from solver_lib.commands.cli import main
    from solver_lib.commands.hexmesh import EXIT_NOT_VALID

    def field(mesh, name):
        path = tmp_path / f"{name}.npz"
        fieldio.save_arrays(path, {"vertices": mesh.vertices, "tets": mesh.tets,
                                   "rotations": np.broadcast_to(np.eye(3), (mesh.n_vertices, 3, 3))})
        return path

    out, report = tmp_path / "box.vtk", tmp_path / "box.json"
    assert main(["hexmesh", str(field(box_mesh(3), "box")), "--hex-size", "0.25", "--out", str(out),
                 "--report", str(report), "--quiet"]) == 0
    assert "verdict: valid" in capsys.readouterr().out
    assert json.loads(report.read_text())["validity"]["valid"] is True
    import meshio

    cells = meshio.read(out).cell_data
    assert set(cells) >= {"scaled_jacobian_min", "inverted", "off_surface"} and not cells["inverted"][0].any()

    from solver_lib.hexmesh import parametrization

    monkeypatch.setattr(parametrization, "boundary_axes", _nearest_axes)  # a map that gives no cell
    out, report = tmp_path / "wedge.vtk", tmp_path / "wedge.json"
    assert main(["hexmesh", str(field(_wedge(), "wedge")), "--hex-size", "0.25", "--out", str(out),
                 "--report", str(report), "--quiet"]) == EXIT_NOT_VALID
    captured = capsys.readouterr()
    assert "NOT VALID: no hex cells" in captured.out and "parametrization stage failed" in captured.err
    assert not out.exists()  # no cell, no mesh; the report says why
    stored = json.loads(report.read_text())["validity"]
    assert stored["valid"] is False and stored["failed_stage"] == "parametrization"


def test_write_hex_mesh_flags_the_bad_cells(tmp_path):
    import meshio

    from solver_lib.fieldio import write_hex_mesh

    v, h = grid_hexes(2)
    sj = np.array([1.0, -0.2, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    off = np.zeros(8, bool)
    off[3] = True
    write_hex_mesh(str(tmp_path / "h.vtk"), v, h, sj, cell_flags={"off_surface": off})
    data = meshio.read(tmp_path / "h.vtk").cell_data
    assert list(data["inverted"][0]) == [0, 1, 1, 0, 0, 0, 0, 0]
    assert list(data["off_surface"][0]) == list(off.astype(int))
    assert np.allclose(data["scaled_jacobian_min"][0], sj)
    write_hex_mesh(str(tmp_path / "h.mesh"), v, h, sj)  # Medit: the inverted flag is the cell reference
    assert list(meshio.read(tmp_path / "h.mesh").cell_data["medit:ref"][0]) == [0, 1, 1, 0, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="cell flag"):
        write_hex_mesh(str(tmp_path / "g.vtk"), v, h, sj, cell_flags={"off_surface": off[:3]})
