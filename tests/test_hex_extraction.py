"""Hex extraction that loses nothing (:mod:`solver_lib.hexmesh.extract`) and the boundary fitting
(:mod:`solver_lib.hexmesh.boundary_fit`), on maps whose hex mesh is known."""

import numpy as np
import pytest

from solver_lib import pipeline
from solver_lib.hexmesh import hex_mesh
from solver_lib.hexmesh.boundary_fit import fit_boundary
from solver_lib.hexmesh.closest import closest_on_segments, closest_points_on_triangles
from solver_lib.hexmesh.extract import _Charts, _corner_vertices, _walk, extract_hexes
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, HEX_FACES, hex_volumes, scaled_jacobians, surface_distances
from solver_lib.hexmesh.tet_frames import GROUP
from solver_lib.hexmesh.untangle import on_surface
from solver_lib.mesh.generation import ball_mesh
from solver_lib.mesh.tetmesh import box_mesh


def boundary_quads(hexes):
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, inv, cnt = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    return quads[cnt[inv.reshape(-1)] == 1]


def identity_transitions(mesh):
    F = len(mesh.faces)
    return np.broadcast_to(np.eye(3), (F, 3, 3)).copy(), np.zeros((F, 3))


@pytest.mark.parametrize("divisions", [4, 5, 8])
def test_a_pure_grid_map_gives_exactly_its_cells(divisions):
    mesh = box_mesh(divisions)  # 4, 8: tet corners on grid points, centres and walks on tet faces
    R, t = identity_transitions(mesh)
    ext = extract_hexes(mesh, 4.0 * mesh.vertices[mesh.tets], R, t, hex_size=0.25)
    assert ext.hexes.shape == (64, 8) and len(ext.vertices) == 125
    assert ext.skipped == {} and ext.non_manifold_faces == 0 and ext.extrapolated_vertices == 0
    assert np.allclose(ext.vertices * 4, np.rint(ext.vertices * 4), atol=1e-9)
    assert scaled_jacobians(ext.vertices, ext.hexes).min() > 1 - 1e-9


def test_cells_are_traced_across_a_quarter_turn_transition():
    mesh = box_mesh(5)
    tets = mesh.tets
    right = mesh.vertices[tets].mean(axis=1)[:, 0] > 0.5  # the tets right of the plane x = 0.5 ...
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    shift = np.array([7.0, -3.0, 2.0])
    uv = 4.0 * mesh.vertices[tets]
    uv[right] = uv[right] @ Rz.T + shift  # ... have their own chart u' = Rz u + shift
    R, t = identity_transitions(mesh)
    ft = mesh.face_tets
    interior = ft[:, 1] >= 0
    a = np.where(interior, right[ft[:, 0]], False)
    b = np.where(interior, right[np.maximum(ft[:, 1], 0)], False)
    fwd, bwd = interior & ~a & b, interior & a & ~b
    R[fwd], t[fwd] = Rz, shift
    R[bwd], t[bwd] = Rz.T, -Rz.T @ shift
    assert (fwd | bwd).sum() > 20
    ext = extract_hexes(mesh, uv, R, t, hex_size=0.25)
    assert ext.hexes.shape == (64, 8) and ext.skipped == {} and ext.non_manifold_faces == 0
    assert len(ext.vertices) == 125
    assert np.isclose(hex_volumes(ext.vertices, ext.hexes).sum(), 1.0)


def test_cells_crossing_a_boundary_off_the_grid_are_kept_and_fitted_onto_the_surface():
    mesh = box_mesh(6)
    R, t = identity_transitions(mesh)
    # the boundary at u = 0.3 and 4.3: every cell whose centre is inside is kept (4 per axis; a
    # cell is lost at each side if corners beyond the boundary drop it: 3 per axis)
    ext = extract_hexes(mesh, 4.0 * mesh.vertices[mesh.tets] + 0.3, R, t, hex_size=0.25)
    assert ext.hexes.shape == (64, 8) and ext.skipped == {} and ext.non_manifold_faces == 0
    assert len(ext.vertices) == 125
    assert ext.extrapolated_vertices == 125 - 64  # the vertices at u = 0 lie beyond x = 0
    fitted = fit_boundary(ext.vertices, ext.hexes, mesh, hex_size=0.25)
    v = fitted.vertices
    assert fitted.report.projected_vertices == 98 and fitted.report.rim_vertices == 0
    assert np.isclose(hex_volumes(v, ext.hexes).sum(), 1.0, rtol=1e-9)
    assert on_surface(v[boundary_quads(ext.hexes).ravel()], mesh.vertices, mesh.boundary_faces, tol=1e-9).all()
    assert scaled_jacobians(v, ext.hexes).min() > 0


