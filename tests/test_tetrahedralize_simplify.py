"""The surface simplified before fTetWild stays inside fTetWild's envelope, and so does the tet mesh;
the winding numbers that fill open surfaces agree with their direct formula."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from solver_lib.core.validation import MeshWarning
from solver_lib.mesh.simplify import simplify_surface
from solver_lib.mesh.surface_distance import (barycentric_grid, distance_to_surface, hausdorff_distance,
                                              point_triangle_distance)
from solver_lib.mesh.tetrahedralize import (_winding_numbers, enclosed_volume, envelope_for, surface_topology,
                                            tetrahedralize)

# dense samples (resolution 6: 28 a triangle, 32 nearest triangles) for the checks, far denser than
# the simplifier's own (10 a triangle of the input, 6 nearest triangles)
DENSE = 6


def _subdivide(vertices, triangles):
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = len(vertices) + inverse.reshape(-1, 3)
    vertices = np.vstack([vertices, vertices[unique].mean(1)])
    a, b, c = triangles.T
    ab, bc, ca = mid.T
    return vertices, np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def bumpy_sphere(levels):
    """Octahedron subdivided ``levels`` times (8 * 4**levels triangles), pushed onto a bumpy sphere."""
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    for _ in range(levels):
        v, f = _subdivide(v, f)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    r = 1 + 0.15 * np.sin(3 * v[:, 0]) * np.sin(4 * v[:, 1]) + 0.05 * np.cos(7 * v[:, 2])
    return v * r[:, None], f


def _euler(vertices, triangles):
    edges = np.unique(np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1), axis=0)
    return len(np.unique(triangles)) - len(edges) + len(triangles)


def test_point_triangle_distance_known_answers_and_dense_reference():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    assert point_triangle_distance(np.array([0.2, 0.2, 0.7]), a, b, c) == pytest.approx(0.7)
    assert point_triangle_distance(np.array([-3.0, -4, 0]), a, b, c) == pytest.approx(5.0)
    assert point_triangle_distance(np.array([1.0, 1, 0]), a, b, c) == pytest.approx(np.sqrt(0.5))
    rng = np.random.default_rng(0)
    p = rng.normal(size=(200, 3))
    tri = rng.normal(size=(200, 3, 3))
    exact = point_triangle_distance(p, tri[:, 0], tri[:, 1], tri[:, 2])
    grid = barycentric_grid(60)
    dense = np.linalg.norm(np.einsum("sk,tkd->tsd", grid, tri) - p[:, None], axis=2).min(1)
    # the grid's nearest point is at most a grid cell from the true nearest point
    cell = np.max(np.linalg.norm(tri - tri[:, [1, 2, 0]], axis=2), axis=1) / 60
    assert np.all(exact <= dense + 1e-12)
    assert np.all(exact >= dense - cell)


def _reference_point_triangle_distance(p, a, b, c):
    """The plain formulation (n, 3)-array at a time: plane distance where the projection falls
    inside, else the nearest of the three edges."""
    def segment(p, a, b):
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)

    n = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)
    d = np.einsum("ij,ij->i", p - a, n) / np.maximum(nn, 1e-300)
    q = p - d[:, None] * n  # projection onto the plane
    inside = (nn > 0) & np.all([np.einsum("ij,ij->i", np.cross(y - x, q - x), n) >= 0
                                for x, y in ((a, b), (b, c), (c, a))], axis=0)
    edge = np.minimum(np.minimum(segment(p, a, b), segment(p, b, c)), segment(p, c, a))
    return np.where(inside, np.abs(d) * np.sqrt(np.maximum(nn, 1e-300)), edge)


def test_point_triangle_distance_agrees_with_the_plain_formulation():
    # random pairs, points near the plane, near-degenerate and degenerate triangles, broadcast shapes
    rng = np.random.default_rng(3)
    m = 50_000  # several blocks of the vectorized kernel
    p, tri = rng.normal(size=(m, 3)), rng.normal(size=(m, 3, 3))
    near = tri.mean(1) + 1e-7 * rng.normal(size=(m, 3))
    sliver = tri.copy()
    sliver[:, 2] = sliver[:, 0] + 1e-9 * rng.normal(size=(m, 3))
    point = np.repeat(tri[:, :1], 3, axis=1)  # all corners equal
    for pts, t in ((p, tri), (near, tri), (p, sliver), (p, point)):
        fast = point_triangle_distance(pts, t[:, 0], t[:, 1], t[:, 2])
        np.testing.assert_allclose(fast, _reference_point_triangle_distance(pts, t[:, 0], t[:, 1], t[:, 2]),
                                   rtol=1e-9, atol=1e-12)
    fan = rng.normal(size=(40, 7, 3, 3))
    broadcast = point_triangle_distance(p[:40, None], fan[:, :, 0], fan[:, :, 1], fan[:, :, 2])
    assert broadcast.shape == (40, 7)
    flat = _reference_point_triangle_distance(np.repeat(p[:40], 7, axis=0), *(fan[:, :, j].reshape(-1, 3)
                                                                             for j in range(3)))
    np.testing.assert_allclose(broadcast.ravel(), flat, rtol=1e-9, atol=1e-12)
    assert point_triangle_distance(np.zeros(3), np.zeros(3), np.eye(3)[0], np.eye(3)[1]).shape == ()


def test_distance_to_surface_is_exact_on_a_fine_surface():
    v, f = bumpy_sphere(3)
    rng = np.random.default_rng(1)
    p = rng.uniform(-1.2, 1.2, size=(50, 3))
    fast, _ = distance_to_surface(p, v, f, k=16)
    tri = v[f]
    brute = point_triangle_distance(p[:, None], tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]).min(1)
    np.testing.assert_allclose(fast, brute, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def simplified():
    v, f = bumpy_sphere(5)  # 8192 triangles, edges ~ 0.03 of the diagonal
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    tolerance, max_edge = 2e-3 * diag, 0.05 * diag
    return v, f, simplify_surface(v, f, tolerance=tolerance, max_edge=max_edge), tolerance, max_edge


def test_simplified_surface_within_tolerance_both_ways(simplified):
    v, f, s, tolerance, _ = simplified
    assert len(s.triangles) < 0.6 * len(f)
    to_input, from_input = hausdorff_distance(s.vertices, s.triangles, v, f, resolution=DENSE)
    assert to_input <= tolerance
    assert from_input <= tolerance
    assert s.max_distance_to_input <= tolerance and s.max_distance_from_input <= tolerance


def test_simplified_surface_is_a_closed_sphere_made_of_input_vertices(simplified):
    v, f, s, _, max_edge = simplified
    topo = surface_topology(s.triangles, len(s.vertices))
    assert topo == {"boundary_edges": 0, "nonmanifold_edges": 0, "shells": 1}
    assert _euler(s.vertices, s.triangles) == _euler(v, f) == 2
    # half-edge collapses keep input positions
    d, _ = cKDTree(v).query(s.vertices)
    assert np.all(d == 0)
    edges = s.vertices[s.triangles] - s.vertices[s.triangles[:, [1, 2, 0]]]
    longest_input = np.max(np.linalg.norm(v[f] - v[f[:, [1, 2, 0]]], axis=2))
    assert np.linalg.norm(edges, axis=2).max() <= max(max_edge, longest_input) + 1e-12
    # orientation kept: the same signed volume, to within the tolerance times the area
    def volume(x, t):
        p = x[t]
        return np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6

    assert volume(s.vertices, s.triangles) == pytest.approx(volume(v, f), rel=0.02)


def test_open_surface_keeps_its_boundary():
    v, f = bumpy_sphere(4)
    f = f[v[f].mean(1)[:, 2] < 0.5]  # cut a cap off
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    s = simplify_surface(v, f, tolerance=3e-3 * diag, max_edge=0.1 * diag)
    assert len(s.triangles) < len(f)

    def boundary(x, t):
        e = np.sort(t[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
        u, counts = np.unique(e, axis=0, return_counts=True)
        return {tuple(map(tuple, np.round(x[pair], 12))) for pair in u[counts == 1]}

    assert boundary(s.vertices, s.triangles) == boundary(v, f)


def test_bad_tolerance_refused():
    v, f = bumpy_sphere(1)
    with pytest.raises(ValueError, match="positive"):
        simplify_surface(v, f, tolerance=0.0, max_edge=1.0)


def test_tet_mesh_boundary_stays_within_the_envelope_of_the_input():
    # fTetWild's optimization on (the default): unoptimized meshes may have a zero-volume tet,
    # which tetrahedralize drops, leaving a cavity whose faces are boundary faces
    v, f = bumpy_sphere(4)
    tet_size = 0.08
    stats = {}
    mesh = tetrahedralize(v, f, tet_size=tet_size, stats=stats)
    assert stats["input_triangles"] == len(f)
    assert stats["simplified_triangles"] < 0.8 * len(f)
    assert not stats["tetwild_simplify"]  # closed: ours alone, so the envelope below is all ours and fTetWild's
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    envelope = envelope_for(tet_size) * diag
    to_input, from_input = hausdorff_distance(mesh.vertices, mesh.boundary_faces, v, f, resolution=4)
    assert to_input <= envelope
    assert from_input <= envelope


def test_open_surface_is_simplified_by_ftetwild_too():
    # ours keeps an open surface's boundary vertices (slivers fan to them): fTetWild's own collapses run as well
    v, f = bumpy_sphere(3)
    f = f[v[f].mean(1)[:, 2] < 0.6]  # a hole at the top
    stats = {}
    with pytest.warns(MeshWarning, match="open"):
        mesh = tetrahedralize(v, f, tet_size=0.1, stats=stats)
    assert stats["tetwild_simplify"]
    assert stats["simplified_triangles"] < len(f)
    assert mesh.total_volume == pytest.approx(enclosed_volume(v, f), rel=0.1)


def _direct(points, vertices, triangles):
    """Van Oosterom-Strackee solid angles summed per point, one point at a time (the reference)."""
    tri = vertices[triangles]
    out = np.empty(len(points))
    for i, p in enumerate(points):
        a, b, c = (tri[:, j] - p for j in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ti,ti->t", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ti,ti->t", a, b) * lc + np.einsum("ti,ti->t", b, c) * la
               + np.einsum("ti,ti->t", c, a) * lb)
        out[i] = np.arctan2(det, den).sum() / (2 * np.pi)
    return out


def test_winding_numbers_match_the_direct_formula_on_an_open_surface():
    v, f = bumpy_sphere(3)
    f = f[v[f].mean(1)[:, 2] < 0.6]  # open: winding numbers between 0 and 1 near the hole
    points = np.random.default_rng(1).uniform(-1.4, 1.4, (400, 3))
    direct = _direct(points, v, f)
    assert np.ptp(direct) > 0.5 and np.any((direct > 0.1) & (direct < 0.9))
    np.testing.assert_allclose(_winding_numbers(points, v, f), direct, atol=1e-9)
    # far from the origin the expansion is taken about the surface's own box: no cancellation
    offset = np.array([3e6, -1e6, 2e6])
    np.testing.assert_allclose(_winding_numbers(points + offset, v + offset, f), direct, atol=1e-6)


def test_winding_numbers_of_a_closed_surface_are_one_inside_zero_outside():
    v, f = bumpy_sphere(2)
    inside = 0.5 * np.random.default_rng(2).uniform(-1, 1, (50, 3)) / np.sqrt(3)
    outside = np.random.default_rng(3).normal(size=(50, 3))
    outside *= 3.0 / np.linalg.norm(outside, axis=1, keepdims=True)
    np.testing.assert_allclose(_winding_numbers(inside, v, f), 1.0, atol=1e-9)
    np.testing.assert_allclose(_winding_numbers(outside, v, f), 0.0, atol=1e-9)
    np.testing.assert_allclose(_winding_numbers(inside, v, f[:, ::-1]), -1.0, atol=1e-9)


def test_optimization_options_reach_ftetwild(monkeypatch):
    # fTetWild's own defaults unless given; pytetwild refuses unknown names, so the real run checks them too
    from solver_lib.mesh import tetwild_process

    real, seen = tetwild_process.run_tetwild, []

    def spy(vertices, triangles, **options):
        seen.append(options)
        return real(vertices, triangles, **options)

    monkeypatch.setattr(tetwild_process, "run_tetwild", spy)
    v, f = bumpy_sphere(2)
    default = tetrahedralize(v, f, tet_size=0.2)
    capped = tetrahedralize(v, f, tet_size=0.2, stop_energy=12.5, max_opt_passes=1)
    assert (seen[0]["stop_energy"], seen[0]["num_opt_iter"]) == (10.0, 80)
    assert (seen[1]["stop_energy"], seen[1]["num_opt_iter"]) == (12.5, 1)
    for mesh in (default, capped):
        assert mesh.total_volume == pytest.approx(enclosed_volume(v, f), rel=0.05)


@pytest.mark.parametrize("bad", [{"stop_energy": 3.0}, {"stop_energy": float("nan")}, {"stop_energy": float("inf")},
                                 {"max_opt_passes": -1}, {"max_opt_passes": 2.5}])
def test_bad_optimization_options_refused(bad, monkeypatch):
    from solver_lib.mesh import tetwild_process

    monkeypatch.setattr(tetwild_process, "run_tetwild", lambda *a, **k: pytest.fail("fTetWild started"))
    v, f = bumpy_sphere(1)
    with pytest.raises(ValueError, match="stop_energy|max_opt_passes"):
        tetrahedralize(v, f, tet_size=0.2, **bad)


def test_open_surface_budget_needs_its_volume_only_near_the_limit(monkeypatch):
    # the winding-number volume is at most the box's: a box within the budget decides without it
    import solver_lib.mesh.tetrahedralize as tetrahedralize_module

    v, f = bumpy_sphere(3)
    f = f[v[f].mean(1)[:, 2] < 0.6]  # its unused vertices must not count
    real, calls = tetrahedralize_module._winding_number_volume, []

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(tetrahedralize_module, "_winding_number_volume", counted)
    estimate = tetrahedralize_module.estimate_tet_count(v, f, tet_size=0.1)
    assert len(calls) == 1
    used, compact = np.unique(f, return_inverse=True)
    assert tetrahedralize_module.estimate_tet_count(v[used], compact.reshape(-1, 3), tet_size=0.1) == estimate
    assert tetrahedralize_module.tet_count_above(v, f, tet_size=0.1, limit=estimate - 1) == estimate
    assert tetrahedralize_module.tet_count_above(v, f, tet_size=0.1, limit=estimate) is None
    calls.clear()
    with pytest.warns(MeshWarning, match="open"):
        tetrahedralize(v, f, tet_size=0.1)  # default budget, far above the box's count
    assert len(calls) == 0
    with pytest.warns(MeshWarning, match="open"), pytest.raises(ValueError, match=f"about {estimate:,} tets"):
        tetrahedralize(v, f, tet_size=0.1, max_tets=estimate - 1)
    assert len(calls) == 1
    with pytest.warns(MeshWarning, match="open"):
        mesh = tetrahedralize(v, f, tet_size=0.1, max_tets=estimate)  # the box is above it, the volume is not
    assert len(calls) == 2
    assert mesh.n_tets > 0
