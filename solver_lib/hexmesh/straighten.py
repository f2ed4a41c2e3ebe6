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
made best first in sweeps, each re-evaluated when it is its turn.
"""

import numpy as np

from ..core.cube_symmetry import ANGLE as _ANGLE, AXIS as _AXIS
from .tet_frames import GROUP, INV, MULT

__all__ = ["straighten_singular_edges"]

_QUARTER = np.isclose(_ANGLE, np.pi / 2)


def _edge_cost(H, frame, direction):
    """Cost of one interior edge with holonomy H (int) in the start tet frame (3, 3)."""
    if H == 0:
        return 0.0
    if not _QUARTER[H]:
        return 8.0
    c = abs(float(frame @ _AXIS[H] @ direction))
    return 2.0 + 4.0 * (1.0 - c)


def _signed(H, frame, direction):
    """+1 / -1 for a quarter-turn holonomy about +- the edge direction (valence 3 / 5), else 0."""
    if H == 0 or not _QUARTER[H]:
        return 0
    c = float(frame @ _AXIS[H] @ direction)
    return 1 if c > 0 else -1


def straighten_singular_edges(mesh, frames, stars, matching, holonomy, face_edge_ids, *, max_sweeps=20):
    """Re-match faces so singular edges follow straighter edge paths.

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    frames : (m, 3, 3) tet frames
    stars : tet_frames.EdgeStars
    matching : (F,) face matchings (a modified copy is returned)
    holonomy : (E,) edge holonomy from ``matching``
    face_edge_ids : (F, 3) edges of each face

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
    # faces around each edge (CSR), for finding the faces next to singular edges
    fe = face_edge_ids
    order = np.argsort(fe.ravel(), kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(fe.ravel(), minlength=n_edges))])
    face_of = order // 3
    boundary_face = face_tets[:, 1] < 0
    face_has_boundary_edge = np.any(~stars.interior[fe], axis=1)
    dirs = V[edges[:, 1]] - V[edges[:, 0]]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

    def star(e):
        nodes, n = [], stars.start_node[e]
        for _ in range(stars.valence[e]):
            nodes.append(n)
            n = stars.next_node[n]
        return nodes

    def steps_of(nodes):
        out = []
        for n in nodes:
            f = stars.next_face[n]
            fw = face_tets[f, 0] == n // 6
            out.append((f, fw))
        return out

    def compose(steps, override=None):
        H = 0
        for f, fw in steps:
            g = matching[f] if override is None or f != override[0] else override[1]
            H = MULT[g if fw else INV[g], H]
        return H

    def match_score(f, g):
        t0, t1 = face_tets[f]
        return float(np.trace(frames[t0].T @ frames[t1] @ GROUP[g]))

    def evaluate(f):
        """Best move at face f: (gain, new matching, [(edge, new holonomy)]) or None."""
        es = fe[f][stars.interior[fe[f]]]  # a boundary edge's star is no loop: no holonomy
        if not np.any(holonomy[es] != 0):
            return None
        info = [(e, steps_of(star(e)), frames[stars.start_node[e] // 6]) for e in es.tolist()]
        before = sum(_edge_cost(holonomy[e], fr, dirs[e]) for e, _, fr in info)
        signed_before = sum(_signed(holonomy[e], fr, dirs[e]) for e, _, fr in info)
        g_now = matching[f]
        s_now = match_score(f, g_now)
        best = None
        for delta in range(1, 24):
            g_new = MULT[g_now, delta]
            hs = [compose(st, (f, g_new)) for _, st, _ in info]
            if face_has_boundary_edge[f] and sum(
                    _signed(h, fr, dirs[e]) for h, (e, _, fr) in zip(hs, info)) != signed_before:
                continue  # a curve may move along the boundary but not leave through it
            after = sum(_edge_cost(h, fr, dirs[e]) for h, (e, _, fr) in zip(hs, info))
            gain = before - after - (s_now - match_score(f, g_new))
            if gain > 1e-9 and (best is None or gain > best[0]):
                best = (gain, g_new, [(e, h) for (e, _, _), h in zip(info, hs)])
        return best

    moves = 0
    for _ in range(max_sweeps):
        singular = np.flatnonzero((holonomy != 0) & stars.interior)
        if singular.size == 0:
            break
        cand = np.unique(np.concatenate([face_of[ptr[e]:ptr[e + 1]] for e in singular]))
        cand = cand[~boundary_face[cand]]
        scored = [(ev[0], f) for f in cand.tolist() if (ev := evaluate(f)) is not None]
        improved = False
        for _, f in sorted(scored, reverse=True):  # best first, re-evaluated as neighbours change
            ev = evaluate(f)
            if ev is None:
                continue
            matching[f] = ev[1]
            for e, h in ev[2]:
                holonomy[e] = h
            moves += 1
            improved = True
        if not improved:
            break
    return matching, holonomy, moves
