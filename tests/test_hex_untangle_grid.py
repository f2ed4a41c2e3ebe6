"""untangle_hexes_slab on a grid of cubes filling a box, with hexes inverted inside it and at its
surface: the inverted hexes untangle, their count never grows, every boundary quad stays within
the judge's tolerance of the surface and the volume stays."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import boundary_quads, hex_volumes, quad_surface_distances, scaled_jacobians
from solver_lib.hexmesh.untangle_slab import untangle_hexes_slab

_N = 4  # cubes per side; h = 1


def _box_surface(n):
    """The box [0, n]^3 as 12 triangles, outward."""
    v = np.array([[x, y, z] for x in (0.0, n) for y in (0.0, n) for z in (0.0, n)])
    t = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, t


def _grid(n):
    g = np.arange(n + 1, dtype=float)
    vertices = np.array([[x, y, z] for z in g for y in g for x in g])
    at = lambda i, j, k: i + (n + 1) * (j + (n + 1) * k)  # noqa: E731
    hexes = np.array([[at(i, j, k), at(i + 1, j, k), at(i + 1, j + 1, k), at(i, j + 1, k),
                       at(i, j, k + 1), at(i + 1, j, k + 1), at(i + 1, j + 1, k + 1), at(i, j + 1, k + 1)]
                      for k in range(n) for j in range(n) for i in range(n)])
    return vertices, hexes, at


def _tangled():
    vertices, hexes, at = _grid(_N)
    V = vertices.copy()
    V[at(2, 2, 2)] += [0.9, 0.8, 0.0]  # an interior vertex pushed across its neighbours' hexes
    V[at(1, 2, 0)] += [0.0, 1.2, 0.0]  # a surface vertex slid along the bottom past its neighbour
    V[at(0, 1, 2)] += [0.0, 0.0, 1.15]  # and one on the side
    return V, hexes


def test_the_constructed_mesh_is_tangled():
    V, hexes = _tangled()
    assert np.count_nonzero(scaled_jacobians(V, hexes).min(axis=1) <= 0) >= 4


@pytest.mark.parametrize("slacks", [(0.05, 0.03, 0.015), (0.08, 0.05, 0.03, 0.015)])
def test_the_grid_untangles_on_the_surface(slacks):
    V, hexes = _tangled()
    sv, st = _box_surface(_N)
    out, before, after = untangle_hexes_slab(V, hexes, hex_size=1.0, surface=(sv, st), slacks=slacks)
    hmin = scaled_jacobians(out, hexes).min(axis=1)
    assert before == np.count_nonzero(scaled_jacobians(V, hexes).min(axis=1) <= 0)
    assert after == np.count_nonzero(hmin <= 0) == 0
    quads = boundary_quads(hexes)[0]
    assert quad_surface_distances(out, quads, sv, st).max() <= 0.1
    assert hex_volumes(out, hexes).sum() >= (1 - 0.002) * _N ** 3 * (1 - 1e-9)


def test_the_count_never_grows_and_quads_stay_when_nothing_can_move():
    V, hexes = _tangled()
    sv, st = _box_surface(_N)
    # a slab of zero: the surface vertices are held to their closest points; the count may stay,
    # never grow, and no quad leaves the surface
    out, before, after = untangle_hexes_slab(V, hexes, hex_size=1.0, surface=(sv, st), slacks=(0.0,), iterations=3,
                                             rounds=1)
    assert after <= before
    assert after == np.count_nonzero(scaled_jacobians(out, hexes).min(axis=1) <= 0)
    quads = boundary_quads(hexes)[0]
    assert quad_surface_distances(out, quads, sv, st).max() <= 0.1


@pytest.mark.parametrize("depth", [0.15, 0.3])
def test_a_corner_pushed_in_beside_the_tangle_comes_back_to_the_surface(depth):
    V, hexes, at = _grid(_N)
    sv, st = _box_surface(_N)
    V[at(1, 2, 0)] += [0.0, 1.2, 0.0]  # a surface vertex slid along the bottom past its neighbour
    V[at(2, 1, 0)] += [0.0, 0.0, depth]  # a corner next to it pushed into the box: its 4 quads off
    quads = boundary_quads(hexes)[0]
    assert np.count_nonzero(quad_surface_distances(V, quads, sv, st) > 0.1) == 4
    out, before, after = untangle_hexes_slab(V, hexes, hex_size=1.0, surface=(sv, st))
    assert before == 2 and after == np.count_nonzero(scaled_jacobians(out, hexes).min(axis=1) <= 0) == 0
    # the penalty on the quads within 0.5 h brings them back within the judge's tolerance
    assert quad_surface_distances(out, quads, sv, st).max() <= 0.1
    assert hex_volumes(out, hexes).sum() >= (1 - 0.002) * hex_volumes(V, hexes).sum()  # the shrink bound
