"""Dual spanning tree, combing and the reduced cut.

Combing gives each tet a cube-group element ``c_t`` so that the combed frames ``F_t G[c_t]`` match
with the identity across the faces of a spanning tree of the dual graph (tets joined by interior
faces). The faces off the tree form the cut; the combed matching of a cut face is its transition
rotation. The cut is then reduced: a cut face with an interior, regular edge on which it is the
only cut face is glued back (its combed matching is then the identity, so nothing else changes),
until no such face is left. What remains ends only on singular edges and on the boundary.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from .tet_frames import INV, MULT

__all__ = ["Cut", "comb", "reduce_cut"]


@dataclass
class Cut:
    """Combing and cut of a tet mesh.

    combing : (m,) cube-group index ``c_t`` per tet
    matching : (F,) combed matching per face (identity on tree faces and on the boundary)
    tree : (F,) bool, faces of the dual spanning tree
    cut : (F,) bool, interior faces across which the map has a transition
    roots : (k,) one root tet per connected component
    """

    combing: np.ndarray
    matching: np.ndarray
    tree: np.ndarray
    cut: np.ndarray
    roots: np.ndarray


def comb(centroids, face_tets, face_matching):
    """Comb the tet frames along a breadth-first dual spanning tree.

    Parameters
    ----------
    centroids : (m, 3) tet centroids (each component's tree grows from its most central tet)
    face_tets : (F, 2) int, -1 in column 1 on the boundary
    face_matching : (F,) cube-group indices from :func:`tet_frames.face_matchings`

    Returns
    -------
    Cut with ``cut`` = all interior non-tree faces (call :func:`reduce_cut` next).
    """
    face_tets = np.asarray(face_tets, dtype=np.int64)
    m = len(centroids)
    inner = np.flatnonzero(face_tets[:, 1] >= 0)
    a, b = face_tets[inner, 0], face_tets[inner, 1]
    graph = sp.coo_matrix((inner + 1, (a, b)), shape=(m, m)).tocsr()
    graph = graph + graph.T
    n_comp, labels = csgraph.connected_components(graph, directed=False)
    roots = []
    pred = np.full(m, -9999, dtype=np.int64)
    for c in range(n_comp):  # one BFS per connected component
        members = np.flatnonzero(labels == c)
        centre = centroids[members].mean(axis=0)
        root = members[np.argmin(np.linalg.norm(centroids[members] - centre, axis=1))]
        roots.append(root)
        _, p = csgraph.breadth_first_order(graph, root, directed=False, return_predecessors=True)
        pred[members] = p[members]
    roots = np.asarray(roots, dtype=np.int64)
    child = np.flatnonzero(pred >= 0)
    # face id of each tree edge (pred -> child), from the graph's stored face index + 1
    tree_face = np.asarray(graph[pred[child], child]).ravel() - 1
    tree = np.zeros(len(face_tets), dtype=bool)
    tree[tree_face] = True
    # transport pred -> child across the tree face
    forward = face_tets[tree_face, 0] == pred[child]
    g_step = np.where(forward, face_matching[tree_face], INV[face_matching[tree_face]])
    step = np.zeros(m, dtype=np.int64)
    step[child] = g_step
    combing = np.zeros(m, dtype=np.int64)
    done = np.zeros(m, dtype=bool)
    done[roots] = True
    parent = np.where(pred >= 0, pred, np.arange(m))
    while not done.all():  # one vectorized pass per tree level
        ready = ~done & done[parent]
        combing[ready] = MULT[step[ready], combing[parent[ready]]]
        done |= ready
    matching = combed_matching(face_tets, face_matching, combing)
    cut = np.zeros(len(face_tets), dtype=bool)
    cut[inner] = ~tree[inner]
    return Cut(combing=combing, matching=matching, tree=tree, cut=cut, roots=roots)


def combed_matching(face_tets, face_matching, combing):
    """Matching of the combed frames: ``c_t1^-1 g c_t0`` per interior face, 0 on the boundary."""
    face_tets = np.asarray(face_tets, dtype=np.int64)
    out = np.zeros(len(face_tets), dtype=np.int64)
    inner = face_tets[:, 1] >= 0
    t0, t1 = face_tets[inner, 0], face_tets[inner, 1]
    out[inner] = MULT[INV[combing[t1]], MULT[face_matching[inner], combing[t0]]]
    return out


def reduce_cut(cut, face_edge_ids, regular_interior_edge):
    """Glue back cut faces that hang on a regular interior edge they alone cut.

    Parameters
    ----------
    cut : Cut (modified copy returned)
    face_edge_ids : (F, 3) edge index of each face's three edges
    regular_interior_edge : (E,) bool, interior edges with identity holonomy

    Returns
    -------
    Cut with the reduced ``cut`` mask. Runs one vectorized pass per peeling layer.
    """
    is_cut = cut.cut.copy()
    n_edges = len(regular_interior_edge)
    while True:
        fe = face_edge_ids[is_cut]
        count = np.bincount(fe.ravel(), minlength=n_edges)
        free = (count == 1) & regular_interior_edge
        removable = np.any(free[fe], axis=1)
        if not removable.any():
            break
        idx = np.flatnonzero(is_cut)[removable]
        is_cut[idx] = False
    if np.any(cut.matching[cut.cut & ~is_cut] != 0):
        raise AssertionError("a glued cut face has a non-identity combed matching")
    return Cut(combing=cut.combing, matching=cut.matching, tree=cut.tree, cut=is_cut, roots=cut.roots)
