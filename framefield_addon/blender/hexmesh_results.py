"""Blender objects of a hex mesh: shrunken hex cells coloured by scaled Jacobian (a material per
SJ class for the solid view and Workbench, the exact colour attribute for Cycles and Eevee), the
integer iso-lines of the parametrization (the hex edges) as a Curves object (one two-point curve
per hex edge, drawn with a small radius).

The objects join the result collection of their source (results.py), parented like the other
result objects, with roles "hex_mesh" / "hex_isolines"; a new hex mesh replaces the earlier one.
The hex cells object keeps the mesher's arrays in custom properties (``hex_vertices``,
``hex_cells``, ``hex_min_scaled_jacobian``) so Export can write the mesh after a reload, and the
mesher's validity verdict (``hex_validity``) when its report has one, how it meets the source's
creases and corners (``hex_features``), and how many hex sizes the
mesher tried (``hex_attempts``, ``hex_size_factor``: it retries at other sizes when the first
attempt is not valid). :func:`apply_as_mesh`
makes a plain mesh of the cells' faces that the user keeps.
"""

import bpy
import numpy as np

from . import results
from .materials import material
from ..solver_lib.hexmesh.quality import HEX_EDGES, HEX_FACES

ROLES = ("hex_mesh", "hex_isolines")
ATTRIBUTE = "scaled_jacobian"
COLOR_ATTRIBUTE = "sj_color"
ISOLINE_COLOR = (0.05, 0.05, 0.05, 1.0)
DEFAULT_SHRINK = 0.85
#: upper edges of the scaled-Jacobian classes drawn with one material each (the solid view and
#: Workbench show material colours; Cycles and Eevee read the exact ``sj_color``)
SJ_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
BOUNDARY_ATTRIBUTE = "hex_boundary"
CELL_ATTRIBUTE = "hex_cell"


def sj_colors(sj):
    """RGBA (k, 4) from red (SJ <= 0) through yellow (0.5) to green (1)."""
    t = np.clip(np.asarray(sj, dtype=np.float64), 0.0, 1.0)[:, None]
    red, yellow, green = np.array([0.8, 0.05, 0.05]), np.array([0.95, 0.85, 0.1]), np.array([0.1, 0.6, 0.15])
    rgb = np.where(t < 0.5, red + (yellow - red) * (2 * t), yellow + (green - yellow) * (2 * t - 1))
    return np.concatenate([rgb, np.ones((len(rgb), 1))], axis=1)


def sj_class(sj):
    """(k,) index into SJ_BINS of the class of each scaled Jacobian (<= 0 is class 0)."""
    return np.minimum(np.searchsorted(np.asarray(SJ_BINS), np.asarray(sj, dtype=np.float64), side="left"),
                      len(SJ_BINS) - 1)


def sj_materials():
    """One tagged material per class of SJ_BINS, coloured at the class's middle (red to green)."""
    edges = np.asarray(SJ_BINS)
    middles = np.concatenate([[0.0], 0.5 * (edges[:-1] + edges[1:])])
    return [material(f"FrameField Hex SJ {'<= 0' if k == 0 else f'{edges[k - 1]:.1f}-{edges[k]:.1f}'}",
                     tuple(float(c) for c in sj_colors([m])[0]), COLOR_ATTRIBUTE)
            for k, m in enumerate(middles)]


def _set_sj_display(mesh, face_sj):
    """Face SJ -> corner colour attribute sj_color and per-face SJ-class materials."""
    col = mesh.color_attributes.new(COLOR_ATTRIBUTE, 'FLOAT_COLOR', 'CORNER')
    totals = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    col.data.foreach_set("color", np.repeat(sj_colors(face_sj), totals, axis=0).astype(np.float32).ravel())
    mesh.color_attributes.active_color = col
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    for mat in sj_materials():
        mesh.materials.append(mat)
    mesh.polygons.foreach_set("material_index", sj_class(face_sj).astype(np.int32))


