"""Hex Mesh in Blender: the operator runs the mesher in the worker on the result's packed field,
the hex objects join the result (parented to the source, replacing an earlier hex mesh), agree
with solver_lib's hex_mesh on the same arrays, export through meshio, and cancelling (Esc or a
cancel callback) leaves no hex objects."""

import time
import types

import bpy
import numpy as np
import pytest

from conftest import solved_arrays
from framefield_addon.blender import hexmesh_results, results
from framefield_addon.compute import ComputeCancelled, hex_mesh_field, start_hex_job
from framefield_addon.operators import FRAMEFIELD_OT_hex_mesh

HEX_SIZE = 0.5  # 2x2x2 cube: 64 hexes


def _reference(source, hex_size):
    from framefield_addon.solver_lib.hexmesh.mesher import hex_mesh
    from framefield_addon.solver_lib.mesh.tetmesh import TetMesh

    arrays = solved_arrays(source)
    mesh = TetMesh.from_arrays(arrays["vertices"], arrays["tets"])
    return hex_mesh(mesh, arrays["rotations"][mesh.vertex_map], hex_size=hex_size)


def test_hex_mesh_operator_builds_hexes_that_match_the_solver(computed_cube, tmp_path):
    cube = computed_cube
    bpy.context.view_layer.objects.active = cube
    assert bpy.ops.framefield.hex_mesh(hex_size=HEX_SIZE) == {'FINISHED'}
    cells = hexmesh_results.hex_cells_object(cube)
    lines, = results.result_objects(cube, "hex_isolines")
    coll = results.find_results(cube)
    for obj in (cells, lines):
        assert obj.parent == cube and obj.name in coll.objects
    assert lines.type == 'CURVES' and len(lines.data.curves) == lines["edge_count"] > 0

    reference = _reference(cube, HEX_SIZE)
    vertices, hexes, sj_min = hexmesh_results.hex_arrays(cube)
    assert cells["hex_count"] == len(hexes) == len(reference.hexes) > 0
    np.testing.assert_allclose(vertices, reference.vertices, atol=1e-9)
    np.testing.assert_array_equal(hexes, reference.hexes)
    assert np.all(sj_min > 0) and cells["min_scaled_jacobian"] > 0
    assert len(cells.data.polygons) == 6 * len(hexes)
    # the cube's creases and corners, and how many the hexes meet, as the solver reported them
    found = hexmesh_results.hex_features(cells)
    assert (found["curves"], found["corners"]) == (12, 8)
    assert (found["curves_met"], found["corners_met"]) == (reference.report.features.curves_met,
                                                           reference.report.features.corners_met)
    # Outermost cell corners: the cube's faces pulled in by the shrink of half a hex (fTetWild
    # tets differ per run, so the hex corners on the faces only up to a small tolerance).
    shrink = hexmesh_results.DEFAULT_SHRINK
    assert _extent_in_cube(cells, cube) == pytest.approx(1 - 0.5 * HEX_SIZE * (1 - shrink), abs=1e-2)

    # A second run replaces the first; on a source moved since, the hexes follow it.
    cube.location.x += 3.0
    bpy.context.view_layer.update()
    assert bpy.ops.framefield.hex_mesh(hex_size=0.4) == {'FINISHED'}
    assert len(hexmesh_results.hex_objects(cube)) == 2
    cells = hexmesh_results.hex_cells_object(cube)
    # 5^3 on an exact cube; fTetWild's tets differ per run: they may cost a cell at the boundary,
    # or the rounding may give one axis of the 2-unit cube 4 cells of 0.5 (5 x 5 x 4, all valid)
    count = cells["hex_count"]
    assert count == len(_reference(cube, 0.4).hexes)
    assert 120 <= count <= 125 or count == 100
    bpy.context.view_layer.update()
    assert _extent_in_cube(cells, cube) == pytest.approx(1 - 0.5 * 0.4 * (1 - shrink), abs=1e-2)

    from test_panels import _draw
    from framefield_addon import ui
    labels = [text for kind, text in _draw(ui.VIEW3D_PT_framefield_hex_mesh, bpy.context) if kind == "label"]
    assert labels[0].startswith("Auto: mean tet edge")  # scene Hex Size 0: the mesher's default
    assert labels[1].startswith(f"{count} hexes")
    if count == 125:
        assert "Skipped cells: 0, flipped tets: 0" in labels

    target = tmp_path / "cube_hex.mesh"
    assert bpy.ops.framefield.export_hex_mesh(filepath=str(target)) == {'FINISHED'}
    import meshio
    written = meshio.read(str(target))
    assert written.cells_dict["hexahedron"].shape == (count, 8)
    assert not (tmp_path / "missing").exists()
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.framefield.export_hex_mesh(filepath=str(tmp_path / "missing" / "x.vtk"))


