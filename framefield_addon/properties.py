"""Properties of the add-on: scene solver settings, the source/result links on objects, and the
add-on preferences (defaults for new scenes)."""

import bpy

from .solver_lib import options

#: tooltips of the choices whose names and labels live in solver_lib.options
METHOD_DESCRIPTIONS = {
    "rtr": "Riemannian trust region from a random start",
    "mbo": "MBO: alternate diffusion and projection onto the frame variety",
    "mmbo": "Modified MBO: MBO with a shrinking time step (robust, the usual first stage)",
    "mbo+rtr": "MBO, then Riemannian trust region to a local minimum",
    "mmbo+rtr": "Modified MBO, then Riemannian trust region to a local minimum",
    "hybrid-mbo": "MBO steps interleaved with exact projections",
    "ray": "Ray et al. 2016: L-BFGS over Euler angles (octahedral only; for comparison)",
    "ray+rtr": "Ray et al. 2016, then Riemannian trust region",
}
VARIETY_DESCRIPTIONS = {
    "octahedral": "Cube-like frames: three orthogonal unit axes (hex meshing)",
    "odeco": "Orthogonal frames with a scale per axis (anisotropic; bars show the scales)",
}
SOLVER_SETTINGS = ("variety", "method", "tet_size", "seed", "max_iterations", "refine")
#: IntProperty holds a signed 32-bit integer
SEED_PROPERTY_MAX = min(options.SEED_MAX, 2 ** 31 - 1)


def _items(names, labels, descriptions, default):
    """EnumProperty items (identifier, label, tooltip); the default's tooltip says so."""
    return [(name, labels[name], descriptions[name] + (" (default)" if name == default else ""))
            for name in names]


VARIETY_ITEMS = _items(options.VARIETIES, options.VARIETY_LABELS, VARIETY_DESCRIPTIONS,
                       options.DEFAULT_VARIETY)
METHOD_ITEMS = _items(options.FIELD_METHODS, options.METHOD_LABELS, METHOD_DESCRIPTIONS,
                      options.DEFAULT_METHOD)


def _solver_properties():
    """Annotations shared by the scene settings and the preferences (same names and tooltips)."""
    return {
        "variety": bpy.props.EnumProperty(
            name="Variety", default=options.DEFAULT_VARIETY, items=VARIETY_ITEMS,
            description="Kind of frame: octahedral (cube symmetry) or odeco (with scales)"),
        "method": bpy.props.EnumProperty(
            name="Method", default=options.DEFAULT_METHOD, items=METHOD_ITEMS,
            description="Optimisation method for the field energy"),
        "tet_size": bpy.props.FloatProperty(
            name="Tet Size", default=options.DEFAULT_TET_SIZE, min=0.005, max=0.5, precision=3,
            description="Target tetrahedron edge length relative to the bounding box diagonal "
                        "(halving it gives about 8x more tets)"),
        "seed": bpy.props.IntProperty(
            name="Seed", default=options.DEFAULT_SEED, min=0, max=SEED_PROPERTY_MAX,
            description="Random seed of the initial field (same seed and tets: same result)"),
        "max_iterations": bpy.props.IntProperty(
            name="Iteration Cap", default=options.DEFAULT_MAX_ITERATIONS, min=1, max=100000,
            description="Maximum iterations of each optimisation stage (MBO, RTR)"),
        "refine": bpy.props.BoolProperty(
            name="Refine", default=options.DEFAULT_REFINE,
            description="After RTR, try blur-and-polish rounds that move to lower nearby minima "
                        "(many on small meshes, none on large ones)"),
    }


HEX_SIZE_DESCRIPTION = ("Target hex edge length in world units (0: the mean tet edge length of the "
                        "result, the hex mesher's default)")

FrameFieldSettings = type("FrameFieldSettings", (bpy.types.PropertyGroup,), {
    "__annotations__": dict(_solver_properties(), hex_size=bpy.props.FloatProperty(
        name="Hex Size", default=0.0, min=0.0, soft_max=10.0, precision=4, subtype='DISTANCE',
        description=HEX_SIZE_DESCRIPTION)),
    "__doc__": "Solver settings of the scene (Scene.framefield)",
})


class FrameFieldObjectLink(bpy.types.PropertyGroup):
    """Object.framefield: a source points at its result collection, a result at its source."""
    source: bpy.props.PointerProperty(
        type=bpy.types.Object, name="Source",
        description="Object whose frame field this result object shows")
    results: bpy.props.PointerProperty(
        type=bpy.types.Collection, name="Frame Field",
        description="Collection with this object's frame field result")


class FrameFieldPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__
    __annotations__ = _solver_properties()

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.label(text="Defaults for scenes that have not set their own solver settings:")
        for name in SOLVER_SETTINGS:
            layout.prop(self, name)


def preferences(context):
    """The add-on preferences, or None when the add-on was registered without being enabled."""
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def apply_preference_defaults(context, scene):
    """Copy the preferences into the scene's solver settings the user has not set."""
    prefs = preferences(context)
    if prefs is None:
        return
    props = scene.framefield
    for name in SOLVER_SETTINGS:
        if not props.is_property_set(name):
            setattr(props, name, getattr(prefs, name))
