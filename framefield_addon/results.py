"""Blender objects that show a computed field: glyph points, singular curves, tet mesh.

Everything for source object ``S`` lives in the collection ``"FrameField S"`` (a child of the
scene collection). Objects carry ``framefield_role`` ("glyphs", "singular_curves", "tets") and
``framefield_source`` custom properties. Node group and materials are shared, tagged with
``framefield_asset``; they are removed together with the last result that uses them.
"""

import os
import shutil
import tempfile
import uuid

import bpy
import numpy as np

from .solver_lib.rotations import quaternions_from_rotations
from .solver_lib.singularities import smooth_polyline

COLLECTION_PREFIX = "FrameField "
NODE_GROUP_NAME = "FrameField Glyphs"
NODE_GROUP_VERSION = 1
CURVE_TYPES = ("valence3", "valence5", "irregular")
AXIS_COLORS = {"X": (0.85, 0.1, 0.1, 1.0), "Y": (0.1, 0.75, 0.1, 1.0), "Z": (0.1, 0.25, 0.9, 1.0)}
CURVE_COLORS = {"valence3": (1.0, 0.45, 0.0, 1.0), "valence5": (0.6, 0.0, 0.9, 1.0),
                "irregular": (1.0, 0.9, 0.0, 1.0)}
OTHER_CURVE_COLOR = (0.5, 0.5, 0.5, 1.0)
DENSITY_SEED = 12345

# Modifier input name -> (socket type, default, min, max)
GLYPH_INPUTS = {
    "Glyph Size": ("NodeSocketFloat", 0.05, 0.0, 1e6),
    "Density": ("NodeSocketFloat", 1.0, 0.0, 1.0),
    "Slice Axis": ("NodeSocketInt", 2, 0, 2),
    "Slice Offset": ("NodeSocketFloat", 0.0, -1e6, 1e6),
    "Slice Thickness": ("NodeSocketFloat", 0.0, 0.0, 1e6),
}


def collection_name(source_name):
    return COLLECTION_PREFIX + source_name


def source_name_of(obj):
    """Name of the source object that obj belongs to (itself unless obj is a result object)."""
    if obj is None:
        return None
    return obj.get("framefield_source", obj.name)


def find_results(source_name):
    """The result collection of the source object name, or None."""
    coll = bpy.data.collections.get(collection_name(source_name))
    if coll is not None and coll.get("framefield_source") == source_name:
        return coll
    return None


def result_objects(source_name, role=None):
    coll = find_results(source_name)
    if coll is None:
        return []
    return [o for o in coll.objects if role is None or o.get("framefield_role") == role]


# -- materials and node group ---------------------------------------------------------------
def _material(name, color):
    mat = bpy.data.materials.get(name)
    if mat is None or mat.get("framefield_asset") != 1:
        mat = bpy.data.materials.new(name)
        mat["framefield_asset"] = 1
    mat.diffuse_color = color
    if getattr(mat, "node_tree", None) is None and hasattr(mat, "use_nodes"):
        mat.use_nodes = True
    if mat.node_tree is not None:
        for node in mat.node_tree.nodes:
            if node.type == 'BSDF_PRINCIPLED':
                node.inputs["Base Color"].default_value = color
    return mat


