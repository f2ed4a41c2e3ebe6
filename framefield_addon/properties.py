"""Scene settings of the add-on (bpy.types.Scene.framefield)."""

import bpy

from . import results
from .compute import METHODS

_METHOD_DESCRIPTIONS = {
    "rtr": "Riemannian trust region from a random start",
    "mbo": "MBO diffusion-projection",
    "mmbo": "Modified MBO",
    "mbo+rtr": "MBO then Riemannian trust region",
    "mmbo+rtr": "Modified MBO then Riemannian trust region (default)",
    "hybrid-mbo": "Hybrid MBO",
    "ray": "Ray et al. 2016 (L-BFGS over Euler angles)",
    "ray+rtr": "Ray et al. 2016 then Riemannian trust region",
}


def _display_changed(self, context):
    results.apply_display_settings(context.scene, self)


class FrameFieldSettings(bpy.types.PropertyGroup):
    variety: bpy.props.EnumProperty(
        name="Variety", default="octahedral",
        items=[("octahedral", "Octahedral", "Unit-scale cube frames (R^9)"),
               ("odeco", "Odeco", "Orthogonally decomposable frames with scales (R^15)")])
    method: bpy.props.EnumProperty(
        name="Method", default="mmbo+rtr",
        items=[(m, m, _METHOD_DESCRIPTIONS[m]) for m in METHODS])
    edge_length_fac: bpy.props.FloatProperty(
        name="Tet Size", default=0.05, min=0.005, max=0.5, precision=3,
        description="Target tetrahedron edge length relative to the bounding box diagonal")
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0)
    max_iterations: bpy.props.IntProperty(name="Iteration Cap", default=200, min=1, max=100000)
    refine: bpy.props.BoolProperty(
        name="Refine", default=True,
        description="After RTR, try blur-and-polish rounds that move to lower nearby minima "
                    "(many on small meshes, none on large ones)")
    glyph_size: bpy.props.FloatProperty(
        name="Glyph Size", default=0.03, min=0.0, soft_max=0.2, precision=3, update=_display_changed,
        description="Glyph length relative to the bounding box diagonal")
    display_density: bpy.props.FloatProperty(
        name="Display Density", default=1.0, min=0.0, max=1.0, subtype='FACTOR', update=_display_changed,
        description="Fraction of frames shown (fixed random subset)")
    slice_axis: bpy.props.EnumProperty(
        name="Slice Axis", default="Z", update=_display_changed,
        items=[("X", "X", ""), ("Y", "Y", ""), ("Z", "Z", "")])
    slice_offset: bpy.props.FloatProperty(
        name="Slice Offset", default=0.0, subtype='DISTANCE', update=_display_changed,
        description="World coordinate of the slice plane along the slice axis")
    slice_thickness: bpy.props.FloatProperty(
        name="Slice Thickness", default=0.0, min=0.0, subtype='DISTANCE', update=_display_changed,
        description="Show only frames within this slab (0 = show all)")
    show_tet_mesh: bpy.props.BoolProperty(
        name="Show Tet Mesh", default=False, update=_display_changed)