def _extent_in_cube(cells, cube):
    """Largest |coordinate| of the cells' vertices in the cube's local frame (the cube is [-1, 1]^3)."""
    to_cube = np.array(cube.matrix_world.inverted() @ cells.matrix_world)
    co = np.array([v.co for v in cells.data.vertices])
    local = co @ to_cube[:3, :3].T + to_cube[:3, 3]
    return float(np.abs(local).max())


def test_hex_mesh_needs_a_field_and_says_why(cube):
    assert not FRAMEFIELD_OT_hex_mesh.poll(bpy.context)
    with pytest.raises(RuntimeError, match="Compute first"):
        bpy.ops.framefield.hex_mesh()


def test_bad_hex_size_is_refused_before_work_and_keeps_the_earlier_hexes(computed_cube):
    cube = computed_cube
    bpy.context.view_layer.objects.active = cube
    assert bpy.ops.framefield.hex_mesh(hex_size=HEX_SIZE) == {'FINISHED'}
    earlier = [o.name for o in hexmesh_results.hex_objects(cube)]
    with pytest.raises(RuntimeError, match="too small"):
        bpy.ops.framefield.hex_mesh(hex_size=1e-4)
    with pytest.raises(RuntimeError, match="no hex cells"):
        bpy.ops.framefield.hex_mesh(hex_size=50.0)
    assert [o.name for o in hexmesh_results.hex_objects(cube)] == earlier
    # Clear removes the hex objects with the rest of the result, data blocks included.
    assert bpy.ops.framefield.clear() == {'FINISHED'}
    assert not any(name in bpy.data.objects for name in earlier)
    assert not any(c.name.startswith("FrameField Iso-lines") for c in bpy.data.hair_curves)
    assert not any(m.name.startswith("FrameField Hexes") for m in bpy.data.meshes)


def _modal_runner(cube, report):
    """Stands in for the operator instance that Blender would make for the modal loop."""
    runner = types.SimpleNamespace(_job=start_hex_job(cube, HEX_SIZE), _source=cube, _warned=0, report=report,
                                   _end=lambda ctx: None, _status_title=FRAMEFIELD_OT_hex_mesh._status_title,
                                   _task=FRAMEFIELD_OT_hex_mesh._task)
    runner._finish = types.MethodType(FRAMEFIELD_OT_hex_mesh._finish, runner)
    return runner


def test_cancel_leaves_no_hex_objects(computed_cube):
    cube = computed_cube
    before = len(bpy.data.objects)
    seen = []
    with pytest.raises(ComputeCancelled):
        hex_mesh_field(bpy.context, cube, HEX_SIZE, progress=seen.append,
                       cancel_event=lambda: any(getattr(m, "stage", None) == "frames" for m in seen))
    assert hexmesh_results.hex_objects(cube) == [] and len(bpy.data.objects) == before

    # Esc in the modal loop kills the worker and removes its files.
    log = []
    runner = _modal_runner(cube, report=lambda kind, text: log.append((set(kind), text)))
    fake = types.SimpleNamespace(workspace=types.SimpleNamespace(status_text_set=log.append),
                                 window_manager=types.SimpleNamespace(progress_update=log.append))
    esc = types.SimpleNamespace(type='ESC', value='PRESS')
    assert FRAMEFIELD_OT_hex_mesh._modal(runner, fake, esc) == {'CANCELLED'}
    assert runner._job.process.poll() is not None and runner._job.temp_dir is None
    assert hexmesh_results.hex_objects(cube) == [] and len(bpy.data.objects) == before
    assert ({'WARNING'}, "Hex meshing cancelled") in log


def test_modal_run_reports_stages_and_builds_the_hexes(computed_cube):
    cube = computed_cube
    log = {"status": [], "reports": [], "progress": []}
    runner = _modal_runner(cube, report=lambda kind, text: log["reports"].append((set(kind), text)))
    fake = types.SimpleNamespace(workspace=types.SimpleNamespace(status_text_set=log["status"].append),
                                 window_manager=types.SimpleNamespace(progress_update=log["progress"].append),
                                 temp_override=bpy.context.temp_override)
    timer = types.SimpleNamespace(type='TIMER', value='NOTHING')
    deadline = time.time() + 60
    while (outcome := FRAMEFIELD_OT_hex_mesh._modal(runner, fake, timer)) == {'RUNNING_MODAL'}:
        assert time.time() < deadline
        time.sleep(0.05)
    assert outcome == {'FINISHED'}, log["reports"]
    assert any("Hex Mesh:" in s for s in log["status"] if s)
    assert all(0 <= p <= 100 for p in log["progress"])
    (_, text), = [r for r in log["reports"] if 'INFO' in r[0]]
    assert text.startswith("64 hexes") and "0 skipped cells" in text
