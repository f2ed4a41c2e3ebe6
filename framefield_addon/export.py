"""Export a computed field: npz (solver format), frames as text, singular curves as .obj."""

import os
import shutil

import bpy
import numpy as np

from . import results
from .solver_lib.rotations import rotations_from_quaternions


def _attribute(mesh, name, width):
    attr = mesh.attributes[name]
    field = {"QUATERNION": "value", "FLOAT_VECTOR": "vector", "FLOAT": "value", "BOOLEAN": "value"}[attr.data_type]
    values = np.empty(len(mesh.vertices) * width, dtype=bool if attr.data_type == "BOOLEAN" else np.float32)
    attr.data.foreach_get(field, values)
    return values.reshape(-1, width) if width > 1 else values


def field_arrays(glyph_obj):
    """Arrays stored with the glyph object: vertices, rotations, scales, coeffs, ... (dict)."""
    mesh = glyph_obj.data
    vertices = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", vertices)
    k = int(glyph_obj["framefield_coeff_count"])
    return {
        "vertices": vertices.reshape(-1, 3).astype(np.float64),
        "rotations": rotations_from_quaternions(_attribute(mesh, "frame_rotation", 4).astype(np.float64)),
        "scales": _attribute(mesh, "frame_scale", 3).astype(np.float64),
        "energy_density": _attribute(mesh, "energy_density", 1).astype(np.float64),
        "boundary": _attribute(mesh, "is_boundary", 1),
        "coeffs": np.asarray(glyph_obj["framefield_coeffs"], dtype=np.float64).reshape(-1, k),
    }


def curve_polylines(curve_obj):
    """List of (k,3) world-space polylines of a curve object's POLY splines."""
    lines = []
    matrix = np.array(curve_obj.matrix_world)
    for spline in curve_obj.data.splines:
        co = np.empty(len(spline.points) * 4, dtype=np.float32)
        spline.points.foreach_get("co", co)
        pts = co.reshape(-1, 4)[:, :3].astype(np.float64)
        lines.append(pts @ matrix[:3, :3].T + matrix[:3, 3])
    return lines


def write_polylines_obj(path, groups):
    """Wavefront .obj with one `o` block per group name and `v`/`l` lines for each polyline."""
    with open(path, "w", encoding="utf-8") as out:
        out.write("# FrameField singular curves\n")
        count = 0
        for name, lines in groups.items():
            out.write(f"o {name}\n")
            for line in lines:
                for p in line:
                    out.write(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n")
                out.write("l " + " ".join(str(count + i + 1) for i in range(len(line))) + "\n")
                count += len(line)


def _exact_curves(npz_path):
    """Singular polylines by type as extracted by the solver (not the smoothed display curves)."""
    with np.load(npz_path, allow_pickle=False) as field:
        if "singular_curve_points" not in field.files:
            return None
        points = field["singular_curve_points"].reshape(-1, 3)
        offsets = field["singular_curve_offsets"]
        types = [str(t) for t in field["singular_curve_types"]]
    groups = {}
    for i, kind in enumerate(types):
        line = points[offsets[i]:offsets[i + 1]]
        if len(line) >= 2:
            groups.setdefault(kind, []).append(line)
    return groups


def export_results(source_name, directory, basename=None):
    """Write <base>_field.npz, <base>_frames.txt, <base>_singular.obj into directory.

    Returns the list of written paths. Raises ValueError when there is nothing to export.
    """
    coll = results.find_results(source_name)
    glyphs = results.result_objects(source_name, "glyphs")
    if coll is None or not glyphs:
        raise ValueError(f"no computed field for '{source_name}': run Compute first")
    directory = bpy.path.abspath(directory) if directory.startswith("//") else directory
    os.makedirs(directory, exist_ok=True)
    base = bpy.path.clean_name(basename or source_name)
    arrays = field_arrays(glyphs[0])

    npz_path = os.path.join(directory, f"{base}_field.npz")
    cached = coll.get("framefield_field_npz", "")
    if cached and os.path.exists(cached):
        shutil.copyfile(cached, npz_path)  # written by pipeline.save_npz in the worker
    else:
        np.savez(npz_path, **arrays)
    frames_path = os.path.join(directory, f"{base}_frames.txt")
    np.savetxt(frames_path, arrays["coeffs"], fmt="%.9g",
               header=f"{arrays['coeffs'].shape[1]} coefficients per frame, one frame per line")
    groups = _exact_curves(cached) if cached and os.path.exists(cached) else None
    if groups is None:  # field file gone: fall back to the (display-smoothed) curve objects
        groups = {}
        for obj in results.result_objects(source_name, "singular_curves"):
            groups.setdefault(obj["singularity_type"], []).extend(curve_polylines(obj))
    obj_path = os.path.join(directory, f"{base}_singular.obj")
    write_polylines_obj(obj_path, groups)
    return [npz_path, frames_path, obj_path]
