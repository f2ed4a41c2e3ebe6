"""Compute a frame field without the UI, save the result and optionally render a preview.

Inside Blender:
    blender -b file.blend -P scripts/batch.py -- --object NAME [options] --output out.blend
With the bpy module:
    python scripts/batch.py [--input model.obj|.stl|.ply|.blend] [--object NAME] [options]
                            [--output out.blend] [--render out.png]

Without --input (and without a .blend opened by Blender) a built-in model is used (--model): a
triangular prism, whose octahedral field has one valence-3 singular curve along the prism axis,
a triangular and a pentagonal prism side by side (valence 3 and valence 5), or Suzanne.
Options: --variety, --method, --seed, --tet-size (edge length / bbox diagonal),
--max-iterations, --max-tets, --glyph-size (bar length / local tet spacing), --density,
--slice-axis, --render-engine WORKBENCH|CYCLES, --resolution W H.
Output paths are checked before any work and written atomically. Prints a short summary; on
error prints one line and exits with a non-zero code.

The add-on it drives is the enabled FrameField extension (``bl_ext.<repository>.framefield``) if
Blender has one, else the ``framefield_addon`` package of a checkout on the import path:
    PYTHONPATH=<project root> .venv/bin/python scripts/batch.py ...
    PYTHONPATH=<project root> blender -b --python-use-system-env file.blend -P scripts/batch.py -- ...
(Blender ignores PYTHONPATH without --python-use-system-env.)
"""

import argparse
import functools
import importlib
import math
import os
import sys
import time

#: the extension id of blender_manifest.toml: enabled extensions are ``bl_ext.<repository>.<id>``
EXTENSION_ID = "framefield"


def _positive_float(text):
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _fraction(text):
    value = float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def _pixels(text):
    value = int(text)
    if not 16 <= value <= 16384:
        raise argparse.ArgumentTypeError(f"must be between 16 and 16384 pixels, got {text}")
    return value


