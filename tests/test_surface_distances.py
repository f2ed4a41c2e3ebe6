"""quality.surface_distances against brute force: exact, and with ``upper`` exact up to it and a
lower bound above it."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import point_triangle_distances, quad_surface_distances, surface_distances
from solver_lib.mesh.generation import ball_mesh


def _brute(points, vertices, triangles):
    T = vertices[triangles]
    p = np.repeat(points, len(T), axis=0)
    t = np.tile(T, (len(points), 1, 1))
    return point_triangle_distances(p, t[:, 0], t[:, 1], t[:, 2]).reshape(len(points), len(T)).min(axis=1)


@pytest.fixture(scope="module")
def sphere():
    mesh = ball_mesh(6)
    rng = np.random.default_rng(3)
    # points near the surface, deep inside and far outside
    points = np.concatenate([rng.normal(size=(150, 3)) * 0.05 + mesh.vertices[mesh.boundary_vertices][:150],
                             rng.uniform(-0.3, 0.3, size=(50, 3)), rng.uniform(-4, 4, size=(50, 3))])
    return mesh.vertices, mesh.boundary_faces, points


def test_exact_without_upper(sphere):
    V, F, P = sphere
    np.testing.assert_allclose(surface_distances(P, V, F), _brute(P, V, F), rtol=0, atol=1e-14)


@pytest.mark.parametrize("upper", [0.0, 0.02, 0.3, 10.0])
def test_upper_is_exact_below_and_a_lower_bound_above(sphere, upper):
    V, F, P = sphere
    exact = _brute(P, V, F)
    got = surface_distances(P, V, F, upper=upper)
    below = exact <= upper
    np.testing.assert_allclose(got[below], exact[below], rtol=0, atol=1e-14)
    assert np.all(got[~below] > upper)
    assert np.all(got[~below] <= exact[~below] + 1e-14)
    # the verdict of a comparison with any tolerance up to ``upper`` is the exact one
    assert np.array_equal(got > upper, exact > upper)


def test_quad_distances_take_upper(sphere):
    V, F, _ = sphere
    rng = np.random.default_rng(0)
    pts = np.concatenate([V, rng.uniform(-3, 3, size=(40, 3))])
    quads = rng.integers(0, len(pts), size=(60, 4))
    exact = quad_surface_distances(pts, quads, V, F)
    got = quad_surface_distances(pts, quads, V, F, upper=0.05)
    assert np.array_equal(got > 0.05, exact > 0.05)
    np.testing.assert_allclose(got[exact <= 0.05], exact[exact <= 0.05], rtol=0, atol=1e-14)


def test_upper_per_point(sphere):
    V, F, P = sphere
    exact = _brute(P, V, F)
    upper = np.random.default_rng(1).uniform(0, 2, size=len(P))
    got = surface_distances(P, V, F, upper=upper)
    assert np.array_equal(got > upper, exact > upper)
    below = exact <= upper
    np.testing.assert_allclose(got[below], exact[below], rtol=0, atol=1e-14)
