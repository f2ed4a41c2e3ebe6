"""Closest points on triangles (hexmesh.closest): the component-major computation against the
(..., 3) formulation it replaced (bit for bit) and against an independent reference."""

import numpy as np
import pytest

from solver_lib.hexmesh.closest import _closest_on_triangle, closest_points_on_triangles


def _closest_by_rows(p, a, b, c):
    """Ericson's closest point on (..., 3) arrays, einsum dot products: the earlier layout."""
    ab, ac, ap = b - a, c - a, p - a

    def dot(u, v):
        return np.einsum("...i,...i->...", u, v)

    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + v[..., None] * ab + w[..., None] * ac
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    on_ab, on_ac = (vc <= 0) & (d1 >= 0) & (d3 <= 0), (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    out = np.where(on_bc[..., None], b + t_bc[..., None] * (c - b), out)
    out = np.where(on_ac[..., None], a + t_ac[..., None] * ac, out)
    out = np.where(on_ab[..., None], a + t_ab[..., None] * ab, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, out)
    return np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, out)


def _cases(rng):
    for kind in range(5):
        m = 300
        p = rng.standard_normal((m, 3)) * [1e-3, 1.0, 1e3][kind % 3]
        a, b, c = (rng.standard_normal((m, 3)) for _ in range(3))
        if kind == 1:
            b = a.copy()  # an edge of length 0
        if kind == 2:
            c = a + 2 * (b - a)  # collinear corners
        if kind == 3:
            b, c = a.copy(), a.copy()  # a point
        if kind == 4:  # points against k triangles each, broadcast as the callers do
            T = rng.standard_normal((40, 3, 3))[rng.integers(0, 40, (m, 6))]
            p, a, b, c = np.broadcast_to(p[:, None], (m, 6, 3)), T[:, :, 0], T[:, :, 1], T[:, :, 2]
        yield p, a, b, c


def test_component_major_closest_points_are_the_row_layouts_bit_for_bit():
    rng = np.random.default_rng(0)
    for p, a, b, c in _cases(rng):
        got = _closest_on_triangle(p, a, b, c)
        assert got.flags.c_contiguous and np.array_equal(got, _closest_by_rows(p, a, b, c))


def _reference(p, a, b, c):
    """The nearest of the projection (when inside), the three edges' closest points, per point."""
    out = []
    for x, u, v, w in zip(p, a, b, c):
        options = []
        for s, t in ((u, v), (v, w), (w, u)):
            e = t - s
            options.append(s + np.clip((x - s) @ e / max(e @ e, 1e-300), 0, 1) * e)
        n = np.cross(v - u, w - u)
        if n @ n > 0:
            q = x - ((x - u) @ n) / (n @ n) * n
            inside = all(np.cross(t - s, q - s) @ n >= 0 for s, t in ((u, v), (v, w), (w, u)))
            if inside:
                options.append(q)
        out.append(min(options, key=lambda q: np.linalg.norm(q - x)))
    return np.array(out)


def test_closest_points_agree_with_a_reference():
    rng = np.random.default_rng(1)
    p, a, b, c = (rng.standard_normal((400, 3)) for _ in range(4))
    got, ref = _closest_on_triangle(p, a, b, c), _reference(p, a, b, c)
    assert np.allclose(np.linalg.norm(got - p, axis=1), np.linalg.norm(ref - p, axis=1), rtol=1e-12, atol=1e-12)


def test_closest_points_on_a_surface():
    # a unit square of two triangles: points above it land on it, points beside it on its rim
    V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    T = np.array([[0, 1, 2], [0, 2, 3]])
    points = np.array([[0.25, 0.5, 2.0], [2.0, 0.5, -1.0], [-1.0, -1.0, 0.0]])
    q, d, _ = closest_points_on_triangles(points, V, T)
    assert np.allclose(q, [[0.25, 0.5, 0], [1, 0.5, 0], [0, 0, 0]])
    assert np.allclose(d, [2.0, np.sqrt(2.0), np.sqrt(2.0)])
