"""The field file schema: npz keys and shapes, curve packing, OBJ polylines and frames text."""

from types import SimpleNamespace

import numpy as np
import pytest

from solver_lib import fieldio
from solver_lib.analysis.singularities import extract_singularities
from solver_lib.core.rotations import random_rotations, rotation_about_z
from solver_lib.mesh.tetmesh import box_mesh
from solver_lib.varieties.odeco import anisotropy

# The z axis runs inside one column of cells, off every face and edge (see test_singularities).
BOX = box_mesh((8, 8, 4), (-1.03, -0.97, 0.0), (0.97, 1.03, 1.0))


def twist(V, k):
    return rotation_about_z(k * np.arctan2(V[:, 1], V[:, 0]))


def read_obj(path):
    """(vertices (P, 3), polylines as 0-based index lists, group name of each polyline)."""
    vertices, lines, groups, group = [], [], [], None
    for row in path.read_text().splitlines():
        parts = row.split()
        if parts and parts[0] == "v":
            vertices.append([float(x) for x in parts[1:]])
        elif parts and parts[0] == "l":
            lines.append([int(x) - 1 for x in parts[1:]])
            groups.append(group)
        elif parts and parts[0] == "o":
            group = parts[1]
    return np.array(vertices).reshape(-1, 3), lines, groups


def fake_result(variety, d, singular=None, seed=0):
    """An object with FieldResult's attributes (the writer reads nothing else)."""
    rng = np.random.default_rng(seed)
    V, T = np.array(BOX.vertices), np.array(BOX.tets)
    n = len(V)
    return SimpleNamespace(
        vertices=V, tets=T.astype(np.int32), rotations=random_rotations(n, rng), scales=np.ones((n, 3)),
        coeffs=rng.standard_normal((n, d)), boundary=np.array(BOX.boundary_vertices),
        constrained=np.array(BOX.boundary_vertices), normals=np.zeros((n, 3)),
        energy_density=rng.uniform(size=n), energy=1.25, variety=variety, method="mmbo", seed=7,
        history=[{"stage": "init", "energy": None}, {"stage": "mmbo", "energy": 2.0}],
        stop_reasons={"mmbo": "iteration cap reached"}, singular=singular)


def test_curve_arrays_and_obj_round_trip(tmp_path):
    V, T = np.array(BOX.vertices), np.array(BOX.tets)
    s = extract_singularities(V, T, twist(V, 0.25))
    flat = fieldio.curve_arrays(s)
    off = flat["singular_curve_offsets"]
    assert off[0] == 0 and off[-1] == len(flat["singular_curve_points"]) and len(off) == len(s.curves) + 1
    for i, c in enumerate(s.curves):
        np.testing.assert_array_equal(flat["singular_curve_points"][off[i]:off[i + 1]], c)
    assert flat["singular_curve_types"].tolist() == s.curve_types
    assert flat["singular_curve_end_kinds"].shape == (1, 2)
    path = tmp_path / "curves.obj"
    lines = s.curves + [np.array([[0.0, 0, 0], [1, 2, 3]])]
    fieldio.write_obj(path, lines)
    verts, polys, groups = read_obj(path)
    assert len(polys) == 2 and groups == [None, None]
    for p, ref in zip(polys, lines):
        np.testing.assert_allclose(verts[p], ref, rtol=1e-8)
    empty = fieldio.curve_arrays(extract_singularities(V, T, np.repeat(np.eye(3)[None], len(V), 0)))
    assert empty["singular_curve_points"].shape == (0, 3) and empty["singular_curve_offsets"].tolist() == [0]


def test_obj_groups_single_points_and_comment(tmp_path):
    a = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    b = np.array([[2.0, 2, 2], [3, 3, 3]])
    lone = np.array([[5.0, 5, 5]])
    path = tmp_path / "groups.obj"
    fieldio.write_obj(path, {"valence3": [a, lone], "valence5": [b]}, comment="test curves")
    text = path.read_text().splitlines()
    assert text[0] == "# test curves"
    assert [t for t in text if t.startswith("o ")] == ["o valence3", "o valence5"]
    verts, polys, groups = read_obj(path)
    assert len(verts) == 6  # the single point is written, without an l line
    assert groups == ["valence3", "valence5"]
    np.testing.assert_array_equal(verts[polys[0]], a)
    np.testing.assert_array_equal(verts[polys[1]], b)
    with pytest.raises(ValueError, match="NaN"):
        fieldio.write_obj(tmp_path / "bad.obj", [a * np.nan])
    assert not (tmp_path / "bad.obj").exists()


