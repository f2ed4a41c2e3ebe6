"""The Geometry Nodes group that draws a result: frame glyphs on a slice and singular curves.

The group is applied to the result's point object (one point per tet-mesh vertex with the
attributes written by results.py) and its inputs are the result's display settings, so each
result keeps its own. Sizes are in units of the result's mean tet edge (input "Tet Edge").

Glyphs: three bars per frame, bar k along frame axis k, of length
``Glyph Size * local_spacing * scale_k`` (``local_spacing``: mean length of the tet edges at
the vertex). "Color By" chooses the bar colour from the point attributes: ``axis_color_k``
(|x|, |y|, |z| of the bar's world direction, independent of the arbitrary axis order),
``anisotropy_color`` or ``energy_color``, stored per instance as ``glyph_color``. The bars stay
instances: each picks one of four prototype cubes by material (closest world axis X, Y, Z with
Color By Direction, else the ramp material), which the solid view and Workbench show, and the
materials read ``glyph_color`` in Cycles and Eevee through the Attribute node's Instancer type.
"Realize Glyphs" makes one mesh of them (``glyph_color`` on its points) for the solid view's
Attribute colours or for applying the modifier; only then are the bars rebuilt as a mesh.

Singular curves: the three curve objects of the result (valence 3, valence 5, irregular) are
read with Object Info, curves shorter than "Curve Min Length" are dropped, optionally clipped to
the slice, and swept into tubes.
"""

import bpy

from . import node_layout
from .materials import material

NODE_GROUP_NAME = "FrameField Display"
NODE_GROUP_VERSION = 5
MODIFIER_NAME = "FrameField"

SLICE_AXES = ("X", "Y", "Z")
COLOR_MODES = ("Direction", "Anisotropy", "Energy Density")
CURVE_TYPES = ("valence3", "valence5", "irregular")
CURVE_LABELS = {"valence3": "Valence 3", "valence5": "Valence 5", "irregular": "Irregular"}
#: curve type -> name of the group input taking its curve object
CURVE_INPUTS = {kind: f"{label} Curves" for kind, label in CURVE_LABELS.items()}
CURVE_RADIUS_FACTOR = {"valence3": 1.0, "valence5": 1.0, "irregular": 0.5}

# name -> (socket type, default, min, max, description). Menus: default is the item index.
INPUTS = {
    "Show Glyphs": ("NodeSocketBool", True, None, None, "Draw a frame glyph at the selected vertices"),
    "Glyph Size": ("NodeSocketFloat", 0.8, 0.0, 10.0,
                   "Bar length relative to the local tet spacing (1: bars of neighbouring frames touch)"),
    "Bar Thickness": ("NodeSocketFloat", 0.18, 0.01, 1.0, "Bar width relative to the bar length"),
    "Color By": ("NodeSocketMenu", 0, None, None,
                 "Direction: |x|,|y|,|z| of each bar's world direction as RGB (solid view: the "
                 "closest world axis). Anisotropy: odeco scale spread. Energy Density: log scale"),
    "Realize Glyphs": ("NodeSocketBool", False, None, None,
                       "Realize the bars into one mesh (for the solid view's Attribute colours and for "
                       "Apply; slower: the bars stay instances otherwise)"),
    "Density": ("NodeSocketFloat", 1.0, 0.0, 1.0, "Fraction of the selected frames drawn (a fixed random subset)"),
    "Slice": ("NodeSocketBool", True, None, None, "Draw only the frames in a slab across the object"),
    "Slice Axis": ("NodeSocketMenu", 2, None, None, "World axis the slab is perpendicular to"),
    "Slice Position": ("NodeSocketFloat", 0.5, 0.0, 1.0,
                       "Slab centre as a fraction of the object's extent along the axis (0.5: middle)"),
    "Slice Thickness": ("NodeSocketFloat", 1.0, 0.0, 1000.0, "Slab thickness in mean tet edges"),
    "Show Curves": ("NodeSocketBool", True, None, None, "Draw the singular curves"),
    "Clip Curves": ("NodeSocketBool", False, None, None, "Draw only the part of the curves inside the slab"),
    "Curve Min Length": ("NodeSocketFloat", 2.0, 0.0, 1e6,
                         "Hide singular curves shorter than this many mean tet edges"),
    "Curve Radius": ("NodeSocketFloat", 0.2, 0.0, 100.0,
                     "Tube radius in mean tet edges (irregular curves: half)"),
    "Tet Edge": ("NodeSocketFloat", 1.0, 0.0, 1e12, "Mean tet edge length of this result: the unit of the sizes"),
    "Valence 3 Curves": ("NodeSocketObject", None, None, None, "Curve object with the valence 3 singular curves"),
    "Valence 5 Curves": ("NodeSocketObject", None, None, None, "Curve object with the valence 5 singular curves"),
    "Irregular Curves": ("NodeSocketObject", None, None, None, "Curve object with the irregular singular curves"),
}
MENU_ITEMS = {"Color By": COLOR_MODES, "Slice Axis": SLICE_AXES}
PANEL_INPUTS = ("Show Glyphs", "Color By", "Glyph Size", "Bar Thickness", "Density", "Realize Glyphs", "Slice",
                "Slice Axis", "Slice Position", "Slice Thickness", "Show Curves", "Clip Curves", "Curve Min Length",
                "Curve Radius")

