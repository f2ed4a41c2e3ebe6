"""Depsgraph evaluation time and memory of the glyph display at 30k and 120k frames.

A synthetic field result (no solver run: a compact tet ball of ``solver_lib.mesh.generation``
with random frames, built by the add-on's ``results.build_results``) is displayed with the whole
volume (Slice off, Density 1: three bars per frame) and with the default slice. For each, with
the bars kept as instances (the default) and realized into one mesh ("Realize Glyphs"), it
prints the first evaluation, the median of slider changes (Glyph Size on the whole volume,
Slice Position on the slice) and the resident memory the evaluated result adds. The time is
that of ``view_layer.update()`` after changing a modifier input: the Geometry Nodes evaluation
a slider move in the viewport triggers (drawing is not included: it needs a window).

    PYTHONPATH=$PWD .venv/bin/python scripts/bench_glyphs.py [--frames 30000 120000] [--repeats 5]
"""

import resource
import time

import numpy as np

import _common
from batch import addon_module, import_addon


def rss_mb():
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def synthetic_field(n_frames, seed=0):
    """save_npz-style arrays of a random field on a tet ball of about n_frames vertices."""
    from solver_lib.core.rotations import random_rotations
    from solver_lib.mesh.generation import ball_divisions_for, ball_mesh

    mesh = ball_mesh(ball_divisions_for(n_frames))
    n = mesh.n_vertices
    rotations = random_rotations(n, rng=seed)
    return {"vertices": mesh.vertices, "tets": mesh.tets, "rotations": rotations,
            "coeffs": np.zeros((n, 9)), "scales": np.ones((n, 3)),
            "energy_density": np.random.default_rng(seed).random(n), "boundary": np.zeros(n, bool),
            "energy": np.array(0.0)}


def timed_update(bpy, field, results, values):
    results.set_display(field, values)
    started = time.perf_counter()
    bpy.context.view_layer.update()
    return time.perf_counter() - started


def main():
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--frames", type=int, nargs="+", default=[30000, 120000])
    parser.add_argument("--repeats", type=int, default=5)
    args = _common.parse_args(parser)
    import bpy

    addon = import_addon()
    results = addon_module("blender.results")
    print(f"{'frames':>7s} {'view':>7s} {'bars':>9s} {'first s':>8s} {'slider s':>9s} {'+MB':>7s}")
    for n_frames in args.frames:
        data = synthetic_field(n_frames)
        for realize in (False, True):
            bpy.ops.wm.read_factory_settings(use_empty=True)
            if not hasattr(bpy.types.Scene, "framefield"):
                addon.register()
            bpy.ops.mesh.primitive_ico_sphere_add(radius=1.0)
            source = bpy.context.active_object
            source.hide_viewport = True
            results.build_results(bpy.context, source, data)
            field = results.field_object(source)
            n = len(data["vertices"])
            for view, values, slider in (
                    ("volume", {"Slice": False, "Density": 1.0, "Show Curves": False}, "Glyph Size"),
                    ("slice", {"Slice": True, "Show Curves": False, **results.default_display(field)},
                     "Slice Position")):
                timed_update(bpy, field, results, {"Show Glyphs": False})
                before = rss_mb()
                first = timed_update(bpy, field, results, {**values, "Show Glyphs": True, "Realize Glyphs": realize})
                added = rss_mb() - before
                steps = np.linspace(0.5, 1.0, args.repeats) if slider == "Glyph Size" else \
                    np.linspace(0.3, 0.7, args.repeats)
                changes = [timed_update(bpy, field, results, {slider: float(v)}) for v in steps]
                depsgraph = bpy.context.evaluated_depsgraph_get()
                bars = sum(1 for inst in depsgraph.object_instances if inst.is_instance
                           and inst.parent and inst.parent.original == field)
                if realize:
                    bars = len(field.evaluated_get(depsgraph).data.vertices) // 8
                kind = "realized" if realize else "instances"
                print(f"{n:7d} {view:>7s} {bars:9d} {first:8.3f} {np.median(changes):9.3f} {added:7.0f}  {kind}",
                      flush=True)
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
