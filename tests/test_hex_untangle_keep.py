"""The slab untangling's penalty on boundary quads leaving the surface (untangle_slab._KeepPenalty, the
``keep`` of untangle_slab._slab_solve): zero while the judge's samples of the quads lie within its
start, the distance's square beyond it, and a gradient that matches central finite differences
(L-BFGS-B relies on it)."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import quad_samples, surface_distances
from solver_lib.hexmesh.untangle_slab import _KeepPenalty

#: the box [0, 2] x [0, 1] x [0, 1] as 12 triangles (outward normals)
_BOX_V = np.array([[x, y, z] for x in (0.0, 2.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
_BOX_T = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
_START, _TOL = 0.07, 0.1


def _quads(heights, rng):
    """Two quads over the top face (z = 1) and one beside the x = 2 face, their corners ``heights``
    (three floats, or one for all) out of the surface plus noise, and one vertex that is no
    quad's: (vertices (13, 3), quads (3, 4))."""
    a, b, c = np.broadcast_to(heights, (3,))
    top = [[0.3, 0.2, a], [0.8, 0.2, a], [0.8, 0.7, a], [0.3, 0.7, a], [1.2, 0.3, b], [1.7, 0.3, b], [1.7, 0.8, b],
           [1.2, 0.8, b]]
    V = [[x, y, 1.0 + t] for x, y, t in top]
    V += [[2.0 + c, y, z] for y, z in [(0.2, 0.2), (0.7, 0.2), (0.7, 0.7), (0.2, 0.7)]]
    V = np.array(V + [[1.0, 0.5, 0.5]])
    V[:12] += rng.uniform(-0.02, 0.02, (12, 3))
    return V, np.array([[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])


def _sample_distances(V, quads, free=None):
    """The distances of the samples the penalty takes: the edge midpoints and centres, and the
    corners at the ``free`` vertices."""
    use = np.ones((len(quads), 9), dtype=bool)
    use[:, [0, 2, 8, 6]] = False if free is None else free[quads]
    return surface_distances(quad_samples(V[quads])[use], _BOX_V, _BOX_T)


def test_nothing_to_pay_within_the_start():
    V, quads = _quads(0.03, np.random.default_rng(0))
    assert _sample_distances(V, quads).max() < _START
    p = _KeepPenalty(quads, _BOX_V, _BOX_T, len(V), start=_START, tolerance=_TOL)
    E, G = p(V, p.candidates(V))
    assert E == 0.0 and not G.any()


_FREE = np.zeros(13, dtype=bool)
_FREE[[1, 2, 9]] = True  # some corners pay too


@pytest.mark.parametrize("free", [None, _FREE])
def test_the_penalty_is_the_square_beyond_the_start(free):
    V, quads = _quads(0.12, np.random.default_rng(1))
    d = _sample_distances(V, quads, free)
    assert d.min() > _START and len(d) == 15 + (0 if free is None else 3)
    p = _KeepPenalty(quads, _BOX_V, _BOX_T, len(V), start=_START, tolerance=_TOL, free=free, weight=10.0)
    E, _ = p(V, p.candidates(V))
    assert E == pytest.approx(10.0 / (_TOL - _START) ** 2 * np.sum((d - _START) ** 2), rel=1e-12)


@pytest.mark.parametrize("seed, free", [(2, None), (3, None), (4, _FREE), (5, _FREE)])
def test_the_gradient_matches_finite_differences(seed, free):
    rng = np.random.default_rng(seed)
    V, quads = _quads([0.05, 0.09, 0.12], rng)  # samples on both sides of the start
    d = _sample_distances(V, quads, free)
    assert (d > _START).any() and (d < _START).any()
    p = _KeepPenalty(quads, _BOX_V, _BOX_T, len(V), start=_START, tolerance=_TOL, free=free)
    cand = p.candidates(V)
    E, G = p(V, cand)
    assert E > 0
    step = 1e-6
    fd = np.zeros_like(V)
    for i in range(len(V)):
        for j in range(3):
            Wp, Wm = V.copy(), V.copy()
            Wp[i, j] += step
            Wm[i, j] -= step
            fd[i, j] = (p(Wp, cand)[0] - p(Wm, cand)[0]) / (2 * step)
    assert np.abs(G - fd).max() <= 1e-5 * np.abs(fd).max()
    assert not G[12].any()  # the vertex of no quad
    # and the penalty falls along its negative gradient
    assert p(V - 1e-4 * G / np.abs(G).max(), cand)[0] < E


def test_a_start_beyond_the_tolerance_is_refused():
    V, quads = _quads(0.0, np.random.default_rng(5))
    with pytest.raises(ValueError, match="start"):
        _KeepPenalty(quads, _BOX_V, _BOX_T, len(V), start=0.1, tolerance=0.1)
