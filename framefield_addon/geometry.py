"""Surface extraction from Blender objects and the checks done before solving."""

import numpy as np


class InputError(ValueError):
    """The selected object cannot be solved; the message is shown to the user."""


def surface_from_object(context, obj):
    """World-space triangle surface of obj's evaluated mesh (modifiers applied).

    Returns (vertices (n,3) float64, triangles (m,3) int32). The object itself is untouched:
    the evaluated copy is converted with to_mesh and freed again.
    """
    if obj is None:
        raise InputError("No active object: select a closed mesh object")
    if obj.type != 'MESH':
        raise InputError(f"'{obj.name}' is a {obj.type.lower()} object, not a mesh")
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
    triangles = triangles.reshape(-1, 3)
    check_closed_surface(vertices, triangles, obj.name)
    return vertices, triangles


def check_closed_surface(vertices, triangles, name="mesh"):
    """Raise InputError unless the triangles form a closed surface enclosing a volume."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    open_edges = int(np.count_nonzero(counts == 1))
    if open_edges:
        raise InputError(f"'{name}' is an open surface ({open_edges} boundary edges): "
                         "it must be closed to enclose a volume")
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    volume = abs(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    if diagonal == 0.0 or volume < 1e-6 * diagonal ** 3:
        raise InputError(f"'{name}' encloses no volume (flat or degenerate surface)")


def bounding_diagonal(vertices):
    """Length of the axis-aligned bounding box diagonal of (n,3) points."""
    vertices = np.asarray(vertices, dtype=np.float64)
    return float(np.linalg.norm(vertices.max(0) - vertices.min(0))) if len(vertices) else 0.0