def test_closest_points_agree_with_a_dense_sampling():
    mesh = ball_mesh(4)
    rng = np.random.default_rng(0)
    p = rng.normal(size=(40, 3)) * 0.7
    q, d, _ = closest_points_on_triangles(p, mesh.vertices, mesh.boundary_faces, candidates=len(mesh.boundary_faces))
    T = mesh.vertices[mesh.boundary_faces]
    w = rng.dirichlet(np.ones(3), size=400)
    samples = np.einsum("sk,tki->tsi", w, T).reshape(-1, 3)
    corners = T.reshape(-1, 3)
    dense = np.linalg.norm(np.concatenate([samples, corners])[None] - p[:, None], axis=-1).min(axis=1)
    assert np.all(d <= dense + 1e-12) and np.all(d >= dense - 0.05)
    assert np.allclose(np.linalg.norm(q - p, axis=1), d)
    assert on_surface(q, mesh.vertices, mesh.boundary_faces, tol=1e-9).all()


def test_closest_points_on_segments_agree_with_a_dense_sampling_and_broadcast():
    rng = np.random.default_rng(1)
    p, a = rng.normal(size=(50, 3)), rng.normal(size=(30, 3))
    b = a + rng.normal(size=(30, 3))
    b[0] = a[0]  # a segment of length 0 is its point
    q = closest_on_segments(p[:, None], a, b)  # (50, 30, 3): all pairs
    t = np.linspace(0.0, 1.0, 2001)
    samples = a[:, None] + t[None, :, None] * (b - a)[:, None]  # (30, 2001, 3)
    dense = np.linalg.norm(samples[None] - p[:, None, None], axis=-1).min(axis=2)  # (50, 30)
    d = np.linalg.norm(q - p[:, None], axis=-1)
    assert np.all(d <= dense + 1e-12) and np.all(d >= dense - 1e-3)
    np.testing.assert_array_equal(q[:, 0], np.broadcast_to(a[0], (50, 3)))
    # the closest point lies on its segment, and the pairs one by one give the same points
    assert np.allclose(np.linalg.norm(q - a, axis=-1) + np.linalg.norm(q - b, axis=-1), np.linalg.norm(b - a, axis=-1))
    i, j = np.repeat(np.arange(50), 30), np.tile(np.arange(30), 50)
    np.testing.assert_array_equal(closest_on_segments(p[i], a[j], b[j]), q.reshape(-1, 3))


def test_a_ball_gives_a_hex_mesh_that_fills_it_with_its_boundary_on_the_surface():
    mesh = ball_mesh(8)
    field = pipeline.solve(mesh, method="mmbo+rtr")
    h = mesh.mean_edge_length
    r = hex_mesh(mesh, field.rotations, hex_size=h)
    assert len(r.hexes) > 100
    assert r.report["extraction"].skipped_cells == {}
    assert r.report["untangle_map"].flipped_after == 0
    # every cell is there; the boundary quads straddle the surface (the straddle stage), so what
    # is missing is less than the 3.8 % of the inscribed polyhedron of ~170 vertices they were
    assert np.isclose(hex_volumes(r.vertices, r.hexes).sum(), mesh.total_volume, rtol=0.02)
    bq = boundary_quads(r.hexes)
    near = surface_distances(r.vertices[bq.ravel()], mesh.vertices, mesh.boundary_faces)
    assert near.max() <= 0.1 * h
    assert r.report["straddle"].moved_vertices > 0


def test_the_mesher_on_a_cube_with_a_scrambled_constant_field_is_still_the_exact_grid():
    mesh = box_mesh(5)
    rotations = GROUP[np.random.default_rng(2).integers(0, 24, mesh.n_vertices)]
    r = hex_mesh(mesh, rotations, hex_size=0.25)
    assert len(r.hexes) == 64 and r.report["fit_boundary"].max_distance_before < 1e-9
    assert np.allclose(r.vertices * 4, np.rint(r.vertices * 4), atol=1e-8)


