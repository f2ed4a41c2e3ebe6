"""rim_snap.snap_off_corners: the corners of boundary quads left about h inside the domain (beyond
the near-miss pull's reach) go back onto the surface, the corners of a quad whose edge cuts
across a crease onto the crease, and the hexes around stay untangled; a mesh with no quad off is
not touched, and the judge's counts never get worse."""

import numpy as np
import pytest

from solver_lib.hexmesh.boundary_fit import pull_quads_to_surface
from solver_lib.hexmesh.quality import (boundary_quads, judge_validity, quad_surface_distances, scaled_jacobians,
                                       surface_distances)
from solver_lib.hexmesh.rim_snap import PIECE_RINGS, snap_off_corners
from solver_lib.hexmesh.untangle_slab import grow_rings
from solver_lib.mesh.tetmesh import box_mesh
from tests.hex_grids import unit_grid, vertex_at

H = 0.25


@pytest.fixture(scope="module")
def domain():
    return box_mesh(4)  # the unit cube


def _off(vertices, hexes, domain):
    d = quad_surface_distances(vertices, boundary_quads(hexes)[0], domain.vertices, domain.boundary_faces)
    return int(np.count_nonzero(d > 0.1 * H))


@pytest.mark.parametrize("where, shift", [([0.5, 0.5, 1], [0, 0, -0.2]),  # a face's middle, 0.8 h in
                                          ([0.25, 0.75, 0], [0.01, -0.01, 0.2]),  # 0.8 h in, a little aside
                                          ([0.5, 0, 0.5], [0.02, 0.18, 0.02])])
def test_a_corner_pulled_inside_is_snapped_back(domain, where, shift):
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, where)
    pulled = vertices.copy()
    pulled[i] += shift
    assert scaled_jacobians(pulled, hexes).min() > 0
    off = _off(pulled, hexes, domain)
    assert off >= 2
    # beyond the near-miss pull's reach (0.5 h): it leaves them off
    assert pull_quads_to_surface(pulled, hexes, domain, hex_size=H)[3] == off
    snap = snap_off_corners(pulled, hexes, domain, hex_size=H)
    assert (snap.off_before, snap.off_after, snap.inverted_before, snap.inverted_after) == (off, 0, 0, 0)
    assert snap.kept == 1 and snap.snapped >= 1
    assert _off(snap.vertices, hexes, domain) == 0
    assert scaled_jacobians(snap.vertices, hexes).min() > 0
    assert judge_validity(snap.vertices, hexes, domain, hex_size=H).valid
    back = surface_distances(snap.vertices[i], domain.vertices, domain.boundary_faces)[0]
    assert back < 0.1 * H < surface_distances(pulled[i], domain.vertices, domain.boundary_faces)[0]
    # only the piece around the corner moved
    around = np.zeros(len(vertices), dtype=bool)
    around[i] = True
    far = ~grow_rings(hexes, around, PIECE_RINGS + 1)
    assert np.array_equal(snap.vertices[far], pulled[far])


def test_a_quad_edge_across_a_crease_gets_its_corner_back_on_the_crease(domain):
    # a vertex of the cube's edge slid 0.6 h down one face: its two quads on the other face have
    # every corner on the surface, but their edges and middles cut 0.3 h across the crease
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, [1, 1, 0.5])
    vertices[i] = [1, 0.85, 0.5]
    quads = boundary_quads(hexes)[0]
    d = quad_surface_distances(vertices, quads, domain.vertices, domain.boundary_faces)
    assert np.count_nonzero(d > 0.1 * H) == 2 and np.all(np.isin(i, quads[d > 0.1 * H]))
    assert surface_distances(vertices[quads[d > 0.1 * H]].reshape(-1, 3), domain.vertices,
                             domain.boundary_faces).max() < 1e-12  # no far corner to snap
    snap = snap_off_corners(vertices, hexes, domain, hex_size=H)
    assert (snap.off_before, snap.off_after, snap.inverted_after, snap.kept) == (2, 0, 0, 1)
    assert np.allclose(snap.vertices[i], [1, 1, 0.5])
    assert judge_validity(snap.vertices, hexes, domain, hex_size=H).valid


