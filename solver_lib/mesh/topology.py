"""Combinatorics of tet index arrays: validation, unique faces and edges, mean edge length.

Plain arrays in, plain arrays out, so that :class:`tetmesh.TetMesh` and the analysis of fields on
raw ``(vertices, tets)`` arrays share one definition of each.
"""

import numpy as np

__all__ = ["LOCAL_FACES", "LOCAL_EDGES", "unique_rows", "check_tets", "face_topology", "edge_topology",
           "face_edge_topology", "mean_edge_length"]

# Face i is opposite vertex i and outward-oriented for a positively oriented tet.
LOCAL_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
LOCAL_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def unique_rows(sorted_rows, n_vertices):
    """np.unique(rows, axis=0, return_index, return_inverse, return_counts) for small int rows.

    Rows must already be sorted within each row. Encodes rows as one int64 key when it fits
    (much faster than the structured ``axis=0`` path).
    """
    k = sorted_rows.shape[1]
    if n_vertices ** k < 2 ** 62:
        key = np.zeros(len(sorted_rows), dtype=np.int64)
        for j in range(k):
            key = key * n_vertices + sorted_rows[:, j]
        _, index, inverse, counts = np.unique(key, return_index=True, return_inverse=True, return_counts=True)
    else:
        _, index, inverse, counts = np.unique(
            sorted_rows, axis=0, return_index=True, return_inverse=True, return_counts=True
        )
    return sorted_rows[index], index, inverse.reshape(-1), counts


def check_tets(tets, n_vertices):
    """Validated tet index array: (m, 4) int64 of distinct vertex indices in ``[0, n_vertices)``.

    Parameters
    ----------
    tets : (m, 4) array_like of int (floats holding integers are accepted)
    n_vertices : int

    Returns
    -------
    (m, 4) int64

    Raises ValueError for another shape or dtype, non-integer entries, no tets, an index out of
    range, or a tet that repeats a vertex.
    """
    arr = np.asarray(tets)
    if arr.dtype == object or arr.dtype.kind not in "iuf":
        raise ValueError(f"tets must be an integer array, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"tets must have shape (m, 4), got {arr.shape}")
    if arr.dtype.kind == "f":
        finite = np.isfinite(arr)
        non_integer = ~finite | (np.where(finite, arr, 0.0) != np.round(np.where(finite, arr, 0.0)))
        if np.any(non_integer):
            raise ValueError(f"tets must contain integer indices; {int(np.count_nonzero(non_integer))} entries are not")
    tets = arr.astype(np.int64)
    if len(tets) == 0:
        raise ValueError("mesh has no tetrahedra")
    out_of_range = (tets < 0) | (tets >= n_vertices)
    if np.any(out_of_range):
        raise ValueError(
            f"tets contain {int(np.count_nonzero(out_of_range))} vertex indices outside [0, {n_vertices}) "
            f"(out of range: min {int(tets.min())}, max {int(tets.max())})"
        )
    s = np.sort(tets, axis=1)
    repeated = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if np.any(repeated):
        raise ValueError(f"{int(np.count_nonzero(repeated))} tets repeat a vertex (repeated indices)")
    return tets


def face_topology(tets, n_vertices):
    """Unique triangles of tets and the tets on either side of each.

    Parameters
    ----------
    tets : (m, 4) int64
    n_vertices : int

    Returns
    -------
    faces : (f, 3) int64, unique triangles, each row sorted ascending (rows in ascending order)
    face_tets : (f, 2) int64, the tets on either side (lower index first); -1 second on the boundary
    tet_faces : (m, 4) int64, index into ``faces`` of the face opposite each tet vertex

    Raises ValueError when a face is shared by more than two tets.
    """
    tets = np.asarray(tets, dtype=np.int64)
    local = np.sort(tets[:, LOCAL_FACES].reshape(-1, 3), axis=1)  # row 4t+i: face opposite vertex i of tet t
    faces, _, inverse, counts = unique_rows(local, n_vertices)
    if np.any(counts > 2):
        raise ValueError(f"{int(np.count_nonzero(counts > 2))} faces are shared by more than two tets (non-manifold or overlapping tets)")
    order = np.argsort(inverse, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    face_tets = np.full((len(faces), 2), -1, dtype=np.int64)
    face_tets[:, 0] = order[starts] // 4
    interior = counts == 2
    face_tets[interior, 1] = order[starts[interior] + 1] // 4
    return faces, face_tets, inverse.reshape(len(tets), 4)


def edge_topology(tets, n_vertices):
    """Unique edges of tets: ``edges`` (e, 2) int64 (rows sorted ascending) and ``tet_edges``
    (m, 6) int64, the index into ``edges`` of each tet's local edge ``LOCAL_EDGES[j]``."""
    tets = np.asarray(tets, dtype=np.int64)
    edges, _, inverse, _ = unique_rows(np.sort(tets[:, LOCAL_EDGES].reshape(-1, 2), axis=1), n_vertices)
    return edges, inverse.reshape(len(tets), 6)


def face_edge_topology(faces, n_vertices):
    """Unique edges of triangles: ``edges`` (e, 2) int64 (rows sorted ascending, in ascending order)
    and ``face_edges`` (f, 3) int64, the index into ``edges`` of the edges (a, b), (b, c), (a, c)
    of each face (a, b, c), whose rows ``faces`` (f, 3) int must be sorted ascending. For the faces
    of a tet mesh the edges are :func:`edge_topology`'s."""
    faces = np.asarray(faces, dtype=np.int64)
    pairs = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]], axis=1).reshape(-1, 2)
    edges, _, inverse, _ = unique_rows(pairs, int(n_vertices))
    return edges, inverse.reshape(-1, 3)


def mean_edge_length(vertices, tets=None, *, edges=None):
    """Mean length of the unique edges of a tet mesh (each edge counted once), as a float.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int, optional
        The tets; or give their unique ``edges`` (e, 2) instead.

    This is :attr:`TetMesh.mean_edge_length`, the length scale of refinement, streamlines and
    the hex mesher.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if edges is None:
        edges, _ = edge_topology(tets, len(vertices))
    return float(np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1).mean())
