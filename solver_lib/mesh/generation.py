"""Deterministic tet meshes of compact volumes (balls) and triangular prisms, for benchmarks and tests (no mesher involved).

fTetWild gives different tets on every run, so a scaling measurement on its meshes mixes mesh
noise into the timings. :func:`ball_mesh` instead maps a structured cube mesh onto the ball: the
same arguments give the same mesh on every machine.
"""

import numpy as np

from ..core.validation import as_float_array
from .tetmesh import TetMesh, dihedral_angles_deg

__all__ = ["ball_mesh", "ball_divisions_for", "prism_mesh", "dihedral_angles"]

#: the 6 monotone corner paths 000 -> 111 of a cube cell (the Kuhn tets around its diagonal)
_KUHN_PERMUTATIONS = ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))


def ball_mesh(divisions, *, radius=1.0, center=(0.0, 0.0, 0.0)):
    """Tet mesh of a ball: ``divisions``^3 cube cells of [-1, 1]^3, Kuhn tets, mapped onto the ball.

    Every cell is cut into the 6 tets around the diagonal that points away from the cube's centre
    (the Kuhn split mirrored in the three coordinate planes, still conforming), so each of the 8
    cube corners is shared by 6 tets and none flattens when the corners move onto the sphere.
    A vertex x of the cube moves to ``x (|x|_inf / |x|_2)^(|x|_inf)``: the identity near the centre,
    the radial projection of the cube's surface onto the unit sphere at the boundary.

    Parameters
    ----------
    divisions : even int >= 2, cells per cube edge: ``(divisions + 1)^3`` vertices,
        ``6 divisions^3`` tets.
    radius, center : the ball.

    Returns a :class:`TetMesh`.
    """
    k = int(divisions)
    if k != divisions or k < 2 or k % 2:
        raise ValueError(f"divisions must be an even integer >= 2, got {divisions}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive number, got {radius}")
    center = as_float_array(center, "center", (3,))
    grid = np.stack(np.meshgrid(*(np.arange(k + 1),) * 3, indexing="ij"), -1).reshape(-1, 3)
    cube = grid * (2.0 / k) - 1.0
    cells = np.stack(np.meshgrid(*(np.arange(k),) * 3, indexing="ij"), -1).reshape(-1, 3)
    strides = np.array([(k + 1) ** 2, k + 1, 1])
    outward = np.where(cells >= k // 2, 1, -1)  # per axis: direction away from the centre
    start = cells + (outward < 0)  # the cell corner nearest the centre
    tets = []
    for perm in _KUHN_PERMUTATIONS:
        path = np.vstack([np.zeros(3, np.int64), np.eye(3, dtype=np.int64)[list(perm)]]).cumsum(axis=0)
        tets.append((start[:, None, :] + path[None] * outward[:, None, :]) @ strides)
    tets = np.concatenate(tets)
    inf_norm = np.abs(cube).max(axis=1)
    two_norm = np.linalg.norm(cube, axis=1)
    scale = np.ones(len(cube))
    nonzero = two_norm > 0
    scale[nonzero] = (inf_norm[nonzero] / two_norm[nonzero]) ** inf_norm[nonzero]
    vertices = center + float(radius) * cube * scale[:, None]
    orientation = _orientations(cube, tets)
    if np.any(_orientations(vertices, tets) != orientation):
        raise AssertionError("the ball map inverted a tet")  # cannot happen for any divisions
    negative = orientation < 0
    tets[negative] = tets[negative][:, [0, 1, 3, 2]]
    return TetMesh.from_arrays(vertices, tets)


def prism_mesh(n, nz):
    """Equilateral triangular prism (corners (-1,0), (1,0), (0,sqrt 3), z in [-1, 1]): the
    triangle cut into n^2 triangles, nz layers, each prism split into 3 tets by the global vertex
    order (so the quad diagonals agree between neighbours). n divisible by 3 puts the axis on
    vertices."""
    ij = [(i, j) for j in range(n + 1) for i in range(n + 1 - j)]
    index = {p: k for k, p in enumerate(ij)}
    ij = np.array(ij, dtype=float)
    a, b, c = np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, np.sqrt(3.0)])
    xy = a + ij[:, :1] / n * (b - a) + ij[:, 1:] / n * (c - a)
    tris = []
    for (i, j), k in index.items():
        if (i + 1, j) in index and (i, j + 1) in index:
            tris.append((k, index[i + 1, j], index[i, j + 1]))
        if j > 0 and (i + 1, j - 1) in index and (i + 1, j) in index:
            tris.append((k, index[i + 1, j - 1], index[i + 1, j]))
    tris = np.sort(np.array(tris), axis=1)
    n2 = len(xy)
    verts = np.concatenate([np.column_stack([xy, np.full(n2, z)]) for z in np.linspace(-1, 1, nz + 1)])
    tets = []
    for layer in range(nz):
        p, q, r = (tris + layer * n2).T
        tets += [np.stack(t, 1) for t in ((p, q, r, r + n2), (p, q, q + n2, r + n2), (p, p + n2, q + n2, r + n2))]
    return TetMesh.from_arrays(verts, np.concatenate(tets))


def _orientations(vertices, tets):
    e = vertices[tets[:, 1:]] - vertices[tets[:, :1]]
    return np.sign(np.linalg.det(e))


def ball_divisions_for(n_vertices):
    """The even ``divisions`` whose :func:`ball_mesh` has the vertex count nearest ``n_vertices``."""
    if not n_vertices >= 1:
        raise ValueError(f"n_vertices must be positive, got {n_vertices}")
    k = 2 * int(round((float(n_vertices) ** (1.0 / 3.0) - 1.0) / 2.0))
    return min((d for d in (k - 2, k, k + 2) if d >= 2), key=lambda d: abs((d + 1) ** 3 - n_vertices))


def dihedral_angles(mesh):
    """(m, 6) interior dihedral angles (degrees) of every tet of a TetMesh (:func:`tetmesh.dihedral_angles_deg`)."""
    return dihedral_angles_deg(mesh.vertices, mesh.tets)
