"""Sidebar panels (View3D > Sidebar > FrameField) and menu entries."""

import bpy

from .blender import glyph_nodes, hexmesh_results, results
from .compute import default_hex_size
from .operators import (
    FRAMEFIELD_OT_apply_hex_mesh, FRAMEFIELD_OT_clear, FRAMEFIELD_OT_compute, FRAMEFIELD_OT_export, FRAMEFIELD_OT_export_hex_mesh,
    FRAMEFIELD_OT_hex_mesh, FRAMEFIELD_OT_make_solid, source_object)
from .properties import SOLVER_SETTINGS


#: what the default tet size gives, measured on scans and CAD parts (docs/blender_guide.md, Tet size)
TET_SIZE_NOTE = ("Tet Size 0.05 (default): about 1-2 k frames, 1-4 min",
                 "on a scan; 0.035 for finer glyphs and curves")


class _Sidebar:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "FrameField"


class _ResultSubpanel(_Sidebar):
    """A subpanel shown only when the active object has a result."""
    bl_parent_id = "VIEW3D_PT_framefield"

    @classmethod
    def poll(cls, context):
        return results.field_object(source_object(context)) is not None


class VIEW3D_PT_framefield(_Sidebar, bpy.types.Panel):
    bl_label = "Frame Field"

    def draw(self, context):
        layout = self.layout
        source = source_object(context)
        layout.operator(FRAMEFIELD_OT_compute.bl_idname, text="Compute", icon='PLAY')
        row = layout.row(align=True)
        row.operator(FRAMEFIELD_OT_clear.bl_idname, text="Clear", icon='TRASH')
        row.operator(FRAMEFIELD_OT_export.bl_idname, text="Export", icon='EXPORT')
        field = results.field_object(source)
        if field is None:
            if source is not None:
                layout.label(text=f"'{source.name}': no frame field yet", icon='INFO')
            return
        col = layout.column(align=True)
        col.label(text=f"{field['framefield_variety'].title()} field of '{source.name}'", icon='OUTLINER_OB_POINTCLOUD')
        col.label(text=f"{len(field.data.vertices)} frames, energy {field.get('framefield_energy', 0.0):.4g}")
        for warning in field.get("framefield_warnings", []):
            col.label(text=warning, icon='ERROR')


class VIEW3D_PT_framefield_solver(_Sidebar, bpy.types.Panel):
    bl_label = "Solver"
    bl_parent_id = "VIEW3D_PT_framefield"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        props = context.scene.framefield
        for name in SOLVER_SETTINGS:
            layout.prop(props, name)
            if name == "tet_size":
                for line in TET_SIZE_NOTE:
                    layout.label(text=line)
        layout.operator(FRAMEFIELD_OT_make_solid.bl_idname, icon='MOD_REMESH')


class VIEW3D_PT_framefield_display(_ResultSubpanel, bpy.types.Panel):
    """Display settings of the active object's result: the inputs of its FrameField modifier."""
    bl_label = "Display"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        source = source_object(context)
        field = results.field_object(source)
        mod = results.display_modifier(field)
        if mod is None:
            layout.label(text="The FrameField modifier was removed", icon='ERROR')
            return
        ids = glyph_nodes.input_identifiers(mod.node_group)
        col = layout.column()
        for name in glyph_nodes.PANEL_INPUTS:
            if name == "Slice":
                col.separator()
            if name == "Show Curves":
                col.separator()
            if name in ids:
                col.prop(mod, f'["{ids[name]}"]', text=name)
        tets = results.result_objects(source, "tets")
        if tets:
            col.separator()
            col.prop(tets[0], "hide_viewport", text="Show Tet Mesh", invert_checkbox=True)


class VIEW3D_PT_framefield_curves(_ResultSubpanel, bpy.types.Panel):
    """Legend of the singular curves: colour, count and length per type."""
    bl_label = "Singular Curves"

    def draw(self, context):
        layout = self.layout
        source = source_object(context)
        legend = results.curve_legend(source)
        icons = {"valence3": 'SEQUENCE_COLOR_01', "valence5": 'SEQUENCE_COLOR_05', "irregular": 'SEQUENCE_COLOR_09'}
        for kind, count, length in legend:
            box = layout.box()
            row = box.row()
            row.label(text=f"{results.CURVE_LABELS.get(kind, kind)} ({'red' if kind == 'valence3' else 'blue' if kind == 'valence5' else 'grey'})",
                      icon=icons.get(kind, 'DOT'))
            row.label(text=f"{count} curves, length {length:.3g}")
            box.label(text=results.CURVE_EXPLANATIONS.get(kind, ""))
        field = results.field_object(source)
        if field is not None:
            settings = results.display_settings(field)
            layout.label(text=f"Curves shorter than {settings['Curve Min Length']:g} tet edges are hidden")