def test_the_rim_of_a_hole_inside_the_domain_stays_where_it_is():
    mesh = box_mesh(4)
    R, t = identity_transitions(mesh)
    ext = extract_hexes(mesh, 4.0 * mesh.vertices[mesh.tets] + 0.25, R, t, hex_size=0.25)
    centre = ext.vertices[ext.hexes].mean(axis=1)
    hole = np.argmin(np.linalg.norm(centre - 0.5 + 0.0625, axis=1))  # a cell away from the surface
    hexes = np.delete(ext.hexes, hole, axis=0)
    fitted = fit_boundary(ext.vertices, hexes, mesh, hex_size=0.25)
    rim = np.unique(ext.hexes[hole])
    assert np.array_equal(fitted.vertices[rim], ext.vertices[rim])
    assert fitted.report.rim_vertices == 8
    others = np.setdiff1d(np.unique(boundary_quads(hexes)), rim)
    assert on_surface(fitted.vertices[others], mesh.vertices, mesh.boundary_faces, tol=1e-9).all()


def _dented_top(depth_centre, depth_ring):
    """The 4 x 4 x 4 grid of the unit cube (h = 0.25) with the top face's middle vertex pushed down
    by ``depth_centre`` h and its eight neighbours on that face by ``depth_ring`` h."""
    mesh = box_mesh(4)
    R, t = identity_transitions(mesh)
    ext = extract_hexes(mesh, 4.0 * mesh.vertices[mesh.tets], R, t, hex_size=0.25)
    V = ext.vertices.copy()
    top = np.isclose(V[:, 2], 1.0)
    ring = top & (np.abs(V[:, 0] - 0.5) < 0.3) & (np.abs(V[:, 1] - 0.5) < 0.3)
    centre = np.flatnonzero(top & np.isclose(V[:, 0], 0.5) & np.isclose(V[:, 1], 0.5))[0]
    V[ring & (np.arange(len(V)) != centre), 2] -= depth_ring * 0.25
    V[centre, 2] -= depth_centre * 0.25
    return mesh, V, ext.hexes, centre


def test_the_inner_corner_of_a_dent_is_fitted_once_its_neighbours_are_on_the_surface():
    # the centre's four quads face into the domain (a half-h step out of them stays inside) until
    # the ring is on the surface; judging them once left the centre 0.8 h deep
    mesh, V, hexes, centre = _dented_top(0.8, 0.6)
    once = fit_boundary(V, hexes, mesh, hex_size=0.25, rim_passes=1, notch_reach=0.0)
    assert once.report.rim_vertices == 1 and np.array_equal(once.vertices[centre], V[centre])
    fitted = fit_boundary(V, hexes, mesh, hex_size=0.25)
    assert fitted.report.rim_vertices == 0
    assert on_surface(fitted.vertices[np.unique(boundary_quads(hexes))], mesh.vertices, mesh.boundary_faces,
                      tol=1e-9).all()
    assert scaled_jacobians(fitted.vertices, hexes).min() > 0


def test_the_inner_corner_of_a_notch_goes_to_its_nearest_surface_point():
    # judged once, the centre's quads face in; all four face up, towards its nearest surface point
    mesh, V, hexes, centre = _dented_top(0.8, 0.6)
    fitted = fit_boundary(V, hexes, mesh, hex_size=0.25, rim_passes=1)
    assert fitted.report.rim_vertices == 0
    assert np.allclose(fitted.vertices[centre], [0.5, 0.5, 1.0], atol=1e-9)
    # beyond the reach it stays
    far = fit_boundary(V, hexes, mesh, hex_size=0.25, rim_passes=1, notch_reach=0.5)
    assert np.array_equal(far.vertices[centre], V[centre])


def test_a_map_squashed_across_a_boundary_off_the_grid_keeps_every_cell():
    mesh = box_mesh(6)
    R, t = identity_transitions(mesh)
    # cells a quarter of h tall (16 per unit in z), the boundary at u = 0.3 in x and y: the corners
    # beyond x = 0 or y = 0 of one cell are extrapolated 0.25 h apart, nearer than outside_merge
    # (0.35 h), yet distinct grid points; joining them dropped every cell of those two sides
    uv = mesh.vertices[mesh.tets] * np.array([4.0, 4.0, 16.0]) + np.array([0.3, 0.3, 0.0])
    ext = extract_hexes(mesh, uv, R, t, hex_size=0.25)
    assert ext.hexes.shape == (4 * 4 * 16, 8) and ext.skipped == {} and ext.non_manifold_faces == 0
    assert len(ext.vertices) == 5 * 5 * 17
    assert ext.extrapolated_vertices == 5 * 5 * 17 - 4 * 4 * 17
    # the map is affine, so the extrapolated corners are its exact grid points
    u = ext.vertices * np.array([4.0, 4.0, 16.0]) + 0.3 * np.array([1.0, 1.0, 0.0])
    assert np.allclose(u, np.rint(u), atol=1e-9)
    assert scaled_jacobians(ext.vertices, ext.hexes).min() > 1 - 1e-9
    fitted = fit_boundary(ext.vertices, ext.hexes, mesh, hex_size=0.25)
    assert on_surface(fitted.vertices[boundary_quads(ext.hexes).ravel()], mesh.vertices, mesh.boundary_faces,
                      tol=1e-9).all()


