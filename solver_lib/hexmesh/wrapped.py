"""Links between copies of a grid point that a cut's transition identifies (used by :mod:`extract`).

Where a chart wraps around a singular curve, corners found on the two sides of its cut carry
different lattice points of the one chart; the transition ``u' = R u + t`` of a cut face near them
maps one key (chart, lattice point) to the other. A key alone does not name one grid point there:
the chart overlaps itself, so a lattice point's image is also held by another grid point of the
chart a cell or two away, and near the curve that one may be closer than the tolerance. A link is
therefore kept only where it closes a crack (:func:`closing_links`): copies left apart across a cut
each lie on boundary quads of the cells on their side, which the links make one quad.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.spatial import cKDTree

from ..mesh.topology import unique_integer_rows
from .quality import boundary_quads

__all__ = ["wrapped_pairs", "lift_by_key", "closing_links"]


def _row_ids(rows):
    """(k,) void view of float rows (-0.0 made 0.0), for sorting and looking rows up."""
    r = np.ascontiguousarray(rows + 0.0)
    return r.view(np.dtype((np.void, r.dtype.itemsize * r.shape[1]))).reshape(-1)


def lift_by_key(points, key_id, reach):
    """``(lifted (k, 4), gap)``: points (k, 3) lifted into one slab per key id (k,) int, the slabs
    ``gap`` apart, more than ``reach`` plus the points' span, so that a KD-tree of the lifted
    points pairs points within ``reach`` only when they share a key (their distances unchanged)."""
    span = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    gap = 4.0 * (span + reach + 1.0)
    return np.concatenate([points, (np.asarray(key_id) * gap)[:, None]], axis=1), gap


def wrapped_pairs(mesh, chart, face_R, face_t, points, keys, *, tol, face_reach):
    """(p, 2) links of corners to the nearest corner closer than ``tol`` whose key (chart, lattice
    point) is the image of theirs by the transition of a cut face within ``face_reach`` of them:
    ``key_j = (chart_b, R q_i + t)`` for a face from chart_i to chart_b (either orientation; a chart
    that wraps around a singular curve meets itself across its cut with R != I). Copies of a corner
    found at one place (same key, same point) link once, from the first of them."""
    none = np.zeros((0, 2), dtype=np.int64)
    ft = mesh.face_tets
    interior = ft[:, 1] >= 0
    ident = np.all(face_R == np.eye(3), axis=(1, 2)) & np.all(face_t == 0, axis=1)
    cut = np.flatnonzero(interior & ~ident)
    k = len(points)
    if len(cut) == 0 or k < 2 or tol <= 0 or face_reach <= 0:
        return none
    # the distinct transitions (chart_0, chart_1, R, t) of the cut faces
    trans = np.concatenate([chart[ft[cut]].astype(np.float64), face_R[cut].reshape(-1, 9), face_t[cut]], axis=1)
    trans, tid = np.unique(np.round(trans, 9), axis=0, return_inverse=True)
    tid = tid.reshape(-1)
    # one corner per (key, point): the copies of a grid point found at one place
    _, rep = np.unique(_row_ids(np.concatenate([keys, np.round(points / tol, 3)], axis=1)), return_index=True)
    sdm = cKDTree(points[rep]).sparse_distance_matrix(cKDTree(mesh.vertices[mesh.faces[cut]].mean(axis=1)),
                                                      face_reach, output_type="ndarray")
    code = np.unique(rep[sdm["i"]].astype(np.int64) * len(trans) + tid[sdm["j"]])
    ci, tr = code // len(trans), code % len(trans)
    c0, c1 = trans[tr, 0], trans[tr, 1]
    R, t = trans[tr, 2:11].reshape(-1, 3, 3), trans[tr, 11:]
    q = keys[ci, 1:]
    fw = keys[ci, 0] == c0  # u_1 = R u_0 + t
    bw = keys[ci, 0] == c1  # u_0 = R^T (u_1 - t)
    src = np.concatenate([ci[fw], ci[bw]])
    img = np.concatenate([np.concatenate([c1[fw, None], np.einsum("kij,kj->ki", R[fw], q[fw]) + t[fw]], axis=1),
                          np.concatenate([c0[bw, None], np.einsum("kji,kj->ki", R[bw], q[bw] - t[bw])], axis=1)])
    img = np.round(img, 6)
    moved = np.any(img != keys[src], axis=1)
    src, img = src[moved], img[moved]
    if len(src) == 0:
        return none
    # corners holding the image key within tol: points lifted into one slab per key
    kid = _row_ids(keys)
    uniq, key_id = np.unique(kid, return_inverse=True)
    pos = np.clip(np.searchsorted(uniq, _row_ids(img)), 0, len(uniq) - 1)
    held = uniq[pos] == _row_ids(img)
    src, pos = src[held], pos[held]
    if len(src) == 0:
        return none
    lifted, gap = lift_by_key(points, key_id.reshape(-1), tol)
    probe = np.concatenate([points[src], (pos * gap)[:, None]], axis=1)
    d, j = cKDTree(lifted).query(probe, distance_upper_bound=tol)
    hit = np.isfinite(d)
    return np.stack([src[hit], j[hit]], axis=1).astype(np.int64)


def closing_links(links, labels, cell_corners):
    """The rows of ``links`` (p, 2) (corner pairs) that close a crack: (p,) bool.

    ``labels`` (k,) are the corners' vertices without the links, ``cell_corners`` (c, 8) the corners
    of each cell (VTK order). A link between vertices a and b is kept when a boundary quad of the
    cells through a and one through b become one quad (the same four vertices, in opposite cyclic
    orders: the faces look at each other) once the kept links join their vertices: the two sides of
    a crack inside the domain. Links between grid points found whole (interior vertices, no
    boundary quad) or whose quads do not meet are dropped; dropping them can leave others
    unsupported, so this repeats until nothing changes."""
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    keep = np.ones(len(links), dtype=bool)
    if len(links) == 0:
        return keep
    labels = np.asarray(labels, dtype=np.int64)
    n = int(labels.max()) + 1
    bq, _, _ = boundary_quads(labels[cell_corners])
    ends = labels[links]
    keep &= ends[:, 0] != ends[:, 1]
    while keep.any():
        e = ends[keep]
        g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        joined = csgraph.connected_components(g, directed=False)[1]
        jq = joined[bq]
        q = np.sort(jq, axis=1)
        whole = np.all(q[:, 1:] != q[:, :-1], axis=1)  # a quad the links do not collapse
        _, group, count = unique_integer_rows(q, return_inverse=True, return_counts=True)
        group = group.reshape(-1)
        # the two sides of a crack face each other: the same quad in opposite cyclic orders
        first = np.argmin(jq, axis=1)
        r = np.arange(len(jq))
        turn = jq[r, (first + 1) % 4] < jq[r, (first + 3) % 4]
        ups = np.bincount(group, weights=turn, minlength=len(count))
        closed = whole & (ups[group] > 0) & (ups[group] < count[group])
        if not closed.any():
            keep[:] = False
            break
        # (closing group, vertex) of every vertex of a closed quad, as sorted codes
        member = np.unique(group[closed, None] * n + bq[closed])
        # a link holds when some group holds both its ends: try each group of its first end
        by_vertex = np.argsort(member % n, kind="stable")
        vs, gs = member[by_vertex] % n, member[by_vertex] // n
        lo, hi = np.searchsorted(vs, e[:, 0]), np.searchsorted(vs, e[:, 0], side="right")
        cnt = hi - lo
        rows = np.repeat(np.arange(len(e)), cnt)
        at = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
        code = gs[at] * n + e[rows, 1]
        hit = member[np.clip(np.searchsorted(member, code), 0, len(member) - 1)] == code
        held = np.zeros(len(e), dtype=bool)
        held[rows[hit]] = True
        if held.all():
            break
        idx = np.flatnonzero(keep)
        keep[idx[~held]] = False
    return keep
