"""Pixel count of the default batch preview on a family of real models.

For each model the add-on's batch driver (``framefield_addon.headless``) computes the field at
default settings (or ``--tet-size``) and renders the default Workbench preview with a
transparent background; this script then classifies the object's pixels and prints a table.

Pixel classes (sRGB values in [0, 1], after compositing the render over white):

* object pixel: alpha > ALPHA_MIN (anything drawn: ghost, outline, glyphs, curves);
* field colour: chroma ``max(R,G,B) - min(R,G,B)`` >= CHROMA_MIN (the glyphs' axis colours and
  the red / blue curves are saturated; ghost and outline are grey);
* dark outline: chroma < CHROMA_MIN and luminance ``0.2126 R + 0.7152 G + 0.0722 B`` < DARK_MAX;
* the rest is the light body (ghost).

Percentages are of the object's pixels. Bar of issue 20: dark outline <= 15 %, field colour
>= 15 % on every model.

Models: public libigl tutorial meshes (``--libigl``: a git directory such as the one the
``fetch`` tool brings, ``/work/.mirror/libigl+libigl-tutorial-data/repo/.git``, or a plain
folder; never committed) converted to .obj with meshio, Blender's Suzanne, the demo prisms and
generated CAD-like parts (a torus, an 8-sided cylinder, a plate with holes). Solved results are
cached as .blend files under ``--out`` (``--fresh`` recomputes); the PNGs (composited over white)
are written there too.

    PYTHONPATH=$PWD .venv/bin/python scripts/preview_pixels.py [--models bunny fandisk ...]
        [--tet-size 0.05] [--resolution 640 480] [--gallery DIR --gallery-models a b c d]
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import _common

ALPHA_MIN = 0.02
CHROMA_MIN = 0.18
DARK_MAX = 0.5
LIBIGL_MODELS = ("bunny", "fertility", "fandisk", "decimated-knight", "cow", "3holes", "screwdriver",
                 "cheburashka")
GENERATED_MODELS = ("suzanne", "prisms", "torus", "cylinder8", "plate")
DEFAULT_LIBIGL = "/work/.mirror/libigl+libigl-tutorial-data/repo/.git"


def classify(rgba):
    """rgba (h, w, 4) floats in [0, 1] -> (object mask, field mask, dark mask), each (h, w) bool."""
    alpha = rgba[..., 3]
    rgb = rgba[..., :3] * alpha[..., None] + (1.0 - alpha[..., None])  # over white
    chroma = rgb.max(axis=-1) - rgb.min(axis=-1)
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    obj = alpha > ALPHA_MIN
    field = obj & (chroma >= CHROMA_MIN)
    dark = obj & ~field & (luminance < DARK_MAX)
    return obj, field, dark


def _libigl_file(source, name, out):
    """Path of the model ``name`` as .obj under out (from a git dir or a folder)."""
    import meshio

    target = out / "models" / f"{name}.obj"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    raw = out / "models" / f"{name}.off"
    if source.name == ".git" or source.suffix == ".git":
        raw.write_bytes(subprocess.run(["git", "--git-dir", str(source), "show", f"HEAD:{name}.off"],
                                       check=True, capture_output=True).stdout)
    else:
        raw = source / f"{name}.off"
    mesh = meshio.read(raw)
    meshio.write(target, mesh)
    return target


def _generated_blend(bpy, name, out):
    """A .blend holding the generated model ``name`` (made once)."""
    path = out / "models" / f"{name}.blend"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if name == "torus":
        bpy.ops.mesh.primitive_torus_add(major_radius=1.0, minor_radius=0.4)
    elif name == "cylinder8":
        bpy.ops.mesh.primitive_cylinder_add(vertices=8, radius=1.0, depth=2.0)
    elif name == "plate":  # a bracket: a plate with two through holes (boolean difference)
        bpy.ops.mesh.primitive_cube_add(size=1.0)
        plate = bpy.context.active_object
        plate.scale = (3.0, 1.6, 0.5)
        bpy.ops.object.transform_apply(scale=True)
        for x in (-0.8, 0.8):
            bpy.ops.mesh.primitive_cylinder_add(vertices=24, radius=0.35, depth=2.0, location=(x, 0, 0))
            hole = bpy.context.active_object
            mod = plate.modifiers.new("hole", 'BOOLEAN')
            mod.operation, mod.object = 'DIFFERENCE', hole
            bpy.context.view_layer.objects.active = plate
            bpy.ops.object.modifier_apply(modifier=mod.name)
            bpy.data.objects.remove(hole)
    bpy.context.view_layer.objects.active.name = name
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _read_png(bpy, path):
    image = bpy.data.images.load(str(path))
    w, h = image.size
    pixels = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    return pixels.reshape(h, w, 4)


def _write_png(bpy, path, rgba):
    h, w = rgba.shape[:2]
    image = bpy.data.images.new("composite", w, h, alpha=False)
    image.pixels.foreach_set(rgba.astype(np.float32).ravel())
    image.filepath_raw = str(path)
    image.file_format = 'PNG'
    image.save()
    bpy.data.images.remove(image)


def run_model(bpy, headless, name, args, out):
    """Solve (or load the cached result) and render model ``name``. -> row dict"""
    tag = f"{name}_t{args.tet_size:g}"
    cache, meta_path, png = out / f"{tag}.blend", out / f"{tag}.json", out / f"{tag}_rgba.png"
    render = ["--render", str(png), "--resolution", *map(str, args.resolution), "--transparent"]
    if args.fresh or not cache.exists() or not meta_path.exists():
        if name in LIBIGL_MODELS:
            inputs = ["--input", str(_libigl_file(Path(args.libigl), name, out))]
        elif name in ("suzanne", "prisms"):
            inputs = ["--model", name]
        else:
            inputs = ["--input", str(_generated_blend(bpy, name, out))]
        started = time.perf_counter()
        data = headless.run(inputs + ["--tet-size", str(args.tet_size), "--output", str(cache)] + render)
        meta = {"seconds": time.perf_counter() - started, "frames": int(len(data["vertices"])),
                "tets": int(len(data["tets"])), "stages": dict(data.get("stage_seconds", {}))}
        meta_path.write_text(json.dumps(meta))
    else:  # rerender the cached result with the current preview code
        import framefield_addon
        from framefield_addon.blender import preview, results
        bpy.ops.wm.open_mainfile(filepath=str(cache))
        if not hasattr(bpy.types.Scene, "framefield"):
            framefield_addon.register()
        from framefield_addon.blender import glyph_nodes
        source = next(o for o in bpy.data.objects if results.field_object(o) is not None)
        field = results.field_object(source)
        mod = results.display_modifier(field)
        if mod.node_group.get("framefield_asset") != glyph_nodes.NODE_GROUP_VERSION:  # made by older code
            kept = results.display_settings(field)
            mod.node_group = glyph_nodes.display_node_group()
            results.set_display(field, {k: v for k, v in kept.items() if k in glyph_nodes.INPUTS})
        results.set_display(field, results.default_display(field, pixels=min(args.resolution)))
        preview.render_preview(bpy, source, str(png), "WORKBENCH", tuple(args.resolution), transparent=True)
        meta = json.loads(meta_path.read_text())
    rgba = _read_png(bpy, png)
    obj, field_mask, dark = classify(rgba)
    alpha = rgba[..., 3:]
    _write_png(bpy, out / f"{tag}.png", np.concatenate([rgba[..., :3] * alpha + 1 - alpha, np.ones_like(alpha)], -1))
    count = max(int(obj.sum()), 1)
    return {"model": name, "frames": meta["frames"], "tets": meta["tets"], "seconds": meta["seconds"],
            "object_px": count, "dark": 100.0 * dark.sum() / count, "field": 100.0 * field_mask.sum() / count,
            "png": str(out / f"{tag}.png")}


def main():
    p = _common.parser(__file__, __doc__)
    p.add_argument("--models", nargs="+", default=list(LIBIGL_MODELS + GENERATED_MODELS),
                   choices=LIBIGL_MODELS + GENERATED_MODELS)
    p.add_argument("--libigl", default=DEFAULT_LIBIGL, help="git dir or folder of the libigl tutorial data")
    p.add_argument("--tet-size", type=float, default=0.05)
    p.add_argument("--resolution", type=int, nargs=2, default=(640, 480))
    p.add_argument("--fresh", action="store_true", help="recompute cached results")
    p.add_argument("--gallery", help="copy the PNGs of --gallery-models into this folder")
    p.add_argument("--gallery-models", nargs="+", default=["bunny", "fandisk", "fertility", "suzanne"])
    _common.add_out(p, __file__)
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    import bpy
    from framefield_addon import headless

    rows = []
    for name in args.models:
        try:
            rows.append(run_model(bpy, headless, name, args, out))
        except Exception as exc:  # noqa: BLE001 - one failing model must not hide the others' rows
            print(f"{name}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        r = rows[-1]
        print(f"{r['model']:18s} {r['frames']:7d} {r['tets']:8d} {r['seconds']:7.1f} {r['object_px']:8d} "
              f"{r['dark']:6.1f} % {r['field']:6.1f} %", flush=True)
    print(f"\n{'model':18s} {'frames':>7s} {'tets':>8s} {'time s':>7s} {'obj px':>8s} {'dark':>8s} {'field':>8s}")
    for r in rows:
        ok = "ok" if r["dark"] <= 15 and r["field"] >= 15 else "FAIL"
        print(f"{r['model']:18s} {r['frames']:7d} {r['tets']:8d} {r['seconds']:7.1f} {r['object_px']:8d} "
              f"{r['dark']:6.1f} % {r['field']:6.1f} %  {ok}")
    if args.gallery:
        import shutil
        Path(args.gallery).mkdir(parents=True, exist_ok=True)
        for r in rows:
            if r["model"] in args.gallery_models:
                shutil.copy(r["png"], Path(args.gallery) / f"preview_{r['model']}.png")
    return 0 if rows and all(r["dark"] <= 15 and r["field"] >= 15 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