def _quad_mesh(mesh, points, quads):
    """Fill an empty bpy mesh with points (n, 3) and quads (f, 4), in bulk."""
    mesh.vertices.add(len(points))
    mesh.vertices.foreach_set("co", np.asarray(points, dtype=np.float32).ravel())
    mesh.loops.add(4 * len(quads))
    mesh.loops.foreach_set("vertex_index", np.asarray(quads, dtype=np.int32).ravel())
    mesh.polygons.add(len(quads))
    mesh.polygons.foreach_set("loop_start", np.arange(0, 4 * len(quads), 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    return mesh


def hex_faces(hexes):
    """The distinct faces of hex cells (k, 8), VTK order.

    Returns (quads (f, 4) oriented as in their first cell, outward for a boundary face,
    cell (f,) the first cell of each face, other (f,) the second cell or -1, boundary (f,)
    bool: faces of one cell only).
    """
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    owner = np.repeat(np.arange(len(hexes)), len(HEX_FACES))
    _, first, inverse, count = np.unique(np.sort(quads, axis=1), axis=0, return_index=True,
                                         return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    other = np.full(len(first), -1, dtype=np.int64)
    second = np.ones(len(quads), dtype=bool)
    second[first] = False
    other[inverse[second]] = owner[second]
    return quads[first], owner[first], other, count == 1


def apply_as_mesh(context, source):
    """A plain mesh object of source's hex mesh: the distinct faces of its cells (world space).

    Face attributes: ``hex_boundary`` (bool, a face of one cell), ``hex_cell`` (int, the first
    cell of the face), ``scaled_jacobian`` (float, the smaller per-cell minimum of the face's
    cells), the corner colour ``sj_color`` and one material per SJ class. The object is the
    user's (not a result object: Clear and a new Hex Mesh leave it), linked to the scene's
    active collection. -> object
    """
    arrays = hex_arrays(source)
    if arrays is None:
        name = source.name if source is not None else "the active object"
        raise ValueError(f"no hex mesh for '{name}': run Hex Mesh first")
    vertices, hexes, sj_min = arrays
    quads, cell, other, boundary = hex_faces(hexes)
    face_sj = np.minimum(sj_min[cell], np.where(other >= 0, sj_min[np.maximum(other, 0)], np.inf))
    mesh = _quad_mesh(bpy.data.meshes.new(f"{source.name} Hex Mesh"), vertices, quads)
    mesh.attributes.new("sharp_face", 'BOOLEAN', 'FACE').data.foreach_set("value", np.ones(len(quads), dtype=bool))
    for name, kind, values in ((BOUNDARY_ATTRIBUTE, 'BOOLEAN', boundary),
                               (CELL_ATTRIBUTE, 'INT', cell.astype(np.int32)),
                               (ATTRIBUTE, 'FLOAT', face_sj.astype(np.float32))):
        mesh.attributes.new(name, kind, 'FACE').data.foreach_set("value", values)
    _set_sj_display(mesh, face_sj)
    obj = bpy.data.objects.new(f"{source.name} Hex Mesh", mesh)
    obj.matrix_world = hex_cells_object(source).matrix_world.copy()  # where the cells are drawn
    context.collection.objects.link(obj)
    obj["hex_count"] = int(len(hexes))
    return obj


def hex_objects(source):
    """The hex result objects of source (cells, iso-lines), possibly empty."""
    return [o for role in ROLES for o in results.result_objects(source, role)]


def hex_cells_object(source):
    objects = results.result_objects(source, "hex_mesh")
    return objects[0] if objects else None


def hex_arrays(source):
    """(vertices (n,3), hexes (k,8), per-hex min scaled Jacobian (k,)) of source's hex mesh, or None."""
    obj = hex_cells_object(source)
    if obj is None or "hex_vertices" not in obj:
        return None
    vertices = np.asarray(obj["hex_vertices"], dtype=np.float64).reshape(-1, 3)
    hexes = np.asarray(obj["hex_cells"], dtype=np.int64).reshape(-1, 8)
    return vertices, hexes, np.asarray(obj["hex_min_scaled_jacobian"], dtype=np.float64)


def clear_hex_objects(source):
    """Remove source's hex objects and their data. -> number removed"""
    objects = hex_objects(source)
    for obj in objects:
        data = obj.data
        bpy.data.objects.remove(obj, do_unlink=True)
        if data is not None and data.users == 0:
            (bpy.data.meshes if isinstance(data, bpy.types.Mesh) else bpy.data.hair_curves).remove(data)
    return len(objects)


def _hex_cells_mesh(name, vertices, hexes, sj_min, shrink):
    corners = vertices[hexes]  # (k, 8, 3)
    centre = corners.mean(axis=1, keepdims=True)
    corners = centre + shrink * (corners - centre)
    k = len(hexes)
    faces = (np.arange(k)[:, None, None] * 8 + HEX_FACES[None]).reshape(-1, 4)
    mesh = _quad_mesh(bpy.data.meshes.new(name), corners.reshape(-1, 3), faces)
    flat = mesh.attributes.new("sharp_face", 'BOOLEAN', 'FACE')  # flat shading shows the cells' faces
    flat.data.foreach_set("value", np.ones(len(faces), dtype=bool))
    face_sj = np.repeat(sj_min, 6)
    attr = mesh.attributes.new(ATTRIBUTE, 'FLOAT', 'FACE')
    attr.data.foreach_set("value", face_sj.astype(np.float32))
    _set_sj_display(mesh, face_sj)
    return mesh


def _isoline_curves(name, vertices, hexes, radius):
    """Curves data with one two-point curve per unique hex edge (set in bulk, no loop per edge)."""
    edges = np.unique(np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1), axis=0)
    curves = bpy.data.hair_curves.new(name)
    if len(edges):
        curves.add_curves([2] * len(edges))
        curves.position_data.foreach_set("vector", vertices[edges].astype(np.float32).ravel())
        width = curves.attributes.get("radius") or curves.attributes.new("radius", 'FLOAT', 'POINT')
        width.data.foreach_set("value", np.full(2 * len(edges), radius, dtype=np.float32))
    return curves, len(edges)


def build_hex_objects(source, hex_result, *, shrink=DEFAULT_SHRINK):
    """Replace source's hex objects by ones built from a hex result. -> (cells, iso-lines)

    hex_result: dict with vertices (n,3), hexes (k,8) VTK order, scaled_jacobian
    (k,8) and report (dict). ``shrink`` in (0, 1] scales each cell about its centre so the
    interior can be seen. Needs source's frame field result (the collection they join).
    """
    if not 0 < shrink <= 1:
        raise ValueError(f"shrink must be in (0, 1], got {shrink}")
    field = results.field_object(source)
    if field is None:
        raise ValueError(f"'{source.name}' has no frame field result")
    vertices = np.asarray(hex_result["vertices"], dtype=np.float64).reshape(-1, 3)
    hexes = np.asarray(hex_result["hexes"], dtype=np.int64).reshape(-1, 8)
    sj_min = np.asarray(hex_result["scaled_jacobian"], dtype=np.float64).reshape(-1, 8).min(axis=1)
    report = hex_result.get("report") or {}
    clear_hex_objects(source)
    coll = results.find_results(source)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0))) if len(vertices) else 1.0

    cells = bpy.data.objects.new(f"FrameField Hexes {source.name}",
                                 _hex_cells_mesh(f"FrameField Hexes {source.name}", vertices, hexes, sj_min, shrink))
    cells["hex_vertices"] = vertices.ravel()
    cells["hex_cells"] = hexes.astype(np.int32).ravel()
    cells["hex_min_scaled_jacobian"] = sj_min
    cells["hex_count"] = int(len(hexes))
    cells["min_scaled_jacobian"] = float(sj_min.min()) if len(hexes) else 0.0
    cells["mean_scaled_jacobian"] = float(sj_min.mean()) if len(hexes) else 0.0
    cells["hex_size"] = float(report.get("hex_size", 0.0))
    cells["skipped_cells"] = int(sum((report.get("extraction", {}).get("skipped_cells") or {}).values()))
    cells["flipped_tets"] = int(report.get("rounding", {}).get("flipped_tets", 0))
    attempts = report.get("attempts") or []
    cells["hex_attempts"] = max(len(attempts), 1)
    if attempts:  # the mesher retries at other hex sizes when the first is not valid
        cells["hex_size_factor"] = float(attempts[int(report.get("chosen_attempt", 0))]["factor"])
    cells.color = (1.0, 1.0, 1.0, 1.0)
    if isinstance(report.get("validity"), dict):
        cells["hex_validity"] = {key: value for key, value in report["validity"].items()
                                 if isinstance(value, (bool, int, float, str))}
    if isinstance(report.get("features"), dict):  # crease curves on hex edges, corners on hex vertices
        cells["hex_features"] = {key: value for key, value in report["features"].items()
                                 if isinstance(value, (int, float))}

    line_data, n_edges = _isoline_curves(f"FrameField Iso-lines {source.name}", vertices, hexes,
                                         0.0015 * diagonal)
    line_data.materials.append(material("FrameField Iso-lines", ISOLINE_COLOR))
    lines = bpy.data.objects.new(f"FrameField Iso-lines {source.name}", line_data)
    lines["edge_count"] = int(n_edges)
    for obj, role in ((cells, "hex_mesh"), (lines, "hex_isolines")):
        coll.objects.link(obj)
        obj.parent = source
        obj.matrix_parent_inverse = field.matrix_parent_inverse.copy()  # same world frame as the field
        results._tag(obj, source, role)
    return cells, lines


