"""Materials of the result objects, shared by every result in a file and tagged as add-on assets."""

import bpy

from . import node_layout

#: stored in ``framefield_asset``; a material with another value is replaced by a new one
ASSET_VERSION = 3


def material(name, color, attribute=None):
    """A tagged material: viewport colour ``color``; Base Color from ``attribute`` if given.

    The attribute is read both from the geometry (a realized mesh) and from the instancer (an
    instance attribute, e.g. the glyph bars): the missing one reads as black, so their sum is
    the colour in either case (Cycles and Eevee; the solid view shows ``color``).
    """
    mat = bpy.data.materials.get(name)
    if mat is None or mat.get("framefield_asset") != ASSET_VERSION:
        mat = bpy.data.materials.new(name)
        mat["framefield_asset"] = ASSET_VERSION
    mat.diffuse_color = color
    if getattr(mat, "node_tree", None) is None and hasattr(mat, "use_nodes"):
        mat.use_nodes = True
    tree = mat.node_tree
    bsdf = next((n for n in tree.nodes if n.type == 'BSDF_PRINCIPLED'), None)
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = color
        bsdf.inputs["Roughness"].default_value = 0.5
        if attribute and not any(n.type == 'ATTRIBUTE' for n in tree.nodes):
            add = tree.nodes.new("ShaderNodeVectorMath")
            add.operation = 'ADD'
            for k, kind in enumerate(('GEOMETRY', 'INSTANCER')):
                node = tree.nodes.new("ShaderNodeAttribute")
                node.attribute_name, node.attribute_type = attribute, kind
                tree.links.new(node.outputs["Color"], add.inputs[k])
            tree.links.new(add.outputs["Vector"], bsdf.inputs["Base Color"])
            node_layout.arrange(tree)
    return mat
