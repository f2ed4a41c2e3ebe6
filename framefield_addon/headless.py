"""Compute a frame field without the UI: the add-on's background driver behind ``scripts/batch.py``.

Loads a model (or a built-in one), computes its field with the add-on's own Compute path, saves
the .blend and renders a preview (:mod:`.blender.preview`). Output paths are checked before any
work and written atomically; errors are one line and a non-zero exit.
"""

import argparse
import math
import os
import sys
import time

from . import compute
from .solver_lib.commands.arguments import add_option_flags
from .solver_lib.core.atomic_files import atomic_path, check_output_path
from .solver_lib.options import HEADLESS, SolveOptions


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


# -- display and render flags (this block: the Blender display; the solver's flags are above) ---
def add_display_args(parser):
    """The display and render flags of batch.py."""
    parser.add_argument("--glyph-size", type=_positive_float, help="bar length relative to the local tet spacing "
                        "(default: 0.8, longer where bars would be shorter than a few pixels)")
    parser.add_argument("--density", type=_fraction, help="fraction of the slice's glyphs shown "
                        "(default: at most ~1500 glyphs, fewer where they would be too small)")
    parser.add_argument("--slice-axis", choices=("X", "Y", "Z"),
                        help="world axis of the glyph slice (default: the largest cross-section, Z unless "
                             "another extent is much smaller); the preview camera faces it")
    parser.add_argument("--output", help="write the resulting .blend here")
    parser.add_argument("--render", help="write a preview PNG here")
    parser.add_argument("--render-engine", default="WORKBENCH", choices=("WORKBENCH", "EEVEE", "CYCLES"))
    parser.add_argument("--resolution", type=_pixels, nargs=2, default=(1280, 960), metavar=("W", "H"))
    parser.add_argument("--transparent", action="store_true", help="render without background (RGBA PNG)")


def render_display(field, args):
    """Display inputs of a batch run: the defaults for the render's size, then the explicit flags."""
    from .blender import results

    display = results.default_display(field, pixels=min(args.resolution)) if args.render else {}
    if args.glyph_size is not None:
        display["Glyph Size"] = args.glyph_size
    if args.density is not None:
        display["Density"] = args.density
    if args.slice_axis is not None:
        display["Slice Axis"] = args.slice_axis
    return display
# -- end of display and render flags -----------------------------------------------------------


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="batch.py", description="FrameField batch computation")
    parser.add_argument("--input", help="mesh (.obj/.stl/.ply) or .blend to load")
    parser.add_argument("--object", help="name of the mesh object (default: the only/active mesh)")
    parser.add_argument("--model", choices=("prism", "prisms", "suzanne"), default="prism",
                        help="built-in model used without --input: a triangular prism (one valence-3 "
                             "curve), a triangular and a pentagonal prism (valence 3 and 5), or "
                             "Blender's Suzanne (an open surface, filled by the solver)")
    # the add-on's solver settings and the tet budget, with the add-on's limits
    add_option_flags(parser, SolveOptions, HEADLESS, check=True)
    add_display_args(parser)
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
    if not meshes:
        raise ValueError("the scene has no mesh object to compute a field in")
    if len(meshes) > 1:
        raise ValueError(f"{len(meshes)} mesh objects in the scene: choose one with --object")
    return meshes[0]


def run(argv):
    import bpy

    from . import register
    from .blender import demo, preview, results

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
        register()

    if not args.input and not args.object and not bpy.data.filepath:
        if args.model == "suzanne":
            bpy.ops.mesh.primitive_monkey_add()
        elif args.model == "prisms":
            demo.add_prism_pair(bpy.context)
        else:
            demo.add_triangular_prism(bpy.context)
    obj = pick_object(bpy, args.object)
    bpy.context.view_layer.objects.active = obj

    settings = compute.Settings.from_properties(args)
    started = time.perf_counter()
    stages = []

    def progress(message):  # one line per stage, as it starts
        stage = getattr(message, "stage", None)  # Progress messages only
        if stage and stage not in ("start", "log") and (not stages or stages[-1] != stage):
            stages.append(stage)
            print(f"  {time.perf_counter() - started:6.1f} s  {stage}", flush=True)

    coll, data = compute.compute_field(bpy.context, obj, settings, progress=progress,
                                       max_tets=args.max_tets)
    results.set_display(results.field_object(obj), render_display(results.field_object(obj), args))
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
        preview.render_preview(bpy, obj, args.render, args.render_engine, tuple(args.resolution),
                               transparent=args.transparent)
        print(f"rendered {args.render} ({time.perf_counter() - t0:.1f} s)")
    return data


def main(argv=None):
    try:
        run(_script_argv() if argv is None else argv)
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001 - one-line message for scripts and CI logs
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
    return 0