# Colours (linear; saturated, since the sRGB view compresses chroma) of the bars in the solid view
# (closest world axis) and of the curve types.
AXIS_COLORS = ((0.80, 0.03, 0.02, 1.0), (0.03, 0.50, 0.03, 1.0), (0.03, 0.10, 0.90, 1.0))
CURVE_COLORS = {"valence3": (0.85, 0.01, 0.01, 1.0), "valence5": (0.01, 0.06, 0.85, 1.0),
                "irregular": (0.3, 0.3, 0.3, 1.0)}


class _Builder:
    """Adds labelled nodes, optionally inside labelled frames; node_layout places them afterwards."""

    def __init__(self, tree):
        self.tree = tree
        self.frames = {}

    def frame(self, label):
        node = self.tree.nodes.new("NodeFrame")
        node.label = label
        node.label_size = 16
        self.frames[label] = node
        return node

    def add(self, kind, label="", frame=None, **settings):
        node = self.tree.nodes.new(kind)
        for key, value in settings.items():
            setattr(node, key, value)
        if label:
            node.label = label
        if frame is not None:
            node.parent = self.frames[frame]
        return node

    def link(self, a, b):
        self.tree.links.new(a, b)


def _interface(tree):
    iface = tree.interface
    iface.new_socket("Geometry", in_out='INPUT', socket_type="NodeSocketGeometry")
    for name, (kind, default, lo, hi, text) in INPUTS.items():
        sock = iface.new_socket(name, in_out='INPUT', socket_type=kind)
        sock.description = text
        if kind in ("NodeSocketFloat", "NodeSocketBool"):
            sock.default_value = default
        if lo is not None:
            sock.min_value, sock.max_value = lo, hi
        if name in ("Density", "Slice Position"):
            sock.subtype = 'FACTOR'
    iface.new_socket("Geometry", in_out='OUTPUT', socket_type="NodeSocketGeometry")


def _menu(b, gin, name, data_type, values, frame):
    """Menu Switch with the items of MENU_ITEMS[name], outputting values[k] for item k."""
    node = b.add("GeometryNodeMenuSwitch", label=name, frame=frame, data_type=data_type)
    items = MENU_ITEMS[name]
    # Renaming the two initial items keeps their ids 0 and 1, so item k is stored as k.
    for k, label in enumerate(items):
        if k < len(node.enum_items):
            node.enum_items[k].name = label
        else:
            node.enum_items.new(label)
    for k, label in enumerate(items):
        node.inputs[label].default_value = values[k]
    b.link(gin.outputs[name], node.inputs["Menu"])
    return node


def _math(b, op, frame, a=None, c=None, label=""):
    node = b.add("ShaderNodeMath", label=label, frame=frame, operation=op)
    for k, value in enumerate((a, c)):
        if value is None:
            continue
        if isinstance(value, (int, float)):
            node.inputs[k].default_value = value
        else:
            b.link(value, node.inputs[k])
    return node


def _bool(b, op, x, y, frame, label=""):
    node = b.add("FunctionNodeBooleanMath", label=label, frame=frame, operation=op)
    b.link(x, node.inputs[0])
    if y is not None:
        b.link(y, node.inputs[1])
    return node


def _named(b, name, data_type, frame):
    node = b.add("GeometryNodeInputNamedAttribute", label=name, frame=frame, data_type=data_type)
    node.inputs["Name"].default_value = name
    return node


