"""Compute / Clear / Export operators and the sidebar panel."""

import time

import bpy

from . import results
from .compute import (ComputeCancelled, InputError, Settings, WorkerError, compute_field,
                      finish_job, format_summary, start_job, summary)
from .export import export_results


def _source_object(context):
    obj = context.active_object
    if obj is not None and "framefield_source" in obj:
        obj = bpy.data.objects.get(obj["framefield_source"])
    return obj


def _progress_text(message):
    parts = [str(message.get("stage", ""))]
    if message.get("iteration") is not None:
        parts.append(f"iteration {message['iteration']}")
    if message.get("energy") is not None:
        parts.append(f"energy {message['energy']:.6g}")
    if message.get("tau") is not None:
        parts.append(f"tau {message['tau']:.3g}")
    return "FrameField: " + ", ".join(parts) + "  (Esc to cancel)"


class FRAMEFIELD_OT_compute(bpy.types.Operator):
    """Compute a boundary-aligned frame field inside the active mesh (runs in a separate process)"""
    bl_idname = "framefield.compute"
    bl_label = "Compute Frame Field"
    bl_options = {'REGISTER', 'UNDO'}

    _running = False  # one computation at a time per Blender session

    @classmethod
    def poll(cls, context):
        return not cls._running

    def execute(self, context):
        """Synchronous run (background mode, scripts, redo)."""
        obj = _source_object(context)
        settings = Settings.from_properties(context.scene.framefield)
        started = time.perf_counter()
        try:
            _, data = compute_field(context, obj, settings)
        except (InputError, WorkerError, ComputeCancelled) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, format_summary(summary(data), time.perf_counter() - started))
        return {'FINISHED'}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        obj = _source_object(context)
        self._settings = Settings.from_properties(context.scene.framefield)
        try:
            self._job = start_job(context, obj, self._settings)
        except (InputError, WorkerError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self._source_name = obj.name
        self._started = time.perf_counter()
        self._iterations = max(1, self._settings.max_iterations)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        type(self)._running = True
        context.workspace.status_text_set("FrameField: starting solver  (Esc to cancel)")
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
            self.report({'ERROR'}, f"Frame field computation failed: {exc}")
            return {'CANCELLED'}

    def _modal(self, context, event):
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            self._job.cancel()
            self._end(context)
            self.report({'WARNING'}, "Frame field computation cancelled")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        self._job.poll()
        last = self._job.last_progress
        if last is not None:
            context.workspace.status_text_set(_progress_text(last))
            fraction = min(1.0, (last.get("iteration") or 0) / self._iterations)
            context.window_manager.progress_update(int(100 * fraction))
        if not self._job.finished:
            return {'RUNNING_MODAL'}
        self._end(context)
        obj = bpy.data.objects.get(self._source_name)
        if obj is None:
            self._job.cleanup()
            self.report({'ERROR'}, "The source object was removed during the computation")
            return {'CANCELLED'}
        try:
            _, data = finish_job(context, obj, self._job, self._settings)
        except (WorkerError, OSError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, format_summary(summary(data), time.perf_counter() - self._started))
        return {'FINISHED'}

    def cancel(self, context):
        # Called when Blender stops the modal operator (e.g. file load, window closed).
        self._job.cancel()
        self._end(context)


class FRAMEFIELD_OT_clear(bpy.types.Operator):
    """Remove the frame field objects of the active object"""
    bl_idname = "framefield.clear"
    bl_label = "Clear Frame Field"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        name = results.source_name_of(context.active_object)
        if name is None or not results.clear_results(name):
            self.report({'WARNING'}, "No frame field to clear")
            return {'CANCELLED'}
        return {'FINISHED'}


class FRAMEFIELD_OT_export(bpy.types.Operator):
    """Export the field (npz), the frames (text, one frame per line) and the singular curves (.obj)"""
    bl_idname = "framefield.export"
    bl_label = "Export Frame Field"

    directory: bpy.props.StringProperty(name="Directory", subtype='DIR_PATH')
    basename: bpy.props.StringProperty(name="File Name Base", default="",
                                       description="Prefix of the exported files (default: object name)")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        name = results.source_name_of(context.active_object)
        if name is None:
            self.report({'ERROR'}, "No active object")
            return {'CANCELLED'}
        if not self.directory:
            self.report({'ERROR'}, "No export directory given")
            return {'CANCELLED'}
        try:
            paths = export_results(name, self.directory, self.basename or None)
        except (ValueError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, "Exported " + ", ".join(paths))
        return {'FINISHED'}


class VIEW3D_PT_framefield(bpy.types.Panel):
    bl_label = "Frame Field"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "FrameField"

    def draw(self, context):
        layout = self.layout
        props = context.scene.framefield
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(props, "variety")
        col.prop(props, "method")
        col.prop(props, "edge_length_fac")
        col.prop(props, "seed")
        col.prop(props, "max_iterations")
        col.prop(props, "refine")
        col.operator(FRAMEFIELD_OT_compute.bl_idname, text="Compute", icon='PLAY')
        row = col.row(align=True)
        row.operator(FRAMEFIELD_OT_clear.bl_idname, text="Clear", icon='TRASH')
        row.operator(FRAMEFIELD_OT_export.bl_idname, text="Export", icon='EXPORT')
        box = layout.box()
        box.label(text="Display")
        sub = box.column()
        sub.use_property_split = True
        sub.use_property_decorate = False
        sub.prop(props, "glyph_size")
        sub.prop(props, "display_density")
        sub.prop(props, "slice_axis")
        sub.prop(props, "slice_offset")
        sub.prop(props, "slice_thickness")
        sub.prop(props, "show_tet_mesh")
        name = results.source_name_of(context.active_object)
        glyphs = results.result_objects(name, "glyphs") if name else []
        if glyphs:
            g = glyphs[0]
            box.label(text=f"{len(g.data.vertices)} frames, energy {g.get('framefield_energy', 0.0):.4g}")
