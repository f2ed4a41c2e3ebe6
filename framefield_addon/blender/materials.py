"""Materials of the result objects, shared by every result in a file and tagged as add-on assets."""

import bpy

from . import node_layout

#: stored in ``framefield_asset``; a material with another value is replaced by a new one
ASSET_VERSION = 2


def material(name, color, attribute=None):
    """A tagged material: viewport colour ``color``; Base Color from ``attribute`` if given."""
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
            node = tree.nodes.new("ShaderNodeAttribute")
            node.attribute_name, node.attribute_type = attribute, 'GEOMETRY'
            tree.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
            node_layout.arrange(tree)
    return mat