def _glyph_node_group():
    """Geometry Nodes group instancing a three-bar glyph on every selected point."""
    ng = bpy.data.node_groups.get(NODE_GROUP_NAME)
    if ng is not None and ng.get("framefield_asset") == NODE_GROUP_VERSION:
        return ng
    ng = bpy.data.node_groups.new(NODE_GROUP_NAME, "GeometryNodeTree")
    ng["framefield_asset"] = NODE_GROUP_VERSION
    iface = ng.interface
    iface.new_socket("Geometry", in_out='INPUT', socket_type="NodeSocketGeometry")
    for name, (socket_type, default, lo, hi) in GLYPH_INPUTS.items():
        sock = iface.new_socket(name, in_out='INPUT', socket_type=socket_type)
        sock.default_value, sock.min_value, sock.max_value = default, lo, hi
    iface.new_socket("Geometry", in_out='OUTPUT', socket_type="NodeSocketGeometry")

    nodes, links = ng.nodes, ng.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    new = nodes.new

    def link(a, b):
        links.new(a, b)

    def compare(data_type, operation):
        node = new("FunctionNodeCompare")
        node.data_type, node.operation = data_type, operation
        return node

    def math(operation):
        node = new("ShaderNodeMath")
        node.operation = operation
        return node

    # Glyph: one bar per frame axis, centred on the point, each with its own material.
    join = new("GeometryNodeJoinGeometry")
    thickness = 0.12
    for axis, size in (("X", (1.0, thickness, thickness)), ("Y", (thickness, 1.0, thickness)),
                       ("Z", (thickness, thickness, 1.0))):
        cube = new("GeometryNodeMeshCube")
        cube.inputs["Size"].default_value = size
        setmat = new("GeometryNodeSetMaterial")
        setmat.inputs["Material"].default_value = _material(f"FrameField Axis {axis}", AXIS_COLORS[axis])
        link(cube.outputs["Mesh"], setmat.inputs["Geometry"])
        link(setmat.outputs["Geometry"], join.inputs["Geometry"])

    # Density: points whose precomputed rank in [0,1) is below Density are shown.
    rank = new("GeometryNodeInputNamedAttribute")
    rank.data_type = 'FLOAT'
    rank.inputs["Name"].default_value = "frame_rank"
    keep = compare('FLOAT', 'LESS_THAN')
    link(rank.outputs["Attribute"], keep.inputs[0])
    link(gin.outputs["Density"], keep.inputs[1])

    # Slice: |position . e_axis - offset| <= thickness / 2, or thickness <= 0 (off).
    axis_vector = new("ShaderNodeCombineXYZ")
    for k, comp in enumerate("XYZ"):
        eq = compare('INT', 'EQUAL')
        link(gin.outputs["Slice Axis"], eq.inputs[2])
        eq.inputs[3].default_value = k
        link(eq.outputs["Result"], axis_vector.inputs[comp])
    position = new("GeometryNodeInputPosition")
    dot = new("ShaderNodeVectorMath")
    dot.operation = 'DOT_PRODUCT'
    link(position.outputs["Position"], dot.inputs[0])
    link(axis_vector.outputs["Vector"], dot.inputs[1])
    minus = math('SUBTRACT')
    link(dot.outputs["Value"], minus.inputs[0])
    link(gin.outputs["Slice Offset"], minus.inputs[1])
    dist = math('ABSOLUTE')
    link(minus.outputs["Value"], dist.inputs[0])
    half = math('MULTIPLY')
    link(gin.outputs["Slice Thickness"], half.inputs[0])
    half.inputs[1].default_value = 0.5
    inside = compare('FLOAT', 'LESS_EQUAL')
    link(dist.outputs["Value"], inside.inputs[0])
    link(half.outputs["Value"], inside.inputs[1])
    off = compare('FLOAT', 'LESS_EQUAL')
    link(gin.outputs["Slice Thickness"], off.inputs[0])
    off.inputs[1].default_value = 0.0
    slice_ok = new("FunctionNodeBooleanMath")
    slice_ok.operation = 'OR'
    link(inside.outputs["Result"], slice_ok.inputs[0])
    link(off.outputs["Result"], slice_ok.inputs[1])
    selected = new("FunctionNodeBooleanMath")
    selected.operation = 'AND'
    link(keep.outputs["Result"], selected.inputs[0])
    link(slice_ok.outputs["Boolean"], selected.inputs[1])

    # Orientation and size from the per-point frame attributes.
    rotation = new("GeometryNodeInputNamedAttribute")
    rotation.data_type = 'QUATERNION'
    rotation.inputs["Name"].default_value = "frame_rotation"
    scale_attr = new("GeometryNodeInputNamedAttribute")
    scale_attr.data_type = 'FLOAT_VECTOR'
    scale_attr.inputs["Name"].default_value = "frame_scale"
    scaled = new("ShaderNodeVectorMath")
    scaled.operation = 'SCALE'
    link(scale_attr.outputs["Attribute"], scaled.inputs[0])
    link(gin.outputs["Glyph Size"], scaled.inputs["Scale"])

    instancer = new("GeometryNodeInstanceOnPoints")
    link(gin.outputs["Geometry"], instancer.inputs["Points"])
    link(selected.outputs["Boolean"], instancer.inputs["Selection"])
    link(join.outputs["Geometry"], instancer.inputs["Instance"])
    link(rotation.outputs["Attribute"], instancer.inputs["Rotation"])
    link(scaled.outputs["Vector"], instancer.inputs["Scale"])
    link(instancer.outputs["Instances"], gout.inputs["Geometry"])
    return ng