def test_a_mesh_with_no_quad_off_is_untouched(domain):
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, [0.5, 0.5, 1])
    vertices[i] += [0.01, -0.02, -0.02]  # off the face, within the tolerance
    assert _off(vertices, hexes, domain) == 0
    snap = snap_off_corners(vertices, hexes, domain, hex_size=H)
    assert (snap.clusters, snap.kept, snap.snapped, snap.off_before, snap.off_after) == (0, 0, 0, 0, 0)
    assert np.array_equal(snap.vertices, vertices)


def test_the_counts_never_get_worse_at_a_hole(domain):
    vertices, hexes = unit_grid()
    corner = np.flatnonzero(np.all(vertices[hexes].max(axis=1) == 1.0, axis=1))[0]
    hexes = np.delete(hexes, corner, axis=0)  # a missing corner cell: its three inner quads 1 h off
    snap = snap_off_corners(vertices, hexes, domain, hex_size=H)
    assert snap.off_before == 3 and snap.off_after <= 3
    assert snap.inverted_after == 0 and scaled_jacobians(snap.vertices, hexes).min() > 0
    assert _off(snap.vertices, hexes, domain) == snap.off_after
    if snap.kept == 0:
        assert np.array_equal(snap.vertices, vertices)


def test_the_mesher_stage_runs_only_where_quads_are_off_and_reports_the_snap(domain):
    from types import SimpleNamespace

    from solver_lib.hexmesh.mesher import STAGE_NAMES, STAGES
    from solver_lib.hexmesh.report import StraddleReport

    assert STAGE_NAMES[-4:] == ("straddle", "rim_snap", "feature_snap", "validity")
    vertices, hexes = unit_grid()
    i = vertex_at(vertices, [0.5, 0.5, 1])
    vertices[i] += [0, 0, -0.2]
    stage = STAGES["rim_snap"]
    run = SimpleNamespace(hex_vertices=vertices, extraction=SimpleNamespace(hexes=hexes), mesh=domain, hex_size=H,
                          fit_boundary=True, reports={"straddle": StraddleReport(0, 0.0, 0, 4, 4)})
    assert stage.applies(run)
    assert not stage.applies(SimpleNamespace(**{**vars(run), "fit_boundary": False}))
    assert not stage.applies(SimpleNamespace(**{**vars(run), "reports": {"straddle": StraddleReport(0, 0.0, 0, 4, 0)}}))
    # a mesh with an inverted hex is not valid whatever the snap does: the stage does not run
    folded = vertices.copy()
    folded[hexes[0, 6]] = folded[hexes[0, 0]] - 0.05
    assert not stage.applies(SimpleNamespace(**{**vars(run), "hex_vertices": folded}))
    report = stage.run(run)
    assert (report.quads_off_before, report.quads_off_after, report.inverted_after, report.kept) == (4, 0, 0, 1)
    assert report.moved_vertices >= 1 and _off(run.hex_vertices, hexes, domain) == 0


def test_the_stage_runs_on_a_near_miss_whose_inverted_hex_it_can_mend():
    from types import SimpleNamespace

    from solver_lib.hexmesh.mesher import STAGES
    from solver_lib.hexmesh.report import StraddleReport

    h = 1 / 8
    domain = box_mesh(4)
    vertices, hexes = unit_grid(8)
    i = vertex_at(vertices, [0.5, 0.5, 1])
    vertices[i] += [0.06, 0.06, -0.1]  # 0.8 h in and aside: 4 quads off, 1 hex inverted (of 512)
    inverted = scaled_jacobians(vertices, hexes).min(axis=1) <= 0
    d = quad_surface_distances(vertices, boundary_quads(hexes)[0], domain.vertices, domain.boundary_faces)
    assert inverted.sum() == 1 and np.count_nonzero(d > 0.1 * h) == 4
    stage = STAGES["rim_snap"]
    run = SimpleNamespace(hex_vertices=vertices, extraction=SimpleNamespace(hexes=hexes), mesh=domain, hex_size=h,
                          fit_boundary=True, reports={"straddle": StraddleReport(0, 0.0, 0, 4, 4)})
    assert stage.applies(run)
    # an inverted hex beyond the pieces the snap mends (at a corner, 7 rings away) keeps the mesh
    # invalid whatever the snap does: the stage does not run
    far = vertices.copy()
    far[i] -= [0.06, 0.06, 0]  # the 4 quads off, no hex inverted there
    far[vertex_at(vertices, 1 / 8)] -= 0.1  # the corner cell inverted
    assert (scaled_jacobians(far, hexes).min(axis=1) <= 0).sum() == 1
    assert not stage.applies(SimpleNamespace(**{**vars(run), "hex_vertices": far}))
    # nor where the inverted hexes and quads off are more than a near miss's share of the hexes
    assert not stage.applies(SimpleNamespace(**{**vars(run), "extraction": SimpleNamespace(hexes=hexes[:400])}))
    report = stage.run(run)
    assert (report.inverted_before, report.inverted_after) == (1, 0)
    assert (report.quads_off_before, report.quads_off_after) == (4, 0)
    assert judge_validity(run.hex_vertices, hexes, domain, hex_size=h).valid


