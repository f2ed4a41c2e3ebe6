"""Merging coincident vertices, and tet arrays made into a TetMesh after welding.

An unwelded ("cracked") mesh has every face on the boundary, so every vertex would be held to a
boundary normal: tet meshes read from files and surfaces given to fTetWild are welded first.
"""

import warnings

import numpy as np

from ..core.validation import MeshWarning, as_float_array
from .tetmesh import TetMesh

__all__ = ["WELD_TOL_FAC", "weld_vertices", "tet_mesh"]

#: Vertices closer than this fraction of the bbox diagonal are the same vertex.
WELD_TOL_FAC = 1e-9


def weld_vertices(vertices, cells, *, tol_fac=WELD_TOL_FAC):
    """Merge vertices used by ``cells`` closer than ``tol_fac`` times their bounding-box diagonal.

    Parameters
    ----------
    vertices : (n, 3) float
    cells : (m, k) int, 0-based (triangles or tets)
    tol_fac : float

    Returns
    -------
    vertices : (n', 3) float64, the first vertex of every group kept
    cells : (m, k) int64, renumbered (cells may now repeat a vertex)
    n_merged : int, number of input vertices merged into another
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64)
    if len(vertices) < 2:
        return vertices, cells, 0
    used = np.unique(cells)  # unreferenced vertices are neither merged nor counted
    points = vertices[used]
    diag = float(np.linalg.norm(points.max(0) - points.min(0))) if len(points) else 0.0
    pairs = used[cKDTree(points).query_pairs(tol_fac * diag, output_type="ndarray")] if len(points) > 1 else []
    if len(pairs) == 0:
        return vertices, cells, 0
    n = len(vertices)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_groups, labels = connected_components(graph, directed=False)
    first = np.full(n_groups, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    order = np.argsort(first)  # groups numbered by their first vertex keep the input order
    rank = np.empty(n_groups, dtype=np.int64)
    rank[order] = np.arange(n_groups)
    return vertices[first[order]], rank[labels][cells], n - n_groups


def tet_mesh(vertices, tets, *, weld=True):
    """:meth:`TetMesh.from_arrays` after merging coincident vertices (a :class:`MeshWarning` says so).

    An unwelded ("cracked") mesh has every face on the boundary, so every vertex would be held
    to a boundary normal. Tets that welding collapses (a repeated vertex) are dropped, with a warning.
    """
    vertices = as_float_array(vertices, "vertices", (3,), allow_single=False)
    if weld and vertices.ndim == 2:
        tets = np.asarray(tets)
        if tets.ndim == 2 and tets.shape[1] == 4 and len(tets) and tets.dtype.kind in "iu" \
                and tets.min() >= 0 and tets.max() < len(vertices):
            vertices, tets, n_merged = weld_vertices(vertices, tets)
            if n_merged:
                s = np.sort(tets, axis=1)
                collapsed = np.any(s[:, 1:] == s[:, :-1], axis=1)
                dropped = int(np.count_nonzero(collapsed))
                tets = tets[~collapsed]
                warnings.warn(
                    f"welded {n_merged} coincident vertices (closer than {WELD_TOL_FAC:g} of the "
                    "bounding-box diagonal) so that tets sharing them are connected"
                    + (f"; dropped {dropped} tets that collapsed" if dropped else ""),
                    MeshWarning, stacklevel=2)
    return TetMesh.from_arrays(vertices, tets)
