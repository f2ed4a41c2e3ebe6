"""Straightening of singular edges by re-matching faces.

A frame field given at vertices puts its singular curves inside tets, so the edges with
non-identity holonomy usually form a staircase (a diagonal edge, then one across the curve, ...).
A seamless map must map every singular edge onto its rotation axis, which collapses the edges
across the curve and flips tets. Changing the matching of one face changes the holonomy of its
three edges only: a staircase step (two singular edges of a face) can become the face's third
edge. This module makes such moves greedily while they lower

    sum over singular interior edges of (2 + 4 (1 - |cos angle(edge, rotation axis)|))
    (8 for holonomies that are not quarter turns)
    + sum over faces of (trace(F_t0^T F_t1 G_best) - trace(F_t0^T F_t1 G_used))

i.e. straighter, fewer singular edges, at the price of matchings other than the closest.
On faces with a boundary edge a move must keep the signed count of quarter-turn edges (+1 about
the edge direction, -1 against it), so that a curve's end can move along the boundary and a
valence 3 / valence 5 pair can cancel, but a curve cannot slide out of the domain. Moves are
made in rounds of simultaneous moves on disjoint edges, best first.
"""

import numpy as np

from ..core.cube_symmetry import AXIS as _AXIS, IS_QUARTER_TURN
from .tet_frames import GROUP, INV, MULT

__all__ = ["straighten_singular_edges"]


def _edge_costs(H, frames, directions):
    """Cost and signed count of interior edges with holonomies H (...) int, start-tet frames
    (..., 3, 3) and unit directions (..., 3): cost 0 for H = I, 8 for non-quarter turns, else
    2 + 4 (1 - |cos|); sign +1 / -1 for a quarter turn about +- the direction (valence 3 / 5)."""
    c = np.einsum("...ij,...j,...i->...", frames, _AXIS[H], directions)
    quarter = IS_QUARTER_TURN[H]
    cost = np.where(H == 0, 0.0, np.where(quarter, 2.0 + 4.0 * (1.0 - np.abs(c)), 8.0))
    sign = np.where(quarter & (H != 0), np.where(c > 0, 1, -1), 0)
    return cost, sign


