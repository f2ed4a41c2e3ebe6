"""Distances between points and triangle surfaces, and the two-sided sampled Hausdorff distance.

Every distance here is an upper bound of the true one (it is measured to a subset of the
triangles), so a tolerance checked with it is never exceeded by the true distance at the sample.
"""

import numpy as np

__all__ = ["point_triangle_distance", "distance_to_surface", "surface_samples", "barycentric_grid",
           "hausdorff_distance"]

#: Barycentric sample points of a triangle: corners, edge midpoints, centre and three inner points.
SAMPLE_BARYCENTRIC = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [.5, .5, 0], [0, .5, .5], [.5, 0, .5],
                               [1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6],
                               [1 / 6, 1 / 6, 2 / 3]])


def _dot(x, y):
    return np.einsum("...i,...i->...", x, y)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(_dot(p - a, ab) / np.maximum(_dot(ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def point_triangle_distance(p, a, b, c):
    """Exact Euclidean distance from points to triangles, broadcast.

    Parameters
    ----------
    p, a, b, c : (..., 3) float, broadcastable; (a, b, c) are the triangles' corners.

    Returns
    -------
    (...) float
    """
    p, a, b, c = np.broadcast_arrays(p, a, b, c)
    ab, ac = b - a, c - a
    n = _cross(ab, ac)
    nn = _dot(n, n)
    safe = np.maximum(nn, 1e-300)
    ap = p - a
    d = _dot(ap, n) / safe
    q = ap - d[..., None] * n  # projection onto the plane, relative to a
    inside = (nn > 0) & (_dot(_cross(ab, q), n) >= 0) & (_dot(_cross(c - b, q - ab), n) >= 0) \
        & (_dot(_cross(q, ac), n) >= 0)
    out = np.array(np.abs(d) * np.sqrt(safe))
    # only the points whose projection falls outside need the distance to the edges
    o = ~inside
    po, ao, bo, co = p[o], a[o], b[o], c[o]
    out[o] = np.minimum(np.minimum(_segment_distance(po, ao, bo), _segment_distance(po, bo, co)),
                        _segment_distance(po, co, ao))
    return out


def _cross(x, y):
    return np.stack([x[..., 1] * y[..., 2] - x[..., 2] * y[..., 1], x[..., 2] * y[..., 0] - x[..., 0] * y[..., 2],
                     x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]], -1)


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
    distance = np.empty(len(points))
    nearest = np.empty(len(points), dtype=np.int64)
    step = max(1, chunk // k)
    for start in range(0, len(points), step):
        p = points[start:start + step]
        _, idx = tree.query(p, k=k)
        idx = idx.reshape(len(p), k)
        t = tri[idx]  # (p, k, 3, 3)
        d = point_triangle_distance(p[:, None], t[:, :, 0], t[:, :, 1], t[:, :, 2])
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
