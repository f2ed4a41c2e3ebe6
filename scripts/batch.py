"""Compute a frame field without the UI, save the result and optionally render a preview.

Inside Blender:
    blender -b file.blend -P scripts/batch.py -- --object NAME [options] --output out.blend
With the bpy module:
    python scripts/batch.py [--input model.obj|.stl|.ply|.blend] [--object NAME] [options]
                            [--output out.blend] [--render out.png]

Without --input (and without a .blend opened by Blender) a triangular prism is used; its
octahedral field has one valence-3 singular curve along the prism axis.
Options: --variety, --method, --seed, --tet-size (edge length / bbox diagonal),
--max-iterations, --render-engine WORKBENCH|CYCLES, --resolution W H.
Prints a short summary; on error prints one line and exits with a non-zero code.
"""

import argparse
import math
import os
import sys
import time

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_args(argv):
    from framefield_addon.compute import METHODS, VARIETIES

    parser = argparse.ArgumentParser(prog="batch.py", description="FrameField batch computation")
    parser.add_argument("--input", help="mesh (.obj/.stl/.ply) or .blend to load")
    parser.add_argument("--object", help="name of the mesh object (default: the only/active mesh)")
    parser.add_argument("--variety", default="octahedral", choices=VARIETIES)
    parser.add_argument("--method", default="mmbo+rtr", choices=METHODS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tet-size", type=float, default=0.05, help="edge length relative to bbox diagonal")
    parser.add_argument("--max-iterations", type=int, default=200)
    parser.add_argument("--no-refine", action="store_true", help="skip the refinement rounds after RTR")
    parser.add_argument("--glyph-size", type=float, default=0.03)
    parser.add_argument("--density", type=float, default=1.0, help="fraction of glyphs shown")
    parser.add_argument("--output", help="write the resulting .blend here")
    parser.add_argument("--render", help="write a preview PNG here")
    parser.add_argument("--render-engine", default="WORKBENCH", choices=("WORKBENCH", "CYCLES"))
    parser.add_argument("--resolution", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    return parser.parse_args(argv)


def _script_argv():
    """Arguments meant for this script: after '--' inside Blender, else sys.argv[1:]."""
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    return sys.argv[1:]


def load_input(bpy, path):
    ext = os.path.splitext(path)[1].lower()
    if not os.path.exists(path):
        raise ValueError(f"input file not found: {path}")
    if ext == ".blend":
        bpy.ops.wm.open_mainfile(filepath=path)
        return
    importers = {".obj": bpy.ops.wm.obj_import, ".stl": bpy.ops.wm.stl_import, ".ply": bpy.ops.wm.ply_import}
    if ext not in importers:
        raise ValueError(f"unsupported input format {ext!r} (use .obj, .stl, .ply or .blend)")
    if importers[ext](filepath=path) != {'FINISHED'}:
        raise ValueError(f"could not import {path}")


def pick_object(bpy, name):
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise ValueError(f"no object named {name!r}")
        return obj
    active = bpy.context.view_layer.objects.active
    if active is not None and active.type == 'MESH' and "framefield_role" not in active:
        return active
    meshes = [o for o in bpy.context.scene.objects if o.type == 'MESH' and "framefield_role" not in o]
    if len(meshes) != 1:
        raise ValueError(f"{len(meshes)} mesh objects in the scene: choose one with --object")
    return meshes[0]


def _look_at(camera, target):
    from mathutils import Vector
    direction = Vector(target) - camera.location
    camera.rotation_euler = direction.to_track_quat('-Z', 'Y').to_euler()


def render_preview(bpy, obj, coll, path, engine, resolution):
    """Camera framing obj, source as wireframe, glyphs and curves visible; writes a PNG."""
    import numpy as np
    from mathutils import Vector

    scene = bpy.context.scene
    corners = np.array([obj.matrix_world @ Vector(c) for c in obj.bound_box])
    lo, hi = corners.min(0), corners.max(0)
    center, diagonal = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cam_data = bpy.data.cameras.new("FrameField Preview Camera")
    cam_data.lens = 50
    camera = bpy.data.objects.new("FrameField Preview Camera", cam_data)
    scene.collection.objects.link(camera)
    direction = Vector((0.45, -1.0, 0.75)).normalized()
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens))
    camera.location = Vector(center) + direction * (0.6 * diagonal / math.tan(fov / 2) + 0.5 * diagonal)
    _look_at(camera, center)
    scene.camera = camera
    if not any(o.type == 'LIGHT' for o in scene.objects):
        light_data = bpy.data.lights.new("FrameField Preview Light", 'SUN')
        light_data.energy = 3.0
        light = bpy.data.objects.new("FrameField Preview Light", light_data)
        light.rotation_euler = (0.6, 0.2, 0.8)
        scene.collection.objects.link(light)

    # The source is shown as a thin wireframe copy; the source object itself is only hidden
    # from the render while rendering.
    wire_mesh = bpy.data.meshes.new_from_object(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()))
    wire = bpy.data.objects.new("FrameField Preview Wire", wire_mesh)
    wire.matrix_world = obj.matrix_world
    mod = wire.modifiers.new("Wireframe", 'WIREFRAME')
    mod.thickness = 0.008 * diagonal
    wire_mat = bpy.data.materials.new("FrameField Preview Wire")
    wire_mat.diffuse_color = (0.15, 0.15, 0.15, 1.0)
    wire_mesh.materials.clear()
    wire_mesh.materials.append(wire_mat)
    scene.collection.objects.link(wire)
    was_hidden = obj.hide_render
    obj.hide_render = True
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'PNG'
    scene.render.filepath = os.path.abspath(path)
    if engine == "CYCLES":
        scene.render.engine = 'CYCLES'
        scene.cycles.device = 'CPU'
        scene.cycles.samples = 16
    else:
        scene.render.engine = 'BLENDER_WORKBENCH'
        shading = scene.display.shading
        shading.light = 'STUDIO'
        shading.color_type = 'MATERIAL'
        shading.show_object_outline = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    try:
        bpy.ops.render.render(write_still=True)
    finally:
        obj.hide_render = was_hidden
        bpy.data.objects.remove(wire)
        bpy.data.meshes.remove(wire_mesh)
        bpy.data.materials.remove(wire_mat)
    return path