def _slab_selection(b, gin):
    """Boolean field: position inside the slab (or Slice off). Frame "Slice"."""
    f = "Slice: slab across the object"
    b.frame(f)
    axis = _menu(b, gin, "Slice Axis", 'VECTOR', [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)], f)
    bbox = b.add("GeometryNodeBoundBox", label="Object extent", frame=f)
    b.link(gin.outputs["Geometry"], bbox.inputs["Geometry"])
    lo = b.add("ShaderNodeVectorMath", label="Extent min along axis", frame=f, operation='DOT_PRODUCT')
    hi = b.add("ShaderNodeVectorMath", label="Extent max along axis", frame=f, operation='DOT_PRODUCT')
    b.link(bbox.outputs["Min"], lo.inputs[0])
    b.link(bbox.outputs["Max"], hi.inputs[0])
    for node in (lo, hi):
        b.link(axis.outputs["Output"], node.inputs[1])
    plane = b.add("ShaderNodeMapRange", label="Plane", frame=f, clamp=False)
    b.link(gin.outputs["Slice Position"], plane.inputs["Value"])
    plane.inputs["From Min"].default_value, plane.inputs["From Max"].default_value = 0.0, 1.0
    b.link(lo.outputs["Value"], plane.inputs["To Min"])
    b.link(hi.outputs["Value"], plane.inputs["To Max"])
    position = b.add("GeometryNodeInputPosition", frame=f)
    along = b.add("ShaderNodeVectorMath", label="Position along axis", frame=f, operation='DOT_PRODUCT')
    b.link(position.outputs["Position"], along.inputs[0])
    b.link(axis.outputs["Output"], along.inputs[1])
    offset = _math(b, 'SUBTRACT', f, along.outputs["Value"], plane.outputs["Result"], label="Offset from plane")
    distance = _math(b, 'ABSOLUTE', f, offset.outputs["Value"], label="Distance to plane")
    half = _math(b, 'MULTIPLY', f, gin.outputs["Slice Thickness"], gin.outputs["Tet Edge"], label="Thickness")
    half = _math(b, 'MULTIPLY', f, half.outputs["Value"], 0.5, label="Half thickness")
    inside = b.add("FunctionNodeCompare", label="Inside slab", frame=f, data_type='FLOAT',
                   operation='LESS_EQUAL')
    b.link(distance.outputs["Value"], inside.inputs[0])
    b.link(half.outputs["Value"], inside.inputs[1])
    off = _bool(b, 'NOT', gin.outputs["Slice"], None, f, label="Slice off")
    return _bool(b, 'OR', inside.outputs["Result"], off.outputs["Boolean"], f, label="In slice")


