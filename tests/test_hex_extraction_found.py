"""Extraction: a corner whose walk left the domain (or a flat tet stopped it) joins the copy of its
grid point (same chart, same lattice point) that another cell's walk found in the domain, up to
``found_point_merge`` h away (:func:`extract._corner_vertices`, :func:`extract._nearest_found`)."""

import numpy as np

from solver_lib.hexmesh.extract import _corner_vertices, _nearest_found


def _reference_nearest_found(points, keys, outside, found_tol):
    """Brute force: each outside point and the nearest inside point with its key within found_tol."""
    out = []
    for i in np.flatnonzero(outside):
        same = np.flatnonzero(~outside & np.all(keys == keys[i], axis=1))
        if len(same) == 0:
            continue
        d = np.linalg.norm(points[same] - points[i], axis=1)
        j = np.argmin(d)
        if d[j] <= found_tol:
            out.append((i, same[j]))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def test_nearest_found_agrees_with_brute_force():
    rng = np.random.default_rng(3)
    k = 400
    points = rng.uniform(0, 10, size=(k, 3))
    keys = np.concatenate([rng.integers(0, 2, size=(k, 1)), rng.integers(0, 3, size=(k, 3))], axis=1).astype(float)
    outside = rng.random(k) < 0.3
    _, key_id = np.unique(keys, axis=0, return_inverse=True)
    span = float(np.ptp(points, axis=0).max())
    for found_tol in (0.5, 2.0, 6.0):
        lifted = np.concatenate([points, (key_id.reshape(-1) * 4.0 * (span + found_tol + 1.0))[:, None]], axis=1)
        fast = _nearest_found(lifted, outside, found_tol)
        ref = _reference_nearest_found(points, keys, outside, found_tol)
        assert len(ref) > 0
        # the same outside points get a link, to a point at the same (least) distance
        assert np.array_equal(np.sort(fast[:, 0]), np.sort(ref[:, 0]))
        f = fast[np.argsort(fast[:, 0])]
        r = ref[np.argsort(ref[:, 0])]
        assert np.allclose(np.linalg.norm(points[f[:, 0]] - points[f[:, 1]], axis=1),
                           np.linalg.norm(points[r[:, 0]] - points[r[:, 1]], axis=1))
        assert np.all(keys[f[:, 0]] == keys[f[:, 1]]) and not outside[f[:, 1]].any()


def test_an_extrapolated_corner_joins_the_found_copy_of_its_grid_point():
    h = 1.0
    p = np.array([[0.0, 0.0, 0.0],   # cell 0, in the domain, lattice point A
                  [2.5, 0.0, 0.0],   # cell 1, extrapolated, A: 2.5 h from its found copy (next to squashed tets)
                  [0.0, 4.0, 0.0],   # cell 2, extrapolated, A: beyond found_point_merge
                  [2.4, 0.0, 0.0],   # cell 1 again, in the domain, lattice point B: its own grid point
                  [10.0, 0.0, 0.0],  # cell 3, extrapolated, C: no copy in the domain
                  [10.0, 2.0, 0.0]])  # cell 4, in the domain, D: near C, another lattice point
    outside = np.array([False, True, True, False, True, False])
    keys = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0], [0, 2, 0, 0], [0, 3, 0, 0]], float)
    cells = np.array([0, 1, 2, 1, 3, 4])
    kw = dict(tol=1e-9, outside_tol=0.35 * h, same_point_tol=1.0 * h)
    lab = _corner_vertices(p, outside, keys, cells, found_tol=3.0 * h, **kw)
    assert lab[0] == lab[1] and lab[2] != lab[0] and lab[3] != lab[1] and lab[4] != lab[5]
    assert len(np.unique(lab)) == 5
    # without it (found_tol 0: the old rule) the extrapolated copy stays apart
    old = _corner_vertices(p, outside, keys, cells, found_tol=0.0, **kw)
    assert len(np.unique(old)) == 6


def test_the_found_copy_never_joins_two_corners_of_one_cell():
    p = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.1, 0.0]])
    outside = np.array([False, True, False])
    # cell 0 has the found copy of A and (extrapolated) A again: two corners of one cell, kept apart
    keys = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0]], float)
    cells = np.array([0, 0, 1])
    lab = _corner_vertices(p, outside, keys, cells, tol=1e-9, outside_tol=0.35, same_point_tol=1.0, found_tol=3.0)
    assert lab[0] != lab[1]


def test_a_blocked_corner_joins_its_found_copy_farther_than_an_extrapolated_one():
    # a corner a flat tet stopped lands 4 h from its found copy (extrapolated through squashed tets);
    # an extrapolated corner beyond the surface as far off stays apart
    p = np.array([[0.0, 0.0, 0.0],   # cell 0, found in the domain, lattice point A
                  [4.0, 0.0, 0.0],   # cell 1, blocked, A
                  [0.0, 0.0, 5.0],   # cell 2, found, B
                  [0.0, 4.0, 5.0],   # cell 3, beyond the surface, B
                  [7.0, 0.0, 0.0]])  # cell 4, blocked, A: beyond blocked_tol
    outside = np.array([False, True, False, True, True])
    blocked = np.array([False, True, False, False, True])
    keys = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]], float)
    cells = np.arange(5)
    kw = dict(tol=1e-9, outside_tol=0.35, same_point_tol=1.0, found_tol=3.0)
    lab = _corner_vertices(p, outside, keys, cells, blocked=blocked, blocked_tol=6.0, **kw)
    assert lab[0] == lab[1] and lab[2] != lab[3] and lab[4] != lab[0]
    old = _corner_vertices(p, outside, keys, cells, **kw)
    assert len(np.unique(old)) == 5
