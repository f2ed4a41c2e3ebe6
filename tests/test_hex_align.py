"""The singular vertices' alignment (hexmesh.align): its moves keep every tet, and measuring only the
tets that can change gives the bits of measuring all of them."""

import numpy as np
import pytest

from solver_lib.hexmesh.align import align_singular_vertices
from solver_lib.mesh.generation import ball_mesh


def _volumes(p, tets):
    q = p[tets]
    return np.einsum("ij,ij->i", np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), q[:, 3] - q[:, 0]) / 6.0


def _reference(vertices, tets, edges, axes, movable, *, iterations=20, step=0.5, min_volume_ratio=0.2):
    """The alignment measuring every tet's volume at every check."""
    v = np.array(vertices, dtype=np.float64)
    vol0 = _volumes(v, tets)
    n = len(v)
    for _ in range(iterations):
        target, count = np.zeros((n, 3)), np.zeros(n)
        for me, other in ((0, 1), (1, 0)):
            i, j = edges[:, me], edges[:, other]
            d = v[i] - v[j]
            np.add.at(target, i, v[j] + np.einsum("e,ei->ei", np.einsum("ei,ei->e", d, axes), axes))
            np.add.at(count, i, 1.0)
        moving = (count > 0) & movable
        if not moving.any():
            break
        new = v.copy()
        new[moving] += step * (target[moving] / count[moving, None] - v[moving])
        for _ in range(10):
            bad_tets = _volumes(new, tets) < min_volume_ratio * vol0
            if not bad_tets.any():
                break
            bad = np.zeros(n, dtype=bool)
            bad[tets[bad_tets].ravel()] = True
            new[bad & moving] = v[bad & moving]
        else:
            new = v
        if np.allclose(new, v):
            break
        v = new
    return v


@pytest.fixture(scope="module")
def ball():
    return ball_mesh(10)


@pytest.mark.parametrize("count, ratio", [(30, 0.2), (120, 0.2), (120, 0.9), (300, 0.99)])
def test_alignment_is_the_all_tets_reference_bit_for_bit(ball, count, ratio):
    rng = np.random.default_rng(count)
    edges = ball.edges[rng.choice(len(ball.edges), count, replace=False)]
    axes = rng.standard_normal((count, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    movable = ~ball.boundary_vertices
    moved = align_singular_vertices(ball.vertices, ball.tets, edges, axes, movable, min_volume_ratio=ratio)
    reference = _reference(ball.vertices, ball.tets, edges, axes, movable, min_volume_ratio=ratio)
    assert np.array_equal(moved, reference)
    assert np.array_equal(moved[~movable], ball.vertices[~movable])  # the domain is unchanged
    assert np.all(_volumes(moved, ball.tets) >= ratio * _volumes(ball.vertices, ball.tets))
    if ratio == 0.2:
        assert np.any(moved != ball.vertices)  # the case moves something
