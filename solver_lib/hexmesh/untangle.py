"""Local untangling of an extracted hex mesh by moving interior vertices.

Where the map squeezes tets (at junctions of singular curves) the extracted hexes can be inverted
although their connectivity is right. Each round moves interior vertices of low-quality hexes
towards the mean of their hex-edge neighbours (a few step lengths are tried), keeping a move only
if, over the hexes around the vertex, no more hexes end with min scaled Jacobian <= 0 and the
lowest min scaled Jacobian rises. Vertices on the domain surface never move (by default all
vertices on boundary quads; :func:`on_surface` tells the rims of skipped cells inside the domain
from the surface), and the moves of one round touch disjoint hexes, so the number of hexes with
SJ <= 0 never grows (:func:`untangle_hexes`). Surface vertices may slide along the surface
instead; given the surface, such a slide is refused where it takes one of the vertex's boundary
quads beyond the judge's tolerance (a vertex sliding off a rim onto a face: its quads' edges cut
across the rim), and so is the move of a free vertex of a boundary quad (one a little off the
surface: on HexMe s15u a fitted corner 0.008 h off it took its quads to 0.2 h).

The boundary hexes this leaves inverted (after ``fit_boundary``: hexes folded flat over a smooth
surface, squeezed at creases) need several vertices to move at once, some a little off the
surface: :func:`untangle_slab.untangle_hexes_slab` minimizes the foldover-free energy of the hexes
around them with the surface vertices kept within a slab of the surface thinner than the judge's
tolerance.
"""

import numpy as np

from scipy.spatial import cKDTree

from ..core.vectors import cross
from ..mesh.topology import unique_integer_rows
from .quality import (HEX_EDGES, HEX_FACES, boundary_quads, quad_samples, quad_surface_distances, scaled_jacobians,
                      surface_distances)

__all__ = ["untangle_hexes", "on_surface", "boundary_quad_vertices"]

_STEPS = (1.0, 0.5, 0.25)
def boundary_quad_vertices(hexes, n):
    """(n,) bool: the vertex lies on a quad of only one hex."""
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, inv, cnt = unique_integer_rows(np.sort(quads, axis=1), return_inverse=True, return_counts=True)
    on = np.zeros(n, dtype=bool)
    on[quads[cnt[inv.reshape(-1)] == 1].ravel()] = True
    return on


