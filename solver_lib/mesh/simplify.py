"""Simplify a triangle surface within a distance tolerance, before fTetWild sees it.

fTetWild's time follows its input triangles (its own envelope-checked simplification and every
envelope test of its optimization), while the tet mesh it makes depends only on the target edge
length. :func:`simplify_surface` removes vertices by half-edge collapses (a vertex moves onto a
neighbour, so every remaining vertex is an input vertex), many at once per round, all vectorized:

1. each free vertex proposes its cheapest collapse (quadric error, then edge length) that keeps the
   surface a manifold (link condition), flips no triangle, keeps triangles well shaped and makes
   no edge longer than ``max_edge``;
2. proposals minimal within two rings are applied together (their stars are disjoint), then, in
   up to :data:`LUBY_PASSES` passes, those minimal among the rest two rings away from them;
3. a proposal is applied only when the new triangles' samples are within ``tolerance`` of the
   input surface, and every sample of the input surface that the removed triangles stood for is
   within ``tolerance`` of the new ones (each input sample keeps a "witness" triangle of the
   current surface within ``tolerance`` of it).

So the result is within ``tolerance`` of the input both ways at the samples. Vertices on boundary
or non-manifold edges never move.
"""

import time

import numpy as np

from .surface_distance import SAMPLE_BARYCENTRIC, barycentric_grid, distance_to_surface, pair_distances

__all__ = ["simplify_surface", "SimplifiedSurface"]

#: Largest angle a triangle's normal may turn in one collapse (radians).
MAX_NORMAL_TURN = np.radians(40.0)
#: A new triangle's quality 4 sqrt(3) area / sum of squared edges (1 = equilateral) must reach
#: this, or at least the quality of the triangle it replaces.
MIN_QUALITY = 0.15
#: A new triangle is checked against the input surface at a barycentric grid with spacing about
#: this fraction of the tolerance, but at most MAX_SAMPLE_RESOLUTION steps per edge.
SAMPLE_SPACING = 1.0
MAX_SAMPLE_RESOLUTION = 6
#: Samples are checked against this fraction of the tolerance, so that the surface between the
#: samples stays within the tolerance too (measured with dense samples, tests).
CHECK_MARGIN = 0.85
#: Selection passes per round (each adds the proposals two rings away from those already chosen).
LUBY_PASSES = 3
#: Rounds without any applied collapse after which the simplification stops.
MAX_IDLE_ROUNDS = 3


class SimplifiedSurface:
    """Result of :func:`simplify_surface`.

    Attributes
    ----------
    vertices : (n', 3) float64, a subset of the input vertices
    triangles : (t', 3) int64
    rounds : int, rounds of parallel collapses
    seconds : float
    max_distance_to_input : float, largest checked distance of the result's samples to the input
    max_distance_from_input : float, largest distance of the input's samples to the result
    """

    def __init__(self, vertices, triangles, rounds, seconds, to_input, from_input):
        self.vertices, self.triangles = vertices, triangles
        self.rounds, self.seconds = rounds, seconds
        self.max_distance_to_input, self.max_distance_from_input = to_input, from_input


def _quadrics(vertices, triangles):
    """Area-weighted plane quadrics (n, 4, 4) summed at each vertex, and the area (n,) per vertex."""
    p = vertices[triangles]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    double_area = np.linalg.norm(normal, axis=1)
    unit = normal / np.maximum(double_area, 1e-300)[:, None]
    plane = np.concatenate([unit, -np.einsum("ij,ij->i", unit, p[:, 0])[:, None]], 1)
    q = 0.5 * double_area[:, None, None] * plane[:, :, None] * plane[:, None, :]
    quadric = np.zeros((len(vertices), 4, 4))
    area = np.zeros(len(vertices))
    for j in range(3):
        np.add.at(quadric, triangles[:, j], q)
        np.add.at(area, triangles[:, j], 0.5 * double_area / 3.0)
    return quadric, area


def _quality(a, b, c):
    double_area = np.linalg.norm(np.cross(b - a, c - a), axis=-1)
    squares = (np.einsum("...i,...i->...", b - a, b - a) + np.einsum("...i,...i->...", c - b, c - b)
               + np.einsum("...i,...i->...", a - c, a - c))
    return 2.0 * np.sqrt(3.0) * double_area / np.maximum(squares, 1e-300)