def run(argv):
    if REPO_ROOT not in sys.path:
        sys.path.insert(0, REPO_ROOT)
    import bpy

    import framefield_addon
    from framefield_addon import compute, demo

    args = parse_args(argv)
    if args.input:
        if not args.input.lower().endswith(".blend"):
            bpy.ops.wm.read_factory_settings(use_empty=True)
        load_input(bpy, args.input)
    elif not bpy.data.filepath:
        # No file given (bpy module, or blender -b without a .blend): start from an empty scene.
        bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types.Scene, "framefield"):
        framefield_addon.register()

    if not args.input and not args.object and not bpy.data.filepath:
        demo.add_triangular_prism(bpy.context)
    obj = pick_object(bpy, args.object)
    bpy.context.view_layer.objects.active = obj

    settings = compute.Settings(variety=args.variety, method=args.method, seed=args.seed,
                                edge_length_fac=args.tet_size, max_iterations=args.max_iterations,
                                refine=not args.no_refine, glyph_size=args.glyph_size,
                                display_density=args.density)
    started = time.perf_counter()
    coll, data = compute.compute_field(bpy.context, obj, settings)
    seconds = time.perf_counter() - started
    info = compute.summary(data)
    # The cached solver npz (for Export inside a session) is not needed past this process.
    cached = coll.get("framefield_field_npz", "")
    if cached and os.path.exists(cached):
        os.remove(cached)
    coll["framefield_field_npz"] = ""
    print(f"FrameField '{obj.name}': " + compute.format_summary(info, seconds))
    for path in (args.output, args.render):
        if path:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if args.output:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.output))
        print(f"saved {args.output}")
    if args.render:
        t0 = time.perf_counter()
        render_preview(bpy, obj, coll, args.render, args.render_engine, tuple(args.resolution))
        print(f"rendered {args.render} ({time.perf_counter() - t0:.1f} s)")
    return info


def main():
    try:
        run(_script_argv())
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001 - one-line message for scripts and CI logs
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
    return 0


if __name__ == "__main__":
    main()
