"""Operators: Compute, Hex Mesh, Apply Hex Mesh, Clear, Export (field, hex mesh), Make Solid."""

import time

import bpy
from bpy_extras.io_utils import ExportHelper

from .blender import hexmesh_results, results
from .compute import (
    CONFIRM_TETS, ComputeCancelled, InputError, Settings, WorkerError, compute_field,
    default_hex_size, tets_above, finish_hex_job, finish_job, format_summary, hex_mesh_field,
    start_hex_job, start_job, summary)
from .blender.export import export_hex_mesh, export_results
from .properties import HEX_SIZE_DESCRIPTION, apply_preference_defaults
from .solver_lib import options


def source_object(context):
    """The object the operators act on: the active object, or the source of an active result."""
    return results.source_of(context.active_object)


def scene_settings(context):
    """The scene's solver settings, unset ones taken from the add-on preferences."""
    apply_preference_defaults(context, context.scene)
    return Settings.from_properties(context.scene.framefield)


def _poll_mesh(cls, context):
    obj = source_object(context)
    if obj is None:
        cls.poll_message_set("Select a mesh object")
        return False
    if obj.type != 'MESH':
        cls.poll_message_set(f"'{obj.name}' is not a mesh object")
        return False
    return True


def _poll_result(cls, context):
    obj = source_object(context)
    if results.find_results(obj) is None:
        cls.poll_message_set("The active object has no frame field: run Compute first")
        return False
    return True


class _WorkerModal:
    """The modal loop of an operator that runs a worker job: a timer polls the job, the status bar
    shows its stage and time, Esc (only) cancels, and ``_finish`` builds the result at the end."""

    _running = False  # one run of each operator at a time per Blender session
    _status_title = "FrameField"
    _task = "Frame field computation"
    _busy = ""  # poll message while a run is going
    _poll_target = None  # _poll_mesh or _poll_result: what the operator needs selected

    @classmethod
    def poll(cls, context):
        if cls._running:
            cls.poll_message_set(cls._busy)
            return False
        return cls._poll_target(cls, context)

    def _begin_modal(self, context, job, source):
        self._job, self._source = job, source
        self._warned = 0
        self._started = time.perf_counter()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        type(self)._running = True
        context.workspace.status_text_set(f"{self._status_title}: starting  (Esc to cancel)")
        return {'RUNNING_MODAL'}

    def _end(self, context):
        if not type(self)._running:
            return
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        type(self)._running = False

    def modal(self, context, event):
        try:
            return self._modal(context, event)
        except Exception as exc:  # noqa: BLE001 - never leave the timer and the worker behind
            self._job.cancel()
            self._end(context)
            self.report({'ERROR'}, f"{self._task} failed: {exc}")
            return {'CANCELLED'}

    def _modal(self, context, event):
        if event.type == 'ESC' and event.value == 'PRESS':
            self._job.cancel()
            self._end(context)
            self.report({'WARNING'}, f"{self._task} cancelled")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        self._job.poll()
        for warning in self._job.warnings[self._warned:]:
            self.report({'WARNING'}, warning)
        self._warned = len(self._job.warnings)
        clock = self._job.clock
        context.workspace.status_text_set(f"{self._status_title}: {clock.text()}  (Esc to cancel)")
        fraction = clock.fraction()
        context.window_manager.progress_update(int(100 * fraction) if fraction is not None else 0)
        if not self._job.finished:
            return {'RUNNING_MODAL'}
        self._end(context)
        try:
            self._source.name  # raises ReferenceError if the source was deleted meanwhile
        except ReferenceError:
            self._job.cleanup()
            self.report({'ERROR'}, f"The source object was removed during the run ({self._task.lower()})")
            return {'CANCELLED'}
        return self._finish(context)

    def cancel(self, context):
        # Called when Blender stops the modal operator (e.g. file load, window closed).
        self._job.cancel()
        self._end(context)


