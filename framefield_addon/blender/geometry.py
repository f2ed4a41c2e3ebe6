"""Surface extraction from Blender objects.

Open, non-manifold or multi-shell surfaces are passed on as they are: the solver fills them by
fTetWild's winding number and says so with a MeshWarning, or refuses a surface that encloses no
volume (flat, or an open sheet) with a message.
"""

import numpy as np


class InputError(ValueError):
    """The selected object cannot be solved; the message is shown to the user."""


def surface_from_object(context, obj):
    """World-space triangle surface of obj's evaluated mesh (modifiers applied).

    Returns (vertices (n,3) float64, triangles (m,3) int32). The object itself is untouched:
    the evaluated copy is converted with to_mesh and freed again.
    """
    if obj is None:
        raise InputError("No active object: select a mesh object")
    if obj.type != 'MESH':
        kind = obj.type.lower()
        article = "an" if kind[0] in "aeiou" else "a"
        raise InputError(f"'{obj.name}' is {article} {kind} object, not a mesh")
    depsgraph = context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        n_vertices = len(mesh.vertices)
        n_triangles = len(mesh.loop_triangles)
        local = np.empty(n_vertices * 3, dtype=np.float64)
        mesh.vertices.foreach_get("co", local)
        triangles = np.empty(n_triangles * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", triangles)
    finally:
        evaluated.to_mesh_clear()
    if n_vertices == 0 or n_triangles == 0:
        raise InputError(f"'{obj.name}' has no faces")
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    vertices = local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
    return vertices, triangles.reshape(-1, 3)
