"""Cells the extraction lost, put back where their corners are known.

A cell skipped inside the domain whose six neighbours were extracted leaves a closed cavity of
six quads (:func:`fill_cavities`). A cell is also lost when a corner's walk is stopped by a flat
or flipped tet and no other cell's walk found that grid point (:func:`extract.extract_hexes`,
"walk through a flipped tet"); at the boundary this leaves a notch about h deep whose quads face
into the domain. Its other seven
corners are vertices of the mesh; where the notch's quads are the neighbours' faces of the cell,
each quad that holds three of the known corners names the missing one as its fourth vertex. When
they all name the same vertex (one that is not a known corner), the cell is put back, in its own
corner order, if its scaled Jacobian is positive at every corner and no quad of it then belongs to
more than two hexes (:func:`fill_lost_cells`).
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ..mesh.topology import unique_integer_rows
from .quality import HEX_FACES, boundary_quads, scaled_jacobians

__all__ = ["fill_cavities", "fill_lost_cells"]


def fill_lost_cells(vertices, hexes, lost):
    """(c, 8) hexes, VTK order, that fill the notches of lost cells.

    vertices (n, 3); hexes (k, 8) VTK order, the extracted cells; lost (l, 8) int, the vertex of
    each lost cell's corner in the same order, -1 where that corner has no vertex. Only cells with
    exactly one corner missing are filled.
    """
    V = np.asarray(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    lost = np.asarray(lost, dtype=np.int64).reshape(-1, 8)
    none = np.zeros((0, 8), dtype=np.int64)
    one_missing = np.count_nonzero(lost < 0, axis=1) == 1
    lost = lost[one_missing]
    if len(lost) == 0 or len(hexes) == 0:
        return none
    n = len(V)
    bq = boundary_quads(hexes)[0]
    if len(bq) == 0:
        return none
    known = lost >= 0
    rows = np.repeat(np.arange(len(lost)), 8)[known.ravel()]
    cell_v = sp.csr_matrix((np.ones(len(rows)), (rows, lost[known])), shape=(len(lost), n))
    quad_v = sp.csr_matrix((np.ones(4 * len(bq)), (np.repeat(np.arange(len(bq)), 4), bq.ravel())),
                           shape=(len(bq), n))
    shared = (cell_v @ quad_v.T).tocoo()  # known corners of cell l in quad q
    pick = shared.data == 3
    cell, quad = shared.row[pick], shared.col[pick]
    if len(cell) == 0:
        return none
    # the fourth vertex of each such quad: the one that is not a known corner of its cell
    qv = bq[quad]  # (p, 4)
    member = np.any(qv[:, :, None] == lost[cell][:, None, :], axis=2)
    fourth = qv[np.arange(len(qv)), np.argmin(member, axis=1)]
    # every quad of a cell must name the same vertex
    lo = np.full(len(lost), np.iinfo(np.int64).max)
    hi = np.full(len(lost), -1)
    np.minimum.at(lo, cell, fourth)
    np.maximum.at(hi, cell, fourth)
    agreed = (hi >= 0) & (lo == hi)
    cells = lost[agreed].copy()
    cells[cells < 0] = hi[agreed]
    if len(cells) == 0:
        return none
    # a vertex once only, a positive scaled Jacobian at every corner, and no cell twice
    s = np.sort(cells, axis=1)
    ok = ~np.any(s[:, 1:] == s[:, :-1], axis=1) & (scaled_jacobians(V, cells).min(axis=1) > 0)
    cells = cells[ok]
    _, first = unique_integer_rows(np.sort(cells, axis=1), return_index=True)
    cells = cells[np.sort(first)]
    existing = np.sort(hexes, axis=1)
    both = np.concatenate([existing, np.sort(cells, axis=1)])
    _, inverse, count = unique_integer_rows(both, return_inverse=True, return_counts=True)
    cells = cells[count[inverse.reshape(-1)][len(hexes):] == 1]  # not a cell already there
    if len(cells) == 0:
        return none
    # no quad in more than two hexes: drop the cells whose quads would be
    quads = np.sort(np.concatenate([hexes, cells])[:, HEX_FACES].reshape(-1, 4), axis=1)
    _, inverse, count = unique_integer_rows(quads, return_inverse=True, return_counts=True)
    crowded = (count[inverse.reshape(-1)] > 2).reshape(-1, 6).any(axis=1)[len(hexes):]
    return cells[~crowded]


def fill_cavities(vertices, hexes):
    """(c, 8) hexes that fill the cavities of exactly one missing cell, VTK order.

    A cell skipped next to a flipped tet whose six neighbours were all extracted leaves a cavity:
    six boundary quads, each of another hex, that close up like a cube's surface (8 vertices, 12
    edges of two quads each, three quads at each vertex) and face into it. The cell is theirs: its
    bottom is one of the quads (whose outward normal points into the cavity, i.e. up into the new
    hex), and each bottom corner's top corner is its one cavity-edge neighbour off that quad. Only
    cells whose scaled Jacobian is positive at every corner are returned (a lone hex's own
    surface, which faces out, gives an inverted one and is never filled)."""
    bq, owner, non_manifold = boundary_quads(hexes)
    if len(bq) < 6 or non_manifold:
        return np.zeros((0, 8), dtype=np.int64)
    n = len(vertices)
    # boundary edges, and the two boundary quads of each
    e = np.sort(bq[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), axis=1)
    key = e[:, 0] * n + e[:, 1]
    uniq, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    owner_q = np.repeat(np.arange(len(bq)), 4)
    order = np.argsort(inv, kind="stable")
    pairs_ok = cnt == 2
    first = np.searchsorted(inv[order], np.arange(len(uniq)))
    a = owner_q[order[first[pairs_ok]]]
    b = owner_q[order[first[pairs_ok] + 1]]
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(bq), len(bq)))
    comp = csgraph.connected_components(graph, directed=False)[1]
    size = np.bincount(comp)
    # a cube's surface: 6 quads, 8 vertices, each edge in two of them, each quad of its own hex
    vert_keys = unique_integer_rows(np.stack([np.repeat(comp, 4), bq.ravel()], axis=1))
    nverts = np.bincount(vert_keys[:, 0], minlength=len(size))
    edge_comp = comp[owner_q]
    bad_edge = np.zeros(len(size), dtype=bool)
    bad_edge[edge_comp[~pairs_ok[inv]]] = True
    hex_keys = unique_integer_rows(np.stack([comp, owner], axis=1))
    nhex = np.bincount(hex_keys[:, 0], minlength=len(size))
    cube = (size == 6) & (nverts == 8) & ~bad_edge & (nhex == 6)
    if not cube.any():
        return np.zeros((0, 8), dtype=np.int64)
    cubes = np.flatnonzero(cube)
    qs = np.flatnonzero(cube[comp])
    qs = qs[np.argsort(comp[qs], kind="stable")].reshape(-1, 6)  # the six quads of each cavity
    bottom = bq[qs[:, 0]]  # (c, 4)
    # every cavity edge (both directions) tagged by its cavity
    ce = bq[qs.reshape(-1)][:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2)
    cid = np.repeat(np.arange(len(cubes)), 24)
    d = np.concatenate([ce, ce[:, ::-1]])
    did = np.concatenate([cid, cid])
    in_bottom = lambda c, v: np.any(bottom[c] == v[:, None], axis=1)  # noqa: E731
    up = in_bottom(did, d[:, 0]) & ~in_bottom(did, d[:, 1])
    d, did = d[up], did[up]
    top_of = unique_integer_rows(np.stack([did, d[:, 0], d[:, 1]], axis=1))  # (cavity, bottom corner, top)
    if len(top_of) != 4 * len(cubes):
        return np.zeros((0, 8), dtype=np.int64)
    # the top corner of each bottom corner, in the bottom's order
    look = top_of[:, 0] * n + top_of[:, 1]
    o = np.argsort(look)
    pos = o[np.searchsorted(look[o], (np.arange(len(cubes))[:, None] * n + bottom).ravel())]
    top = top_of[pos, 2].reshape(-1, 4)
    cells = np.concatenate([bottom, top], axis=1).astype(np.int64)
    ok = scaled_jacobians(vertices, cells).min(axis=1) > 0
    return cells[ok]
