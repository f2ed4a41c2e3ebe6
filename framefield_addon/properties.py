"""Properties of the add-on: scene solver settings, the source/result links on objects, and the
add-on preferences (defaults for new scenes). The solver and hex settings are generated from the
option schema (``solver_lib.options``): names, defaults, limits, choices and tooltips."""

import bpy

from .solver_lib.options import ADDON, HexOptions, SolveOptions

#: how a few properties are shown (presentation only; names, limits and tooltips are the schema's)
DISPLAY = {
    "tet_size": {"precision": 3},
    "hex_size": {"precision": 4, "subtype": 'DISTANCE', "soft_max": 10.0},
}
#: the scene's solver settings, also the preferences' (defaults for new scenes)
SOLVER_SETTINGS = tuple(o.name for o in SolveOptions.offered(ADDON))
#: the scene's hex mesher settings
HEX_SETTINGS = tuple(o.name for o in HexOptions.offered(ADDON))


def description(option):
    """The tooltip of an option: its help, and what the add-on's stand-in for "not set" means."""
    text = option.help
    if option.unset is not None and option.none_means:
        text += f" ({option.unset:g}: {option.none_means})"
    return text


def enum_items(option):
    """EnumProperty items (identifier, label, tooltip) of a choice option; the default's tooltip says so."""
    labels, helps = option.choice_labels or {}, option.choice_help or {}
    return [(name, labels.get(name, name), helps.get(name, name) + (" (default)" if name == option.default else ""))
            for name in option.choices]


def bpy_property(option):
    """The bpy property of an option: its label, default, tooltip and the add-on's limits."""
    common = {"name": option.label, "description": description(option), **DISPLAY.get(option.name, {})}
    if option.choices is not None:
        return bpy.props.EnumProperty(items=enum_items(option), default=option.default, **common)
    if option.type is bool:
        return bpy.props.BoolProperty(default=option.default, **common)
    low, high, _, _ = option.limits(addon=True)
    if option.unset is not None:
        low = option.unset  # below the limits, meaning "not set"
    limits = {k: v for k, v in (("min", low), ("max", high)) if v is not None}
    default = option.unset if option.default is None else option.default
    if option.type is int:
        return bpy.props.IntProperty(default=default, **limits, **common)
    return bpy.props.FloatProperty(default=default, **limits, **common)


def _annotations(schema):
    return {o.name: bpy_property(o) for o in schema.offered(ADDON)}


#: the tooltip of the Hex Mesh operator's own hex size
HEX_SIZE_DESCRIPTION = description(HexOptions.option("hex_size"))

FrameFieldSettings = type("FrameFieldSettings", (bpy.types.PropertyGroup,), {
    "__annotations__": {**_annotations(SolveOptions), **_annotations(HexOptions)},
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
    __annotations__ = _annotations(SolveOptions)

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
