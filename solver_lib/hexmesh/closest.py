"""Closest points of a triangle surface (the domain's boundary), and of line segments (its
creases), to query points."""

import numpy as np
from scipy.spatial import cKDTree

from ..core.vectors import cross

__all__ = ["closest_points_on_triangles", "closest_on_segments"]


def closest_points_on_triangles(points, vertices, triangles, *, candidates=16, normals=None, min_cos=0.5):
    """Closest point of a triangle surface to each point, among the ``candidates`` triangles whose
    centroids are nearest (exact when the surface's triangles are small against their distance).

    points : (p, 3); vertices : (n, 3); triangles : (t, 3) int.
    normals : optional (p, 3) unit vectors: only triangles whose normal is within ``min_cos`` of
        the point's are taken (the nearest of all where none is)
    Returns (closest (p, 3), distance (p,), triangle (p,) index of the triangle it lies on).
    """
    points = np.asarray(points, dtype=np.float64)
    T = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles, dtype=np.int64)]
    if len(points) == 0:
        return points.copy(), np.zeros(0), np.zeros(0, dtype=np.int64)
    k = min(candidates, len(T))
    _, near = cKDTree(T.mean(axis=1)).query(points, k=k)
    near = near.reshape(len(points), k)
    q = _closest_on_triangle(np.broadcast_to(points[:, None], (len(points), k, 3)),
                             T[near, 0], T[near, 1], T[near, 2])
    d = np.linalg.norm(q - points[:, None], axis=-1)
    if normals is not None:
        tn = cross(T[near, 1] - T[near, 0], T[near, 2] - T[near, 0])
        tn /= np.maximum(np.linalg.norm(tn, axis=-1), 1e-300)[..., None]
        aligned = np.einsum("pki,pi->pk", tn, normals) >= min_cos
        aligned |= ~aligned.any(axis=1, keepdims=True)
        d = np.where(aligned, d, np.inf)
    best = np.argmin(d, axis=1)
    rows = np.arange(len(points))
    return q[rows, best], np.linalg.norm(q[rows, best] - points, axis=1), near[rows, best]


def closest_on_segments(points, a, b):
    """The closest point (..., 3) of each segment a-b to each point: points, a, b (..., 3) arrays
    that broadcast together, e.g. (k, 3) each for k pairs, or points (p, 1, 3) against segments
    (s, 3) for all pairs. A segment of length 0 is its point a."""
    ab = b - a
    t = np.einsum("...j,...j->...", points - a, ab) / np.maximum(np.einsum("...j,...j->...", ab, ab), 1e-300)
    return a + np.clip(t, 0.0, 1.0)[..., None] * ab


def _closest_on_triangle(p, a, b, c):
    """Closest point to p on triangle abc, all (..., 3) arrays that broadcast together (Ericson,
    Real-Time Collision Detection 5.1.5, by Voronoi region; degenerate triangles fall back to their
    edges). Computed component-major, (3, ...) contiguous: numpy's loops over (..., 3) arrays run
    three elements at a time, 1.5x slower."""
    shape = np.broadcast_shapes(p.shape, a.shape, b.shape, c.shape)
    p, a, b, c = (np.ascontiguousarray(np.moveaxis(np.broadcast_to(x, shape), -1, 0)) for x in (p, a, b, c))
    return np.ascontiguousarray(np.moveaxis(_closest_component_major(p, a, b, c), 0, -1))


def _dot(u, v):
    """Dot products of component-major (3, ...) arrays, summed as np.einsum sums three products
    ((0 + 2) + 1), so the distances keep the bits of the (..., 3) einsum this replaced."""
    return (u[0] * v[0] + u[2] * v[2]) + u[1] * v[1]


def _closest_component_major(p, a, b, c):
    """:func:`_closest_on_triangle` of component-major (3, ...) arrays of one shape."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + v * ab + w * ac  # interior
        # edges
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    on_ab, on_ac = (vc <= 0) & (d1 >= 0) & (d3 <= 0), (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    # later regions take precedence
    np.copyto(out, b + t_bc * (c - b), where=on_bc)
    np.copyto(out, a + t_ac * ac, where=on_ac)
    np.copyto(out, a + t_ab * ab, where=on_ab)
    np.copyto(out, c, where=(d6 >= 0) & (d5 <= d6))
    np.copyto(out, b, where=(d3 >= 0) & (d4 <= d3))
    np.copyto(out, a, where=(d1 <= 0) & (d2 <= 0))
    return out
