"""Folded pairs of boundary quads joined: fins and cracks of the extracted hex mesh closed.

Where two copies of one grid point are not joined at extraction (copies extrapolated beyond the
surface from different tets where a singular curve meets it, or found either side of a cut),
the hex mesh has two boundary quads folded onto each other about an edge they share: a fin (they
share three corners and their fourth corners are the two copies) or the bottom of a crack (they
share an edge and their other corners lie pairwise together). Once the boundary fit has moved the
copies onto the surface they lie 0.1-1.5 h apart; :func:`zip_folded_quads` makes each such pair
one vertex, so the two quads become one interior face. A join is kept only where no hex then has
a corner twice, no quad belongs to more than two hexes and no hex that was not inverted inverts;
the joins repeat for a few rounds (closing a crack's bottom folds its next pair).
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..core.vectors import cross
from ..mesh.topology import unique_integer_rows
from .quality import HEX_FACES, boundary_quads, quad_normals, scaled_jacobians

__all__ = ["zip_folded_quads", "split_pinched_vertices", "drop_stacked_hexes"]


def _folded_pairs(V, hexes, tol, max_cos):
    """(p, 2) vertex pairs to join: for two boundary quads [a, b, c, d] and [b, a, x, y] sharing
    the edge a-b whose normals are opposite (cosine below ``max_cos``), d with x and c with y
    where they lie within ``tol`` (equal vertices are not pairs)."""
    bq = boundary_quads(hexes)[0]
    if len(bq) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    n = len(V)
    qn = quad_normals(V[bq])
    # each quad's four directed edges (a, b) with the two corners after them (c, d)
    k = np.arange(4)
    a, b = bq[:, k], bq[:, (k + 1) % 4]
    c, d = bq[:, (k + 2) % 4], bq[:, (k + 3) % 4]
    q = np.repeat(np.arange(len(bq)), 4)
    a, b, c, d = a.ravel(), b.ravel(), c.ravel(), d.ravel()
    key = a * n + b
    rev = b * n + a
    order = np.argsort(key)
    pos = np.searchsorted(key[order], rev)
    pos = np.minimum(pos, len(key) - 1)
    hit = key[order[pos]] == rev
    i = np.flatnonzero(hit)
    j = order[pos[i]]
    keep = i < j  # each pair of quads once
    i, j = i[keep], j[keep]
    folded = np.einsum("ij,ij->i", qn[q[i]], qn[q[j]]) < max_cos
    i, j = i[folded], j[folded]
    # quad i is [a, b, c, d], quad j is [b, a, x, y]: d lies on x, c on y
    x, y = c[j], d[j]
    pairs = np.concatenate([np.stack([d[i], x], axis=1), np.stack([c[i], y], axis=1)])
    same = pairs[:, 0] == pairs[:, 1]
    close = np.linalg.norm(V[pairs[:, 0]] - V[pairs[:, 1]], axis=1) <= tol
    pairs = pairs[~same & close]
    return unique_integer_rows(np.sort(pairs, axis=1))


def zip_folded_quads(vertices, hexes, *, hex_size, reach=1.6, max_cos=-0.5, rounds=3):
    """Join the copies of grid points where boundary quads fold onto each other (module docstring).

    vertices (n, 3), hexes (k, 8) VTK order, hex_size h; copies farther apart than ``reach`` h
    stay apart. Returns (vertices (m, 3), hexes (k, 8) renumbered, joined pairs int, kept (m,) int
    the old index of each vertex): a joined pair's vertex lies at the mean of the two, and
    vertices no hex uses any more are dropped.
    """
    V = np.array(vertices, dtype=np.float64)
    H = np.asarray(hexes, dtype=np.int64).copy()
    n = len(V)
    joined = 0
    hex_min0 = scaled_jacobians(V, H).min(axis=1) if len(H) else np.zeros(0)
    for _ in range(rounds):
        pairs = _folded_pairs(V, H, reach * hex_size, max_cos)
        if len(pairs) == 0:
            break
        # two copies in one hex are distinct corners of it: never joined
        in_hex = sp.csr_matrix((np.ones(H.size), (np.repeat(np.arange(len(H)), 8), H.ravel())), shape=(len(H), n))
        both = np.asarray((in_hex[:, pairs[:, 0]].multiply(in_hex[:, pairs[:, 1]])).sum(axis=0)).ravel() > 0
        pairs = pairs[~both]
        # a vertex in one pair only (chains are ambiguous)
        count = np.bincount(pairs.ravel(), minlength=n)
        pairs = pairs[(count[pairs] == 1).all(axis=1)]
        if len(pairs) == 0:
            break
        to = np.arange(n)
        to[pairs[:, 1]] = pairs[:, 0]
        newV = V.copy()
        newV[pairs[:, 0]] = 0.5 * (V[pairs[:, 0]] + V[pairs[:, 1]])
        newH = to[H]
        # undo the joins whose hexes get a corner twice, whose quads get a third hex, or whose
        # hexes invert
        s = np.sort(newH, axis=1)
        bad_hex = np.any(s[:, 1:] == s[:, :-1], axis=1)
        quads = np.sort(newH[:, HEX_FACES].reshape(-1, 4), axis=1)
        _, inverse, qcount = unique_integer_rows(quads, return_inverse=True, return_counts=True)
        bad_hex |= (qcount[inverse.reshape(-1)] > 2).reshape(-1, 6).any(axis=1)
        sj = np.where(bad_hex, -1.0, scaled_jacobians(newV, np.where(bad_hex[:, None], H, newH)).min(axis=1))
        bad_hex |= (sj <= 0) & (hex_min0 > 0)
        touched = np.zeros(n, dtype=bool)
        touched[pairs.ravel()] = True
        changed = np.any(touched[H], axis=1)
        bad_v = np.zeros(n, dtype=bool)
        bad_v[H[bad_hex & changed].ravel()] = True
        ok = ~(bad_v[pairs[:, 0]] | bad_v[pairs[:, 1]])
        pairs = pairs[ok]
        if len(pairs) == 0:
            break
        to = np.arange(n)
        to[pairs[:, 1]] = pairs[:, 0]
        V[pairs[:, 0]] = 0.5 * (V[pairs[:, 0]] + V[pairs[:, 1]])
        H = to[H]
        joined += len(pairs)
    if joined == 0:
        return V, H, 0, np.arange(n)
    used = np.unique(H)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[H], joined, used


def split_pinched_vertices(vertices, hexes, at):
    """Give each fan of hexes at a pinched vertex its own copy of it: where the hexes around a
    vertex of ``at`` (n,) bool fall into several groups joined through the quads at the vertex
    (fans touching at the vertex only), every group but the first gets a new vertex there (at the
    same point), so the untangling can move the fans apart. No quad changes its hexes.

    vertices (n, 3), hexes (k, 8). Returns (vertices (m, 3), hexes (k, 8), the old index (m,) int
    of each vertex, the vertices (m,) bool split or added)."""
    V = np.asarray(vertices, dtype=np.float64)
    H = np.asarray(hexes, dtype=np.int64).copy()
    n = len(V)
    asked = np.asarray(at, dtype=bool)
    # nodes of one graph: (vertex, hex) for every asked vertex of every hex, sorted by vertex then
    # hex, then (vertex, quad) for every quad of the hexes at the asked vertices; a hex's node joins
    # the nodes of its quads at that vertex, so each component is one fan of one vertex
    hex_of, corner = np.nonzero(asked[H])
    pair_vertex, hex_of = unique_integer_rows(np.stack([H[hex_of, corner], hex_of], axis=1)).T
    if len(hex_of) == 0:
        return V.copy(), H, np.arange(n), np.zeros(n, dtype=bool)
    pair_faces = np.sort(H[hex_of][:, HEX_FACES], axis=2)  # (p, 6, 4)
    has = np.any(pair_faces == pair_vertex[:, None, None], axis=2)  # (p, 6)
    pair_row, face_col = np.nonzero(has)
    quad_keys = np.concatenate([pair_vertex[pair_row, None], pair_faces[pair_row, face_col]], axis=1)
    _, quad_node = unique_integer_rows(quad_keys, return_inverse=True)
    p = len(hex_of)
    graph = sp.coo_matrix((np.ones(len(pair_row)), (pair_row, p + quad_node.reshape(-1))),
                          shape=(p + quad_node.max() + 1,) * 2)
    # the fans (every component holds a (vertex, hex) node) are numbered in the order of their first
    # node: by vertex, then smallest hex; each vertex's first fan keeps it
    count, label = connected_components(graph, directed=False)
    label = label[:p]
    fan_vertex = np.zeros(count, dtype=np.int64)
    fan_vertex[label] = pair_vertex
    is_new = np.ones(count, dtype=bool)
    is_new[np.unique(fan_vertex, return_index=True)[1]] = False
    new_index = np.full(count, -1, dtype=np.int64)
    new_index[is_new] = n + np.arange(int(is_new.sum()))
    moved = new_index[label] >= 0
    rows, cols = np.nonzero(H[hex_of[moved]] == pair_vertex[moved, None])
    H[hex_of[moved][rows], cols] = new_index[label[moved]][rows]
    source = np.concatenate([np.arange(n), fan_vertex[is_new]])
    split = np.zeros(len(source), dtype=bool)
    split[n:] = True
    split[source[n:]] = True
    return V[source], H, source, split


def drop_stacked_hexes(vertices, hexes):
    """Where a quad has three hexes, two of them lie on one side of it (overlapping, a mesh no
    vertex move makes valid): the one of those two with more boundary quads (a cap the other
    covers) is dropped. HexMe n08u: one such quad at the apex, its mesh valid without the cap.

    vertices (n, 3), hexes (k, 8). Returns (vertices (m, 3), hexes (k', 8) renumbered, dropped
    hexes int, kept (m,) int the old index of each vertex: vertices no hex uses any more go)."""
    V = np.asarray(vertices, dtype=np.float64)
    H = np.asarray(hexes, dtype=np.int64)
    n = len(V)
    quads = np.sort(H[:, HEX_FACES].reshape(-1, 4), axis=1)
    _, inverse, count = unique_integer_rows(quads, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    crowded = np.flatnonzero(count == 3)
    if len(crowded) == 0:
        return V.copy(), H.copy(), 0, np.arange(n)
    open_faces = (count[inverse] == 1).reshape(-1, 6).sum(axis=1)
    drop = np.zeros(len(H), dtype=bool)
    for f in crowded:
        rows = np.flatnonzero(inverse == f)
        hx = rows // 6
        if drop[hx].any():
            continue
        P = V[H[hx[0]][HEX_FACES[rows[0] % 6]]]
        normal = cross(P[2] - P[0], P[3] - P[1])
        side = np.sign((V[H[hx]].mean(axis=1) - P.mean(axis=0)) @ normal)
        for s in (-1.0, 1.0):
            same = hx[side == s]
            if len(same) == 2:
                drop[same[np.argmax(open_faces[same])]] = True
    H = H[~drop]
    used = np.unique(H)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[H], int(drop.sum()), used
