"""Blender objects that show a computed field, tied to their source object.

A result of source object ``S`` is a collection (created by the add-on, referenced from
``S.framefield.results``; never found or adopted by name) holding, all parented to ``S``:

* the field object ("FrameField S", role "field"): one point per tet-mesh vertex with the frame
  attributes, drawn by the "FrameField" Geometry Nodes modifier (glyph_nodes.py) whose inputs
  are this result's display settings; the solver's arrays are packed into its custom property
  ``framefield_field`` so they are saved with the .blend (Export and a rerun read them there);
* one curve object per singular-curve type (role "singular_curves", hidden: the modifier draws
  them as tubes), holding the smoothed display polylines;
* the tet mesh as wire edges (role "tets", hidden unless Show Tet Mesh).

Each result object has ``framefield.source`` pointing at ``S`` and a ``framefield_role``
custom property. The objects keep the world-space positions the solver used: their parent
inverse is the source's world matrix at compute time, so moving the source moves them.
"""

import warnings

import bpy
import numpy as np

from . import glyph_nodes
from .attributes import DEFAULT_PIXELS, display_defaults, density_ranks, direction_colors, local_spacing, log_ramp, ramp
from ..solver_lib.core.rotations import quaternions_from_rotations
from ..solver_lib.analysis.polylines import polyline_length, smooth_polyline
from ..solver_lib.core.validation import MeshWarning
from ..solver_lib.fieldio import curves_by_type
from ..solver_lib.mesh.tetmesh import TetMesh

CURVE_TYPES = glyph_nodes.CURVE_TYPES
CURVE_LABELS = glyph_nodes.CURVE_LABELS
CURVE_EXPLANATIONS = {
    "valence3": "3 hexahedra around the edge: the frame turns +90 deg around it",
    "valence5": "5 hexahedra around the edge: the frame turns -90 deg around it",
    "irregular": "any other turn (e.g. 180 deg) or junction pieces: not a hex-mesh edge",
}
PACKED = "framefield_field"


# -- lookup ------------------------------------------------------------------------------------
def source_of(obj):
    """The source object obj belongs to (itself unless obj is a result object)."""
    if obj is None:
        return None
    link = getattr(obj, "framefield", None)
    if link is not None and link.source is not None and "framefield_role" in obj:
        return link.source
    return obj


def find_results(source):
    """The result collection of the source object, or None."""
    if source is None or getattr(source, "framefield", None) is None:
        return None
    coll = source.framefield.results
    if coll is None or coll.get("framefield_source") != source:
        return None  # e.g. a duplicate of the source: it copied the reference, not the result
    return coll


def result_objects(source, role=None):
    coll = find_results(source)
    if coll is None:
        return []
    return [o for o in coll.objects if "framefield_role" in o and (role is None or o["framefield_role"] == role)]


def field_object(source):
    objects = result_objects(source, "field")
    return objects[0] if objects else None


# -- packed solver arrays ---------------------------------------------------------------------
def pack_field(obj, arrays):
    """Store numeric/string arrays (a save_npz dict) in obj[PACKED]; shapes kept beside them."""
    group = {}
    for name, value in arrays.items():
        value = np.asarray(value)
        if value.dtype.kind in "US":
            group[name] = [str(v) for v in value.ravel()]
        elif value.dtype.kind == "b":
            group[name] = value.astype(np.int32).ravel()
        elif value.dtype.kind in "iu":
            group[name] = value.astype(np.int32).ravel()  # IDProperty integers are 32-bit
        else:
            group[name] = value.astype(np.float64).ravel()
        group[name + ".shape"] = list(value.shape) or [0]
        group[name + ".dtype"] = value.dtype.kind + ("0" if value.ndim == 0 else "")
    obj[PACKED] = group


def unpack_field(obj):
    """Arrays stored by pack_field -> dict (shapes and bool/str kinds restored)."""
    group = obj.get(PACKED)
    if group is None:
        return None
    out = {}
    for name in group.keys():
        if name.endswith((".shape", ".dtype")):
            continue
        kind = group[name + ".dtype"]
        raw = group[name]
        if kind[0] in "US":
            value = np.array(list(raw), dtype=str)
        else:
            value = np.array(raw)
        if kind.endswith("0"):
            value = value.reshape(())
        else:
            value = value.reshape(tuple(group[name + ".shape"]))
        if kind[0] == "b":
            value = value.astype(bool)
        elif kind[0] in "iu":
            value = value.astype(np.int64)
        out[name] = value
    return out


# -- display settings (the modifier inputs) --------------------------------------------------
def display_modifier(obj):
    mod = obj.modifiers.get(glyph_nodes.MODIFIER_NAME) if obj is not None else None
    return mod if mod is not None and mod.node_group is not None else None


