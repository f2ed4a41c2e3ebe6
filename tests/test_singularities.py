"""Singular structure: matchings, holonomy, face classes and curves on constructed fields."""

import numpy as np
import pytest

from solver_lib.analysis import polylines as P, singularities as S
from solver_lib.analysis.report import field_report
from solver_lib.analysis.singular_curves import FACE_TYPE_NAMES, assemble_curves
from solver_lib.core.cube_symmetry import matchings
from solver_lib.core.rotations import (cube_group, exp_so3, log_so3, random_rotations, rotation_about_z, rotations_z_to)
from solver_lib.mesh.tetmesh import box_mesh
from solver_lib.mesh.topology import face_topology
from solver_lib.varieties.odeco import anisotropy


def grid_mesh(shape, lo, hi):
    """Box [lo, hi] split into shape cells of 6 Kuhn tets: (vertices, tets) arrays."""
    mesh = box_mesh(shape, lo, hi)
    return np.array(mesh.vertices), np.array(mesh.tets)


def drop_tets(V, T, keep):
    T = T[keep]
    used = np.unique(T)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    return V[used], remap[T]


# The z axis passes through the interior of one column of cells, away from every face and edge,
# so no mesh edge subtends exactly half a turn around it (that would make the matching a tie).
BOX = grid_mesh((8, 8, 4), (-1.03, -0.97, 0.0), (0.97, 1.03, 1.0))


def twist_field(V, k):
    return rotation_about_z(k * np.arctan2(V[:, 1], V[:, 0]))


def torus_mesh_and_field(sign):
    """Box with a hole around the z axis; the frame twists by sign/4 turn about the tangent of the
    circle of radius 1.33 at z = 0.07: R = Rz(phi) Ry(sign * psi / 4)."""
    V, T = grid_mesh((20, 20, 8), (-2.0, -2.0, -0.8), (2.0, 2.0, 0.8))
    c = V[T].mean(axis=1)
    V, T = drop_tets(V, T, np.hypot(c[:, 0], c[:, 1]) > 0.7)
    phi = np.arctan2(V[:, 1], V[:, 0])
    psi = np.arctan2(V[:, 2] - 0.07, np.hypot(V[:, 0], V[:, 1]) - 1.33)
    R = rotation_about_z(phi) @ exp_so3(np.array([0.0, 1.0, 0.0]) * (sign * psi / 4)[:, None])
    return V, T, R


# ----------------------------------------------------------------------------- topology

def test_tet_faces_matches_slow_reference():
    V, T = grid_mesh((2, 2, 1), (0, 0, 0), (1, 1, 1))
    faces, face_tets, tet_face_ids = face_topology(T, len(V))
    ref = {}
    for t, tet in enumerate(T.tolist()):
        for i in range(4):
            key = tuple(sorted(tet[:i] + tet[i + 1:]))
            ref.setdefault(key, []).append(t)
    assert len(faces) == len(ref)
    for f, (row, ft) in enumerate(zip(faces.tolist(), face_tets.tolist())):
        expect = ref[tuple(row)]
        assert sorted(x for x in ft if x >= 0) == sorted(expect)
        assert (ft[1] == -1) == (len(expect) == 1)
    for t in range(len(T)):
        for i in range(4):
            assert tuple(faces[tet_face_ids[t, i]]) == tuple(sorted(np.delete(T[t], i)))


# ----------------------------------------------------------------------------- matching

def test_matching_is_symmetric_and_optimal():
    rng = np.random.default_rng(1)
    Ra, Rb = random_rotations(300, rng), random_rotations(300, rng)
    G = cube_group()
    g_ab = matchings(Ra, Rb)
    g_ba = matchings(Rb, Ra)
    # g_ab = g_ba^-1
    np.testing.assert_array_equal(np.einsum("eij,ejk->eik", G[g_ab], G[g_ba]), np.repeat(np.eye(3)[None], 300, 0))
    # brute force minimum of |R_a - R_b g|
    dist = np.linalg.norm(Ra[:, None] - np.einsum("eij,gjk->egik", Rb, G), axis=(2, 3))
    np.testing.assert_allclose(dist[np.arange(300), g_ab], dist.min(axis=1), atol=1e-12)


