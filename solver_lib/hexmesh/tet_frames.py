"""Per-tet frames, face matchings and edge holonomy of a vertex frame field.

A tet's frame is the average of its four vertex frames after matching them into the cube group
relative to the frame of its first vertex, projected back to SO(3). Frames are (..., 3, 3)
rotations whose columns are the frame axes.

Conventions (shared with :mod:`solver_lib.analysis.singularities`)
    The matching of an interior face with tets ``(t0, t1) = face_tets[f]`` is the cube-group
    index ``g`` with ``F_t1 G[g] ~ F_t0``: it transports the frame of t0 to t1. The reverse
    direction is ``INV[g]``. Walking once around an interior edge (lo, hi) counterclockwise about
    ``p_hi - p_lo`` from the tet ``t0`` of the walk's first step, the frame returns as
    ``F_t0 G[H]`` with ``H = g_k ... g_2 g_1`` (later steps on the left). A +90 deg ``H`` about the
    edge direction is valence 3, -90 deg valence 5, anything else non-identity irregular.
"""

from dataclasses import dataclass

import numpy as np

from ..core.rotations import project_to_so3
from ..core.cube_symmetry import (AXIS as _AXIS, GROUP as _G, INVERSE as _INV, IS_QUARTER_TURN, PRODUCT as _MULT,
                                  matchings)
from ..mesh.tetmesh import LOCAL_EDGES

__all__ = ["GROUP", "MULT", "INV", "tet_frames", "face_matchings", "EdgeStars", "edge_stars",
           "edge_holonomy", "classify_edges", "EDGE_TYPE_NAMES"]

#: The 24 cube rotations (identity first), their multiplication table MULT[i, j] = index(G_i G_j)
#: and inverses, as used by :mod:`solver_lib.analysis.singularities`.
GROUP, MULT, INV = _G, _MULT, _INV
EDGE_TYPE_NAMES = ("regular", "valence3", "valence5", "irregular")

# For local edge (i, j): the remaining local vertices (k, l) with (i, j, k, l) an even permutation,
# so that det(p_j - p_i, p_k - p_i, p_l - p_i) > 0 in a positively oriented tet.
_EDGE_OPPOSITE = np.array([[2, 3], [3, 1], [1, 2], [0, 3], [2, 0], [0, 1]])


def tet_frames(tets, rotations):
    """Frame of each tet from its vertex frames.

    Parameters
    ----------
    tets : (m, 4) int
    rotations : (n, 3, 3) vertex frames (columns are axes)

    Returns
    -------
    frames : (m, 3, 3) rotations
    """
    R = np.asarray(rotations, dtype=np.float64)[np.asarray(tets, dtype=np.int64)]  # (m, 4, 3, 3)
    ref = R[:, 0]
    acc = ref.copy()
    for k in range(1, 4):
        g = matchings(ref, R[:, k])  # R_k G[g] ~ R_0
        acc += R[:, k] @ GROUP[g]
    return project_to_so3(acc)


def face_matchings(frames, face_tets):
    """Cube-group index per face: ``F_t1 G[g] ~ F_t0`` for interior faces, 0 on the boundary.

    frames : (m, 3, 3); face_tets : (F, 2) with -1 in column 1 on the boundary. Returns (F,) int64.
    """
    face_tets = np.asarray(face_tets, dtype=np.int64)
    g = np.zeros(len(face_tets), dtype=np.int64)
    inner = face_tets[:, 1] >= 0
    g[inner] = matchings(frames[face_tets[inner, 0]], frames[face_tets[inner, 1]])
    return g


@dataclass
class EdgeStars:
    """The cyclic order of the tets around every edge.

    Nodes are (tet, local edge) incidences, node ``6 t + j`` for ``LOCAL_EDGES[j]`` of tet t.

    edges : (E, 2) sorted vertex pairs; tet_edges : (m, 6) edge index per incidence
    next_node : (6m,) the incidence in the next tet counterclockwise about ``p_hi - p_lo``, -1 at
        the boundary; next_face : (6m,) the face crossed on that step
    start_node : (E,) first incidence of each edge (for boundary edges, the one after the
        boundary); valence : (E,) number of tets around each edge; interior : (E,) bool
    """

    edges: np.ndarray
    tet_edges: np.ndarray
    next_node: np.ndarray
    next_face: np.ndarray
    start_node: np.ndarray
    valence: np.ndarray
    interior: np.ndarray


