"""fins.split_pinched_vertices and the untangle stage's split (untangle_slab.split_pinches): two hexes
that share one vertex only, each wanting it elsewhere, untangle once each has its own copy."""

import numpy as np

from solver_lib.hexmesh.fins import split_pinched_vertices
from solver_lib.hexmesh.quality import boundary_quads, scaled_jacobians
from solver_lib.hexmesh.untangle_slab import split_pinches, untangle_hexes_slab

CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
BOX_TRIANGLES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                          [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


def _pinched():
    """Hex A, the unit cube, and hex B, whose other corners lie on the cube [0.5, 1.5]^3, sharing
    A's corner (1, 1, 1) as B's first corner (B inverted there: it belongs at (0.5, 0.5, 0.5)); the
    surface: both cubes' boxes (A's corner on it, so it may leave it by the slab only)."""
    b = CUBE + 0.5
    vertices = np.concatenate([CUBE, b[1:]])
    hexes = np.array([np.arange(8), np.r_[6, np.arange(8, 15)]])
    surface = (np.concatenate([CUBE, b]), np.concatenate([BOX_TRIANGLES, BOX_TRIANGLES + 8]))
    return vertices, hexes, surface


def test_a_pinched_vertex_gets_a_copy_per_fan_and_no_quad_changes_its_hexes():
    vertices, hexes, _ = _pinched()
    V, H, source, split = split_pinched_vertices(vertices, hexes, np.ones(len(vertices), dtype=bool))
    assert len(V) == len(vertices) + 1 and source[-1] == 6 and np.array_equal(V[-1], vertices[6])
    assert H[0, 6] == 6 and H[1, 0] == len(vertices)  # A keeps the vertex, B has the copy
    assert np.flatnonzero(split).tolist() == [6, len(vertices)]
    assert len(boundary_quads(H)[0]) == len(boundary_quads(hexes)[0]) == 12
    # a vertex of one fan, or not asked for, stays
    same = split_pinched_vertices(vertices, hexes, np.arange(len(vertices)) != 6)
    assert len(same[0]) == len(vertices) and not same[3].any()


def test_the_slab_solve_untangles_the_pinched_hexes_only_once_split():
    vertices, hexes, surface = _pinched()
    assert scaled_jacobians(vertices, hexes).min(axis=1).tolist()[1] <= 0
    _, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=surface)
    assert before == after == 1  # the shared corner may leave A's corner by the slab only
    V, H, _, split = split_pinched_vertices(vertices, hexes, np.ones(len(vertices), dtype=bool))
    out, before, after = untangle_hexes_slab(V, H, hex_size=1.0, surface=surface, only=split)
    assert before == 1 and after == 0
    assert np.allclose(out[6], vertices[6], atol=0.08)  # A's corner stays (within the slab)


def test_the_split_is_kept_where_fewer_hexes_are_inverted():
    vertices, hexes, surface = _pinched()
    V, H, source, after = split_pinches(vertices, hexes, hex_size=1.0, surface=surface, inverted=1)
    assert after == 0 and len(V) == len(vertices) + 1 and np.array_equal(source, np.r_[np.arange(len(vertices)), 6])
    assert H[1, 0] == len(vertices) and scaled_jacobians(V, H).min() > 0
    # nothing to gain (no hex inverted at a pinched vertex): the inputs come back
    good = np.concatenate([CUBE, CUBE[1:] + 1.0])
    V, H, source, after = split_pinches(good, hexes, hex_size=1.0, surface=surface, inverted=0)
    assert after == 0 and V is good and H is hexes and np.array_equal(source, np.arange(len(good)))


def _split_one_vertex_at_a_time(vertices, hexes, at):
    """The reference of split_pinched_vertices: each asked vertex in turn, its hexes grouped by the
    quads at it (the first group, by smallest hex, keeps the vertex)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from solver_lib.hexmesh.quality import HEX_FACES

    H = np.array(hexes, dtype=np.int64)
    source = list(range(len(vertices)))
    for v in np.flatnonzero(at):
        around = np.flatnonzero(np.any(H == v, axis=1))
        if len(around) < 2:
            continue
        faces = np.sort(H[around][:, HEX_FACES], axis=2)
        has = np.any(faces == v, axis=2)
        rows = np.repeat(np.arange(len(around)), 6)[has.ravel()]
        key = np.unique(faces[has], axis=0, return_inverse=True)[1].reshape(-1)
        g = sp.coo_matrix((np.ones(len(rows)), (rows, key)), shape=(len(around), key.max() + 1)).tocsr()
        count, label = connected_components(g @ g.T, directed=False)
        for c in range(1, count):
            hx = around[label == c]
            H[hx] = np.where(H[hx] == v, len(source), H[hx])
            source.append(int(v))
    return H, np.array(source)


def test_the_split_of_all_vertices_at_once_is_the_one_vertex_at_a_time_split():
    # random subsets of a 5^3 grid's cells (fans touching at corners and along edges), vertices
    # renumbered at random, so fans and their first hexes are in no particular order
    g = np.arange(6)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3).astype(float)
    c = np.stack(np.meshgrid(g[:-1], g[:-1], g[:-1], indexing="ij"), axis=-1).reshape(-1, 3)
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    cells = ((c[:, None, :] + corners[None]) * [36, 6, 1]).sum(axis=2)
    rng = np.random.default_rng(3)
    split_any = 0
    for share in (0.3, 0.5, 0.7):
        relabel = rng.permutation(len(grid))
        hexes = relabel[cells[rng.random(len(cells)) < share]]
        hexes = hexes[rng.permutation(len(hexes))]
        vertices = np.empty_like(grid)
        vertices[relabel] = grid
        at = rng.random(len(grid)) < 0.8
        V, H, source, split = split_pinched_vertices(vertices, hexes, at)
        H_ref, source_ref = _split_one_vertex_at_a_time(vertices, hexes, at)
        assert np.array_equal(H, H_ref) and np.array_equal(source, source_ref)
        assert np.array_equal(V, vertices[source_ref])
        assert np.array_equal(split[len(vertices):], np.ones(len(V) - len(vertices), dtype=bool))
        split_any += len(V) - len(vertices)
    assert split_any > 20  # the cases split many vertices
