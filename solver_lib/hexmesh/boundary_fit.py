"""Boundary fitting of an extracted hex mesh: its boundary vertices onto the domain's surface.

Where the map's boundary is on integer planes the hex mesh's boundary quads already lie on the
surface; elsewhere (boundary faces left without a plane, corners extrapolated beyond the surface)
they lie a little inside or outside. Every vertex of a boundary quad that faces out of the
domain, within ``reach`` hex sizes of the surface, is fitted; the rims of holes (quads that face
into the domain: a half-h step out of them stays inside) and vertices farther away stay. Which
quads face in is judged again after each pass of fitting (a notch's inner corner faces out once
the corners around it are on the surface), and a vertex left off the surface whose quads all face
towards its nearest surface point (the inner corner of a notch) goes there, unless a hex inverts.
Each boundary quad takes the plane of the nearest surface triangle that faces its way; a
vertex goes to the least-squares point of its quads' planes in the directions they fix (one on
a smooth surface, two on a crease, three at a corner, so vertices land on the surface's features
rather than beside them), then onto the surface. A few rounds of smoothing then slide the fitted
vertices off the features towards the mean of their boundary-edge neighbours (back onto the
surface), and the interior vertices next to them towards their neighbours' mean; a round's move
is undone where it takes a hex's minimum scaled Jacobian below ``keep_quality``.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..core.vectors import cross
from ..mesh.topology import unique_integer_rows
from .quality import (BOUNDARY_TOLERANCE, HEX_EDGES, boundary_quads, quad_normals, quad_samples, quad_surface_distances,
                      scaled_jacobians)
from .closest import closest_points_on_triangles
from .report import BoundaryFitReport
from .surface_lp import lp_pull_quads

__all__ = ["fit_boundary", "BoundaryFit", "straddle_surface", "pull_quads_to_surface"]


@dataclass
class BoundaryFit:
    """vertices (n, 3) fitted; report: :class:`BoundaryFitReport`."""

    vertices: np.ndarray
    report: BoundaryFitReport


def _fit_points(points, surface_v, surface_t):
    return closest_points_on_triangles(points, surface_v, surface_t)[0]


def _fit_to_planes(V, quads, idx, nearest, surface_v, surface_t, *, feature_ratio=0.25):
    """New positions (len(idx), 3) of the boundary vertices idx, and smooth (len(idx),) bool.

    Each quad's plane is that of the surface triangle nearest its centre among those facing its
    way. The directions fixed by a vertex's planes are the eigenvectors of ``sum n n^T`` whose
    eigenvalue exceeds ``feature_ratio`` of the largest; along them the vertex goes to the planes'
    least-squares point, along the others it stays at its ``nearest`` surface point; then onto
    the surface. ``smooth``: one direction only (not on a crease or corner)."""
    n = len(V)
    P = V[quads]
    centre = P.mean(axis=1)
    qn = quad_normals(P)  # outward (HEX_FACES order)
    c, _, tri = closest_points_on_triangles(centre, surface_v, surface_t, normals=qn)
    T = surface_v[surface_t[tri]]
    normal = cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    nn = normal[:, :, None] * normal[:, None, :]  # (q, 3, 3)
    rhs = np.einsum("qij,qj->qi", nn, c)
    N = np.zeros((n, 3, 3))
    r = np.zeros((n, 3))
    count = np.zeros(n)
    for k in range(4):
        np.add.at(N, quads[:, k], nn)
        np.add.at(r, quads[:, k], rhs)
        np.add.at(count, quads[:, k], 1.0)
    Ni, ri = N[idx], r[idx]
    ev, vec = np.linalg.eigh(Ni)  # ascending
    # least squares in the directions the planes fix (eigenvalues above feature_ratio of the
    # largest), the nearest point in the others
    use = ev > feature_ratio * np.maximum(ev[:, 2:], 1e-300)
    resid = np.einsum("pji,pj->pi", vec, ri - np.einsum("pij,pj->pi", Ni, nearest))
    coef = np.where(use, resid / np.where(use, ev, 1.0), 0.0)
    x = nearest + np.einsum("pij,pj->pi", vec, coef)
    # onto the surface: a point on a crease is its own closest point, one off it is pulled back
    return _fit_points(x, surface_v, surface_t), ~use[:, 1]


def _inside(points, mesh, *, candidates=16, eps=1e-9):
    """(p,) bool: the point lies in one of the ``candidates`` tets whose centroids are nearest."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    T = mesh.vertices[mesh.tets]
    k = min(candidates, len(T))
    _, near = cKDTree(T.mean(axis=1)).query(points, k=k)
    near = near.reshape(len(points), k)
    E = np.swapaxes(T[near, 1:] - T[near, :1], -1, -2)  # (p, k, 3, 3)
    lam = np.linalg.solve(E, (points[:, None] - T[near, 0])[..., None])[..., 0]
    lam = np.concatenate([1 - lam.sum(axis=-1, keepdims=True), lam], axis=-1)
    return np.any(lam.min(axis=-1) >= -eps, axis=1)