def _glyphs(b, gin, in_slice):
    f = "Glyphs: three bars per frame"
    b.frame(f)
    rank = _named(b, "frame_rank", 'FLOAT', f)
    keep = b.add("FunctionNodeCompare", label="Density subset", frame=f, data_type='FLOAT',
                 operation='LESS_THAN')
    b.link(rank.outputs["Attribute"], keep.inputs[0])
    b.link(gin.outputs["Density"], keep.inputs[1])
    selected = _bool(b, 'AND', keep.outputs["Result"], in_slice, f, label="Selected frames")
    mode = _menu(b, gin, "Color By", 'INT', [0, 1, 2], f)
    rotation = _named(b, "frame_rotation", 'QUATERNION', f)
    scale = _named(b, "frame_scale", 'FLOAT_VECTOR', f)
    spacing = _named(b, "local_spacing", 'FLOAT', f)
    length = _math(b, 'MULTIPLY', f, spacing.outputs["Attribute"], gin.outputs["Glyph Size"],
                   label="Bar length unit")
    width = _math(b, 'MULTIPLY', f, length.outputs["Value"], gin.outputs["Bar Thickness"], label="Bar width")
    split = b.add("ShaderNodeSeparateXYZ", label="Scales", frame=f)
    b.link(scale.outputs["Attribute"], split.inputs["Vector"])
    cube = b.add("GeometryNodeMeshCube", label="Unit bar", frame=f)
    # Four prototypes, one per material: bars closest to X, Y, Z (Color By Direction) and ramp.
    prototypes = b.add("GeometryNodeGeometryToInstance", label="Bar prototypes", frame=f)
    # The multi-input lists its links last-linked first: link the ramp first so X is instance 0.
    for k, name in reversed(list(enumerate(("X", "Y", "Z", None)))):
        setmat = b.add("GeometryNodeSetMaterial", label=f"Axis {name} colour" if name else "Ramp colours", frame=f)
        b.link(cube.outputs["Mesh"], setmat.inputs["Geometry"])
        setmat.inputs["Material"].default_value = (
            material(f"FrameField Axis {name}", AXIS_COLORS[k], "glyph_color") if name else
            material("FrameField Glyph Ramp", (0.6, 0.6, 0.6, 1.0), "glyph_color"))
        b.link(setmat.outputs["Geometry"], prototypes.inputs["Geometry"])
    is_direction = b.add("FunctionNodeCompare", label="Color By Direction", frame=f, data_type='INT',
                         operation='EQUAL')
    b.link(mode.outputs["Output"], is_direction.inputs[2])
    ramp_color = [_named(b, "anisotropy_color", 'FLOAT_COLOR', f),
                  _named(b, "energy_color", 'FLOAT_COLOR', f)]
    join = b.add("GeometryNodeJoinGeometry", label="All bars", frame=f)
    for k, comp in enumerate("XYZ"):
        bar_length = _math(b, 'MULTIPLY', f, split.outputs[comp], length.outputs["Value"],
                           label=f"Bar {k + 1} length")
        size = b.add("ShaderNodeCombineXYZ", label=f"Bar {k + 1} size", frame=f)
        for c in "XYZ":
            b.link((bar_length if c == comp else width).outputs["Value"], size.inputs[c])
        axis_class = _named(b, f"axis_class_{k}", 'INT', f)
        prototype = b.add("GeometryNodeSwitch", label=f"Bar {k + 1} prototype", frame=f, input_type='INT')
        b.link(is_direction.outputs["Result"], prototype.inputs["Switch"])
        prototype.inputs["False"].default_value = 3
        b.link(axis_class.outputs["Attribute"], prototype.inputs["True"])
        inst = b.add("GeometryNodeInstanceOnPoints", label=f"Bar {k + 1} (frame axis {k + 1})", frame=f)
        b.link(gin.outputs["Geometry"], inst.inputs["Points"])
        b.link(selected.outputs["Boolean"], inst.inputs["Selection"])
        b.link(prototypes.outputs["Instances"], inst.inputs["Instance"])
        inst.inputs["Pick Instance"].default_value = True
        b.link(prototype.outputs["Output"], inst.inputs["Instance Index"])
        b.link(rotation.outputs["Attribute"], inst.inputs["Rotation"])
        b.link(size.outputs["Vector"], inst.inputs["Scale"])
        direction = _named(b, f"axis_color_{k}", 'FLOAT_COLOR', f)
        pick = b.add("GeometryNodeIndexSwitch", label=f"Bar {k + 1} colour", frame=f, data_type='RGBA')
        pick.index_switch_items.new()
        b.link(mode.outputs["Output"], pick.inputs["Index"])
        for slot, source in enumerate([direction] + ramp_color):
            b.link(source.outputs["Attribute"], pick.inputs[slot + 1])
        store = b.add("GeometryNodeStoreNamedAttribute", label="glyph_color", frame=f,
                      data_type='FLOAT_COLOR', domain='INSTANCE')
        store.inputs["Name"].default_value = "glyph_color"
        b.link(inst.outputs["Instances"], store.inputs["Geometry"])
        b.link(pick.outputs["Output"], store.inputs["Value"])
        b.link(store.outputs["Geometry"], join.inputs["Geometry"])
    realize = b.add("GeometryNodeRealizeInstances", label="One mesh", frame=f)
    b.link(join.outputs["Geometry"], realize.inputs["Geometry"])
    geometry = b.add("GeometryNodeSwitch", label="Realize Glyphs", frame=f, input_type='GEOMETRY')
    b.link(gin.outputs["Realize Glyphs"], geometry.inputs["Switch"])
    b.link(join.outputs["Geometry"], geometry.inputs["False"])
    b.link(realize.outputs["Geometry"], geometry.inputs["True"])
    show = b.add("GeometryNodeSwitch", label="Show Glyphs", frame=f, input_type='GEOMETRY')
    b.link(gin.outputs["Show Glyphs"], show.inputs["Switch"])
    b.link(geometry.outputs["Output"], show.inputs["True"])
    return show


