"""Bad inputs, cancellation and worker crashes create nothing and leave no temp files."""

import glob
import os
import tempfile

import bpy
import pytest

from framefield_addon.blender import results
from framefield_addon.compute import ComputeCancelled, InputError, WorkerError, compute_field

WORKER_HOOKS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "worker_hooks.py")


@pytest.fixture(autouse=True)
def private_temp_dir(tmp_path, monkeypatch):
    """Temporary files of this process and its workers go to tmp_path (other processes on the
    machine may create and remove framefield_* directories in /tmp meanwhile)."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    monkeypatch.setenv("TMPDIR", str(folder))
    return folder


def _framefield_temp_dirs():
    return set(glob.glob(os.path.join(tempfile.gettempdir(), "framefield*")))


def _datablock_counts():
    return {k: len(getattr(bpy.data, k)) for k in ("objects", "meshes", "curves", "collections",
                                                   "node_groups", "materials")}


def _assert_nothing_made(before_counts, before_dirs):
    assert _datablock_counts() == before_counts
    assert _framefield_temp_dirs() == before_dirs


def _run_operator_expect_error(capsys=None):
    with pytest.raises(RuntimeError) as info:  # bpy turns an ERROR report into RuntimeError
        bpy.ops.framefield.compute()
    return str(info.value)


def test_no_active_object(blender):
    blender.view_layer.objects.active = None
    before = _datablock_counts()
    with pytest.raises(InputError, match="No active object"):
        compute_field(blender, None, __import__("framefield_addon.compute").compute.Settings())
    assert not bpy.ops.framefield.compute.poll()  # the button is greyed out
    assert _datablock_counts() == before


@pytest.mark.parametrize("kind", ["empty", "camera"])
def test_non_mesh_object(blender, kind):
    if kind == "empty":
        bpy.ops.object.empty_add()
    else:
        bpy.ops.object.camera_add()
    before = _datablock_counts()
    assert not bpy.ops.framefield.compute.poll()
    with pytest.raises(InputError, match=f"is an? {kind} object, not a mesh"):
        compute_field(blender, blender.active_object, __import__("framefield_addon.compute").compute.Settings())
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
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    message = _run_operator_expect_error()
    assert "flat" in message and "no volume" in message
    _assert_nothing_made(before, dirs)


def test_open_sheet_is_refused_with_a_reason(blender):
    # A curved open sheet: fTetWild's winding-number fill gives only a thin slab.
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8)
    sphere = blender.active_object
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='DESELECT')
    bpy.ops.object.mode_set(mode='OBJECT')
    for v in sphere.data.vertices:
        v.select = v.co.z > -0.2
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.delete(type='VERT')
    bpy.ops.object.mode_set(mode='OBJECT')
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    from framefield_addon.compute import Settings
    with pytest.raises(WorkerError, match="encloses no volume"):
        compute_field(blender, sphere, Settings(tet_size=0.2))
    _assert_nothing_made(before, dirs)


def test_cancel_after_first_progress_line(cube, fast_settings):
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    seen = []
    with pytest.raises(ComputeCancelled):
        compute_field(bpy.context, cube, fast_settings, progress=seen.append, cancel_event=lambda: bool(seen))
    assert seen and seen[0].stage == "start"
    _assert_nothing_made(before, dirs)
    assert results.find_results(cube) is None


def test_cancel_keeps_previous_result(cube, fast_settings):
    compute_field(bpy.context, cube, fast_settings)
    names = sorted(o.name for o in results.result_objects(cube))
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    import threading
    event = threading.Event()
    event.set()
    with pytest.raises(ComputeCancelled):
        compute_field(bpy.context, cube, fast_settings, cancel_event=event)
    _assert_nothing_made(before, dirs)
    assert sorted(o.name for o in results.result_objects(cube)) == names


def _inject_worker_hook(monkeypatch, mode):
    """Run the real worker with its job replaced by ``tests/worker_hooks.py``'s ``mode``."""
    from framefield_addon.worker import job as job_module
    monkeypatch.setattr(job_module.WorkerJob, "worker_command", (WORKER_HOOKS, mode))