def _neighbour_mean(V, edges, n):
    """(n, 3) mean of each vertex's neighbours along ``edges`` (e, 2), and the degree (n,)."""
    deg = np.bincount(edges.ravel(), minlength=n).astype(np.float64)
    s = np.zeros((n, 3))
    for c in range(3):
        s[:, c] = (np.bincount(edges[:, 0], weights=V[edges[:, 1], c], minlength=n)
                   + np.bincount(edges[:, 1], weights=V[edges[:, 0], c], minlength=n))
    return s / np.maximum(deg, 1)[:, None], deg


def _vertices_of(hexes, which, n):
    """(n,) bool: the vertices of the hexes ``which`` ((k,) bool)."""
    mask = np.zeros(n, dtype=bool)
    mask[hexes[which].ravel()] = True
    return mask


def _rim_quads(V, quads, mesh, hex_size):
    """(q,) bool: a half-h step out of the quad's centre along its normal stays in the domain."""
    P = V[quads]
    qn = quad_normals(P)
    return _inside(P.mean(axis=1) + 0.5 * hex_size * qn, mesh)


def _notch_corners(V, quads, idx, closest, dist, candidate, *, min_cos):
    """(len(idx),) bool: candidate vertices idx off the surface whose boundary quads (q, 4) all face
    towards their nearest surface point ``closest`` (the cosine of normal and direction at least
    ``min_cos``)."""
    n = len(V)
    P = V[quads]
    qn = quad_normals(P)
    direction = np.zeros((n, 3))
    direction[idx] = (closest - V[idx]) / np.maximum(dist, 1e-300)[:, None]
    corners = quads.ravel()
    cos = np.einsum("ij,ij->i", np.repeat(qn, 4, axis=0), direction[corners])
    worst = np.full(n, np.inf)
    np.minimum.at(worst, corners, cos)
    return candidate & (worst[idx] >= min_cos)


