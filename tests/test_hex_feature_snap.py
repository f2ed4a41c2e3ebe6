"""The feature snap (hexmesh.feature_snap): the hex mesh's crease vertices onto the domain's
creases and corners, on hex grids of the unit cube whose answers are known."""

from types import SimpleNamespace

import numpy as np
import pytest

from solver_lib.hexmesh.feature_snap import crease_vertices, snap_to_features
from solver_lib.hexmesh.features import match_features
from solver_lib.hexmesh.quality import boundary_quads, judge_validity, quad_surface_distances, scaled_jacobians
from solver_lib.hexmesh.report import RimSnapReport, StraddleReport
from solver_lib.hexmesh.untangle import boundary_quad_vertices
from solver_lib.mesh.tetmesh import box_mesh
from tests.hex_grids import unit_grid

N = 4
H = 1.0 / N


@pytest.fixture(scope="module")
def box():
    return box_mesh(N)


def chamfered(depth=0.08):
    """The cube's grid with its vertices on the edge x = y = 1 moved ``depth`` h inwards along x
    and y (a chamfer the judge accepts at 0.08 h), and which vertices those are."""
    v, hexes = unit_grid(N)
    on = np.isclose(v[:, 0], 1) & np.isclose(v[:, 1], 1)
    v[on, :2] -= depth * H
    return v, hexes, on


def test_the_crease_vertices_of_a_grid_are_its_edges_vertices():
    v, hexes = unit_grid(N)
    ids = crease_vertices(v, boundary_quads(hexes)[0])
    on_two_faces = np.count_nonzero(np.isclose(v, 0) | np.isclose(v, 1), axis=1) >= 2
    assert np.array_equal(np.sort(ids), np.flatnonzero(on_two_faces))


def test_a_chamfered_crease_goes_back_onto_the_crease(box):
    v, hexes, on = chamfered()
    snap = snap_to_features(v, hexes, box, hex_size=H)
    assert snap.candidates == snap.moved == np.count_nonzero(on) == N + 1
    np.testing.assert_allclose(snap.vertices, unit_grid(N)[0], atol=1e-12)
    assert snap.curves_met == (12 - 5, 12) and snap.corners_met == (8 - 2, 8)
    assert match_features(snap.vertices, hexes, box, hex_size=H).all_met


def test_nothing_moves_on_a_grid_that_meets_every_feature_or_beyond_reach(box):
    v, hexes = unit_grid(N)
    snap = snap_to_features(v, hexes, box, hex_size=H)
    assert snap.candidates == snap.moved == 0 and np.array_equal(snap.vertices, v)
    # the chamfer's vertices are 0.08 sqrt(2) = 0.11 h from its crease; the two at its ends are
    # 0.08 h from the creases along x and y at z = 0 and 1, and go there
    v, hexes, on = chamfered()
    snap = snap_to_features(v, hexes, box, hex_size=H, reach=0.1)
    moved = np.flatnonzero(np.any(snap.vertices != v, axis=1))
    ends = on & (np.isclose(v[:, 2], 0) | np.isclose(v[:, 2], 1))
    assert snap.moved == 2 and np.array_equal(moved, np.flatnonzero(ends))
    assert np.all(np.isclose(snap.vertices[moved, :2], 1).sum(axis=1) == 1)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("keep_quality", [0.2, 1.0])
def test_no_hex_gets_worse_no_quad_leaves_the_surface_and_no_feature_is_lost(box, seed, keep_quality):
    rng = np.random.default_rng(seed)
    v, hexes, on = chamfered()
    inner = ~boundary_quad_vertices(hexes, len(v))
    v[inner] += rng.uniform(-0.15, 0.15, (np.count_nonzero(inner), 3)) * H
    v[on, :2] += 0.08 * H - rng.uniform(0.0, 0.1, (np.count_nonzero(on), 1)) * H  # chamfers 0-0.1 h deep
    before = judge_validity(v, hexes, box, hex_size=H)
    snap = snap_to_features(v, hexes, box, hex_size=H, keep_quality=keep_quality)
    sj_before, sj_after = (scaled_jacobians(x, hexes).min(axis=1) for x in (v, snap.vertices))
    assert np.all(sj_after >= np.minimum(sj_before, keep_quality) - 1e-12)
    quads = boundary_quads(hexes)[0]
    d_before, d_after = (quad_surface_distances(x, quads, box.vertices, box.boundary_faces) for x in (v, snap.vertices))
    assert np.all((d_after <= 0.1 * H) | (d_after <= d_before + 1e-12))
    assert judge_validity(snap.vertices, hexes, box, hex_size=H).valid >= before.valid
    assert snap.curves_met[1] >= snap.curves_met[0] and snap.corners_met[1] >= snap.corners_met[0]
    assert snap.moved > 0


def test_the_mesher_stage_runs_only_where_nothing_is_off_or_inverted(box):
    from solver_lib.hexmesh.mesher import STAGES

    stage = STAGES["feature_snap"]
    v, hexes, _ = chamfered()
    run = SimpleNamespace(hex_vertices=v, extraction=SimpleNamespace(hexes=hexes), mesh=box, hex_size=H,
                          fit_boundary=True, reports={"straddle": StraddleReport(0, 0.0, 0, 0, 0)})
    assert stage.applies(run)
    report = stage.run(run)
    assert (report.moved, report.curves_met_before, report.curves_met_after) == (N + 1, 7, 12)
    np.testing.assert_allclose(run.hex_vertices, unit_grid(N)[0], atol=1e-12)
    # a quad still off after the rim snap, or an inverted hex, or no boundary fit: no snap
    off = RimSnapReport(clusters=1, kept=0, snapped_corners=0, moved_vertices=0, quads_off_before=2,
                        quads_off_after=1, inverted_before=0, inverted_after=0)
    assert not stage.applies(SimpleNamespace(**{**vars(run), "reports": {**run.reports, "rim_snap": off}}))
    inverted = v.copy()
    inverted[np.flatnonzero(np.all(np.isclose(v, 0.5), axis=1))] += 0.6 * H
    assert not stage.applies(SimpleNamespace(**{**vars(run), "hex_vertices": inverted}))
    assert not stage.applies(SimpleNamespace(**{**vars(run), "fit_boundary": False}))