def _locked_vertices(triangles, n):
    """Vertices on an edge that does not have exactly two triangles."""
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges[:, 0] * n + edges[:, 1], return_counts=True)
    bad = unique[counts != 2]
    locked = np.zeros(n, dtype=bool)
    locked[bad // n] = True
    locked[bad % n] = True
    return locked


def _ring_min(indptr, indices, values, alive):
    """min(values[v], values of v's neighbours) per vertex (CSR adjacency)."""
    out = values.copy()
    nonempty = np.diff(indptr) > 0
    if len(indices):
        mins = np.minimum.reduceat(values[indices], indptr[:-1][nonempty])
        out[nonempty] = np.minimum(out[nonempty], mins)
    out[~alive] = values[~alive]
    return out


def _independent_minima(rnd, a, valid, ranks, alive):
    """Valid proposals (vertex a[i], rank ranks[i]) two rings apart, chosen as in Luby's algorithm:
    the minima within two rings, then again among those not within two rings of a chosen one."""
    indptr, indices = rnd.adjacency.indptr, rnd.adjacency.indices
    n = len(alive)
    big = np.iinfo(np.int64).max
    chosen = np.zeros(len(a), dtype=bool)
    open_ = valid.copy()
    for _ in range(LUBY_PASSES):
        rank = np.full(n, big)
        rank[a[open_]] = ranks[open_]
        ring = _ring_min(indptr, indices, _ring_min(indptr, indices, rank, alive), alive)
        new = open_ & (rank[a] == ring[a])
        if not np.any(new):
            break
        chosen |= new
        # block everything within two rings of a chosen vertex
        mark = np.zeros(n, dtype=np.int64)
        mark[a[chosen]] = 1
        for _ in range(2):
            mark = mark + (rnd.adjacency @ mark > 0)
        open_ &= ~chosen & (mark[a] == 0)
    return chosen


class _Round:
    """Connectivity of the current surface: edges, adjacency and vertex stars."""

    def __init__(self, triangles, n):
        from scipy.sparse import coo_matrix

        self.n = n
        heads = triangles.reshape(-1)
        tails = triangles[:, [1, 2, 0]].reshape(-1)
        adjacency = coo_matrix((np.ones(2 * len(heads)), (np.r_[heads, tails], np.r_[tails, heads])),
                               shape=(n, n)).tocsr()
        adjacency.sum_duplicates()
        adjacency.data[:] = 1.0
        self.adjacency = adjacency
        self.valence = np.diff(adjacency.indptr)
        # vertex stars: corners sorted by vertex
        order = np.argsort(heads, kind="stable")
        self.corner_triangle, self.corner_position = order // 3, order % 3
        self.star_ptr = np.r_[0, np.cumsum(np.bincount(heads, minlength=n))]

    def common_neighbours(self, a, b):
        """Number of common neighbours of each vertex pair (a[i], b[i])."""
        adj = self.adjacency
        rows_a = adj[a]
        rows_b = adj[b]
        return np.asarray(rows_a.multiply(rows_b).sum(axis=1)).ravel()


def _stars(rnd, triangles, a, b):
    """Rows (candidate, triangle of star(a)): candidate index, triangle, the other two corners, and
    whether the triangle contains b (it disappears)."""
    size = rnd.star_ptr[a + 1] - rnd.star_ptr[a]
    cand = np.repeat(np.arange(len(a)), size)
    start = np.repeat(rnd.star_ptr[a], size)
    offset = np.arange(len(cand)) - np.repeat(np.cumsum(size) - size, size)
    corner = start + offset
    tri = rnd.corner_triangle[corner]
    pos = rnd.corner_position[corner]
    u = triangles[tri, (pos + 1) % 3]
    w = triangles[tri, (pos + 2) % 3]
    removed = (u == b[cand]) | (w == b[cand])
    return cand, tri, pos, u, w, removed


def _all_per_candidate(flags, cand, n_cand):
    bad = np.zeros(n_cand, dtype=bool)
    np.logical_or.at(bad, cand, ~flags)
    return ~bad


def _max_per_candidate(values, cand, n_cand):
    out = np.zeros(n_cand)
    np.maximum.at(out, cand, values)
    return out


def simplify_surface(vertices, triangles, *, tolerance, max_edge, max_rounds=500, k_nearest=4):
    """Simplify a triangle surface so that it stays within ``tolerance`` of the input.

    Parameters
    ----------
    vertices : (n, 3) float
    triangles : (t, 3) int, 0-based, without repeated vertices in a triangle
    tolerance : float
        Largest distance (absolute, in the vertices' units) allowed between the result and the
        input, checked both ways at sample points.
    max_edge : float
        No collapse makes an edge longer than this (absolute).
    max_rounds : int
        At most this many rounds of parallel collapses.
    k_nearest : int
        Input triangles (nearest by centroid) that each new sample is measured against.

    Returns
    -------
    SimplifiedSurface
    """
    from scipy.spatial import cKDTree

    t0 = time.perf_counter()
    tolerance, max_edge = float(tolerance), float(max_edge)
    if not tolerance > 0 or not max_edge > 0:
        raise ValueError(f"tolerance and max_edge must be positive, got {tolerance} and {max_edge}")
    checked = CHECK_MARGIN * tolerance
    points = np.asarray(vertices, dtype=np.float64)
    triangles = np.array(triangles, dtype=np.int64)
    n = len(points)
    input_triangles = triangles.copy()
    input_tree = cKDTree(points[triangles].mean(1))
    quadric, area = _quadrics(points, triangles)
    locked = _locked_vertices(triangles, n)
    # input samples: every vertex once (witnessed by one of its triangles), then the triangles' inner points
    inner = SAMPLE_BARYCENTRIC[np.all(SAMPLE_BARYCENTRIC < 1, axis=1)]
    corner_of = np.full(n, -1)
    corner_of[triangles.reshape(-1)] = np.repeat(np.arange(len(triangles)), 3)
    has = np.flatnonzero(corner_of >= 0)
    samples = np.concatenate([points[has], np.einsum("sk,tkd->tsd", inner, points[triangles]).reshape(-1, 3)])
    witness = np.concatenate([corner_of[has], np.repeat(np.arange(len(triangles)), len(inner))])
    witness_distance = np.zeros(len(samples))
    sample_columns = np.ascontiguousarray(samples.T)
    triangle_distance = np.zeros(len(triangles))  # checked distance of each triangle to the input
    failed = np.zeros(0, dtype=np.int64)  # keys a * n + b of collapses refused for good
    cos_turn = np.cos(MAX_NORMAL_TURN)
    rounds = idle = 0
    while rounds < max_rounds and idle < MAX_IDLE_ROUNDS:
        rounds += 1
        rnd = _Round(triangles, n)
        alive = rnd.valence > 0
        # 1. each free vertex's cheapest collapse that keeps a manifold
        adj = rnd.adjacency.tocoo()
        a, b = adj.row.astype(np.int64), adj.col.astype(np.int64)
        ok = ~locked[a]
        a, b = a[ok], b[ok]
        if len(failed):
            keep = ~np.isin(a * n + b, failed)
            a, b = a[keep], b[keep]
        if len(a) == 0:
            break
        pb = np.concatenate([points[b], np.ones((len(b), 1))], 1)
        q = quadric[a] + quadric[b]
        cost = np.einsum("ci,cij,cj->c", pb, q, pb) / np.maximum(area[a] + area[b], 1e-300)
        length2 = np.einsum("ij,ij->i", points[a] - points[b], points[a] - points[b])
        cost = np.maximum(cost, 0.0) + 1e-3 * tolerance ** 2 * length2 / max_edge ** 2
        order = np.lexsort((cost, a))
        a, b, cost = a[order], b[order], cost[order]
        first = np.r_[True, a[1:] != a[:-1]]
        a, b, cost = a[first], b[first], cost[first]
        # cheap checks: link condition, valences, flips, shapes, edge lengths
        cand, tri, pos, u, w, removed = _stars(rnd, triangles, a, b)
        n_removed = np.bincount(cand, weights=removed, minlength=len(a))
        valid = (rnd.common_neighbours(a, b) == 2) & (n_removed == 2)
        opposite = np.where(removed, np.where(u == b[cand], w, u), -1)
        valid &= _all_per_candidate(~removed | (rnd.valence[np.maximum(opposite, 0)] >= 4), cand, len(a))
        pa, pbb, pu, pw = points[a[cand]], points[b[cand]], points[u], points[w]
        old_normal = np.cross(pu - pa, pw - pa)
        new_normal = np.cross(pu - pbb, pw - pbb)
        cos = np.einsum("ij,ij->i", old_normal, new_normal) / np.maximum(
            np.linalg.norm(old_normal, axis=1) * np.linalg.norm(new_normal, axis=1), 1e-300)
        quality = _quality(pbb, pu, pw)
        shaped = (quality >= MIN_QUALITY) | (quality >= _quality(pa, pu, pw))
        short = np.maximum(np.linalg.norm(pu - pbb, axis=1), np.linalg.norm(pw - pbb, axis=1)) <= max_edge
        valid &= _all_per_candidate(removed | ((cos >= cos_turn) & shaped & short), cand, len(a))
        failed = np.union1d(failed, a[~valid] * n + b[~valid])
        # 2. apply together the valid proposals minimal within two rings
        by_cost = np.argsort(cost, kind="stable")
        ranks = np.empty(len(a), dtype=np.int64)
        ranks[by_cost] = np.arange(len(a))
        chosen = _independent_minima(rnd, a, valid, ranks, alive)
        if not np.any(chosen):
            idle += 1
            continue
        index = np.full(len(a), -1)
        index[chosen] = np.arange(np.count_nonzero(chosen))
        a, b = a[chosen], b[chosen]
        rows = chosen[cand]
        cand, tri, pos, u, w, removed = index[cand[rows]], tri[rows], pos[rows], u[rows], w[rows], removed[rows]
        # 3. distances: first the input's samples that the star's triangles stood for, against the fan
        new = ~removed
        fan_cand, fan_tri = cand[new], tri[new]
        corners = np.stack([points[b[fan_cand]], points[u[new]], points[w[new]]], 1)  # (f, 3, 3)
        star_of = np.full(len(triangles), -1)
        star_of[tri] = cand
        owner = star_of[witness]
        moved = np.flatnonzero(owner >= 0)
        fan_size = np.bincount(fan_cand, minlength=len(a))
        fan_order = np.argsort(fan_cand, kind="stable")
        slot_start = np.r_[0, np.cumsum(fan_size)[:-1]]
        c = owner[moved]
        # every (moved sample, triangle of its candidate's fan) pair, sample by sample
        sample_width = fan_size[c]
        pair_sample = np.repeat(np.arange(len(moved)), sample_width)
        pair_start = np.cumsum(sample_width) - sample_width
        pair_row = fan_order[np.repeat(slot_start[c] - pair_start, sample_width) + np.arange(len(pair_sample))]
        d = pair_distances(sample_columns, *(np.ascontiguousarray(corners[:, j].T) for j in range(3)),
                           p_index=moved[pair_sample], t_index=pair_row)
        # each sample's nearest fan triangle (the first of equals, in fan order) is its new witness
        best_distance = np.minimum.reduceat(d, pair_start) if len(d) else np.zeros(0)
        first = np.flatnonzero(d == best_distance[pair_sample])
        first = first[np.r_[True, pair_sample[first[1:]] != pair_sample[first[:-1]]]]
        best_row = pair_row[first]  # fan row of each moved sample's new witness
        near = _max_per_candidate(best_distance, c, len(a)) <= checked
        # then the new triangles of those candidates, sampled, against the input surface
        fan_distance = np.zeros(len(fan_tri))
        longest = np.max(np.linalg.norm(corners - corners[:, [1, 2, 0]], axis=2), axis=1)
        resolution = np.clip(np.ceil(longest / (SAMPLE_SPACING * tolerance)), 2, MAX_SAMPLE_RESOLUTION).astype(int)
        for r in np.unique(resolution):
            pick = np.flatnonzero((resolution == r) & near[fan_cand])
            if len(pick) == 0:
                continue
            grid = barycentric_grid(r)
            pts = np.einsum("sk,fkd->fsd", grid, corners[pick]).reshape(-1, 3)
            d, _ = distance_to_surface(pts, points, input_triangles, k=k_nearest,
                                       tree=input_tree)
            fan_distance[pick] = d.reshape(len(pick), -1).max(1)
        accepted = near & (_max_per_candidate(fan_distance, fan_cand, len(a)) <= checked)
        failed = np.union1d(failed, a[~accepted] * n + b[~accepted])
        if not np.any(accepted):
            idle += 1
            continue
        idle = 0
        # apply: move a onto b in the kept star triangles, drop the two that contained the edge
        take = accepted[c]
        witness[moved[take]] = fan_tri[best_row[take]]
        witness_distance[moved[take]] = best_distance[take]
        keep_rows = accepted[fan_cand]
        triangles[fan_tri[keep_rows], pos[new][keep_rows]] = b[fan_cand[keep_rows]]
        triangle_distance[fan_tri[keep_rows]] = fan_distance[keep_rows]
        dead = np.zeros(len(triangles), dtype=bool)
        dead[tri[removed & accepted[cand]]] = True
        quadric[b[accepted]] += quadric[a[accepted]]
        area[b[accepted]] += area[a[accepted]]
        renumber = np.cumsum(~dead) - 1
        triangles, triangle_distance = triangles[~dead], triangle_distance[~dead]
        witness = renumber[witness]
    used, compact = np.unique(triangles, return_inverse=True)
    return SimplifiedSurface(points[used], compact.reshape(-1, 3), rounds, time.perf_counter() - t0,
                             float(triangle_distance.max(initial=0.0)), float(witness_distance.max(initial=0.0)))