def test_matching_recovers_exact_symmetry():
    rng = np.random.default_rng(2)
    G = cube_group()
    h = rng.integers(0, 24, 100)
    Rb = random_rotations(100, rng)
    Ra = Rb @ G[h]
    np.testing.assert_array_equal(matchings(Ra, Rb), h)


def test_holonomy_matches_slow_reference():
    rng = np.random.default_rng(3)
    V, T = BOX
    R = twist_field(V, 0.25) @ exp_so3(0.6 * rng.standard_normal((len(V), 3)))
    faces, _, _ = face_topology(T, len(V))
    H = S.face_holonomies(R, faces, n_vertices=len(V))
    G = cube_group()

    def match(a, b):  # g with R_b g closest to R_a
        return G[np.argmin([np.linalg.norm(R[a] - R[b] @ g) for g in G])]

    for f in rng.choice(len(faces), 60, replace=False):
        a, b, c = faces[f]
        np.testing.assert_array_equal(match(c, a), match(a, c).T)
        ref = match(c, a) @ match(b, c) @ match(a, b)  # transport a -> b -> c -> a
        np.testing.assert_array_equal(G[H[f]], ref)


# ----------------------------------------------------------------------------- classification

@pytest.mark.parametrize("local_angle, tilt_deg, expected", [
    (np.pi / 2, 30.0, "valence3"),
    (-np.pi / 2, 30.0, "valence5"),
    (np.pi / 2, 150.0, "valence5"),  # axis pointing against the normal: the opposite type
    (np.pi / 2, 85.0, "irregular"),  # axis almost in the face plane
    (np.pi, 0.0, "irregular"),
])
def test_classify_single_face_sign_convention(local_angle, tilt_deg, expected):
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])  # walk 0 -> 1 -> 2 is counterclockwise about +z
    t = np.deg2rad(tilt_deg)
    n = np.array([np.sin(t), 0.0, np.cos(t)])
    R0 = rotations_z_to(n[None])[0] @ rotation_about_z(np.array([0.7]))[0]  # frame axis 2 = n
    H = exp_so3(np.array([0.0, 0.0, local_angle]))  # holonomy about the frame's own axis 2
    G = cube_group()
    h = int(np.argmin(np.linalg.norm(G - H, axis=(1, 2))))
    assert np.allclose(G[h], H)
    R = np.stack([R0, R0, R0])
    code = S.classify_faces(V, R, np.array([[0, 1, 2]]), np.array([h]))[0]
    assert FACE_TYPE_NAMES[code] == expected


def test_constant_field_has_no_singular_face():
    V, T = BOX
    for R0 in (np.eye(3), random_rotations(1, 0)[0]):
        s = S.extract_singularities(V, T, np.repeat(R0[None], len(V), 0))
        assert len(s.faces) == 0 and len(s.boundary_faces) == 0 and s.curves == []


@pytest.mark.parametrize("k, expected", [(0.25, "valence3"), (-0.25, "valence5")])
def test_quarter_twist_gives_one_curve_along_z(k, expected):
    V, T = BOX
    s = S.extract_singularities(V, T, twist_field(V, k))
    assert len(s.curves) == 1
    assert s.curve_types == [expected]
    assert set(s.face_types.tolist()) == {expected}
    assert s.curve_end_kinds == [("boundary", "boundary")]
    assert len(s.junctions) == 0
    pts = s.curves[0]
    # The curve stays in the column of cells containing the z axis (cell size 0.25) ...
    assert np.all(np.hypot(pts[:, 0], pts[:, 1]) < 0.25 * np.sqrt(2))
    # ... and runs from the bottom face to the top face.
    assert np.isclose(pts[:, 2].min(), 0.0) and np.isclose(pts[:, 2].max(), 1.0)
    assert s.curve_lengths[0] >= 1.0
    # every singular face lies on that curve: one curve point per singular face centroid
    centroids = V[s.faces].mean(axis=1)
    d = np.linalg.norm(centroids[:, None] - pts[None], axis=2).min(axis=1)
    assert np.all(d < 1e-12)
    summary = s.summary()
    assert summary[f"{expected}_curves"] == 1 and summary["dangling_ends"] == 0


