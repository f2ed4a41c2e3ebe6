"""Combinatorics of tet index arrays: validation, unique faces and edges, mean edge length.

Plain arrays in, plain arrays out, so that :class:`tetmesh.TetMesh` and the analysis of fields on
raw ``(vertices, tets)`` arrays share one definition of each.
"""

import numpy as np

__all__ = ["LOCAL_FACES", "LOCAL_EDGES", "unique_integer_rows", "check_tets", "face_topology", "edge_topology",
           "face_edge_topology", "mean_edge_length"]

# Face i is opposite vertex i and outward-oriented for a positively oriented tet.
LOCAL_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
LOCAL_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def unique_integer_rows(rows, *, return_index=False, return_inverse=False, return_counts=False):
    """``np.unique(rows, axis=0, ...)`` of an (N, k) integer array, with the same results, about
    10x faster.

    numpy sorts the rows as raw bytes of a structured dtype; here each row becomes one int64 key
    whose order is the rows' lexicographic order (the columns' offsets from their minima in mixed
    radix; where the next column would overflow, the partial key is first replaced by its rank),
    and np.unique sorts those keys. The same order and the same stable sort give the same unique
    rows, first indices, inverse and counts.

    Parameters
    ----------
    rows : (N, k) array of integers (any integer or bool dtype).
    return_index, return_inverse, return_counts : as in ``np.unique``.

    Returns
    -------
    unique : (u, k) rows in lexicographic order, of ``rows``' dtype; then, as asked, index (u,)
    (first occurrences), inverse (N,) and counts (u,), int64.
    """
    rows = np.asarray(rows)
    if rows.ndim != 2 or rows.dtype.kind not in "biu":
        raise ValueError(f"rows must be a 2-D integer array, got {rows.dtype} {rows.shape}")
    flags = {"return_index": return_index, "return_inverse": return_inverse, "return_counts": return_counts}
    lows = [int(c.min()) for c in rows.T] if rows.size else []
    spans = [int(c.max()) - low + 1 for c, low in zip(rows.T, lows)]
    if rows.size == 0 or max(spans) > _SPAN_LIMIT or len(rows) > _SPAN_LIMIT:  # no rows, or no key
        return np.unique(rows, axis=0, **flags)
    key = rows[:, 0].astype(np.int64) - lows[0]
    top = spans[0]  # key < top
    for column, low, span in zip(rows.T[1:], lows[1:], spans[1:]):
        if top * span >= _KEY_LIMIT:
            _, key = np.unique(key, return_inverse=True)
            top = int(key.max()) + 1
        key = key * span + (column.astype(np.int64) - low)
        top *= span
    _, index, inverse, counts = np.unique(key, return_index=True, return_inverse=True, return_counts=True)
    out = [rows[index]]
    out += [a for a, asked in ((index, return_index), (inverse.reshape(-1), return_inverse),
                                (counts, return_counts)) if asked]
    return out[0] if len(out) == 1 else tuple(out)


#: int64 keys stay below this; a column span or a rank up to the second keeps key * span below it
_KEY_LIMIT = 2 ** 62
_SPAN_LIMIT = 2 ** 31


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
    faces, inverse, counts = unique_integer_rows(local, return_inverse=True, return_counts=True)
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
    edges, inverse = unique_integer_rows(np.sort(tets[:, LOCAL_EDGES].reshape(-1, 2), axis=1), return_inverse=True)
    return edges, inverse.reshape(len(tets), 6)


def face_edge_topology(faces, n_vertices):
    """Unique edges of triangles: ``edges`` (e, 2) int64 (rows sorted ascending, in ascending order)
    and ``face_edges`` (f, 3) int64, the index into ``edges`` of the edges (a, b), (b, c), (a, c)
    of each face (a, b, c), whose rows ``faces`` (f, 3) int must be sorted ascending. For the faces
    of a tet mesh the edges are :func:`edge_topology`'s."""
    faces = np.asarray(faces, dtype=np.int64)
    pairs = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]], axis=1).reshape(-1, 2)
    edges, inverse = unique_integer_rows(pairs, return_inverse=True)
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