def _stored_group(obj, key, needed):
    """The dict kept under ``key`` on a hex cells object, or None (no object, no group, or a group
    without the keys ``needed``)."""
    group = obj.get(key) if obj is not None else None
    if group is None:
        return None
    found = group.to_dict() if hasattr(group, "to_dict") else dict(group)
    return found if set(needed) <= set(found) else None


def hex_validity(obj):
    """The mesher's validity verdict stored on a hex cells object (dict), or None."""
    return _stored_group(obj, "hex_validity", ("valid",))


def hex_features(obj):
    """How the hex mesh meets the source's creases and corners, stored on a hex cells object
    (dict with ``curves``, ``curves_met``, ``corners``, ``corners_met``, ...), or None."""
    return _stored_group(obj, "hex_features", ("curves", "curves_met", "corners", "corners_met"))


def hex_attempts(obj):
    """(hex sizes the mesher tried, the kept one's factor of the asked size) of a hex cells object:
    (1, 1.0) when the first attempt was kept or the object predates retries."""
    return int(obj.get("hex_attempts", 1)), float(obj.get("hex_size_factor", 1.0))


def hex_summary(obj):
    """One line: hex count, min/mean scaled Jacobian, skipped cells, flipped tets."""
    return (f"{obj['hex_count']} hexes (size {obj['hex_size']:.4g}), scaled Jacobian min "
            f"{obj['min_scaled_jacobian']:.3f} mean {obj['mean_scaled_jacobian']:.3f}, "
            f"{obj['skipped_cells']} skipped cells, {obj['flipped_tets']} flipped tets")
