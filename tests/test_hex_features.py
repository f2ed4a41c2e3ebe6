"""How a hex mesh meets the domain's crease curves and corners (hexmesh.features), on hex grids
of the unit cube whose answers are known."""

import json

import numpy as np
import pytest

from solver_lib.core.rotations import exp_so3
from solver_lib.hexmesh.features import feature_curves, match_features
from solver_lib.hexmesh.mesher import hex_mesh
from solver_lib.hexmesh.quality import judge_validity
from solver_lib.mesh.generation import ball_mesh
from solver_lib.mesh.tetmesh import TetMesh, box_mesh
from tests.hex_grids import unit_grid

N = 4
H = 1.0 / N


@pytest.fixture(scope="module")
def box():
    return box_mesh(N)


def test_the_cubes_creases_are_twelve_curves_between_eight_corners(box):
    edges, curve, corners = feature_curves(box)
    assert len(edges) == 12 * N and curve.max() + 1 == 12
    assert np.all(np.bincount(curve) == N)  # each curve is one cube edge, N tet edges long
    assert sorted(map(tuple, box.vertices[corners])) == sorted(
        (x, y, z) for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0))
    for c in range(12):  # the edges of one curve lie on one line: two coordinates are constant
        p = box.vertices[edges[curve == c].ravel()]
        assert np.count_nonzero(np.ptp(p, axis=0) < 1e-12) == 2


def test_the_grid_of_the_cube_meets_every_curve_and_corner(box):
    v, hexes = unit_grid(N)
    found = match_features(v, hexes, box, hex_size=H)
    assert found.all_met and found.where is None
    assert (found.curves, found.curves_met, found.corners, found.corners_met) == (12, 12, 8, 8)
    assert found.length_met == 1.0 and found.max_curve_distance < 1e-12 and found.max_corner_distance < 1e-12


def test_a_chamfered_crease_is_valid_but_not_met(box):
    # the grid vertices on the cube edge x = y = 1 moved 0.08 h inwards along x and y: every quad
    # stays within the judge's 0.1 h, but the crease is 0.11 h from the nearest hex edge
    v, hexes = unit_grid(N)
    on = np.isclose(v[:, 0], 1) & np.isclose(v[:, 1], 1)
    v[on, :2] -= 0.08 * H
    assert judge_validity(v, hexes, box, hex_size=H).valid
    found = match_features(v, hexes, box, hex_size=H)
    # that curve, and the four that end at its two corners, are not met; nor are those corners
    assert (found.curves_met, found.corners_met) == (12 - 5, 8 - 2)
    assert found.length_met == pytest.approx(1 - (N + 4) / (12 * N))
    assert found.max_curve_distance == pytest.approx(0.08 * np.sqrt(2))
    assert found.where is not None and found.where[0] == pytest.approx(1.0) and found.where[1] == pytest.approx(1.0)


def test_a_grid_shifted_half_a_cell_meets_no_curve(box):
    v, hexes = unit_grid(N)
    found = match_features(v + [0.5 * H, 0.0, 0.0], hexes, box, hex_size=H)
    assert (found.curves_met, found.corners_met) == (0, 0)
    # the four curves along x are met, except their first tet edge, beyond the shifted grid
    assert found.length_met == pytest.approx(4 * (N - 1) / (12 * N))
    assert found.max_curve_distance == pytest.approx(0.5) and found.max_corner_distance == pytest.approx(0.5)


def test_the_match_is_invariant_under_rotation_translation_and_scale(box):
    v, hexes = unit_grid(N)
    on = np.isclose(v[:, 0], 1) & np.isclose(v[:, 1], 1)
    v[on, :2] -= 0.08 * H
    R, s, t = exp_so3(np.array([0.3, -0.7, 1.1])), 2.5, np.array([1.0, -2.0, 0.5])
    moved = TetMesh(box.vertices @ R.T * s + t, box.tets)
    a = match_features(v, hexes, box, hex_size=H)
    b = match_features(v @ R.T * s + t, hexes, moved, hex_size=s * H)
    assert (a.curves, a.curves_met, a.corners, a.corners_met) == (b.curves, b.curves_met, b.corners, b.corners_met)
    assert b.length_met == pytest.approx(a.length_met)
    assert b.max_curve_distance == pytest.approx(a.max_curve_distance)
    assert b.max_corner_distance == pytest.approx(a.max_corner_distance)


def test_a_ball_has_no_feature_and_an_empty_mesh_meets_none(box):
    v, hexes = unit_grid(N)
    ball = match_features(v, hexes, ball_mesh(6), hex_size=H)
    assert (ball.curves, ball.corners, ball.length_met) == (0, 0, 1.0) and ball.all_met
    empty = match_features(np.zeros((0, 3)), np.zeros((0, 8), dtype=np.int64), box, hex_size=H)
    assert (empty.curves, empty.curves_met, empty.corners, empty.corners_met) == (12, 0, 8, 0)
    assert np.isnan(empty.max_curve_distance) and np.isnan(empty.max_corner_distance) and empty.length_met == 0


def test_the_hex_mesher_reports_the_features_of_its_result(box):
    result = hex_mesh(box, np.broadcast_to(np.eye(3), (box.n_vertices, 3, 3)).copy(), hex_size=H / 2)
    found = result.report.features
    assert found == match_features(result.vertices, result.hexes, box, hex_size=result.report.hex_size)
    assert found.all_met and (found.curves, found.corners) == (12, 8)
    assert json.loads(json.dumps(result.report.as_dict()))["features"]["curves_met"] == 12


def test_the_benchmark_measures_the_features_of_kept_meshes(box, tmp_path, capsys):
    import sys
    from pathlib import Path

    from solver_lib.fieldio import write_hex_mesh

    scripts = str(Path(__file__).resolve().parents[1] / "scripts")
    sys.path.insert(0, scripts)
    try:
        import hexme_benchmark
    finally:
        sys.path.remove(scripts)
    cache, meshes = tmp_path / "cache", tmp_path / "run" / "meshes"
    cache.mkdir()
    meshes.mkdir(parents=True)
    np.savez(cache / "s01u_cube.npz", vertices=box.vertices, tets=box.tets)
    v, hexes = unit_grid(N)
    on = np.isclose(v[:, 0], 1) & np.isclose(v[:, 1], 1)
    v[on, :2] -= 0.08 * H  # the chamfer: 7 of 12 curves, 6 of 8 corners
    write_hex_mesh(str(meshes / "s01u_cube_mmbo+rtr.vtk"), v, hexes)
    row = {"name": "s01u_cube", "method": "mmbo+rtr", "valid": True, "hexes": len(hexes), "hex_size": H}
    results = tmp_path / "run" / "results.json"
    results.write_text(json.dumps([row, {**row, "method": "ray"}]))  # the Ray row has no kept mesh
    assert hexme_benchmark.main(["--features", "--results", str(results), "--cache", str(cache),
                                 "--out", str(tmp_path / "out")]) == 0
    stored = json.loads(results.read_text())
    assert (stored[0]["features"]["curves_met"], stored[0]["features"]["corners_met"]) == (7, 6)
    assert "features" not in stored[1]
    assert "features measured on 1 rows" in capsys.readouterr().out