def glyph_input_identifiers(node_group):
    """Modifier input name -> socket identifier (the key used in modifier[...])."""
    return {item.name: item.identifier for item in node_group.interface.items_tree
            if item.item_type == 'SOCKET' and item.in_out == 'INPUT' and item.name in GLYPH_INPUTS}


def set_glyph_inputs(obj, values):
    """Set modifier inputs (by name, see GLYPH_INPUTS) on a glyph object."""
    mod = obj.modifiers.get("FrameField Glyphs")
    if mod is None or mod.node_group is None:
        return
    ids = glyph_input_identifiers(mod.node_group)
    for name, value in values.items():
        if name in ids:
            mod[ids[name]] = int(value) if GLYPH_INPUTS[name][0] == "NodeSocketInt" else float(value)
    obj.update_tag()


def glyph_inputs(obj):
    mod = obj.modifiers.get("FrameField Glyphs")
    ids = glyph_input_identifiers(mod.node_group)
    return {name: mod[ident] for name, ident in ids.items()}


def display_values(settings, diagonal):
    """Modifier input values from the add-on settings; glyph size is relative to diagonal."""
    return {
        "Glyph Size": settings.glyph_size * diagonal,
        "Density": settings.display_density,
        "Slice Axis": "XYZ".index(settings.slice_axis),
        "Slice Offset": settings.slice_offset,
        "Slice Thickness": settings.slice_thickness,
    }


def apply_display_settings(scene, settings):
    """Push display settings into every FrameField result object of the scene."""
    for obj in scene.objects:
        role = obj.get("framefield_role")
        if role == "glyphs":
            set_glyph_inputs(obj, display_values(settings, obj.get("framefield_diagonal", 1.0)))
        elif role == "tets":
            obj.hide_viewport = not settings.show_tet_mesh


# -- building ---------------------------------------------------------------------------------
def _tag(obj, source_name, role):
    obj["framefield_source"] = source_name
    obj["framefield_role"] = role


def density_ranks(n, seed=DENSITY_SEED):
    """(n,) floats (k + 0.5)/n in a fixed random order: Density d shows the points with rank < d."""
    order = np.random.default_rng(seed).permutation(n)
    ranks = np.empty(n, dtype=np.float64)
    ranks[order] = (np.arange(n) + 0.5) / max(n, 1)
    return ranks


def _glyph_object(source_name, data, settings, diagonal):
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    n = len(vertices)
    mesh = bpy.data.meshes.new(f"FrameField Frames {source_name}")
    mesh.vertices.add(n)
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    quats = quaternions_from_rotations(np.asarray(data["rotations"], dtype=np.float64))
    attributes = (
        ("frame_rotation", 'QUATERNION', "value", quats),
        ("frame_scale", 'FLOAT_VECTOR', "vector", np.asarray(data["scales"], dtype=np.float64)),
        ("energy_density", 'FLOAT', "value", np.asarray(data["energy_density"], dtype=np.float64)),
        ("is_boundary", 'BOOLEAN', "value", np.asarray(data["boundary"], dtype=bool)),
        ("frame_rank", 'FLOAT', "value", density_ranks(n)),
    )
    for name, kind, field, values in attributes:
        attr = mesh.attributes.new(name, kind, 'POINT')
        flat = values.ravel() if values.dtype == bool else values.astype(np.float32).ravel()
        attr.data.foreach_set(field, flat)
    mesh.update()
    obj = bpy.data.objects.new(f"FrameField Glyphs {source_name}", mesh)
    _tag(obj, source_name, "glyphs")
    obj["framefield_diagonal"] = diagonal
    obj["framefield_variety"] = "odeco" if data["coeffs"].shape[1] == 15 else "octahedral"
    obj["framefield_energy"] = float(data["energy"])
    # Coefficients stay with the blend file so Export works after reopening it.
    obj["framefield_coeffs"] = np.asarray(data["coeffs"], dtype=np.float64).ravel().tolist()
    obj["framefield_coeff_count"] = int(data["coeffs"].shape[1])
    mod = obj.modifiers.new("FrameField Glyphs", 'NODES')
    mod.node_group = _glyph_node_group()
    set_glyph_inputs(obj, display_values(settings, diagonal))
    return obj