@pytest.mark.parametrize("k", [1 / 3, -1 / 3])
def test_third_turn_about_body_diagonal_is_irregular(k):
    """Frame turning by 120 deg about (1,1,1) (a cube symmetry) going around the z axis."""
    V, T = BOX
    n = np.ones(3) / np.sqrt(3)
    s = S.extract_singularities(V, T, exp_so3(n * (k * np.arctan2(V[:, 1], V[:, 0]))[:, None]))
    assert s.curve_types == ["irregular"]
    assert s.curve_end_kinds == [("boundary", "boundary")]
    angles = np.linalg.norm(log_so3(cube_group()[s.face_holonomy]), axis=1)
    np.testing.assert_allclose(angles, 2 * np.pi / 3)
    # A half turn about z cannot sit on one triangle here (an edge would have to turn > 45 deg):
    # it splits into quarter-turn curves whose total index (#valence3 - #valence5) / 4 is 1/2.
    half = S.extract_singularities(V, T, twist_field(V, 0.5))
    assert len(half.curves) >= 2 and half.summary()["dangling_ends"] == 0
    assert half.curve_types.count("valence3") - half.curve_types.count("valence5") == 2
    assert "irregular" not in half.curve_types


def test_four_index_quarter_zeros_give_four_valence3_curves():
    """2D cross field angle arg(u)/4 with u = (z^4 - c) / (1 - c z^4): four simple zeros, each
    index +1/4, extruded along z -> four valence-3 curves at radius c^(1/4)."""
    V, T = grid_mesh((12, 12, 2), (-1.01, -0.99, 0.0), (0.99, 1.01, 0.4))
    z = V[:, 0] + 1j * V[:, 1]
    c = 0.3
    u = (z**4 - c) / (1 - c * z**4)
    s = S.extract_singularities(V, T, rotation_about_z(np.angle(u) / 4))
    assert len(s.curves) == 4
    assert s.curve_types == ["valence3"] * 4
    assert all(e == ("boundary", "boundary") for e in s.curve_end_kinds)
    centres = np.array([c.mean(axis=0) for c in s.curves])
    np.testing.assert_allclose(np.hypot(centres[:, 0], centres[:, 1]), c**0.25, atol=0.2)


@pytest.mark.parametrize("sign, expected", [(-1, "valence3"), (1, "valence5")])
def test_twist_around_circle_closes_into_loop(sign, expected):
    V, T, R = torus_mesh_and_field(sign)
    s = S.extract_singularities(V, T, R)
    assert len(s.curves) == 1
    assert s.curve_end_kinds == [("loop", "loop")]
    assert s.curve_types == [expected]
    pts = s.curves[0]
    np.testing.assert_allclose(pts[0], pts[-1])
    assert np.all(np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 1.33) < 0.2)
    assert np.all(np.abs(pts[:, 2] - 0.07) < 0.2)
    assert s.summary()["closed_loops"] == 1


def test_result_invariant_under_equivalent_frames():
    rng = np.random.default_rng(7)
    V, T = BOX
    R = twist_field(V, 0.25) @ exp_so3(0.5 * rng.standard_normal((len(V), 3)))  # many singularities
    G = cube_group()
    R2 = R @ G[rng.integers(0, 24, len(V))]
    a = S.extract_singularities(V, T, R)
    b = S.extract_singularities(V, T, R2)
    assert len(a.faces) > 5  # the test is not vacuous
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(a.face_types, b.face_types)
    np.testing.assert_array_equal(a.boundary_faces, b.boundary_faces)
    assert a.curve_types == b.curve_types and a.curve_end_kinds == b.curve_end_kinds
    for ca, cb in zip(a.curves, b.curves):
        np.testing.assert_array_equal(ca, cb)
    # world-space holonomy R_a H R_a^T is the same, although H itself is conjugated
    fa = a.faces[:, 0]
    Wa = R[fa] @ G[a.face_holonomy] @ np.swapaxes(R[fa], 1, 2)
    Wb = R2[fa] @ G[b.face_holonomy] @ np.swapaxes(R2[fa], 1, 2)
    np.testing.assert_allclose(Wa, Wb, atol=1e-12)


