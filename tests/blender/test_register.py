"""Register/unregister: everything the add-on registers goes away again."""

import bpy

import framefield_addon
from framefield_addon.compute import compute_field


def _handler_count():
    return sum(len(h) for h in vars(bpy.app.handlers).values() if isinstance(h, list)) \
        if hasattr(bpy.app.handlers, "__dict__") else sum(
            len(getattr(bpy.app.handlers, n)) for n in dir(bpy.app.handlers)
            if isinstance(getattr(bpy.app.handlers, n), list))


def test_unregister_removes_classes_and_properties(blender):
    for cls in framefield_addon.classes:
        assert cls.is_registered
    assert hasattr(bpy.types.Scene, "framefield")
    assert hasattr(bpy.ops.framefield, "compute")
    framefield_addon.unregister()
    for cls in framefield_addon.classes:
        assert not cls.is_registered
    assert not hasattr(bpy.types.Scene, "framefield")
    assert not hasattr(bpy.types, "VIEW3D_PT_framefield")
    assert not hasattr(bpy.types, "FRAMEFIELD_OT_compute")
    # Nothing was put into the file by registering.
    assert not bpy.data.node_groups and not bpy.data.materials
    framefield_addon.register()  # re-registering works (the fixture unregisters again)
    assert bpy.types.Scene.framefield is not None


def test_register_adds_no_handlers(blender):
    framefield_addon.unregister()
    before = _handler_count()
    framefield_addon.register()
    assert _handler_count() == before


def test_results_stay_as_user_data_after_unregister(cube, fast_settings):
    coll, data = compute_field(bpy.context, cube, fast_settings)
    framefield_addon.unregister()
    assert "FrameField Cube" in bpy.data.collections
    glyphs = bpy.data.objects["FrameField Glyphs Cube"]
    mod = glyphs.modifiers["FrameField Glyphs"]
    assert mod.node_group is not None and mod.node_group.users >= 1
    # The glyphs still evaluate without any add-on code.
    depsgraph = bpy.context.evaluated_depsgraph_get()
    count = sum(1 for i in depsgraph.object_instances
                if i.is_instance and i.parent is not None and i.parent.original == glyphs)
    assert count == len(data["vertices"])