def test_worker_crash_is_an_error(cube, fast_settings, monkeypatch):
    _inject_worker_hook(monkeypatch, "crash")
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(WorkerError, match="failing on purpose"):
        compute_field(bpy.context, cube, fast_settings)
    _assert_nothing_made(before, dirs)
    message = _run_operator_expect_error()
    assert "solver failed" in message
    _assert_nothing_made(before, dirs)


def test_killing_the_worker_mid_solve_is_reported(cube, fast_settings, monkeypatch):
    import signal
    _inject_worker_hook(monkeypatch, "hang")
    before, dirs = _datablock_counts(), _framefield_temp_dirs()

    def kill_once_started(message):
        if getattr(message, "stage", None) == "start":
            os.kill(job_pids[-1], signal.SIGKILL)

    from framefield_addon.worker import job as job_module
    job_pids = []
    original = job_module.WorkerJob.start

    def start(self):
        out = original(self)
        job_pids.append(self.process.pid)
        return out

    monkeypatch.setattr(job_module.WorkerJob, "start", start)
    with pytest.raises(WorkerError, match="killed during 'start'"):
        compute_field(bpy.context, cube, fast_settings, progress=kill_once_started)
    _assert_nothing_made(before, dirs)
    assert results.find_results(cube) is None


def test_describe_exit_names_the_tetrahedralizer():
    from framefield_addon.worker.job import describe_exit
    assert "fTetWild" in describe_exit(-11, "tetrahedralize") and "SIGSEGV" in describe_exit(-11, "tetrahedralize")
    assert "exit code" not in describe_exit(-11, "rtr")


def test_bad_settings_are_refused_before_the_worker_starts(cube, fast_settings):
    fast_settings.method = "no-such-method"
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(InputError, match="unknown Method 'no-such-method'; choose one of 'rtr'"):
        compute_field(bpy.context, cube, fast_settings)
    fast_settings.method = "mbo"
    fast_settings.tet_size = 0.0
    with pytest.raises(InputError, match=r"Tet Size must be a positive number \(a fraction"):
        compute_field(bpy.context, cube, fast_settings)
    _assert_nothing_made(before, dirs)


def test_worker_of_another_protocol_version_is_refused(cube, fast_settings, monkeypatch):
    _inject_worker_hook(monkeypatch, "old-protocol")
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(WorkerError, match="worker protocol version 0, expected 1 .*reinstall the extension"):
        compute_field(bpy.context, cube, fast_settings)
    _assert_nothing_made(before, dirs)


def test_make_solid_adds_a_closed_copy_and_keeps_the_source(blender):
    import numpy as np
    bpy.ops.mesh.primitive_monkey_add()
    suzanne = blender.active_object
    before = np.empty(len(suzanne.data.vertices) * 3)
    suzanne.data.vertices.foreach_get("co", before)
    blender.scene.framefield.tet_size = 0.05
    assert bpy.ops.framefield.make_solid() == {'FINISHED'}
    solid = blender.active_object
    assert solid != suzanne and solid.name == "Suzanne Solid"
    after = np.empty(len(suzanne.data.vertices) * 3)
    suzanne.data.vertices.foreach_get("co", after)
    np.testing.assert_array_equal(before, after)
    assert not suzanne.modifiers and not solid.modifiers
    # The copy is closed: every edge has two faces.
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(solid.data)
    assert all(edge.is_manifold for edge in bm.edges)
    bm.free()


def test_tet_count_estimate_grows_with_the_cube_of_the_inverse_tet_size(cube):
    from framefield_addon.compute import Settings, tets_above
    coarse = tets_above(bpy.context, cube, Settings(tet_size=0.1), 0)
    fine = tets_above(bpy.context, cube, Settings(tet_size=0.05), 0)
    assert coarse > 0 and 7.0 < fine / coarse < 9.0
    assert tets_above(bpy.context, cube, Settings(tet_size=0.1), coarse) is None


def test_tet_budget_reaches_the_solver(cube, fast_settings):
    before, dirs = _datablock_counts(), _framefield_temp_dirs()
    with pytest.raises(WorkerError, match="tets"):
        compute_field(bpy.context, cube, fast_settings, max_tets=10)
    _assert_nothing_made(before, dirs)