def fit_boundary(vertices, hexes, mesh, *, hex_size, reach=1.25, smooth_rounds=3, step=0.5, keep_quality=0.2,
                 rim_passes=3, notch_reach=1.75, notch_cos=0.3):
    """Move the hex mesh's boundary vertices onto the tet mesh's surface, then smooth.

    Parameters
    ----------
    vertices : (n, 3); hexes : (k, 8) int VTK order
    mesh : tetmesh.TetMesh, the domain
    hex_size : float, h
    reach : vertices of boundary quads that face out of the domain within ``reach * h`` of the
        surface are fitted; farther ones, and the rims of holes inside the domain, stay
    smooth_rounds, step : rounds of smoothing, each moving ``step`` of the way to the neighbour mean
    keep_quality : a smoothing move is undone where it takes a hex's min scaled Jacobian below
        this and below its value before the move
    rim_passes : the quads facing into the domain are judged again after each pass of fitting,
        at most this many passes (the vertices of quads that then face out are fitted too)
    notch_reach, notch_cos : a vertex left off the surface within ``notch_reach * h`` of it, all
        of whose boundary quads face towards its nearest surface point (cosine >= ``notch_cos``),
        is the inner corner of a notch and goes to that point (undone where a hex inverts)

    Returns
    -------
    BoundaryFit
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    n = len(V)
    surface_v, surface_t = mesh.vertices, mesh.boundary_faces
    if len(hexes) == 0:
        return BoundaryFit(V, BoundaryFitReport(0, 0.0, 0.0, 0, 0))
    bq_all = boundary_quads(hexes)[0]
    on_bq = np.zeros(n, dtype=bool)
    on_bq[bq_all.ravel()] = True
    idx = np.flatnonzero(on_bq)
    closest, dist, _ = closest_points_on_triangles(V[idx], surface_v, surface_t)
    hex_min0 = scaled_jacobians(V, hexes).min(axis=1)
    fit = np.zeros(len(idx), dtype=bool)
    smooth = np.zeros(len(idx), dtype=bool)
    for rim_pass in range(max(1, rim_passes)):
        # the rim of a hole faces into the domain: a step out of its quad stays inside. Judged again
        # after each pass: the inner corner of a notch, whose quads all seemed to face in while
        # their other corners were off the surface, faces out once those are on it
        rim_quad = _rim_quads(V, bq_all, mesh, hex_size)
        bq = bq_all[~rim_quad]
        on_surface_quad = np.zeros(n, dtype=bool)
        on_surface_quad[bq.ravel()] = True
        new = (dist <= reach * hex_size) & on_surface_quad[idx] & ~fit
        if not new.any():
            break
        start = V[idx[new]].copy()
        before_pass = scaled_jacobians(V, hexes).min(axis=1)
        V[idx[new]], smooth[new] = _fit_to_planes(V, bq, idx[new], closest[new], surface_v, surface_t)
        if rim_pass:
            # vertices first judged rims stay where fitting them takes a hex below keep_quality
            after = scaled_jacobians(V, hexes).min(axis=1)
            worse = (after < keep_quality) & (after < before_pass - 1e-12)
            back = _vertices_of(hexes, worse, n)
            undo = back[idx[new]]
            V[idx[new][undo]] = start[undo]
            new[np.flatnonzero(new)[undo]] = False
        fit |= new
    # the inner corner of a notch whose quads still face into the domain: all of them face towards
    # its nearest surface point, so moving it there grows its hexes over the notch; undone where
    # that inverts a hex
    notch = _notch_corners(V, bq_all, idx, closest, dist, ~fit & (dist > 1e-6 * hex_size) & (dist <= notch_reach * hex_size),
                           min_cos=notch_cos)
    if notch.any():
        start = V[idx[notch]].copy()
        V[idx[notch]] = closest[notch]
        worse = (scaled_jacobians(V, hexes).min(axis=1) <= 0) & (hex_min0 > 0)
        back = _vertices_of(hexes, worse, n)
        undo = back[idx[notch]]
        V[idx[notch][undo]] = start[undo]
        notch[np.flatnonzero(notch)[undo]] = False
        smooth[notch] = True
        fit |= notch
    before = float(dist[fit].max() / hex_size) if fit.any() else 0.0
    # where the planes' point inverts a hex that was not, its vertices take their nearest point
    worse = (scaled_jacobians(V, hexes).min(axis=1) <= 0) & (hex_min0 > 0)
    back = _vertices_of(hexes, worse, n)
    back_fit = back[idx] & fit
    V[idx[back_fit]] = closest[back_fit]
    smooth[back_fit] = True
    smooth = smooth[fit]
    on_feature = np.zeros(n, dtype=bool)
    on_feature[idx[fit][~smooth]] = True
    fitted = np.zeros(n, dtype=bool)
    fitted[idx[fit]] = True
    # only vertices that were off the surface are smoothed (on integer planes the grid already
    # lies on the surface, with its corners on the features), with the interior ones next to them
    off = np.zeros(n, dtype=bool)
    off[idx[fit & (dist > 1e-6 * hex_size)]] = True
    # smoothing: boundary vertices along boundary-quad edges, interior ones along hex edges
    bedges = unique_integer_rows(np.sort(bq[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), axis=1))
    bedges = bedges[fitted[bedges].all(axis=1)]
    hedges = unique_integer_rows(np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1))
    near_boundary = np.zeros(n, dtype=bool)
    near_boundary[hedges[off[hedges].any(axis=1)].ravel()] = True
    inner_move = near_boundary & ~on_bq
    undone = 0
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    for _ in range(smooth_rounds):
        mean_b, deg_b = _neighbour_mean(V, bedges, n)
        mean_h, _ = _neighbour_mean(V, hedges, n)
        new = V.copy()
        mb = off & ~on_feature & (deg_b > 0)  # vertices on creases and corners stay on them
        new[mb] = V[mb] + step * (mean_b[mb] - V[mb])
        new[mb] = _fit_points(new[mb], surface_v, surface_t)
        new[inner_move] = V[inner_move] + step * (mean_h[inner_move] - V[inner_move])
        moved = mb | inner_move
        for _ in range(4):  # undo the moves around hexes that got worse (a few passes: undoing can chain)
            new_min = scaled_jacobians(new, hexes).min(axis=1)
            worse = (new_min < keep_quality) & (new_min < hex_min - 1e-12)
            back = _vertices_of(hexes, worse, n)
            back &= moved & np.any(new != V, axis=1)
            if not back.any():
                break
            undone += int(back.sum())
            new[back] = V[back]
        V = new
        hex_min = scaled_jacobians(V, hexes).min(axis=1)
    _, dist_after, _ = closest_points_on_triangles(V[idx[fit]], surface_v, surface_t)
    after = float(dist_after.max() / hex_size) if fit.any() else 0.0
    return BoundaryFit(V, BoundaryFitReport(projected_vertices=int(fit.sum()), max_distance_before=before,
                                            max_distance_after=after, rim_vertices=int((~fit).sum()),
                                            undone_moves=undone))


def straddle_surface(vertices, hexes, mesh, *, hex_size, rounds=6, smooth_cos=0.8, near=0.25, cap=0.1,
                     keep_quality=0.2):
    """Move boundary vertices along their normals so each boundary quad straddles the surface.

    A bilinear quad whose corners lie on a curved surface is inscribed: its middle lies inside,
    by about h^2 / 4R, and the hex mesh loses that volume all over a curved boundary (about 1 %
    on a ball of 5k vertices at the default hex size). Each round, every quad's signed offset from
    the surface is the midrange of its nine judge samples (positive outside); a vertex moves along
    its mean quad normal by minus the mean of its quads' offsets, so the quad's extreme samples
    become equally far out and in. Only vertices on smooth parts of the boundary move (the normals
    of their quads within ``smooth_cos`` of their mean: creases and corners keep their fitted
    positions), only where all their quads are within ``near`` h of the surface (not the rims of
    holes), by at most ``cap`` h in all; a round's move is undone around hexes whose minimum scaled
    Jacobian it takes below ``keep_quality`` and below its value before.

    vertices (n, 3), hexes (k, 8) VTK order, mesh the domain (tetmesh.TetMesh, boundary faces
    oriented outward), hex_size h. Returns (vertices (n, 3) new array, moved vertices int, largest
    move in h float).
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    n, h = len(V), float(hex_size)
    if len(hexes) == 0:
        return V, 0, 0.0
    bq = boundary_quads(hexes)[0]
    corners = bq.ravel()
    P = V[bq]
    qn = quad_normals(P)
    normal = np.zeros((n, 3))
    np.add.at(normal, corners, np.repeat(qn, 4, axis=0))
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    min_cos = np.full(n, 2.0)
    np.minimum.at(min_cos, corners, np.einsum("ij,ij->i", np.repeat(qn, 4, axis=0), normal[corners]))
    _, dist, _ = closest_points_on_triangles(quad_samples(P).reshape(-1, 3), mesh.vertices, mesh.boundary_faces)
    near_quad = dist.reshape(-1, 9).max(axis=1) <= near * h
    all_near = np.ones(n, dtype=bool)
    np.logical_and.at(all_near, corners, np.repeat(near_quad, 4))
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[corners] = True
    ids = np.flatnonzero(on_boundary & all_near & (min_cos > smooth_cos))
    if len(ids) == 0:
        return V, 0, 0.0
    used = bq[near_quad].ravel()
    total = np.zeros(n)
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    for _ in range(rounds):
        samples = quad_samples(V[bq[near_quad]]).reshape(-1, 3)
        closest, _, tri = closest_points_on_triangles(samples, mesh.vertices, mesh.boundary_faces)
        T = mesh.vertices[mesh.boundary_faces[tri]]
        tn = cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        tn /= np.maximum(np.linalg.norm(tn, axis=1), 1e-300)[:, None]
        offset = np.einsum("ij,ij->i", samples - closest, tn).reshape(-1, 9)
        midrange = 0.5 * (offset.max(axis=1) + offset.min(axis=1))
        acc = np.bincount(used, weights=np.repeat(midrange, 4), minlength=n)
        count = np.bincount(used, minlength=n)
        shift = np.clip(-acc / np.maximum(count, 1), -cap * h - total, cap * h - total)[ids]
        new = V.copy()
        new[ids] += shift[:, None] * normal[ids]
        new_min = scaled_jacobians(new, hexes).min(axis=1)
        worse = (new_min < keep_quality) & (new_min < hex_min - 1e-12)
        back = _vertices_of(hexes, worse, n)
        new[back] = V[back]
        total[ids] += np.where(back[ids], 0.0, shift)
        V = new
        hex_min = scaled_jacobians(V, hexes).min(axis=1)
    moved = np.abs(total[ids]) > 1e-12 * h
    return V, int(moved.sum()), float(np.abs(total[ids]).max() / h)