def test_pack_and_unpack_polylines_are_inverse():
    rng = np.random.default_rng(0)
    lines = [rng.standard_normal((k, 3)) for k in (3, 0, 1, 5)]
    points, offsets = fieldio.pack_polylines(lines)
    assert points.shape == (9, 3) and offsets.tolist() == [0, 3, 3, 4, 9]
    back = fieldio.unpack_polylines(points, offsets)
    assert len(back) == 4
    for got, ref in zip(back, lines):
        np.testing.assert_array_equal(got, ref.reshape(-1, 3))
    with pytest.raises(ValueError, match="offsets"):
        fieldio.unpack_polylines(points, [0, 3, 8])
    with pytest.raises(ValueError, match="offsets"):
        fieldio.unpack_polylines(points, [0, 5, 3, 9])


@pytest.mark.parametrize("variety, d", [("octahedral", 9), ("odeco", 15)])
def test_field_npz_keys_shapes_and_values(tmp_path, variety, d):
    V = np.array(BOX.vertices)
    structure = extract_singularities(V, np.array(BOX.tets), twist(V, -0.25))
    result = fake_result(variety, d, singular=structure)
    path = tmp_path / "field.npz"
    fieldio.save_npz(result, path)
    data = fieldio.load_npz(path)
    n = len(V)
    base = {"vertices": (n, 3), "tets": (BOX.n_tets, 4), "rotations": (n, 3, 3), "scales": (n, 3),
            "coeffs": (n, d), "boundary": (n,), "constrained": (n,), "normals": (n, 3),
            "energy_density": (n,), "energy": (), "variety": (), "method": (), "seed": (),
            "history_energy": (2,), "history_stage": (2,), "stop_reason_stage": (1,), "stop_reason": (1,)}
    curves = {"singular_curve_points", "singular_curve_offsets", "singular_curve_types",
              "singular_curve_lengths", "singular_curve_end_kinds", "singular_faces",
              "singular_face_types", "singular_junctions"}
    extra = {"anisotropy"} if variety == "odeco" else set()
    assert set(data) == set(base) | curves | extra
    for key, shape in base.items():
        assert data[key].shape == shape, key
    assert data["tets"].dtype == np.int64 and data["boundary"].dtype == bool
    assert str(data["variety"]) == variety and int(data["seed"]) == 7 and float(data["energy"]) == 1.25
    np.testing.assert_array_equal(data["history_energy"], [np.nan, 2.0])
    assert data["history_stage"].tolist() == ["init", "mmbo"]
    assert data["stop_reason_stage"].tolist() == ["mmbo"] and data["stop_reason"].tolist() == ["iteration cap reached"]
    np.testing.assert_array_equal(data["coeffs"], result.coeffs)
    if extra:
        np.testing.assert_array_equal(data["anisotropy"], anisotropy(result.coeffs))
    grouped = fieldio.curves_by_type(data)
    assert sorted(grouped) == sorted(set(structure.curve_types))
    for kind, lines in grouped.items():
        ref = [c for c, t in zip(structure.curves, structure.curve_types) if t == kind]
        assert len(lines) == len(ref)
        for got, want in zip(lines, ref):
            np.testing.assert_array_equal(got, want)


def test_field_without_singular_structure_has_no_curves(tmp_path):
    result = fake_result("octahedral", 9)
    fieldio.save_npz(result, tmp_path / "f.npz")
    data = fieldio.load_npz(tmp_path / "f.npz")
    assert not any(key.startswith(fieldio.CURVE_PREFIX) for key in data)
    assert fieldio.curves_by_type(data) == {}


def test_save_arrays_needs_npz_name(tmp_path):
    with pytest.raises(ValueError, match="npz"):
        fieldio.save_arrays(tmp_path / "f.txt", {"a": np.zeros(2)})
    assert list(tmp_path.iterdir()) == []


def test_frames_text_round_trip(tmp_path):
    coeffs = np.random.default_rng(3).standard_normal((20, 15))
    path = tmp_path / "frames.txt"
    fieldio.write_frames(path, coeffs)
    assert path.read_text().splitlines()[0] == "# 15 coefficients per frame, one frame per line"
    np.testing.assert_allclose(np.loadtxt(path), coeffs, rtol=1e-8, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        fieldio.write_frames(tmp_path / "f2.txt", coeffs[0])
