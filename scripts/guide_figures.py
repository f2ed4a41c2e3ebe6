"""The rendered pictures of docs/blender_guide.md, made with the bpy module and the add-on.

* ``guide_hex_cells.png``: Hex Mesh on an 8-sided cylinder, the shrunk cells coloured by scaled
  Jacobian class (Workbench, material colours, as in the solid view);
* ``guide_hex_applied.png``: the same hex mesh after Apply as Mesh (a plain mesh), Workbench
  with ``color_type='VERTEX'`` showing its ``sj_color`` attribute.

    PYTHONPATH=$PWD .venv/bin/python scripts/guide_figures.py --out docs/figures [--tet-size 0.08]
"""

import numpy as np

import _common


def _render(bpy, path, resolution, color_type='MATERIAL'):
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    shading = scene.display.shading
    shading.light, shading.color_type = 'STUDIO', color_type
    shading.show_cavity = shading.show_shadows = shading.show_object_outline = False
    scene.display.render_aa = '8'
    scene.view_settings.view_transform = 'Standard'
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.film_transparent = False
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (1.0, 1.0, 1.0)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def _camera(bpy, target_obj):
    from mathutils import Matrix, Vector

    from framefield_addon.blender import preview

    scene = bpy.context.scene
    cam = bpy.data.objects.new("Guide Camera", bpy.data.cameras.new("Guide Camera"))
    cam.data.lens = 85
    scene.collection.objects.link(cam)
    back = preview.view_direction(2)
    rotation = np.array(Vector(tuple(back)).to_track_quat('Z', 'Y').to_matrix())
    points = np.array([tuple(target_obj.matrix_world @ Vector(c)) for c in target_obj.bound_box])
    aspect = scene.render.resolution_x / scene.render.resolution_y
    eye = preview.frame_camera(rotation, points, cam.data.angle, aspect, margin=1.1)
    cam.matrix_world = Matrix.Translation(Vector(tuple(eye))) @ Matrix(rotation.tolist()).to_4x4()
    scene.camera = cam
    return cam


def main():
    parser = _common.parser(__file__, __doc__)
    _common.add_out(parser, __file__)
    parser.add_argument("--tet-size", type=float, default=0.08)
    parser.add_argument("--resolution", type=int, nargs=2, default=(640, 480))
    args = _common.parse_args(parser)
    import bpy

    import framefield_addon
    from framefield_addon.blender import hexmesh_results, results
    from framefield_addon.compute import Settings, compute_field, hex_mesh_field

    bpy.ops.wm.read_factory_settings(use_empty=True)
    framefield_addon.register()
    bpy.ops.mesh.primitive_cylinder_add(vertices=8, radius=1.0, depth=2.0)
    source = bpy.context.active_object
    compute_field(bpy.context, source, Settings(tet_size=args.tet_size))
    cells, lines, data = hex_mesh_field(bpy.context, source)
    print(hexmesh_results.hex_summary(cells))
    field = results.field_object(source)
    source.hide_render = field.hide_render = lines.hide_render = True
    bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y = args.resolution
    _camera(bpy, source)
    _render(bpy, args.out / "guide_hex_cells.png", args.resolution)
    applied = hexmesh_results.apply_as_mesh(bpy.context, source)
    cells.hide_render = True
    _render(bpy, args.out / "guide_hex_applied.png", args.resolution, color_type='VERTEX')
    print(f"applied: {len(applied.data.polygons)} faces")


if __name__ == "__main__":
    main()