def curves_by_type(data):
    """dict curve type -> list of (k,3) polylines, from the worker's packed arrays."""
    points = np.asarray(data["curve_points"], dtype=np.float64).reshape(-1, 3)
    offsets = np.asarray(data["curve_offsets"], dtype=np.int64)
    types = [str(t) for t in data["curve_types"]]
    grouped = {}
    for i, kind in enumerate(types):
        grouped.setdefault(kind, []).append(points[offsets[i]:offsets[i + 1]])
    return grouped


def _curve_objects(source_name, data, diagonal):
    objects = []
    for kind, polylines in curves_by_type(data).items():
        curve = bpy.data.curves.new(f"FrameField {kind} {source_name}", 'CURVE')
        curve.dimensions = '3D'
        curve.bevel_depth = 0.01 * diagonal
        curve.bevel_resolution = 2
        curve.use_fill_caps = True
        for line in polylines:
            if len(line) < 2:
                continue
            line = smooth_polyline(line)
            spline = curve.splines.new('POLY')
            spline.points.add(len(line) - 1)
            co = np.ones((len(line), 4), dtype=np.float32)
            co[:, :3] = line
            spline.points.foreach_set("co", co.ravel())
        curve.materials.append(_material(f"FrameField Singular {kind}", CURVE_COLORS.get(kind, OTHER_CURVE_COLOR)))
        obj = bpy.data.objects.new(f"FrameField {kind} {source_name}", curve)
        _tag(obj, source_name, "singular_curves")
        obj["singularity_type"] = kind
        obj["curve_count"] = len(polylines)
        objects.append(obj)
    return objects


def tet_edges(tets):
    """Unique undirected edges (e,2) of tets (m,4)."""
    tets = np.asarray(tets, dtype=np.int64)
    pairs = np.concatenate([tets[:, [i, j]] for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def _tet_object(source_name, data, show):
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    edges = tet_edges(data["tets"])
    mesh = bpy.data.meshes.new(f"FrameField Tets {source_name}")
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.edges.add(len(edges))
    mesh.edges.foreach_set("vertices", edges.astype(np.int32).ravel())
    mesh.update()
    obj = bpy.data.objects.new(f"FrameField Tets {source_name}", mesh)
    _tag(obj, source_name, "tets")
    obj["tet_count"] = int(len(data["tets"]))
    obj.display_type = 'WIRE'
    obj.hide_viewport = not show
    obj.hide_render = True
    return obj


def _persist_field_file(path):
    """Copy the worker's field npz out of its temp dir; returns the new path or ''."""
    if not path or not os.path.exists(path):
        return ""
    folder = os.path.join(tempfile.gettempdir(), "framefield_results")
    os.makedirs(folder, exist_ok=True)
    target = os.path.join(folder, f"{uuid.uuid4().hex}.npz")
    shutil.copyfile(path, target)
    return target


def build_results(context, source_name, data, settings):
    """Replace the result collection of source_name by one built from the worker's data."""
    clear_results(source_name)
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0))) if len(vertices) else 1.0
    coll = bpy.data.collections.new(collection_name(source_name))
    coll["framefield_source"] = source_name
    coll["framefield_field_npz"] = _persist_field_file(data.get("field_npz_path"))
    context.scene.collection.children.link(coll)
    objects = [_glyph_object(source_name, data, settings, diagonal)]
    objects += _curve_objects(source_name, data, diagonal)
    objects.append(_tet_object(source_name, data, settings.show_tet_mesh))
    for obj in objects:
        coll.objects.link(obj)
    return coll


# -- clearing -----------------------------------------------------------------------------------
def _remove_unused_assets():
    for ng in list(bpy.data.node_groups):
        if ng.get("framefield_asset") is not None and ng.users == 0:
            bpy.data.node_groups.remove(ng)
    for mat in list(bpy.data.materials):
        if mat.get("framefield_asset") is not None and mat.users == 0:
            bpy.data.materials.remove(mat)


def clear_results(source_name):
    """Remove the result collection of source_name with its objects and their data. -> bool"""
    coll = find_results(source_name)
    if coll is None:
        return False
    field_file = coll.get("framefield_field_npz", "")
    for obj in list(coll.objects):
        data = obj.data
        bpy.data.objects.remove(obj, do_unlink=True)
        if data is not None and data.users == 0:
            if isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)
            elif isinstance(data, bpy.types.Curve):
                bpy.data.curves.remove(data)
    bpy.data.collections.remove(coll)
    _remove_unused_assets()
    if field_file and os.path.exists(field_file):
        try:
            os.remove(field_file)
        except OSError:
            pass
    return True
