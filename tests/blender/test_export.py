"""Export writes the field npz, frames as text and curves as .obj polylines."""

import numpy as np
import bpy

from framefield_addon import results
from framefield_addon.compute import compute_field


def _read_obj(path):
    vertices, lines = [], []
    for row in open(path, encoding="utf-8"):
        parts = row.split()
        if parts and parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts and parts[0] == "l":
            lines.append([int(x) - 1 for x in parts[1:]])
    return np.array(vertices).reshape(-1, 3), lines


def test_export_files(prism, tmp_path):
    from framefield_addon.compute import Settings
    coll, data = compute_field(bpy.context, prism, Settings(edge_length_fac=0.2, max_iterations=20))
    bpy.context.view_layer.objects.active = bpy.data.objects["FrameField Glyphs Prism"]  # result obj works too
    assert bpy.ops.framefield.export(directory=str(tmp_path)) == {'FINISHED'}

    with np.load(tmp_path / "Prism_field.npz") as field:
        assert len(field.files) > 0
    frames = np.loadtxt(tmp_path / "Prism_frames.txt")
    assert frames.shape == data["coeffs"].shape
    np.testing.assert_allclose(frames, data["coeffs"], rtol=1e-7, atol=1e-9)

    vertices, lines = _read_obj(tmp_path / "Prism_singular.obj")
    polylines = [line for kind_lines in results.curves_by_type(data).values() for line in kind_lines
                 if len(line) >= 2]
    assert len(lines) == len(polylines)
    expected = np.concatenate(polylines) if polylines else np.zeros((0, 3))
    got = np.concatenate([vertices[idx] for idx in lines]) if lines else np.zeros((0, 3))
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-5)


def test_export_without_field_is_an_error(cube, tmp_path):
    import pytest
    with pytest.raises(RuntimeError, match="run Compute first"):
        bpy.ops.framefield.export(directory=str(tmp_path))


def test_export_from_blend_data_when_solver_file_is_gone(cube, tmp_path):
    from framefield_addon.compute import Settings
    coll, data = compute_field(bpy.context, cube, Settings(edge_length_fac=0.3, max_iterations=10))
    coll["framefield_field_npz"] = ""  # as after reopening a .blend saved by batch.py
    assert bpy.ops.framefield.export(directory=str(tmp_path), basename="again") == {'FINISHED'}
    with np.load(tmp_path / "again_field.npz") as field:
        np.testing.assert_allclose(field["coeffs"], data["coeffs"], rtol=1e-12)
        np.testing.assert_allclose(field["rotations"], data["rotations"], atol=1e-5)
        np.testing.assert_allclose(field["vertices"], data["vertices"], atol=1e-5)