#: bilinear weights (9, 4) of the judge's samples (:func:`quality.quad_samples`) in a quad's corners
_SAMPLE_WEIGHTS = quad_samples(np.eye(4)[None])[0]  # the samples of unit corner values


def pull_quads_to_surface(vertices, hexes, mesh, *, hex_size, target=0.05, reach=0.5, rounds=10,
                          tolerance=BOUNDARY_TOLERANCE, keep_quality=0.2, programme=True):
    """Move the corners of the boundary quads that lie a little off the surface so that the
    judge's samples of the quads come within ``target`` h of it.

    The judge samples each boundary quad at its corners, edge midpoints and centre
    (:func:`quality.quad_samples`); a quad whose corners are on the surface can still stray from
    it where an edge cuts across a crease or rim, or where a corner lies a little off. The quads
    whose farthest sample is between ``tolerance`` and ``reach`` h off move (near misses: the
    quads of holes lie about h or more off). Each round, each of them still farther than
    ``target`` h asks each of its samples to go onto its closest surface point; its corners take
    the least-squares move of the bilinear samples (exact on a plane), averaged over their quads.
    A round's move is undone around the hexes whose minimum scaled Jacobian it takes below
    ``keep_quality`` and below its value before, and at the corners of any boundary quad it takes
    beyond ``tolerance`` h where it was within (or farther than it was where it was beyond).
    Quads within the tolerance do not move but for corners they share with those that do (a quad
    straddling a curved surface, :func:`straddle_surface`, would be inscribed again). With
    ``programme`` the quads still beyond the tolerance then have their corners moved together by a
    linear programme (:func:`surface_lp.lp_pull_quads`: the least squares averages the quads'
    wishes at shared corners and stalls where a crease runs along a quad's diagonal).

    vertices (n, 3), hexes (k, 8) VTK order, mesh the domain (tetmesh.TetMesh), hex_size h.
    Returns (vertices (n, 3) new array, moved vertices int, quads over ``tolerance`` before, after).
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    n, h = len(V), float(hex_size)
    if len(hexes) == 0:
        return V, 0, 0, 0
    sv, st = mesh.vertices, mesh.boundary_faces
    bq = boundary_quads(hexes)[0]

    def quad_dist(W, quads):
        return quad_surface_distances(W, quads, sv, st)

    dist = quad_dist(V, bq)
    before = int(np.count_nonzero(dist > tolerance * h))
    W = _SAMPLE_WEIGHTS  # (9, 4)
    solve = np.linalg.pinv(W)  # (4, 9): least-squares corner moves of sample moves
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    start = V.copy()
    # only the quads the judge would fail move (and those they share corners with): a quad within
    # the tolerance stays as it is, e.g. straddling a curved surface (:func:`straddle_surface`),
    # where pulling its samples onto the surface would inscribe it again
    failing = (dist > tolerance * h) & (dist <= reach * h)
    for _ in range(rounds):
        active = np.flatnonzero(failing & (dist > target * h))
        if active.size == 0:
            break
        S = quad_samples(V[bq[active]])  # (a, 9, 3)
        closest = closest_points_on_triangles(S.reshape(-1, 3), sv, st)[0]
        want = closest.reshape(S.shape) - S  # every sample onto the surface (on a plane the quad's corners'
        # offsets are bilinear in them: the least squares recovers them exactly)
        corner_move = np.einsum("ks,asj->akj", solve, want)  # (a, 4, 3)
        corners = bq[active].ravel()
        acc = np.zeros((n, 3))
        np.add.at(acc, corners, corner_move.reshape(-1, 3))
        count = np.bincount(corners, minlength=n)
        moving = np.flatnonzero(count)
        new = V.copy()
        new[moving] += acc[moving] / count[moving, None]
        for _ in range(4):  # undoing can chain: undo until nothing spoils
            new_min = scaled_jacobians(new, hexes).min(axis=1)
            worse = (new_min < keep_quality) & (new_min < hex_min - 1e-12)
            back = _vertices_of(hexes, worse, n)
            touched = np.flatnonzero(np.any(np.isin(bq, np.flatnonzero(np.any(new != V, axis=1))), axis=1))
            new_dist = dist.copy()
            new_dist[touched] = quad_dist(new, bq[touched])
            spoilt = touched[new_dist[touched] > np.maximum(tolerance * h, dist[touched]) + 1e-12]
            back[bq[spoilt].ravel()] = True
            back &= np.any(new != V, axis=1)
            if not back.any():
                break
            new[back] = V[back]
        else:
            continue  # still spoiling after the undo passes: this round's move is dropped
        if not np.any(new != V):
            break
        V = new
        hex_min = scaled_jacobians(V, hexes).min(axis=1)
        dist = new_dist
    if programme:
        V = lp_pull_quads(V, hexes, mesh, hex_size=h, reach=reach, tolerance=tolerance, keep_quality=keep_quality)[0]
    moved = int(np.count_nonzero(np.any(V != start, axis=1)))
    return V, moved, before, int(np.count_nonzero(quad_dist(V, bq) > tolerance * h))