def test_consistent_matchings_leave_no_dangling_end():
    rng = np.random.default_rng(11)
    V, T = BOX
    R = twist_field(V, 0.25) @ exp_so3(0.8 * rng.standard_normal((len(V), 3)))
    s = S.extract_singularities(V, T, R)
    assert s.summary()["dangling_ends"] == 0
    faces, face_tets, tet_face_ids = face_topology(T, len(V))
    H = S.face_holonomies(R, faces, n_vertices=len(V))
    per_tet = np.count_nonzero(H[tet_face_ids] != 0, axis=1)
    assert not np.any(per_tet == 1)  # a tet's boundary is a sphere: one singular face cannot be alone
    assert len(s.junctions) == np.count_nonzero(per_tet >= 3)


def test_precomputed_faces_give_same_result():
    V, T = BOX
    R = twist_field(V, -0.25)
    faces, face_tets, _ = face_topology(T, len(V))
    a = S.extract_singularities(V, T, R)
    b = S.extract_singularities(V, T, R, faces=faces[:, ::-1], face_tets=face_tets[:, ::-1])
    np.testing.assert_array_equal(a.faces, b.faces)
    assert a.curve_types == b.curve_types
    np.testing.assert_allclose(a.curve_lengths, b.curve_lengths)


# ----------------------------------------------------------------------------- assembly

def test_assemble_curves_junction_and_dangling_ends():
    V, T = grid_mesh((3, 3, 3), (0, 0, 0), (1, 1, 1))
    faces, face_tets, tet_face_ids = face_topology(T, len(V))
    interior = face_tets[:, 1] >= 0
    # a tet whose 4 faces are all interior: mark 3 of them -> a junction with three one-face arms
    centre = int(np.flatnonzero(np.all(interior[tet_face_ids], axis=1))[0])
    marked = tet_face_ids[centre, :3]
    tet_centroids = V[T].mean(axis=1)
    curves, types, lengths, ends, junctions = assemble_curves(
        face_tets, marked, np.ones(3, dtype=np.int8), V[faces[marked]].mean(axis=1), tet_centroids)
    assert len(curves) == 3
    assert junctions.tolist() == [centre]
    assert sorted(ends) == [("junction", "interior")] * 3
    assert types == ["valence3"] * 3
    for c, length in zip(curves, lengths):
        assert len(c) == 3 and np.allclose(c[0], tet_centroids[centre])
        assert np.isclose(length, np.linalg.norm(np.diff(c, axis=0), axis=1).sum())


# ----------------------------------------------------------------------------- report

def test_anisotropy_and_report():
    q = np.zeros((2, 15))
    q[0, 1:6] = [3, 0, 4, 0, 0]
    q[1, 6:] = 1.0
    np.testing.assert_allclose(anisotropy(q), [5.0, 0.0])
    V, T = BOX
    s = S.extract_singularities(V, T, twist_field(V, 0.25))
    rep = field_report(s, energy=2.5, energy_density=np.array([1.0, 3.0]), coeffs=q)
    assert rep["energy"] == 2.5 and rep["energy_density"]["mean"] == 2.0
    assert rep["anisotropy"]["max"] == 5.0 and rep["valence3_curves"] == 1
    import json
    json.dumps(rep)
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 15\), got \(3, 9\)"):
        anisotropy(np.zeros((3, 9)))


# ----------------------------------------------------------------------------- malformed input