def straighten_singular_edges(mesh, frames, stars, matching, holonomy, face_edge_ids, *, max_rounds=200):
    """Re-match faces so singular edges follow straighter edge paths.

    Each round scores every move (face next to a singular edge, new matching) at once; the moves
    made are the best move of each face whose gain is the largest among the faces sharing an
    edge with it (so the moves of a round touch disjoint edges and their gains add up).

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    frames : (m, 3, 3) tet frames
    stars : tet_frames.EdgeStars
    matching : (F,) face matchings (a modified copy is returned)
    holonomy : (E,) edge holonomy from ``matching``
    face_edge_ids : (F, 3) edges of each face
    max_rounds : int, cap on the rounds of simultaneous moves

    Returns
    -------
    (matching (F,), holonomy (E,), moves: int)
    """
    matching = matching.copy()
    holonomy = holonomy.copy()
    face_tets = mesh.face_tets
    V = mesh.vertices
    edges = stars.edges
    n_edges = len(edges)
    fe = face_edge_ids
    interior = stars.interior
    dirs = V[edges[:, 1]] - V[edges[:, 0]]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    start_frame = frames[stars.start_node // 6]
    face_has_boundary_edge = np.any(~interior[fe], axis=1)
    inner_face = face_tets[:, 1] >= 0
    # the star node of (face, interior edge): the step of the edge's loop that crosses the face
    node_edge = stars.tet_edges.reshape(-1)
    live = np.flatnonzero((stars.next_node >= 0) & interior[node_edge])
    keys = stars.next_face[live] * n_edges + node_edge[live]
    order = np.argsort(keys)
    keys, live = keys[order], live[order]
    fe_key = np.arange(len(fe))[:, None] * n_edges + fe
    pos = np.clip(np.searchsorted(keys, fe_key), 0, max(len(keys) - 1, 0))
    has_node = interior[fe] & inner_face[:, None] & (keys[pos] == fe_key) if len(keys) else np.zeros(fe.shape, bool)
    face_node = np.where(has_node, live[pos] if len(keys) else 0, -1)  # (F, 3)
    node_forward = face_tets[stars.next_face, 0] == np.arange(len(stars.next_face)) // 6
    max_valence = int(stars.valence[interior].max()) if interior.any() else 0
    loop_edges = np.flatnonzero(interior)
    T = np.einsum("fji,fjk->fik", frames[face_tets[:, 0]], frames[np.maximum(face_tets[:, 1], 0)])
    deltas = np.arange(1, 24)

    moves = 0
    for _ in range(max_rounds):
        sing_edge = (holonomy != 0) & interior
        cand = np.flatnonzero(inner_face & np.any(sing_edge[fe], axis=1))
        if cand.size == 0:
            break
        # prefix products B (steps before each node) around every interior loop
        step = np.where(node_forward, matching[stars.next_face], INV[matching[stars.next_face]])
        prefix = np.zeros(len(step), dtype=np.int64)
        node = stars.start_node[loop_edges].copy()
        B = np.zeros(len(loop_edges), dtype=np.int64)
        val = stars.valence[loop_edges]
        for k in range(max_valence):
            a = k < val
            prefix[node[a]] = B[a]
            B[a] = MULT[step[node[a]], B[a]]
            node[a] = stars.next_node[node[a]]
        n = face_node[cand]  # (c, 3)
        ok = n >= 0
        nn = np.where(ok, n, 0)
        e = fe[cand]
        H = np.where(ok, holonomy[e], 0)
        Bn = prefix[nn]
        A = MULT[H, INV[MULT[step[nn], Bn]]]
        g_now = matching[cand]
        g_new = MULT[g_now[:, None], deltas[None, :]]  # (c, 23)
        fw = node_forward[nn]
        s_new = np.where(fw[:, None, :], g_new[:, :, None], INV[g_new][:, :, None])  # (c, 23, 3)
        H_new = np.where(ok[:, None, :], MULT[A[:, None, :], MULT[s_new, Bn[:, None, :]]], 0)
        fr = start_frame[e]
        dr = dirs[e]
        cost0, sign0 = _edge_costs(H, fr, dr)
        cost0 = np.where(ok, cost0, 0.0).sum(axis=1)
        sign0 = np.where(ok, sign0, 0).sum(axis=1)
        cost1, sign1 = _edge_costs(H_new, fr[:, None], dr[:, None])
        cost1 = np.where(ok[:, None, :], cost1, 0.0).sum(axis=2)
        sign1 = np.where(ok[:, None, :], sign1, 0).sum(axis=2)
        score = np.einsum("cij,gji->cg", T[cand], GROUP)  # trace(T G_g)
        s_now = score[np.arange(len(cand)), g_now]
        gain = cost0[:, None] - cost1 - (s_now[:, None] - np.take_along_axis(score, g_new, axis=1))
        # a curve may move along the boundary but not leave through it
        gain[face_has_boundary_edge[cand][:, None] & (sign1 != sign0[:, None])] = -np.inf
        best = np.argmax(gain, axis=1)
        best_gain = gain[np.arange(len(cand)), best]
        good = best_gain > 1e-9
        if not good.any():
            break
        cand, best, best_gain, ok, e = cand[good], best[good], best_gain[good], ok[good], e[good]
        H_new = H_new[good, best]
        g_new = g_new[good, best]
        rank = np.empty(len(cand), dtype=np.int64)
        rank[np.lexsort((cand, -best_gain))] = np.arange(len(cand))
        edge_best = np.full(n_edges, len(cand), dtype=np.int64)
        np.minimum.at(edge_best, e[ok], np.broadcast_to(rank[:, None], e.shape)[ok])
        chosen = np.all(~ok | (edge_best[e] == rank[:, None]), axis=1)
        matching[cand[chosen]] = g_new[chosen]
        holonomy[e[chosen][ok[chosen]]] = H_new[chosen][ok[chosen]]
        moves += int(chosen.sum())
    return matching, holonomy, moves