def set_display(obj, values):
    """Set display inputs of a field object by name (menus by item label or index)."""
    mod = display_modifier(obj)
    ids = glyph_nodes.input_identifiers(mod.node_group)
    for name, value in values.items():
        mod[ids[name]] = glyph_nodes.encode(name, value)
    obj.update_tag()


def display_settings(obj):
    """Display inputs of a field object by name (menus as item labels)."""
    mod = display_modifier(obj)
    ids = glyph_nodes.input_identifiers(mod.node_group)
    return {name: glyph_nodes.decode(name, mod[ident]) for name, ident in ids.items()}


# -- building ---------------------------------------------------------------------------------
def _parent_to(obj, source):
    obj.parent = source
    obj.matrix_parent_inverse = source.matrix_world.inverted()


def _tag(obj, source, role):
    obj["framefield_role"] = role
    obj.framefield.source = source


def _field_object(source, data, edges, tet_edge):
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    rotations = np.asarray(data["rotations"], dtype=np.float64)
    n = len(vertices)
    mesh = bpy.data.meshes.new(f"FrameField {source.name}")
    mesh.vertices.add(n)
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    spacing = local_spacing(vertices, edges)
    colors, closest = direction_colors(rotations)
    density = np.asarray(data["energy_density"], dtype=np.float64)
    if "anisotropy" in data:
        aniso = np.asarray(data["anisotropy"], dtype=np.float64)
        aniso_color = ramp((aniso - aniso.min()) / max(np.ptp(aniso), 1e-12))
    else:
        aniso_color = ramp(np.zeros(n))
    attributes = [
        ("frame_rotation", 'QUATERNION', "value", quaternions_from_rotations(rotations)),
        ("frame_scale", 'FLOAT_VECTOR', "vector", np.asarray(data["scales"], dtype=np.float64)),
        ("energy_density", 'FLOAT', "value", density),
        ("is_boundary", 'BOOLEAN', "value", np.asarray(data["boundary"], dtype=bool)),
        ("frame_rank", 'FLOAT', "value", density_ranks(n)),
        ("local_spacing", 'FLOAT', "value", spacing),
        ("anisotropy_color", 'FLOAT_COLOR', "color", aniso_color),
        ("energy_color", 'FLOAT_COLOR', "color", log_ramp(density)),
    ]
    for k in range(3):
        attributes.append((f"axis_color_{k}", 'FLOAT_COLOR', "color", colors[:, k]))
        attributes.append((f"axis_class_{k}", 'INT', "value", closest[:, k].astype(np.int32)))
    for name, kind, field, values in attributes:
        attr = mesh.attributes.new(name, kind, 'POINT')
        if values.dtype == bool or values.dtype.kind == "i":
            flat = values.ravel()
        else:
            flat = values.astype(np.float32).ravel()
        attr.data.foreach_set(field, flat)
    mesh.update()
    obj = bpy.data.objects.new(f"FrameField {source.name}", mesh)
    _tag(obj, source, "field")
    obj["framefield_variety"] = str(data.get("variety", "odeco" if data["coeffs"].shape[1] == 15 else "octahedral"))
    obj["framefield_energy"] = float(data["energy"])
    obj["framefield_tet_edge"] = tet_edge
    mod = obj.modifiers.new(glyph_nodes.MODIFIER_NAME, 'NODES')
    mod.node_group = glyph_nodes.display_node_group()
    return obj


def default_display(field, pixels=DEFAULT_PIXELS):
    """Display inputs of field that read when its bounding-box diagonal spans ``pixels`` on
    screen (attributes.display_defaults): Slice Axis, Glyph Size, Density, Curve Radius."""
    mesh = field.data
    vertices = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", vertices)
    spacing = np.empty(len(mesh.vertices), dtype=np.float32)
    mesh.attributes["local_spacing"].data.foreach_get("value", spacing)
    values = display_defaults(vertices.reshape(-1, 3), spacing, float(field["framefield_tet_edge"]),
                              glyph_size=glyph_nodes.INPUTS["Glyph Size"][1],
                              slab=glyph_nodes.INPUTS["Slice Thickness"][1], pixels=pixels)
    return values


