"""The batch preview render: a camera framing the object, a ghost of its surface, a PNG."""

import os

from ..solver_lib.core.atomic_files import atomic_path


def _frame_camera(camera, points, aspect, margin=1.06):
    """Place the camera (keeping its rotation) so the points fill the frame with a small margin."""
    import numpy as np
    from mathutils import Vector

    rotation = np.array(camera.rotation_euler.to_matrix())
    right, up, back = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    pts = np.asarray([tuple(p) for p in points], dtype=np.float64)
    x, y = pts @ right, pts @ up
    centre = pts.mean(axis=0)
    centre += right * (0.5 * (x.max() + x.min()) - centre @ right) + up * (0.5 * (y.max() + y.min()) - centre @ up)
    rel = pts - centre
    x, y, z = rel @ right, rel @ up, rel @ back
    half = camera.data.angle / 2  # the angle of the larger image side (sensor fit AUTO)
    tx, ty = (np.tan(half), np.tan(half) / aspect) if aspect >= 1 else (np.tan(half) * aspect, np.tan(half))
    distance = max(np.max(np.abs(x) / tx + z), np.max(np.abs(y) / ty + z)) * margin
    camera.location = Vector(centre + back * distance)


def render_preview(bpy, obj, path, engine, resolution):
    """Camera framing obj over a ghosted copy of it; glyphs and curves as computed; writes a PNG.

    The source itself is only hidden from the render while rendering; the helper objects
    (camera, light, ghost) are removed afterwards.
    """
    import numpy as np
    from mathutils import Vector

    scene = bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    corners = [evaluated.matrix_world @ v.co for v in evaluated.data.vertices] or \
        [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    cam_data = bpy.data.cameras.new("FrameField Preview Camera")
    cam_data.lens = 85
    camera = bpy.data.objects.new("FrameField Preview Camera", cam_data)
    scene.collection.objects.link(camera)
    camera.rotation_euler = Vector((0.35, -1.0, 1.0)).normalized().to_track_quat('Z', 'Y').to_euler()
    scene.camera = camera
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    _frame_camera(camera, corners, resolution[0] / resolution[1])
    helpers = [camera]

    ghost_mesh = bpy.data.meshes.new_from_object(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()))
    ghost = bpy.data.objects.new("FrameField Preview Ghost", ghost_mesh)
    ghost.matrix_world = obj.matrix_world
    ghost_mat = bpy.data.materials.new("FrameField Preview Ghost")
    ghost_mat.diffuse_color = (0.55, 0.6, 0.7, 0.12)
    ghost_mat.surface_render_method = 'BLENDED'
    if ghost_mat.node_tree is None:
        ghost_mat.use_nodes = True
    bsdf = ghost_mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (0.55, 0.6, 0.7, 1.0)
        bsdf.inputs["Alpha"].default_value = 0.12
    ghost_mesh.materials.clear()
    ghost_mesh.materials.append(ghost_mat)
    scene.collection.objects.link(ghost)
    helpers.append(ghost)
    # Its edges, thin and dark, so the shape reads through the transparency.
    outline = bpy.data.objects.new("FrameField Preview Outline", ghost_mesh)
    outline.matrix_world = obj.matrix_world
    wire = outline.modifiers.new("Edges", 'WIREFRAME')
    wire.thickness = 0.003 * max(obj.dimensions.length, 1e-9) / max(max(obj.scale), 1e-12)
    wire.use_replace = True
    wire.material_offset = 1
    outline_mat = bpy.data.materials.new("FrameField Preview Outline")
    outline_mat.diffuse_color = (0.25, 0.27, 0.3, 1.0)
    ghost_mesh.materials.append(outline_mat)
    scene.collection.objects.link(outline)
    helpers.append(outline)
    if engine == "CYCLES":
        light_data = bpy.data.lights.new("FrameField Preview Light", 'SUN')
        light_data.energy = 4.0
        light = bpy.data.objects.new("FrameField Preview Light", light_data)
        light.rotation_euler = (0.6, 0.2, 0.8)
        scene.collection.objects.link(light)
        helpers.append(light)

    was_hidden = obj.hide_render
    obj.hide_render = True
    scene.render.image_settings.file_format = 'PNG'
    world = scene.world or bpy.data.worlds.new("FrameField Preview World")
    scene.world = world
    world.color = (1.0, 1.0, 1.0)
    if engine == "CYCLES":
        scene.render.engine = 'CYCLES'
        scene.cycles.device = 'CPU'
        scene.cycles.samples = 32
        scene.cycles.use_denoising = False
    else:
        scene.render.engine = 'BLENDER_WORKBENCH'
        shading = scene.display.shading
        shading.light = 'STUDIO'
        shading.color_type = 'MATERIAL'
        shading.show_object_outline = False
        shading.show_cavity = False
        scene.display.render_aa = '8'
    scene.view_settings.view_transform = 'Standard'
    try:
        with atomic_path(os.path.abspath(path)) as tmp:
            scene.render.filepath = tmp
            bpy.ops.render.render(write_still=True)
    finally:
        obj.hide_render = was_hidden
        datablocks = {h.data.name: h.data for h in helpers if h.data is not None}
        for helper in helpers:
            bpy.data.objects.remove(helper)
        for data in datablocks.values():
            for collection in (bpy.data.meshes, bpy.data.cameras, bpy.data.lights):
                if data in collection.values():
                    collection.remove(data)
        bpy.data.materials.remove(ghost_mat)
        bpy.data.materials.remove(outline_mat)
    return path