def _count(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _seed(text):
    value = int(text)
    if not 0 <= value <= 2 ** 31 - 1:
        raise argparse.ArgumentTypeError(f"must be an integer in 0..{2 ** 31 - 1}, got {text}")
    return value


@functools.cache  # one add-on per run, even after factory settings disable the extension
def import_addon():
    """The add-on package: the enabled FrameField extension, else ``framefield_addon``."""
    import bpy

    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == EXTENSION_ID:
            return importlib.import_module(name)
    try:
        return importlib.import_module("framefield_addon")
    except ModuleNotFoundError as exc:
        if exc.name != "framefield_addon":
            raise
        raise ValueError("the FrameField add-on is not importable: enable the FrameField extension, or put the "
                         "project root on PYTHONPATH (in Blender also pass --python-use-system-env)") from None


def addon_module(name):
    """The add-on's submodule ``name`` (e.g. "compute", "solver_lib.core.atomic_files")."""
    return importlib.import_module(f"{import_addon().__name__}.{name}")


def parse_args(argv):
    compute = addon_module("compute")

    parser = argparse.ArgumentParser(prog="batch.py", description="FrameField batch computation")
    parser.add_argument("--input", help="mesh (.obj/.stl/.ply) or .blend to load")
    parser.add_argument("--object", help="name of the mesh object (default: the only/active mesh)")
    parser.add_argument("--model", choices=("prism", "prisms", "suzanne"), default="prism",
                        help="built-in model used without --input: a triangular prism (one valence-3 "
                             "curve), a triangular and a pentagonal prism (valence 3 and 5), or "
                             "Blender's Suzanne (an open surface, filled by the solver)")
    parser.add_argument("--variety", default="octahedral", choices=compute.VARIETIES)
    parser.add_argument("--method", default="mmbo+rtr", choices=compute.METHODS)
    parser.add_argument("--seed", type=_seed, default=0)
    parser.add_argument("--tet-size", type=_positive_float, default=0.05, help="edge length relative to bbox diagonal")
    parser.add_argument("--max-iterations", type=_count, default=200)
    parser.add_argument("--max-tets", type=_count, help="tet budget (default: the solver's limit)")
    parser.add_argument("--no-refine", action="store_true", help="skip the refinement rounds after RTR")
    parser.add_argument("--glyph-size", type=_positive_float, help="bar length relative to the local tet spacing")
    parser.add_argument("--density", type=_fraction, help="fraction of the slice's glyphs shown (default: ~1500 glyphs)")
    parser.add_argument("--slice-axis", choices=("X", "Y", "Z"), help="world axis of the glyph slice (default Z)")
    parser.add_argument("--output", help="write the resulting .blend here")
    parser.add_argument("--render", help="write a preview PNG here")
    parser.add_argument("--render-engine", default="WORKBENCH", choices=("WORKBENCH", "CYCLES"))
    parser.add_argument("--resolution", type=_pixels, nargs=2, default=(1280, 960), metavar=("W", "H"))
    args = parser.parse_args(argv)
    if args.tet_size > 0.5:
        parser.error(f"argument --tet-size: must be at most 0.5, got {args.tet_size}")
    return args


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
    if not meshes:
        raise ValueError("the scene has no mesh object to compute a field in")
    if len(meshes) > 1:
        raise ValueError(f"{len(meshes)} mesh objects in the scene: choose one with --object")
    return meshes[0]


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

    atomic_path = addon_module("solver_lib.core.atomic_files").atomic_path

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


def run(argv):
    import bpy

    addon = import_addon()
    compute, demo, results = (addon_module(name) for name in ("compute", "blender.demo", "blender.results"))
    files = addon_module("solver_lib.core.atomic_files")
    atomic_path, check_output_path = files.atomic_path, files.check_output_path

    args = parse_args(argv)
    if args.output:
        check_output_path(args.output, "--output", ".blend")
    if args.render:
        check_output_path(args.render, "--render", ".png")
    if args.input:
        if not args.input.lower().endswith(".blend"):
            bpy.ops.wm.read_factory_settings(use_empty=True)
        load_input(bpy, args.input)
    elif not bpy.data.filepath:
        # No file given (bpy module, or blender -b without a .blend): start from an empty scene.
        bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types.Scene, "framefield"):
        addon.register()

    if not args.input and not args.object and not bpy.data.filepath:
        if args.model == "suzanne":
            bpy.ops.mesh.primitive_monkey_add()
        elif args.model == "prisms":
            demo.add_prism_pair(bpy.context)
        else:
            demo.add_triangular_prism(bpy.context)
    obj = pick_object(bpy, args.object)
    bpy.context.view_layer.objects.active = obj

    settings = compute.Settings(variety=args.variety, method=args.method, seed=args.seed,
                                tet_size=args.tet_size, max_iterations=args.max_iterations,
                                refine=not args.no_refine)
    display = {}
    if args.glyph_size is not None:
        display["Glyph Size"] = args.glyph_size
    if args.density is not None:
        display["Density"] = args.density
    if args.slice_axis is not None:
        display["Slice Axis"] = args.slice_axis
    started = time.perf_counter()
    stages = []

    def progress(message):  # one line per stage, as it starts
        stage = message.get("stage")
        if stage and stage not in ("start", "log") and (not stages or stages[-1] != stage):
            stages.append(stage)
            print(f"  {time.perf_counter() - started:6.1f} s  {stage}", flush=True)

    coll, data = compute.compute_field(bpy.context, obj, settings, progress=progress,
                                       max_tets=args.max_tets, display=display)
    seconds = time.perf_counter() - started
    for warning in data["warnings"]:
        print(f"warning: {warning}")
    print(f"FrameField '{obj.name}': " + compute.format_summary(compute.summary(data), seconds))
    legend = results.curve_legend(obj)
    print("singular curves shown: " + ", ".join(f"{kind} {count} (length {length:.3g})"
                                                for kind, count, length in legend))
    if args.output:
        with atomic_path(os.path.abspath(args.output)) as tmp:
            os.remove(tmp)  # an existing file would make Blender keep a .blend1 backup of it
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True)
        print(f"saved {args.output}")
    if args.render:
        t0 = time.perf_counter()
        render_preview(bpy, obj, args.render, args.render_engine, tuple(args.resolution))
        print(f"rendered {args.render} ({time.perf_counter() - t0:.1f} s)")
    return data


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
