"""Register/unregister: everything the add-on registers goes away again."""

import bpy

import framefield_addon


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


def test_register_adds_one_load_handler_and_removes_it(blender):
    framefield_addon.unregister()
    before = _handler_count()
    framefield_addon.register()
    assert _handler_count() == before + 1
    framefield_addon.unregister()
    assert _handler_count() == before
    framefield_addon.register()


def test_operators_are_in_the_menus_and_grey_out_with_a_reason(blender):
    object_menu = [f.__name__ for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()]
    export_menu = [f.__name__ for f in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()]
    assert "draw_object_menu" in object_menu and "draw_export_menu" in export_menu
    blender.view_layer.objects.active = None
    assert not bpy.ops.framefield.compute.poll()
    assert not bpy.ops.framefield.clear.poll() and not bpy.ops.framefield.export.poll()


def test_every_property_has_a_tooltip(blender):
    from framefield_addon.blender import glyph_nodes
    from framefield_addon.properties import FrameFieldObjectLink, FrameFieldPreferences, FrameFieldSettings
    for cls in (FrameFieldSettings, FrameFieldObjectLink, FrameFieldPreferences):
        for prop in cls.bl_rna.properties:
            if prop.identifier in ("rna_type", "name", "bl_idname"):
                continue
            assert prop.description, (cls.__name__, prop.identifier)
            for item in getattr(prop, "enum_items", []):
                assert item.description, (prop.identifier, item.identifier)
    for op in (bpy.ops.framefield.compute, bpy.ops.framefield.export, bpy.ops.framefield.clear,
               bpy.ops.framefield.make_solid):
        assert op.get_rna_type().description
    tree = glyph_nodes.display_node_group()
    for item in tree.interface.items_tree:
        if item.item_type == 'SOCKET' and item.in_out == 'INPUT' and item.name != "Geometry":
            assert item.description, item.name
    labelled = [n for n in tree.nodes if n.type not in ('FRAME', 'GROUP_INPUT', 'GROUP_OUTPUT')]
    assert len({tuple(n.location) for n in labelled}) > 0.9 * len(labelled)  # laid out, not stacked
    assert sum(n.type == 'FRAME' for n in tree.nodes) >= 3


def test_results_stay_as_user_data_after_unregister(computed_cube):
    framefield_addon.unregister()
    assert "framefield_source" in bpy.data.collections["FrameField Cube"]
    field = bpy.data.objects["FrameField Cube"]
    mod = field.modifiers["FrameField"]
    assert mod.node_group is not None and mod.node_group.users >= 1
    # The glyphs (instances) and curve tubes still evaluate without any add-on code.
    depsgraph = bpy.context.evaluated_depsgraph_get()
    bars = [i for i in depsgraph.object_instances if i.is_instance and i.parent and i.parent.original == field]
    assert len(bars) > 0