class FRAMEFIELD_OT_compute(_WorkerModal, bpy.types.Operator):
    """Compute a smooth boundary-aligned frame field inside the active mesh (in a separate process; Esc cancels)"""
    bl_idname = "framefield.compute"
    bl_label = "Compute Frame Field"
    bl_options = {'REGISTER', 'UNDO'}

    max_tets: bpy.props.IntProperty(
        name="Tet Budget", default=0, min=0, options={'HIDDEN', 'SKIP_SAVE'},
        description="Largest tet count the solver may create (0: the solver's default limit)")

    _running = False

    _busy = "A frame field computation is running (Esc cancels it)"
    _poll_target = staticmethod(_poll_mesh)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        obj = source_object(context)
        try:
            estimate = tets_above(context, obj, scene_settings(context), CONFIRM_TETS)
        except (InputError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        if estimate is not None:
            self.max_tets = max(options.DEFAULT_MAX_TETS, int(1.5 * estimate))
            return context.window_manager.invoke_confirm(
                self, event, title="Large tet mesh",
                message=f"About {estimate / 1e6:.1f} million tets at this Tet Size: this can take long "
                        "and use many GB of memory. Compute anyway?",
                confirm_text="Compute", icon='WARNING')
        return self.execute(context)

    def execute(self, context):
        settings = scene_settings(context)
        obj = source_object(context)
        max_tets = self.max_tets or None
        if not bpy.app.background and context.window is not None:
            return self._start_modal(context, obj, settings, max_tets)
        started = time.perf_counter()
        try:
            _, data = compute_field(context, obj, settings, max_tets=max_tets)
        except (InputError, WorkerError, ComputeCancelled) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self._report_result(data, time.perf_counter() - started)
        return {'FINISHED'}

    def _report_result(self, data, seconds):
        for warning in data.get("warnings", []):
            self.report({'WARNING'}, warning)
        self.report({'INFO'}, format_summary(summary(data), seconds))

    # -- modal run (UI) ---------------------------------------------------------------------
    def _start_modal(self, context, obj, settings, max_tets):
        try:
            job = start_job(context, obj, settings, max_tets=max_tets)
        except (InputError, WorkerError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self._settings_used = settings
        return self._begin_modal(context, job, obj)

    def _finish(self, context):
        try:
            _, data = finish_job(context, self._source, self._job, self._settings_used)
        except (WorkerError, OSError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        data["warnings"] = []  # already reported while running
        self._report_result(data, time.perf_counter() - self._started)
        return {'FINISHED'}


class FRAMEFIELD_OT_hex_mesh(_WorkerModal, bpy.types.Operator):
    """Build a hex mesh guided by the active object's frame field (in a separate process; Esc cancels)"""
    bl_idname = "framefield.hex_mesh"
    bl_label = "Hex Mesh"
    bl_options = {'REGISTER', 'UNDO'}

    hex_size: bpy.props.FloatProperty(
        name="Hex Size", default=0.0, min=0.0, precision=4, subtype='DISTANCE', options={'SKIP_SAVE'},
        description=HEX_SIZE_DESCRIPTION + "; unset: the scene's Hex Size")

    _running = False
    _status_title = "FrameField Hex Mesh"
    _task = "Hex meshing"

    _busy = "A hex meshing run is in progress (Esc cancels it)"
    _poll_target = staticmethod(_poll_result)

    def _hex_size(self, context):
        size = self.hex_size if self.properties.is_property_set("hex_size") else context.scene.framefield.hex_size
        return size if size > 0 else default_hex_size(source_object(context))

    def execute(self, context):
        source = source_object(context)
        hex_size = self._hex_size(context)
        if not bpy.app.background and context.window is not None:
            return self._start_modal(context, source, hex_size)
        try:
            cells, _, _ = hex_mesh_field(context, source, hex_size)
        except (InputError, WorkerError, ComputeCancelled, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, hexmesh_results.hex_summary(cells))
        return {'FINISHED'}

    def _start_modal(self, context, source, hex_size):
        try:
            job = start_hex_job(source, hex_size)
        except (InputError, WorkerError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return self._begin_modal(context, job, source)

    def _finish(self, context):
        try:
            cells, _, _ = finish_hex_job(context, self._source, self._job)
        except (WorkerError, OSError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, hexmesh_results.hex_summary(cells))
        return {'FINISHED'}


def _select_only(context, obj):
    """Make ``obj`` the only selected object and the active one (as Blender's own Add operators do)."""
    for other in context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


def _poll_hex_mesh(cls, context):
    if hexmesh_results.hex_cells_object(source_object(context)) is None:
        cls.poll_message_set("The active object has no hex mesh: run Hex Mesh first")
        return False
    return True


class FRAMEFIELD_OT_apply_hex_mesh(bpy.types.Operator):
    """Add a plain mesh of the hex cells' faces (boundary faces marked; cell id and scaled Jacobian as face attributes) that stays when the result is cleared"""
    bl_idname = "framefield.apply_hex_mesh"
    bl_label = "Apply Hex Mesh as Mesh"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _poll_hex_mesh(cls, context)

    def execute(self, context):
        source = source_object(context)
        try:
            obj = hexmesh_results.apply_as_mesh(context, source)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        _select_only(context, obj)
        self.report({'INFO'}, f"Added '{obj.name}': {len(obj.data.polygons)} faces of {obj['hex_count']} hexes")
        return {'FINISHED'}


class FRAMEFIELD_OT_clear(bpy.types.Operator):
    """Remove the frame field result of the active object"""
    bl_idname = "framefield.clear"
    bl_label = "Clear Frame Field"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _poll_result(cls, context)

    def execute(self, context):
        if not results.clear_results(source_object(context)):
            self.report({'WARNING'}, "No frame field to clear")
            return {'CANCELLED'}
        return {'FINISHED'}


class _Export(ExportHelper):
    """File > Export of a source object's result: a file name from the object, errors reported."""

    def default_name(self, source):
        """File name the browser opens with (without folder)."""
        raise NotImplementedError

    def write(self, source, path):
        """Write the files for source at path. -> list of written paths"""
        raise NotImplementedError

    def invoke(self, context, event):
        source = source_object(context)
        if not self.filepath and source is not None:
            self.filepath = self.default_name(source)
        return ExportHelper.invoke(self, context, event)

    def execute(self, context):
        try:
            paths = self.write(source_object(context), bpy.path.abspath(self.filepath))
        except (ValueError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, "Exported " + ", ".join(paths))
        return {'FINISHED'}


class FRAMEFIELD_OT_export(bpy.types.Operator, _Export):
    """Export the active object's frame field: the field (.npz), frames as text and singular curves (.obj)"""
    bl_idname = "framefield.export"
    bl_label = "Export Frame Field"

    filename_ext = ".npz"
    filter_glob: bpy.props.StringProperty(default="*.npz", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return _poll_result(cls, context)

    def default_name(self, source):
        return bpy.path.clean_name(source.name) + "_field.npz"

    def write(self, source, path):
        return export_results(source, path)


class FRAMEFIELD_OT_export_hex_mesh(bpy.types.Operator, _Export):
    """Export the active object's hex mesh (.vtk, .vtu, Medit .mesh, Abaqus .inp or Gmsh .msh, through meshio) with the per-hex minimum scaled Jacobian where the format has cell data"""
    bl_idname = "framefield.export_hex_mesh"
    bl_label = "Export Hex Mesh"

    filename_ext = ".vtk"
    filter_glob: bpy.props.StringProperty(default="*.vtk;*.vtu;*.mesh;*.inp;*.msh", options={'HIDDEN'})
    file_format: bpy.props.EnumProperty(
        name="Format", default=".vtk", description="File format (the file name's suffix follows it)",
        items=[(".vtk", "VTK (.vtk)", "Legacy VTK unstructured grid of hexahedra"),
               (".vtu", "VTK XML (.vtu)", "VTK XML unstructured grid of hexahedra"),
               (".mesh", "Medit (.mesh)", "Medit mesh with Hexahedra"),
               (".inp", "Abaqus (.inp)", "Abaqus input file with C3D8 elements (no cell data)"),
               (".msh", "Gmsh (.msh)", "Gmsh 4.1 mesh with hexahedra and the scaled Jacobian as element data")])

    @classmethod
    def poll(cls, context):
        return _poll_hex_mesh(cls, context)

    def check(self, context):
        self.filename_ext = self.file_format
        return ExportHelper.check(self, context)

    def default_name(self, source):
        return bpy.path.clean_name(source.name) + "_hex" + self.file_format

    def write(self, source, path):
        return [export_hex_mesh(source, path)]


class FRAMEFIELD_OT_make_solid(bpy.types.Operator):
    """Add a closed copy of the active mesh, voxel-remeshed at the tet size (the source stays as it is)"""
    bl_idname = "framefield.make_solid"
    bl_label = "Make Solid Copy"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context)

    def execute(self, context):
        source = source_object(context)
        settings = scene_settings(context)
        depsgraph = context.evaluated_depsgraph_get()
        mesh = bpy.data.meshes.new_from_object(source.evaluated_get(depsgraph))
        solid = bpy.data.objects.new(f"{source.name} Solid", mesh)
        solid.matrix_world = source.matrix_world.copy()
        for coll in source.users_collection:
            coll.objects.link(solid)
        diagonal = max(solid.dimensions.length, 1e-12)
        remesh = solid.modifiers.new("Make Solid", 'REMESH')
        remesh.mode = 'VOXEL'
        scale = max(max(solid.scale), 1e-12)
        remesh.voxel_size = 0.5 * settings.tet_size * diagonal / scale
        with context.temp_override(object=solid, active_object=solid):
            bpy.ops.object.modifier_apply(modifier=remesh.name)
        if len(solid.data.polygons) == 0:
            bpy.data.objects.remove(solid)
            bpy.data.meshes.remove(mesh)
            self.report({'ERROR'}, f"Voxel remesh of '{source.name}' gave an empty mesh")
            return {'CANCELLED'}
        _select_only(context, solid)
        self.report({'INFO'}, f"Added '{solid.name}' ({len(solid.data.polygons)} faces); '{source.name}' is unchanged")
        return {'FINISHED'}