def on_surface(points, vertices, triangles, *, tol, candidates=16):
    """(p,) bool: each point lies within ``tol`` of one of the ``candidates`` triangles whose
    centroids are nearest to it (inside the triangle up to ``tol``).

    points : (p, 3); vertices : (n, 3) and triangles (t, 3) int of the surface.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0 or len(triangles) == 0:
        return np.zeros(len(points), dtype=bool)
    T = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles, dtype=np.int64)]  # (t, 3, 3)
    k = min(candidates, len(T))
    _, near = cKDTree(T.mean(axis=1)).query(points, k=k)
    near = near.reshape(len(points), k)
    a, b, c = T[near, 0], T[near, 1], T[near, 2]  # (p, k, 3)
    e1, e2, d = b - a, c - a, points[:, None, :] - a
    normal = cross(e1, e2)
    area2 = np.linalg.norm(normal, axis=-1)
    normal = normal / np.maximum(area2, 1e-300)[..., None]
    height = np.abs(np.einsum("pki,pki->pk", d, normal))
    # barycentric coordinates of the projection, scaled by edge lengths into distances
    w1 = np.einsum("pki,pki->pk", cross(d, e2), normal) / np.maximum(area2, 1e-300)
    w2 = np.einsum("pki,pki->pk", cross(e1, d), normal) / np.maximum(area2, 1e-300)
    slack = tol / np.maximum(np.linalg.norm(np.stack([e1, e2, c - b]), axis=-1).min(axis=0), 1e-300)
    inside = (w1 >= -slack) & (w2 >= -slack) & (1 - w1 - w2 >= -slack)
    return np.any(inside & (height <= tol) & (area2 > 0), axis=1)


def untangle_hexes(vertices, hexes, *, fixed=None, target=0.2, max_rounds=50, slide=None, project=None,
                   surface=None, tolerance=None):
    """Move interior vertices so that inverted hexes untangle, never adding a hex with SJ <= 0.

    Parameters
    ----------
    vertices : (n, 3) float
    hexes : (k, 8) int, VTK order
    fixed : optional (n,) bool, vertices that must stay (default: the vertices on boundary quads)
    target : float, vertices of hexes whose min scaled Jacobian is below this are moved
    max_rounds : int, cap on the rounds of simultaneous moves
    slide : optional (n,) bool, fixed vertices that may still move along the domain's surface: each
        trial position of theirs is put back on it by ``project`` ((p, 3) -> (p, 3) closest surface
        points), so they stay on the surface while they untangle the hexes around them
    surface, tolerance : optional (vertices (s, 3), triangles (t, 3)) of the domain's surface and a
        distance, together: a move of a sliding vertex, or of a free vertex on a boundary quad, is
        refused where it takes one of the vertex's boundary quads farther from the surface than
        both the tolerance and the quad was

    Returns
    -------
    (vertices (n, 3) new array, moved: int number of vertices moved, rounds: int)
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    n, k = len(V), len(hexes)
    if k == 0:
        return V, 0, 0
    fixed = boundary_quad_vertices(hexes, n) if fixed is None else np.asarray(fixed, dtype=bool)
    if fixed.shape != (n,):
        raise ValueError(f"fixed must have shape ({n},), got {fixed.shape}")
    slide = np.zeros(n, dtype=bool) if slide is None else np.asarray(slide, dtype=bool) & fixed
    if slide.any() and project is None:
        raise ValueError("slide needs project, the closest points on the surface")
    if (surface is None) != (tolerance is None):
        raise ValueError("surface and tolerance go together")
    # given the surface, the moves of the vertices on boundary quads (the slides, and the free
    # ones: corners a little off the surface, rims of skipped cells) keep those quads
    guarded = (slide | ~fixed) & boundary_quad_vertices(hexes, n)
    guard = _QuadGuard(hexes, guarded, surface, tolerance, V) if surface is not None and guarded.any() else None
    e = unique_integer_rows(np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1))
    degree = np.bincount(e.ravel(), minlength=n).astype(np.float64)
    hv = hexes.ravel()
    hh = np.repeat(np.arange(k), 8)
    corner = np.tile(np.arange(8), k)
    moved = np.zeros(n, dtype=bool)
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        low = hex_min < target
        cand = np.zeros(n, dtype=bool)
        cand[hexes[low].ravel()] = True
        cand &= ~fixed | slide
        pairs = np.flatnonzero(cand[hv])
        if pairs.size == 0:
            rounds -= 1
            break
        pv, ph, pc = hv[pairs], hh[pairs], corner[pairs]
        old_min = np.full(n, np.inf)
        np.minimum.at(old_min, pv, hex_min[ph])
        old_bad = np.bincount(pv, weights=hex_min[ph] <= 0, minlength=n)
        mean = np.zeros((n, 3))
        for c in range(3):
            mean[:, c] = (np.bincount(e[:, 0], weights=V[e[:, 1], c], minlength=n)
                          + np.bincount(e[:, 1], weights=V[e[:, 0], c], minlength=n))
        mean /= np.maximum(degree, 1)[:, None]
        best_gain = np.zeros(n)
        best_pos = V.copy()
        P0 = V[hexes[ph]]  # (p, 8, 3)
        flat = np.arange(8 * len(pairs)).reshape(-1, 8)
        for s in _STEPS:
            pos = V + s * (mean - V)
            sliding = np.flatnonzero(cand & slide)
            if sliding.size:
                pos[sliding] = project(pos[sliding])
            P = P0.copy()
            P[np.arange(len(pairs)), pc] = pos[pv]
            new = scaled_jacobians(P.reshape(-1, 3), flat).min(axis=1)
            new_min = np.full(n, np.inf)
            np.minimum.at(new_min, pv, new)
            new_bad = np.bincount(pv, weights=new <= 0, minlength=n)
            allowed = cand & (new_bad <= old_bad)
            # fewer hexes with SJ <= 0 first, then a higher lowest SJ
            with np.errstate(invalid="ignore"):
                gain = np.where(allowed, 4.0 * (old_bad - new_bad) + new_min - old_min, 0.0)
            watched = np.flatnonzero(cand & guarded) if guard is not None else sliding[:0]
            if watched.size:
                # the guard's distances only for the moves that would be taken (its test is per
                # vertex, and the costly part of a round)
                ask = watched[gain[watched] > best_gain[watched] + 1e-12]
                if ask.size:
                    gain[ask[~guard.keeps(V, ask, pos[ask])]] = 0.0
            better = gain > best_gain + 1e-12
            best_gain[better] = gain[better]
            best_pos[better] = pos[better]
        movers = np.flatnonzero(best_gain > 1e-9)
        if movers.size == 0:
            rounds -= 1
            break
        # one mover per hex: the best gain among the movers of each of its hexes
        rank = np.full(n, np.iinfo(np.int64).max)
        rank[movers[np.lexsort((movers, -best_gain[movers]))]] = np.arange(movers.size)
        hex_best = rank[hexes].min(axis=1)
        vertex_best = np.full(n, np.iinfo(np.int64).max)
        np.minimum.at(vertex_best, hv, hex_best[hh])
        chosen = movers[rank[movers] == vertex_best[movers]]
        V[chosen] = best_pos[chosen]
        moved[chosen] = True
        touched = np.unique(hh[np.isin(hv, chosen)])
        hex_min[touched] = scaled_jacobians(V, hexes[touched]).min(axis=1)
        if guard is not None:
            guard.update(V, chosen)
    return V, int(moved.sum()), rounds


