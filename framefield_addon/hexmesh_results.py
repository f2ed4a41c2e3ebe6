"""Blender objects of a hex mesh: shrunken hex cells coloured by scaled Jacobian, and the
integer iso-lines of the parametrization (the hex edges) as curves.

``build_hex_objects`` takes a ``solver_lib.hexmesh.HexMeshResult`` (or any object with
``vertices`` (n, 3), ``hexes`` (k, 8) in VTK order and ``scaled_jacobian`` (k, 8)) and returns
the two new objects, tagged like the other results (``framefield_source``, ``framefield_role``
"hex_mesh" / "hex_isolines"); linking them into a collection is the caller's.
"""

import bpy
import numpy as np

from .results import _material, _tag
from .solver_lib.hexmesh.quality import HEX_EDGES, HEX_FACES

ATTRIBUTE = "scaled_jacobian"
COLOR_ATTRIBUTE = "sj_color"
ISOLINE_COLOR = (0.05, 0.05, 0.05, 1.0)


def sj_colors(sj):
    """RGBA (k, 4) from red (SJ <= 0) through yellow (0.5) to green (1)."""
    t = np.clip(np.asarray(sj, dtype=np.float64), 0.0, 1.0)[:, None]
    red, yellow, green = np.array([0.8, 0.05, 0.05]), np.array([0.95, 0.85, 0.1]), np.array([0.1, 0.6, 0.15])
    rgb = np.where(t < 0.5, red + (yellow - red) * (2 * t), yellow + (green - yellow) * (2 * t - 1))
    return np.concatenate([rgb, np.ones((len(rgb), 1))], axis=1)


def _hex_material():
    mat = _material("FrameField Hex Quality", (1.0, 1.0, 1.0, 1.0))
    tree = mat.node_tree
    if tree is not None and not any(n.type == 'ATTRIBUTE' for n in tree.nodes):
        attr = tree.nodes.new("ShaderNodeAttribute")
        attr.attribute_name = COLOR_ATTRIBUTE
        bsdf = next(n for n in tree.nodes if n.type == 'BSDF_PRINCIPLED')
        tree.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def _hex_cells_object(source_name, result, shrink):
    v = np.asarray(result.vertices, dtype=np.float64)
    hexes = np.asarray(result.hexes, dtype=np.int64)
    sj = np.asarray(result.scaled_jacobian, dtype=np.float64).min(axis=1)
    corners = v[hexes]  # (k, 8, 3)
    centre = corners.mean(axis=1, keepdims=True)
    corners = centre + shrink * (corners - centre)
    k = len(hexes)
    faces = (np.arange(k)[:, None, None] * 8 + HEX_FACES[None]).reshape(-1, 4)
    mesh = bpy.data.meshes.new(f"FrameField Hexes {source_name}")
    mesh.from_pydata(corners.reshape(-1, 3).tolist(), [], faces.tolist())
    face_sj = np.repeat(sj, 6)
    attr = mesh.attributes.new(ATTRIBUTE, 'FLOAT', 'FACE')
    attr.data.foreach_set("value", face_sj.astype(np.float32))
    col = mesh.color_attributes.new(COLOR_ATTRIBUTE, 'FLOAT_COLOR', 'CORNER')
    col.data.foreach_set("color", np.repeat(sj_colors(face_sj), 4, axis=0).astype(np.float32).ravel())
    mesh.materials.append(_hex_material())
    mesh.update()
    obj = bpy.data.objects.new(f"FrameField Hexes {source_name}", mesh)
    _tag(obj, source_name, "hex_mesh")
    obj["hex_count"] = int(k)
    obj["min_scaled_jacobian"] = float(sj.min()) if k else 0.0
    return obj


def _isoline_object(source_name, result, diagonal):
    hexes = np.asarray(result.hexes, dtype=np.int64)
    edges = np.unique(np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1), axis=0)
    v = np.asarray(result.vertices, dtype=np.float64)
    curve = bpy.data.curves.new(f"FrameField Iso-lines {source_name}", 'CURVE')
    curve.dimensions = '3D'
    curve.bevel_depth = 0.002 * diagonal
    for a, b in edges.tolist():
        spline = curve.splines.new('POLY')
        spline.points.add(1)
        co = np.ones((2, 4), dtype=np.float32)
        co[:, :3] = v[[a, b]]
        spline.points.foreach_set("co", co.ravel())
    curve.materials.append(_material("FrameField Iso-lines", ISOLINE_COLOR))
    obj = bpy.data.objects.new(f"FrameField Iso-lines {source_name}", curve)
    _tag(obj, source_name, "hex_isolines")
    obj["edge_count"] = int(len(edges))
    return obj


def build_hex_objects(source_name, result, *, shrink=0.85):
    """(hex cells object, iso-line curve object) for a hex mesh result; ``shrink`` in (0, 1]
    scales each cell about its centre so the interior cells can be seen."""
    if not 0 < shrink <= 1:
        raise ValueError(f"shrink must be in (0, 1], got {shrink}")
    v = np.asarray(result.vertices, dtype=np.float64)
    diagonal = float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 1.0
    return _hex_cells_object(source_name, result, shrink), _isoline_object(source_name, result, diagonal)