def _curves(b, gin, in_slice):
    f = "Singular curves: length filter, clip, tubes"
    b.frame(f)
    min_length = _math(b, 'MULTIPLY', f, gin.outputs["Curve Min Length"], gin.outputs["Tet Edge"],
                       label="Min length")
    radius = _math(b, 'MULTIPLY', f, gin.outputs["Curve Radius"], gin.outputs["Tet Edge"], label="Radius")
    outside = _bool(b, 'NOT', in_slice, None, f, label="Outside slab")
    clip = _bool(b, 'AND', outside.outputs["Boolean"], gin.outputs["Clip Curves"], f, label="Clip")
    join = b.add("GeometryNodeJoinGeometry", label="All curves", frame=f)
    for k, kind in enumerate(CURVE_TYPES):
        info = b.add("GeometryNodeObjectInfo", label=CURVE_INPUTS[kind], frame=f,
                     transform_space='RELATIVE')
        b.link(gin.outputs[CURVE_INPUTS[kind]], info.inputs["Object"])
        length = b.add("GeometryNodeSplineLength", label="Curve length", frame=f)
        short = b.add("FunctionNodeCompare", label="Shorter than min", frame=f, data_type='FLOAT',
                      operation='LESS_THAN')
        b.link(length.outputs["Length"], short.inputs[0])
        b.link(min_length.outputs["Value"], short.inputs[1])
        drop = b.add("GeometryNodeDeleteGeometry", label="Drop short curves", frame=f, domain='CURVE')
        b.link(info.outputs["Geometry"], drop.inputs["Geometry"])
        b.link(short.outputs["Result"], drop.inputs["Selection"])
        cut = b.add("GeometryNodeDeleteGeometry", label="Clip to slab", frame=f, domain='POINT')
        b.link(drop.outputs["Geometry"], cut.inputs["Geometry"])
        b.link(clip.outputs["Boolean"], cut.inputs["Selection"])
        tube_radius = _math(b, 'MULTIPLY', f, radius.outputs["Value"], CURVE_RADIUS_FACTOR[kind],
                            label=f"{CURVE_LABELS[kind]} radius")
        profile = b.add("GeometryNodeCurvePrimitiveCircle", label="Tube profile", frame=f)
        profile.inputs["Resolution"].default_value = 10
        b.link(tube_radius.outputs["Value"], profile.inputs["Radius"])
        tube = b.add("GeometryNodeCurveToMesh", label="Tube", frame=f)
        tube.inputs["Fill Caps"].default_value = True
        b.link(cut.outputs["Geometry"], tube.inputs["Curve"])
        b.link(profile.outputs["Curve"], tube.inputs["Profile Curve"])
        setmat = b.add("GeometryNodeSetMaterial", label=kind, frame=f)
        setmat.inputs["Material"].default_value = material(f"FrameField Singular {kind}", CURVE_COLORS[kind])
        b.link(tube.outputs["Mesh"], setmat.inputs["Geometry"])
        b.link(setmat.outputs["Geometry"], join.inputs["Geometry"])
    show = b.add("GeometryNodeSwitch", label="Show Curves", frame=f, input_type='GEOMETRY')
    b.link(gin.outputs["Show Curves"], show.inputs["Switch"])
    b.link(join.outputs["Geometry"], show.inputs["True"])
    return show


def display_node_group():
    """The shared node group (built once per file, rebuilt when NODE_GROUP_VERSION changes)."""
    tree = bpy.data.node_groups.get(NODE_GROUP_NAME)
    if tree is not None and tree.get("framefield_asset") == NODE_GROUP_VERSION:
        return tree
    tree = bpy.data.node_groups.new(NODE_GROUP_NAME, "GeometryNodeTree")
    tree["framefield_asset"] = NODE_GROUP_VERSION
    tree.description = "FrameField result: frame glyphs on a slice and singular curves"
    _interface(tree)
    b = _Builder(tree)
    gin = b.add("NodeGroupInput", label="Display settings")
    in_slice = _slab_selection(b, gin).outputs["Boolean"]
    glyphs = _glyphs(b, gin, in_slice)
    curves = _curves(b, gin, in_slice)
    join = b.add("GeometryNodeJoinGeometry", label="Glyphs and curves")
    b.link(glyphs.outputs["Output"], join.inputs["Geometry"])
    b.link(curves.outputs["Output"], join.inputs["Geometry"])
    gout = b.add("NodeGroupOutput")
    b.link(join.outputs["Geometry"], gout.inputs["Geometry"])
    node_layout.arrange(tree)
    for item in tree.interface.items_tree:  # menu defaults need the linked Menu Switch items
        if item.item_type == 'SOCKET' and item.name in MENU_ITEMS:
            item.default_value = MENU_ITEMS[item.name][INPUTS[item.name][1]]
    return tree


def input_identifiers(tree):
    """Input name -> socket identifier (the key of the value in modifier[...])."""
    return {item.name: item.identifier for item in tree.interface.items_tree
            if item.item_type == 'SOCKET' and item.in_out == 'INPUT' and item.name in INPUTS}


def encode(name, value):
    """Modifier value for input ``name``: menu items by label or index, floats, bools, objects."""
    kind = INPUTS[name][0]
    if kind == "NodeSocketMenu":
        return MENU_ITEMS[name].index(value) if isinstance(value, str) else int(value)
    if kind == "NodeSocketBool":
        return bool(value)
    if kind == "NodeSocketFloat":
        return float(value)
    return value


def decode(name, value):
    if INPUTS[name][0] == "NodeSocketMenu":
        return MENU_ITEMS[name][int(value)]
    return value
