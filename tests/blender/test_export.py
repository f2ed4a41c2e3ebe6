"""Export writes the field npz, frames as text and curves as .obj polylines, from the .blend."""

import numpy as np
import bpy
import pytest

from framefield_addon.blender import results
from framefield_addon.compute import Settings, compute_field


def _read_obj(path):
    vertices, lines = [], []
    for row in open(path, encoding="utf-8"):
        parts = row.split()
        if parts and parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts and parts[0] == "l":
            lines.append([int(x) - 1 for x in parts[1:]])
    return np.array(vertices).reshape(-1, 3), lines


def test_export_after_save_and_reload(prism, tmp_path):
    coll, data = compute_field(bpy.context, prism, Settings(tet_size=0.2, max_iterations=20))
    blend = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    prism = bpy.data.objects["Prism"]
    # A result object as active object exports its source's field.
    bpy.context.view_layer.objects.active = results.field_object(prism)
    target = tmp_path / "out" / "prism.npz"
    target.parent.mkdir()
    assert bpy.ops.framefield.export(filepath=str(target)) == {'FINISHED'}
    assert sorted(p.name for p in target.parent.iterdir()) == ["prism.npz", "prism_frames.txt",
                                                               "prism_singular.obj"]
    with np.load(target) as field:
        for name in ("vertices", "tets", "rotations", "coeffs", "boundary", "energy_density"):
            np.testing.assert_array_equal(field[name], data[name])
        assert str(field["variety"]) == "octahedral"
        np.testing.assert_array_equal(field["singular_curve_offsets"], data["singular_curve_offsets"])
    frames = np.loadtxt(target.parent / "prism_frames.txt")
    np.testing.assert_allclose(frames, data["coeffs"], rtol=1e-7, atol=1e-9)

    vertices, lines = _read_obj(target.parent / "prism_singular.obj")
    polylines = [line for kind_lines in results.curves_by_type(data).values() for line in kind_lines
                 if len(line) >= 2]
    assert len(lines) == len(polylines)
    expected = np.concatenate(polylines) if polylines else np.zeros((0, 3))
    got = np.concatenate([vertices[idx] for idx in lines]) if lines else np.zeros((0, 3))
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-8)


def test_export_is_greyed_out_without_a_field(cube, tmp_path):
    assert not bpy.ops.framefield.export.poll()
    with pytest.raises(RuntimeError, match="run Compute first"):
        bpy.ops.framefield.export(filepath=str(tmp_path / "x.npz"))


def test_export_checks_the_path_first(cube, tmp_path):
    from framefield_addon.blender.export import check_export_path
    with pytest.raises(ValueError, match="must end in .npz"):
        check_export_path(str(tmp_path / "x.txt"))
    with pytest.raises(ValueError, match="does not exist"):
        check_export_path(str(tmp_path / "missing" / "x.npz"))
