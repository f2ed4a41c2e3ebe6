"""Distances between points and triangle surfaces, and the two-sided sampled Hausdorff distance.

Every distance here is an upper bound of the true one (it is measured to a subset of the
triangles), so a tolerance checked with it is never exceeded by the true distance at the sample.
"""

import numpy as np

__all__ = ["point_triangle_distance", "pair_distances", "distance_to_surface", "surface_samples", "barycentric_grid",
           "hausdorff_distance"]

#: Barycentric sample points of a triangle: corners, edge midpoints, centre and three inner points.
SAMPLE_BARYCENTRIC = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [.5, .5, 0], [0, .5, .5], [.5, 0, .5],
                               [1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6],
                               [1 / 6, 1 / 6, 2 / 3]])


#: Point-triangle pairs per block of :func:`pair_distances`: its dozens of (block,) temporaries
#: stay in the CPU cache.
PAIR_BLOCK = 1 << 14


def _dot3(x, y):
    # summed in the order numpy's einsum sums a length-3 product on x86-64 (0 + 2, then 1): the
    # distances are bitwise those of the former einsum formulation (same simplified surfaces)
    return x[0] * y[0] + x[2] * y[2] + x[1] * y[1]


def _cross3(x, y):
    return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])


def _sub3(x, y):
    return (x[0] - y[0], x[1] - y[1], x[2] - y[2])


def _segment_distance2(p, a, b):
    """Squared distance from points to segments ab, coordinates as 3-tuples of (m,) arrays."""
    ab, ap = _sub3(b, a), _sub3(p, a)
    t = _dot3(ap, ab) / np.maximum(_dot3(ab, ab), 1e-300)
    np.clip(t, 0.0, 1.0, out=t)
    dx, dy, dz = p[0] - (a[0] + t * ab[0]), p[1] - (a[1] + t * ab[1]), p[2] - (a[2] + t * ab[2])
    return dx * dx + dy * dy + dz * dz


def pair_distances(p, a, b, c, p_index=None, t_index=None):
    """Distances (m,) from points to triangles, pair by pair.

    p : (3, np) point coordinates; a, b, c : (3, nt) corner coordinates of the triangles.
    p_index, t_index : (m,) int, the point and the triangle of each pair; None: pair i is point i
    and triangle i (np = nt = m).

    The distance to the plane where the projection falls inside the triangle (all three edge
    tests), else to the nearest of the three edges. Coordinates are gathered and handled as
    separate arrays, in blocks of :data:`PAIR_BLOCK` pairs.
    """
    m = p.shape[1] if p_index is None else len(p_index)
    out = np.empty(m)
    for s in range(0, m, PAIR_BLOCK):
        e = min(m, s + PAIR_BLOCK)
        pi = slice(s, e) if p_index is None else p_index[s:e]
        ti = slice(s, e) if t_index is None else t_index[s:e]
        P = (p[0, pi], p[1, pi], p[2, pi])
        A, B, C = ((x[0, ti], x[1, ti], x[2, ti]) for x in (a, b, c))
        ab, ac = _sub3(B, A), _sub3(C, A)
        n = _cross3(ab, ac)
        nn = _dot3(n, n)
        safe = np.maximum(nn, 1e-300)
        ap = _sub3(P, A)
        d = _dot3(ap, n) / safe
        q = (ap[0] - d * n[0], ap[1] - d * n[1], ap[2] - d * n[2])  # projection, relative to a
        inside = (nn > 0) & (_dot3(_cross3(ab, q), n) >= 0) & (_dot3(_cross3(_sub3(C, B), _sub3(q, ab)), n) >= 0) \
            & (_dot3(_cross3(q, ac), n) >= 0)
        edge = np.minimum(np.minimum(_segment_distance2(P, A, B), _segment_distance2(P, B, C)),
                          _segment_distance2(P, C, A))
        out[s:e] = np.where(inside, np.abs(d) * np.sqrt(safe), np.sqrt(edge))
    return out