def test_at_most_max_tries_groups_are_tried(domain, monkeypatch):
    # two corners pulled 0.8 h inside, far apart (two clusters): with one try allowed, the first is
    # snapped back and the other stays off; with the default cap both are
    from solver_lib.hexmesh import rim_snap

    vertices, hexes = unit_grid()
    pulled = vertices.copy()
    for where in ([0.5, 0.5, 1], [0.5, 0.5, 0]):
        pulled[vertex_at(vertices, where), 2] += 0.2 * (1 - 2 * where[2])
    off = _off(pulled, hexes, domain)
    both = snap_off_corners(pulled, hexes, domain, hex_size=H)
    assert (both.clusters, both.kept, both.off_after) == (2, 2, 0)
    monkeypatch.setattr(rim_snap, "MAX_TRIES", 1)
    one = snap_off_corners(pulled, hexes, domain, hex_size=H)
    assert (one.clusters, one.kept) == (1, 1)
    assert 0 < one.off_after < off


def test_the_work_bound_stops_the_tries_and_binds_only_when_spent(monkeypatch):
    # two corners 0.7 h inside and 0.6 h aside, far apart (two clusters, each inverting a hex that
    # the slab untangling mends): with the default bound both are mended and it did not bind; with
    # the bound at the first try's work the second is not tried, and the first is as without it
    from solver_lib.hexmesh import rim_snap

    h, domain = 1 / 8, box_mesh(4)
    vertices, hexes = unit_grid(8)
    pulled = vertices.copy()
    for where, up in (([0.5, 0.5, 1], -1), ([0.5, 0.5, 0], 1)):
        pulled[vertex_at(vertices, where)] += [0.6 * h, 0.6 * h, 0.7 * h * up]
    both = snap_off_corners(pulled, hexes, domain, hex_size=h)
    assert (both.clusters, both.kept, both.off_after, both.inverted_after, both.out_of_work) == (2, 2, 0, 0, False)
    monkeypatch.setattr(rim_snap, "MAX_TRIES", 1)
    first = snap_off_corners(pulled, hexes, domain, hex_size=h)
    assert 0 < first.work < both.work and (first.clusters, first.kept) == (1, 1)
    monkeypatch.setattr(rim_snap, "MAX_TRIES", 24)
    monkeypatch.setattr(rim_snap, "MAX_WORK", first.work)
    bounded = snap_off_corners(pulled, hexes, domain, hex_size=h)
    assert bounded.out_of_work and bounded.work == first.work
    assert (bounded.clusters, bounded.kept) == (1, 1) and bounded.off_after > 0
    assert np.array_equal(bounded.vertices, first.vertices)


def test_the_report_line_says_when_the_work_bound_stopped_the_snap():
    from solver_lib.commands.hexmesh import format_rim_snap
    from solver_lib.hexmesh.report import RimSnapReport

    report = RimSnapReport(clusters=13, kept=4, snapped_corners=9, moved_vertices=40, quads_off_before=59,
                           quads_off_after=31, inverted_before=0, inverted_after=0, work=12_000_100, out_of_work=True)
    line = format_rim_snap(report)
    assert line.startswith("rim snap: 4 of 13 groups kept, quads off 59 -> 31") and "work bound" in line
    assert "work bound" not in format_rim_snap(RimSnapReport(1, 1, 1, 1, 4, 0, 0, 0, work=10, out_of_work=False))
