"""FrameField: smooth boundary-aligned volumetric frame fields inside a mesh.

Registration happens in one place: ``classes`` is registered in order and unregistered in
reverse, then ``Scene.framefield`` (solver settings), ``Object.framefield`` (source/result
links), the Object menu and File > Export entries, and a load_post handler that fills unset
scene solver settings from the add-on preferences. The modal Compute operator's timer lives
only while it runs. Result objects, their node group and materials are user data: unregistering
leaves them in the file (they need no add-on code to display or render).
"""

import bpy
from bpy.app.handlers import persistent

from .operators import (
    FRAMEFIELD_OT_apply_hex_mesh, FRAMEFIELD_OT_clear, FRAMEFIELD_OT_compute, FRAMEFIELD_OT_export, FRAMEFIELD_OT_export_hex_mesh,
    FRAMEFIELD_OT_hex_mesh, FRAMEFIELD_OT_make_solid)
from .properties import (
    FrameFieldObjectLink, FrameFieldPreferences, FrameFieldSettings, apply_preference_defaults)
from .ui import MENUS, PANELS

classes = (
    FrameFieldPreferences,
    FrameFieldSettings,
    FrameFieldObjectLink,
    FRAMEFIELD_OT_compute,
    FRAMEFIELD_OT_hex_mesh,
    FRAMEFIELD_OT_apply_hex_mesh,
    FRAMEFIELD_OT_clear,
    FRAMEFIELD_OT_export,
    FRAMEFIELD_OT_export_hex_mesh,
    FRAMEFIELD_OT_make_solid,
) + PANELS


@persistent
def _load_post(_filepath):
    for scene in bpy.data.scenes:
        apply_preference_defaults(bpy.context, scene)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.framefield = bpy.props.PointerProperty(type=FrameFieldSettings)
    bpy.types.Object.framefield = bpy.props.PointerProperty(type=FrameFieldObjectLink)
    for menu, draw in MENUS:
        menu.append(draw)
    bpy.app.handlers.load_post.append(_load_post)


def unregister():
    if _load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_load_post)
    for menu, draw in reversed(MENUS):
        menu.remove(draw)
    del bpy.types.Object.framefield
    del bpy.types.Scene.framefield
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