class _QuadGuard:
    """The boundary quads of the guarded vertices (n,) bool and their distances from the surface,
    for :func:`untangle_hexes`'s ``surface`` test."""

    def __init__(self, hexes, guarded, surface, tolerance, V):
        bq = boundary_quads(hexes)[0]
        self.quads = bq[np.any(guarded[bq], axis=1)]
        self.surface, self.tolerance = (np.asarray(a) for a in surface), float(tolerance)
        self.sv, self.st = self.surface
        self.dist = quad_surface_distances(V, self.quads, self.sv, self.st)
        # (vertex, quad, corner) triples of the guarded corners
        corner = np.flatnonzero(guarded[self.quads.ravel()])
        self.qv, self.qq, self.qc = self.quads.ravel()[corner], corner // 4, corner % 4

    def keeps(self, V, ids, pos):
        """(len(ids),) bool: moving each vertex ids[i] alone to pos[i] keeps its quads' distances."""
        at = np.full(len(V), -1)
        at[ids] = np.arange(len(ids))
        rows = np.flatnonzero(at[self.qv] >= 0)
        if rows.size == 0:
            return np.ones(len(ids), dtype=bool)
        q = self.qq[rows]
        P = V[self.quads[q]]
        P[np.arange(len(rows)), self.qc[rows]] = pos[at[self.qv[rows]]]
        samples = quad_samples(P)
        d = surface_distances(samples.reshape(-1, 3), self.sv, self.st).reshape(len(rows), -1).max(axis=1)
        spoilt = d > np.maximum(self.tolerance, self.dist[q])
        out = np.ones(len(ids), dtype=bool)
        out[at[self.qv[rows][spoilt]]] = False
        return out

    def update(self, V, moved):
        touched = np.flatnonzero(np.isin(self.quads, moved).any(axis=1))
        if touched.size:
            self.dist[touched] = quad_surface_distances(V, self.quads[touched], self.sv, self.st)
