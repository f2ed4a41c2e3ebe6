"""FrameField: smooth boundary-aligned volumetric frame fields inside a mesh.

Registration happens in one place: ``classes`` is registered in order and unregistered in
reverse; the only other registration is ``Scene.framefield``. The add-on installs no
handlers and no persistent timers (the modal Compute operator's timer lives only while it runs).
Result objects, their node group and materials are user data: unregistering leaves them in
the file (they need no add-on code to display or render).
"""

import bpy

from .operators import (FRAMEFIELD_OT_clear, FRAMEFIELD_OT_compute, FRAMEFIELD_OT_export,
                        VIEW3D_PT_framefield)
from .properties import FrameFieldSettings

classes = (
    FrameFieldSettings,
    FRAMEFIELD_OT_compute,
    FRAMEFIELD_OT_clear,
    FRAMEFIELD_OT_export,
    VIEW3D_PT_framefield,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.framefield = bpy.props.PointerProperty(type=FrameFieldSettings)


def unregister():
    del bpy.types.Scene.framefield
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