def edge_stars(mesh):
    """:class:`EdgeStars` of a ``tetmesh.TetMesh`` (vectorized; no loop over edges)."""
    tets = mesh.tets
    m = len(tets)
    edges, tet_edges = mesh.edges, mesh.tet_edges
    face_tets, tet_faces = mesh.face_tets, mesh.tet_faces
    vi = tets[:, LOCAL_EDGES[:, 0]]  # (m, 6)
    vj = tets[:, LOCAL_EDGES[:, 1]]
    # Counterclockwise about lo -> hi, the tet's wedge runs from vertex k to vertex l; the next tet
    # lies across the face (lo, hi, l), the face opposite k. Reversed edges swap k and l.
    k = np.where(vi < vj, _EDGE_OPPOSITE[:, 0][None, :], _EDGE_OPPOSITE[:, 1][None, :])
    t_idx = np.repeat(np.arange(m), 6)
    face = tet_faces[t_idx, k.ravel()]
    ft = face_tets[face]
    nbr = np.where(ft[:, 0] == t_idx, ft[:, 1], ft[:, 0])
    e = tet_edges.ravel()
    next_node = np.full(6 * m, -1, dtype=np.int64)
    ok = nbr >= 0
    local = np.argmax(tet_edges[nbr[ok]] == e[ok, None], axis=1)
    next_node[ok] = 6 * nbr[ok] + local
    valence = np.bincount(e, minlength=len(edges))
    has_prev = np.zeros(6 * m, dtype=bool)
    has_prev[next_node[ok]] = True
    boundary_edge = np.zeros(len(edges), dtype=bool)
    boundary_edge[e[~ok]] = True
    # Start: for boundary edges the node nobody points to; otherwise any node (the first one).
    start = np.full(len(edges), -1, dtype=np.int64)
    nodes = np.arange(6 * m)
    cand = ~has_prev
    start[e[cand]] = nodes[cand]
    missing = start < 0
    first = np.full(len(edges), 6 * m, dtype=np.int64)
    np.minimum.at(first, e, nodes)
    start[missing] = first[missing]
    return EdgeStars(edges=edges, tet_edges=tet_edges, next_node=next_node, next_face=face,
                     start_node=start, valence=valence, interior=~boundary_edge)


def edge_holonomy(stars, face_tets, face_matching):
    """Holonomy ``H`` (cube-group index) of every interior edge, in the frame of the tet of its
    start node (0 = identity; 0 for boundary edges).

    Composes the matchings around each edge by pointer doubling: log2(max valence) vectorized steps.
    """
    face_tets = np.asarray(face_tets, dtype=np.int64)
    nxt = stars.next_node.copy()
    n_nodes = len(nxt)
    tet_of = np.arange(n_nodes) // 6
    f = stars.next_face
    forward = face_tets[f, 0] == tet_of
    step = np.where(forward, face_matching[f], INV[face_matching[f]])
    dead = nxt < 0
    step[dead] = 0
    nxt[dead] = np.flatnonzero(dead)
    length = np.where(stars.interior, stars.valence, 0)
    result = np.zeros(len(length), dtype=np.int64)
    cur = stars.start_node.copy()
    P, N = step, nxt
    bit = 0
    while np.any(length >> bit):
        take = ((length >> bit) & 1).astype(bool)
        result[take] = MULT[P[cur[take]], result[take]]
        cur[take] = N[cur[take]]
        P, N = MULT[P[N], P], N[N]
        bit += 1
    return result


def classify_edges(vertices, frames, stars, holonomy):
    """Edge type codes (E,) int8 indexing :data:`EDGE_TYPE_NAMES` and the holonomy axis index.

    A +-90 deg holonomy whose world axis is within 45 deg of the edge line is valence 3 (positive
    rotation about ``p_hi - p_lo``) or valence 5; other non-identity holonomies are irregular.
    Returns ``(types, axis)`` where ``axis`` (E,) is the coordinate axis (0, 1, 2) of the
    holonomy's rotation axis in the start tet's frame, -1 if it is not a coordinate axis or H = I.
    """
    types = np.zeros(len(holonomy), dtype=np.int8)
    singular = holonomy != 0
    types[singular] = 3
    ax = _AXIS[holonomy]
    axis = np.where(np.isclose(np.abs(ax).max(axis=1), 1.0) & singular, np.argmax(np.abs(ax), axis=1), -1)
    quarter = np.flatnonzero(singular & IS_QUARTER_TURN[holonomy])
    if quarter.size:
        t0 = stars.start_node[quarter] // 6
        d = vertices[stars.edges[quarter, 1]] - vertices[stars.edges[quarter, 0]]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        world = np.einsum("eij,ej->ei", frames[t0], ax[quarter])
        c = np.einsum("ei,ei->e", world, d)
        aligned = np.abs(c) >= np.cos(np.deg2rad(45.0))
        types[quarter[aligned & (c > 0)]] = 1
        types[quarter[aligned & (c < 0)]] = 2
    return types, axis
