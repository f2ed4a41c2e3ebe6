"""Bad inputs, cancellation and worker crashes create nothing and leave no temp files."""

import glob
import os
import tempfile

import bpy
import pytest

from framefield_addon import results
from framefield_addon.compute import ComputeCancelled, InputError, WorkerError, compute_field


def _framefield_temp_dirs():
    return set(glob.glob(os.path.join(tempfile.gettempdir(), "framefield_*")))


def _datablock_counts():
    return {k: len(getattr(bpy.data, k)) for k in ("objects", "meshes", "curves", "collections",
                                                   "node_groups", "materials")}


def _assert_nothing_made(before_counts, before_dirs):
    assert _datablock_counts() == before_counts
    assert _framefield_temp_dirs() - before_dirs <= {os.path.join(tempfile.gettempdir(), "framefield_results")}


def _run_operator_expect_error(capsys=None):
    with pytest.raises(RuntimeError) as info:  # bpy turns an ERROR report into RuntimeError
        bpy.ops.framefield.compute()
    return str(info.value)


def test_no_active_object(blender):
    blender.view_layer.objects.active = None
    before = _datablock_counts()
    message = _run_operator_expect_error()
    assert "No active object" in message
    assert _datablock_counts() == before


@pytest.mark.parametrize("kind", ["empty", "camera"])
def test_non_mesh_object(blender, kind):
    if kind == "empty":
        bpy.ops.object.empty_add()
    else:
        bpy.ops.object.camera_add()
    before = _datablock_counts()
    message = _run_operator_expect_error()
    assert "not a mesh" in message
    assert _datablock_counts() == before


def test_empty_mesh(blender):
    mesh = bpy.data.meshes.new("Nothing")
    obj = bpy.data.objects.new("Nothing", mesh)
    blender.scene.collection.objects.link(obj)
    blender.view_layer.objects.active = obj
    before = _datablock_counts()
    assert "no faces" in _run_operator_expect_error()
    assert _datablock_counts() == before


def test_flat_plane(blender):
    bpy.ops.mesh.primitive_plane_add()
    before = _datablock_counts()
    assert "open surface" in _run_operator_expect_error()
    assert _datablock_counts() == before


def test_closed_but_flat_surface(blender):
    # Two coincident, oppositely oriented quads: closed, but enclosing no volume.
    mesh = bpy.data.meshes.new("Flat")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3), (3, 2, 1, 0)])
    obj = bpy.data.objects.new("Flat", mesh)
    blender.scene.collection.objects.link(obj)
    with pytest.raises(InputError, match="encloses no volume"):
        compute_field(blender, obj, __import__("framefield_addon.compute").compute.Settings())


def test_cancel_after_first_progress_line(cube, fast_settings):
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    seen = []
    with pytest.raises(ComputeCancelled):
        compute_field(bpy.context, cube, fast_settings, progress=seen.append, cancel_event=lambda: bool(seen))
    assert seen and seen[0]["stage"] == "start"
    _assert_nothing_made(before, dirs)
    assert results.find_results("Cube") is None


def test_cancel_keeps_previous_result(cube, fast_settings):
    compute_field(bpy.context, cube, fast_settings)
    names = sorted(o.name for o in results.result_objects("Cube"))
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    import threading
    event = threading.Event()
    event.set()
    with pytest.raises(ComputeCancelled):
        compute_field(bpy.context, cube, fast_settings, cancel_event=event)
    _assert_nothing_made(before, dirs)
    assert sorted(o.name for o in results.result_objects("Cube")) == names


def test_worker_crash_is_an_error(cube, fast_settings, monkeypatch):
    monkeypatch.setenv("FRAMEFIELD_WORKER_TEST_CRASH", "1")
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(WorkerError, match="failing on purpose"):
        compute_field(bpy.context, cube, fast_settings)
    _assert_nothing_made(before, dirs)
    message = _run_operator_expect_error()
    assert "solver failed" in message
    _assert_nothing_made(before, dirs)


def test_solver_rejecting_arguments_is_an_error(cube, fast_settings):
    fast_settings.method = "no-such-method"
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(WorkerError, match="exit code 1"):
        compute_field(bpy.context, cube, fast_settings)
    _assert_nothing_made(before, dirs)