def test_a_corner_whose_walk_a_flat_tet_blocks_is_found_from_the_neighbouring_cells():
    mesh = box_mesh(4)
    R, t = identity_transitions(mesh)
    centroids = mesh.vertices[mesh.tets].mean(axis=1)
    inner_cube = np.flatnonzero(np.all((centroids > 0.25) & (centroids < 0.5), axis=1))
    corners = np.array([1.0, 1.0, 1.0]) + HEX_CORNER_OFFSETS
    blocked = 0
    for tet in inner_cube:
        uv = 4.0 * mesh.vertices[mesh.tets]
        uv[tet, 3] = uv[tet, :3].mean(axis=0)  # a flat image: walks stop before it
        charts = _Charts(mesh, uv, R, t)
        holds_centre = charts.bary(inner_cube, np.full((len(inner_cube), 3), 1.5)).min(axis=1) > -1e-9
        start = inner_cube[holds_centre & (inner_cube != tet)][0]
        status = _walk(charts, np.full(8, start), np.full((8, 3), 1.5), corners.astype(float))[2]
        blocked += bool(np.any(status == 2))
        ext = extract_hexes(mesh, uv, R, t, hex_size=0.25)
        # the inner cell's corners are corners of its neighbours too, whose walks find them
        assert ext.hexes.shape == (64, 8) and len(ext.vertices) == 125 and ext.skipped == {}
        assert np.allclose(ext.vertices * 4, np.rint(ext.vertices * 4), atol=1e-9)
        assert scaled_jacobians(ext.vertices, ext.hexes).min() > 1 - 1e-9
    assert blocked >= 4  # most flat tets block a walk of the inner cell (the old code skipped it)


def test_a_map_whose_every_cell_is_lost_gives_no_cells_and_says_why():
    # a cube's map folded through itself: two cells are found, and every corner walk of both is
    # blocked by a flipped tet (this indexed an empty vertex list: the paper's genus3 mesh crashed)
    mesh = box_mesh(1)
    R, t = identity_transitions(mesh)
    uv = np.array([[1.7, 2.4, 2.1], [1.7, 2.4, 0.1], [1.7, 0.4, 2.1], [1.7, 0.4, 0.1],
                   [1.72, 0.36, 0.04], [1.72, 0.36, 2.08], [1.72, 2.4, 0.04], [-0.3, 0.4, 0.1]])
    det = np.linalg.det(uv[mesh.tets][:, 1:] - uv[mesh.tets][:, :1])
    assert np.any(det < 0) and np.any(det > 0)
    ext = extract_hexes(mesh, uv[mesh.tets], R, t, hex_size=0.5)
    assert ext.hexes.shape == (0, 8) and len(ext.vertices) == 0
    assert ext.skipped == {"walk through a flipped tet": 2}


def test_copies_of_a_grid_point_are_one_vertex_and_corners_of_one_cell_never_are():
    h = 1.0
    p = np.array([[0.0, 0.0, 0.0],   # cell 0, in the domain, lattice point A
                  [0.5, 0.0, 0.0],   # cell 1, in the domain, A: a copy in another sheet of a fold
                  [3.0, 0.0, 0.0],   # cell 2, in the domain, A: 3 h away, another grid point
                  [9.0, 0.0, 0.0],   # cell 3, extrapolated, lattice point B
                  [9.6, 0.0, 0.0],   # cell 4, extrapolated, B from another tet (beyond outside_tol)
                  [9.1, 0.0, 0.0],   # cell 3 again, extrapolated, lattice point C: near B, same cell
                  [20.0, 0.0, 0.0],  # cell 5, in the domain, D
                  [20.0, 0.0, 0.0]])  # cell 6, in the domain, E: the same point of the map
    outside = np.array([False, False, False, True, True, True, False, False])
    keys = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0], [0, 1, 1, 0],
                     [0, 5, 5, 5], [0, 6, 6, 6]], dtype=float)
    cells = np.array([0, 1, 2, 3, 4, 3, 5, 6])
    lab = _corner_vertices(p, outside, keys, cells, tol=1e-9, outside_tol=0.35 * h, same_point_tol=1.0 * h)
    assert lab[0] == lab[1] != lab[2]
    assert lab[3] == lab[4] != lab[5]
    assert lab[6] == lab[7]
    assert len(np.unique(lab)) == 5