def test_malformed_inputs_raise():
    V, T = grid_mesh((1, 1, 1), (0, 0, 0), (1, 1, 1))
    R = np.repeat(np.eye(3)[None], len(V), 0)
    with pytest.raises(ValueError, match="vertices"):
        S.extract_singularities(V[:, :2], T, R)
    bad = V.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        S.extract_singularities(bad, T, R)
    with pytest.raises(ValueError, match="rotations"):
        S.extract_singularities(V, T, R[:-1])
    refl = R.copy()
    refl[0] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="rotation"):
        S.extract_singularities(V, T, refl)
    with pytest.raises(ValueError, match="rotation"):
        S.extract_singularities(V, T, R * 2.0)
    with pytest.raises(ValueError, match="out of range"):
        S.extract_singularities(V, np.vstack([T, [[0, 1, 2, len(V)]]]), R)
    with pytest.raises(ValueError, match="out of range"):
        S.extract_singularities(V, np.vstack([T, [[0, 1, 2, -1]]]), R)
    with pytest.raises(ValueError, match="shape"):
        S.extract_singularities(V, T[:, :3], R)
    with pytest.raises(ValueError, match="integer"):
        S.extract_singularities(V, T + 0.5, R)
    with pytest.raises(ValueError, match="repeated"):
        S.extract_singularities(V, np.vstack([T, [[0, 0, 1, 2]]]), R)
    with pytest.raises(ValueError, match="both"):
        S.extract_singularities(V, T, R, faces=np.zeros((1, 3), int))
    with pytest.raises(ValueError, match="more than two"):
        S.extract_singularities(V, np.vstack([T, T[:1]]), R)


def test_smooth_polyline_keeps_endpoints_and_straightens_zigzag():
    from solver_lib.analysis.polylines import smooth_polyline

    t = np.linspace(0, 1, 21)
    zigzag = np.column_stack([0.05 * (-1) ** np.arange(21), np.zeros(21), t])
    smooth = smooth_polyline(zigzag, iterations=20)
    np.testing.assert_allclose(smooth[[0, -1]], zigzag[[0, -1]])
    assert np.abs(smooth[5:-5, 0]).max() < 0.2 * np.abs(zigzag[:, 0]).max()  # away from the fixed ends
    theta = np.linspace(0, 2 * np.pi, 13)
    loop = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(13)])
    smoothed_loop = smooth_polyline(loop, iterations=3)
    np.testing.assert_allclose(smoothed_loop[0], smoothed_loop[-1])


def test_smoothed_twist_curve_is_close_to_the_axis_length():
    # The raw curve alternates face and tet centroids, so it zigzags around the z axis; the
    # display curve is near the true length 1 and stays within one cell of the axis.
    V, T = BOX
    jitter = np.random.default_rng(5).uniform(-0.06, 0.06, V.shape) * [1, 1, 0]
    inner = (np.abs(V[:, 2] - 0.5) < 0.49)
    V = V + jitter * inner[:, None]
    s = S.extract_singularities(V, T, twist_field(V, 0.25))
    (raw,) = s.curves
    smooth = P.smooth_polyline(raw)
    assert P.polyline_length(raw) > 1.15
    assert abs(P.polyline_length(smooth) - 1.0) < 0.04
    np.testing.assert_allclose(smooth[[0, -1]], raw[[0, -1]])
    assert np.hypot(smooth[:, 0], smooth[:, 1]).max() <= np.hypot(raw[:, 0], raw[:, 1]).max()
    # Resampling alone keeps the polyline (uniform spacing, same endpoints and length up to chords).
    resampled = P.resample_polyline(raw, 0.01)
    assert P.polyline_length(resampled) <= P.polyline_length(raw) + 1e-12
    assert P.polyline_length(resampled) > 0.97 * P.polyline_length(raw)


def test_smoothing_keeps_a_circle_round():
    t = np.linspace(0.0, 2 * np.pi, 200)
    noisy = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)
    noisy[:-1] += 0.01 * np.random.default_rng(1).standard_normal((199, 3))
    noisy[-1] = noisy[0]
    smooth = P.smooth_polyline(noisy)
    np.testing.assert_allclose(smooth[0], smooth[-1])  # still closed
    # Laplacian smoothing pulls a circle in by about width^2 / (2 radius): ~2% here.
    radius = np.linalg.norm(smooth[:, :2], axis=1)
    assert abs(np.median(radius) - 1.0) < 0.025 and np.ptp(radius) < 0.02
    assert abs(P.polyline_length(smooth) - 2 * np.pi) < 0.2