class VIEW3D_PT_framefield_hex_mesh(_ResultSubpanel, bpy.types.Panel):
    """Hex mesh of the active object's field: Hex Size, the button and the last run's figures."""
    bl_label = "Hex Mesh"

    def draw(self, context):
        layout = self.layout
        source = source_object(context)
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(context.scene.framefield, "hex_size")
        if context.scene.framefield.hex_size <= 0:
            auto = default_hex_size(source)
            if auto is not None:
                col.label(text=f"Auto: mean tet edge {auto:.4g}", icon='INFO')
        row = layout.row(align=True)
        row.operator(FRAMEFIELD_OT_hex_mesh.bl_idname, text="Hex Mesh", icon='MESH_CUBE')
        row.operator(FRAMEFIELD_OT_export_hex_mesh.bl_idname, text="Export", icon='EXPORT')
        cells = hexmesh_results.hex_cells_object(source)
        if cells is None:
            return
        box = layout.column(align=True)
        box.label(text=f"{cells['hex_count']} hexes, size {cells['hex_size']:.4g}", icon='MESH_CUBE')
        tried, factor = hexmesh_results.hex_attempts(cells)
        if tried > 1:
            box.label(text=f"Tried {tried} hex sizes, kept {factor:g} x the asked one", icon='INFO')
        box.label(text=f"Scaled Jacobian: min {cells['min_scaled_jacobian']:.3f}, mean {cells['mean_scaled_jacobian']:.3f}")
        box.label(text=f"Skipped cells: {cells['skipped_cells']}, flipped tets: {cells['flipped_tets']}",
                  icon='ERROR' if cells['skipped_cells'] or cells['flipped_tets'] else 'CHECKMARK')
        box.label(text="Colour: red SJ <= 0, yellow 0.5, green 1")
        verdict = hexmesh_results.hex_validity(cells)
        if verdict is not None:
            _draw_validity(layout.column(align=True), verdict)
        found = hexmesh_results.hex_features(cells)
        if found is not None and (found["curves"] or found["corners"]):
            col = layout.column(align=True)
            for what, on in (("curves", "Crease curves on hex edges"), ("corners", "Corners on hex vertices")):
                met, total = int(found[what + "_met"]), int(found[what])
                col.label(text=f"{on}: {met} of {total}", icon='CHECKMARK' if met == total else 'INFO')
        layout.operator(FRAMEFIELD_OT_apply_hex_mesh.bl_idname, text="Apply as Mesh", icon='MESH_DATA')


def _draw_validity(col, verdict):
    """The mesher's validity verdict: valid or why not, coverage, inverted hexes, boundary distance."""
    valid = bool(verdict.get("valid"))
    reason = str(verdict.get("reason", "") or "")
    col.label(text="Valid hex mesh" if valid else f"Not valid: {reason or 'no reason given'}",
              icon='CHECKMARK' if valid else 'ERROR')
    figures = []
    if isinstance(verdict.get("coverage"), (int, float)):
        figures.append(f"coverage {100 * verdict['coverage']:.1f} %")
    if isinstance(verdict.get("inverted_hexes"), (int, float)):
        figures.append(f"{int(verdict['inverted_hexes'])} inverted")
    if isinstance(verdict.get("max_boundary_distance"), (int, float)):
        figures.append(f"boundary distance {verdict['max_boundary_distance']:.3g}")
    if figures:
        col.label(text=", ".join(figures))


def draw_object_menu(self, context):
    layout = self.layout
    layout.separator()
    layout.operator(FRAMEFIELD_OT_compute.bl_idname, icon='PLAY')
    layout.operator(FRAMEFIELD_OT_hex_mesh.bl_idname, icon='MESH_CUBE')
    layout.operator(FRAMEFIELD_OT_apply_hex_mesh.bl_idname, icon='MESH_DATA')
    layout.operator(FRAMEFIELD_OT_clear.bl_idname, icon='TRASH')


def draw_export_menu(self, context):
    self.layout.operator(FRAMEFIELD_OT_export.bl_idname, text="Frame Field (.npz, .txt, .obj)")
    self.layout.operator(FRAMEFIELD_OT_export_hex_mesh.bl_idname, text="FrameField Hex Mesh (.vtk, .vtu, .mesh, .inp, .msh)")


PANELS = (VIEW3D_PT_framefield, VIEW3D_PT_framefield_solver, VIEW3D_PT_framefield_display,
          VIEW3D_PT_framefield_curves, VIEW3D_PT_framefield_hex_mesh)
MENUS = ((bpy.types.VIEW3D_MT_object, draw_object_menu), (bpy.types.TOPBAR_MT_file_export, draw_export_menu))
