"""Near-miss boundary quads onto the surface by a linear programme over their corners.

A quad a little off the surface (0.1-0.5 h: an edge or the middle across a crease or a rim) can
come within the judge's tolerance when its corners move off the surface by a little, so that the
quad straddles it. The least-squares pull (:func:`boundary_fit.pull_quads_to_surface`) asks every
sample to go onto the surface and averages the quads' wishes at shared corners; here the corners
of all the near-miss quads move at once, to bring the farthest sample of each quad around them
within ``target`` h, with the smallest total move. Each round linearizes the samples' signed
distances (the plane of each sample's closest triangle) and solves

    minimize   sum_q e_q + lam * sum |d|        over corner moves d, excesses e >= 0
    subject to |s_j + n_j . (sum_k w_jk d_k)| <= target + e_q   for each sample j of each quad q,
               |d| <= step (per coordinate)

(HiGHS, :func:`scipy.optimize.linprog`); a round's moves are undone around hexes whose minimum
scaled Jacobian they take below ``keep_quality`` and below its value before, and the round is
dropped when it leaves more quads beyond the tolerance, or a farther one, than before.
"""

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix, hstack, vstack

from ..core.vectors import cross
from .closest import closest_points_on_triangles
from .quality import (BOUNDARY_TOLERANCE, boundary_quads, quad_samples, quad_surface_distances, scaled_jacobians)

__all__ = ["lp_pull_quads"]

#: bilinear weights (9, 4) of the judge's samples in a quad's corners
_W = quad_samples(np.eye(4)[None])[0]


def _signed_offsets(samples, sv, st):
    """(s,) signed distance along the closest triangle's outward normal, and the normals (s, 3)."""
    closest, _, tri = closest_points_on_triangles(samples, sv, st)
    T = sv[st[tri]]
    n = cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    return np.einsum("ij,ij->i", samples - closest, n), n


def lp_pull_quads(vertices, hexes, mesh, *, hex_size, target=0.08, reach=0.5, step=0.06, rounds=6, lam=0.05,
                  tolerance=BOUNDARY_TOLERANCE, keep_quality=0.2, max_vertices=3000):
    """Move the corners of boundary quads between ``tolerance`` and ``reach`` h off the surface so
    that the quads around them come within ``target`` h (module docstring: the programme).

    Only corners of those quads move, and none of a quad farther than ``reach`` h (a hole's rim);
    every boundary quad at a moving corner is constrained. ``step``: the largest move per round
    and coordinate, in h; ``lam``: the weight of the total move against the quads' excesses.
    vertices (n, 3), hexes (k, 8) VTK order, mesh the domain (tetmesh.TetMesh), hex_size h.
    Returns (vertices (n, 3) new array, moved vertices int).
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    n, h = len(V), float(hex_size)
    if len(hexes) == 0:
        return V, 0
    sv, st = mesh.vertices, mesh.boundary_faces
    bq = boundary_quads(hexes)[0]
    dist = quad_surface_distances(V, bq, sv, st)
    start = V.copy()
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    for _ in range(rounds):
        failing = (dist > tolerance * h) & (dist <= reach * h)
        if not failing.any():
            break
        fixed = np.zeros(n, dtype=bool)
        fixed[bq[dist > reach * h].ravel()] = True
        move = np.zeros(n, dtype=bool)
        move[bq[failing].ravel()] = True
        move &= ~fixed
        ids = np.flatnonzero(move)
        if len(ids) == 0 or len(ids) > max_vertices:
            break
        col = np.full(n, -1, dtype=np.int64)
        col[ids] = np.arange(len(ids))
        quads = np.flatnonzero(move[bq].any(axis=1) & (dist <= reach * h))
        S = quad_samples(V[bq[quads]]).reshape(-1, 3)  # (9 q, 3)
        off, normal = _signed_offsets(S, sv, st)
        off, normal = off / h, normal  # distances in h, moves in h
        nq, m = len(quads), len(ids)
        # rows: sample j of quad q; columns: the 3 coordinates of each moving corner
        j = np.arange(9 * nq)
        corner = col[bq[quads]]  # (q, 4)
        rows = np.repeat(j, 12)
        corner_of = np.repeat(corner, 9, axis=0)  # (9 q, 4)
        weight = np.tile(_W, (nq, 1))  # (9 q, 4)
        vals = (weight[:, :, None] * normal[:, None, :]).reshape(-1)  # (9 q * 4 * 3)
        cols = (3 * corner_of[:, :, None] + np.arange(3)).reshape(-1)
        keep = np.repeat(corner_of.reshape(-1) >= 0, 3)
        G = coo_matrix((vals[keep], (rows[keep], cols[keep])), shape=(9 * nq, 3 * m)).tocsr()
        E = coo_matrix((np.ones(9 * nq), (j, np.repeat(np.arange(nq), 9))), shape=(9 * nq, nq))
        # variables: d+ (3m), d- (3m), e (nq); |off + G (d+ - d-)| <= target + e
        A = vstack([hstack([G, -G, -E]), hstack([-G, G, -E])]).tocsr()
        b = np.concatenate([target - off, target + off])
        c = np.concatenate([np.full(6 * m, lam), np.ones(nq)])
        bounds = [(0, step)] * (6 * m) + [(0, None)] * nq
        res = linprog(c, A_ub=A, b_ub=b, bounds=bounds, method="highs")
        if res.status != 0:
            break
        d = (res.x[:3 * m] - res.x[3 * m:6 * m]).reshape(m, 3) * h
        new = V.copy()
        new[ids] += d
        for _ in range(4):  # undoing can chain
            new_min = scaled_jacobians(new, hexes).min(axis=1)
            back = np.zeros(n, dtype=bool)
            back[hexes[(new_min < keep_quality) & (new_min < hex_min - 1e-12)].ravel()] = True
            back &= np.any(new != V, axis=1)
            if not back.any():
                break
            new[back] = V[back]
        new_dist = dist.copy()
        touched = np.flatnonzero(np.any(new[bq] != V[bq], axis=(1, 2)))
        new_dist[touched] = quad_surface_distances(new, bq[touched], sv, st)
        over, new_over = np.count_nonzero(dist > tolerance * h), np.count_nonzero(new_dist > tolerance * h)
        if new_over > over or new_dist.max() > dist.max() + 1e-12 or not np.any(new != V):
            break
        if (scaled_jacobians(new, hexes).min(axis=1) <= 0).sum() > (hex_min <= 0).sum():
            break
        V, dist = new, new_dist
        hex_min = scaled_jacobians(V, hexes).min(axis=1)
    return V, int(np.count_nonzero(np.any(V != start, axis=1)))