def _curve_object(source, kind, polylines, tet_edge):
    curve = bpy.data.curves.new(f"FrameField {CURVE_LABELS.get(kind, kind)} {source.name}", 'CURVE')
    curve.dimensions = '3D'
    lengths = []
    for line in polylines:
        if len(line) < 2:
            continue
        line = smooth_polyline(line)
        lengths.append(polyline_length(line))
        spline = curve.splines.new('POLY')
        spline.points.add(len(line) - 1)
        co = np.ones((len(line), 4), dtype=np.float32)
        co[:, :3] = line
        spline.points.foreach_set("co", co.ravel())
    obj = bpy.data.objects.new(curve.name, curve)
    _tag(obj, source, "singular_curves")
    obj["singularity_type"] = kind
    obj["curve_lengths"] = np.asarray(lengths, dtype=np.float64)
    obj.hide_viewport = True  # drawn as tubes by the field object's modifier
    obj.hide_render = True
    return obj


def _tet_object(source, data, edges, show):
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    mesh = bpy.data.meshes.new(f"FrameField Tets {source.name}")
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.edges.add(len(edges))
    mesh.edges.foreach_set("vertices", edges.astype(np.int32).ravel())
    mesh.update()
    obj = bpy.data.objects.new(f"FrameField Tets {source.name}", mesh)
    _tag(obj, source, "tets")
    obj["tet_count"] = int(len(data["tets"]))
    obj.display_type = 'WIRE'
    obj.hide_viewport = not show
    obj.hide_render = True
    return obj


def _tet_mesh(data):
    """The TetMesh of a save_npz dict (its MeshWarnings were reported when it was solved)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        mesh = TetMesh.from_arrays(data["vertices"], data["tets"])
    if mesh.n_vertices != len(data["vertices"]):
        raise ValueError(f"{len(data['vertices']) - mesh.n_vertices} result vertices are in no tet")
    return mesh


def build_results(context, source, data, show_tet_mesh=False, display=None):
    """Replace the result of ``source`` by one built from a save_npz dict. -> collection.

    display: optional display inputs by name (see glyph_nodes.INPUTS) applied over the
    defaults; by default a centred slab across the largest cross-section, glyphs and tubes sized
    for the object seen whole on screen (:func:`default_display`).
    """
    mesh = _tet_mesh(data)  # a bad result is refused before the earlier one is removed
    clear_results(source)
    edges, tet_edge = mesh.edges, mesh.mean_edge_length
    coll = bpy.data.collections.new(f"FrameField {source.name}")
    coll["framefield_source"] = source
    context.scene.collection.children.link(coll)
    field = _field_object(source, data, edges, tet_edge)
    pack_field(field, data)
    objects = [field]
    grouped = curves_by_type(data)
    curve_objects = {kind: _curve_object(source, kind, grouped.get(kind, []), tet_edge) for kind in CURVE_TYPES}
    objects += list(curve_objects.values())
    objects.append(_tet_object(source, data, edges, show_tet_mesh))
    for obj in objects:
        coll.objects.link(obj)
        _parent_to(obj, source)
    source.framefield.results = coll
    values = {"Tet Edge": tet_edge}
    values.update({glyph_nodes.CURVE_INPUTS[k]: o for k, o in curve_objects.items()})
    values.update(default_display(field))
    values.update(display or {})
    set_display(field, values)
    return coll


def curve_legend(source):
    """[(type, count, total length)] of the curves the modifier draws (at least Curve Min Length)."""
    field = field_object(source)
    if field is None:
        return []
    settings = display_settings(field)
    min_length = settings["Curve Min Length"] * settings["Tet Edge"]
    rows = []
    for obj in result_objects(source, "singular_curves"):
        lengths = np.asarray(obj.get("curve_lengths", []), dtype=np.float64)
        shown = lengths[lengths >= min_length]
        rows.append((obj["singularity_type"], int(len(shown)), float(shown.sum())))
    order = {kind: i for i, kind in enumerate(CURVE_TYPES)}
    return sorted(rows, key=lambda row: order.get(row[0], len(order)))


# -- clearing -----------------------------------------------------------------------------------
def remove_unused_assets():
    for tree in list(bpy.data.node_groups):
        if tree.get("framefield_asset") is not None and tree.users == 0:
            bpy.data.node_groups.remove(tree)
    for mat in list(bpy.data.materials):
        if mat.get("framefield_asset") is not None and mat.users == 0:
            bpy.data.materials.remove(mat)


def clear_results(source):
    """Remove the result of source (collection, objects and their data). -> bool"""
    coll = find_results(source)
    if coll is None:
        return False
    _remove_collection(coll)
    source.framefield.results = None
    return True


def _remove_collection(coll):
    for obj in list(coll.objects):
        data = obj.data
        bpy.data.objects.remove(obj, do_unlink=True)
        if data is not None and data.users == 0:
            if isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)
            elif isinstance(data, bpy.types.Curve):
                bpy.data.curves.remove(data)
            elif isinstance(data, bpy.types.Curves):
                bpy.data.hair_curves.remove(data)
    bpy.data.collections.remove(coll)
    remove_unused_assets()