def _columns(x):
    """(3, m) contiguous float64 coordinates of points (..., 3)."""
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, 3).T)


def point_triangle_distance(p, a, b, c):
    """Exact Euclidean distance from points to triangles, broadcast.

    Parameters
    ----------
    p, a, b, c : (..., 3) float, broadcastable; (a, b, c) are the triangles' corners.

    Returns
    -------
    (...) float
    """
    p, a, b, c = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (p, a, b, c)))
    return pair_distances(*(_columns(x) for x in (p, a, b, c))).reshape(p.shape[:-1])


def distance_to_surface(points, vertices, triangles, *, k=16, tree=None, chunk=200_000):
    """Distance (upper bound) from points to a triangle surface.

    Exact against the ``k`` triangles whose centroids are nearest each point: an upper bound of the
    distance to the whole surface, and equal to it on any reasonable tessellation.

    Parameters
    ----------
    points : (p, 3) float
    vertices : (n, 3) float
    triangles : (t, 3) int
    k : int
    tree : scipy.spatial.cKDTree of the triangles' centroids, or None to build it

    Returns
    -------
    distance : (p,) float
    nearest : (p,) int, the triangle at that distance
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    if tree is None:
        tree = cKDTree(tri.mean(1))
    k = min(int(k), len(tri))
    corners = [_columns(tri[:, j]) for j in range(3)]  # 3 x (3, t)
    distance = np.empty(len(points))
    nearest = np.empty(len(points), dtype=np.int64)
    step = max(1, chunk // k)
    for start in range(0, len(points), step):
        p = points[start:start + step]
        _, idx = tree.query(p, k=k)
        idx = idx.reshape(len(p), k)
        d = pair_distances(_columns(p), *corners, p_index=np.repeat(np.arange(len(p)), k),
                            t_index=idx.reshape(-1)).reshape(len(p), k)
        j = np.argmin(d, axis=1)
        distance[start:start + step] = d[np.arange(len(p)), j]
        nearest[start:start + step] = idx[np.arange(len(p)), j]
    return distance, nearest


def barycentric_grid(resolution):
    """(m, 3) barycentric coordinates of the regular grid with ``resolution`` steps per edge
    (m = (r + 1)(r + 2) / 2), corners included."""
    r = int(resolution)
    i, j = np.meshgrid(np.arange(r + 1), np.arange(r + 1), indexing="ij")
    keep = i + j <= r
    i, j = i[keep], j[keep]
    return np.stack([r - i - j, i, j], 1) / r


def surface_samples(vertices, triangles, *, resolution=None):
    """Sample points (m * t, 3) of every triangle: :data:`SAMPLE_BARYCENTRIC`, or with
    ``resolution`` the :func:`barycentric_grid` of that many steps."""
    bary = SAMPLE_BARYCENTRIC if resolution is None else barycentric_grid(resolution)
    return np.einsum("sk,tkd->tsd", bary, np.asarray(vertices, dtype=np.float64)[triangles]).reshape(-1, 3)


def hausdorff_distance(a_vertices, a_triangles, b_vertices, b_triangles, *, resolution=None, k=32):
    """Two-sided sampled Hausdorff distance between two triangle surfaces.

    Samples of each surface (:func:`surface_samples`) against the other's triangles (the ``k``
    nearest by centroid, see :func:`distance_to_surface`).

    Returns
    -------
    (a_to_b, b_to_a) : two floats, the largest distance of a's samples to b and of b's to a
    """
    a_to_b = distance_to_surface(surface_samples(a_vertices, a_triangles, resolution=resolution),
                                 b_vertices, b_triangles, k=k)[0].max()
    b_to_a = distance_to_surface(surface_samples(b_vertices, b_triangles, resolution=resolution),
                                 a_vertices, a_triangles, k=k)[0].max()
    return float(a_to_b), float(b_to_a)
