"""Hex vertices next to the domain's creases and corners moved onto them (the mesher's
``feature_snap`` stage), once no hex is inverted and no boundary quad is off the surface.

The map makes a crease a grid line where the faces on its two sides hold different map axes.
After the boundary stages the hex vertices along it can still lie beside it: the straddle step
moves vertices on curved parts along their normals, and on faces without a plane (freed faces,
creases no frame axis follows) the grid is only fitted to the surface. A valid mesh then cuts
the crease with narrow chamfers (hex edges up to about 0.4 h from it, which the judge's 0.1 h
band lets through), and its curves and corners are not met (:mod:`features`).

:func:`snap_to_features` takes the hex mesh's own crease vertices: boundary vertices with two
boundary quads whose normals are more than ``angle_deg`` apart. Each one within ``reach`` h of a
crease goes to its closest crease point, and the nearest of them to each corner goes onto the
corner. A move is undone where it would:

* take a hex's minimum scaled Jacobian below ``keep_quality`` (and below its value before);
* take a boundary quad beyond the judge's tolerance (or farther, if it was already beyond);
* take a curve or corner that was met off it.

The undoing repeats until no move is undone; the moves undone are then retried in rounds of moves
that share no hex. So no hex inverts and no quad leaves the surface:
a valid mesh stays valid (the hex volume is checked as well), and the features met only grow.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .crease_axes import SHARP_DEVIATION_DEG
from .features import feature_distances, nearest_on_segments
from .quality import (BOUNDARY_TOLERANCE, COVERAGE_TOLERANCE, boundary_quads, hex_volumes, quad_normals,
                      quad_surface_distances, scaled_jacobians)

__all__ = ["FeatureSnap", "snap_to_features", "crease_vertices"]


@dataclass(frozen=True)
class FeatureSnap:
    """vertices (n, 3); candidates: crease vertices within reach of a crease, moved: those kept
    on it (or on a corner); curves_met, corners_met: (before, after)."""

    vertices: np.ndarray
    candidates: int
    moved: int
    curves_met: tuple
    corners_met: tuple


def crease_vertices(vertices, quads, *, angle_deg=SHARP_DEVIATION_DEG):
    """(c,) the vertices of boundary quads (q, 4) with two of their quads' normals more than
    ``angle_deg`` apart: where the hex mesh's own surface bends."""
    if len(quads) == 0:
        return np.zeros(0, dtype=np.int64)
    normals = quad_normals(vertices[quads])
    corner_of, quad_of = quads.ravel(), np.repeat(np.arange(len(quads)), 4)
    order = np.argsort(corner_of, kind="stable")
    corner_of, quad_of = corner_of[order], quad_of[order]
    ids, start, count = np.unique(corner_of, return_index=True, return_counts=True)
    slot = np.arange(len(corner_of)) - np.repeat(start, count)
    row = np.repeat(np.arange(len(ids)), count)
    N = np.zeros((len(ids), int(count.max()), 3))
    N[row, slot] = normals[quad_of]  # (vertices, most quads at one, 3), padded; pads count as equal
    dots = np.einsum("vki,vli->vkl", N, N)
    present = np.zeros(N.shape[:2], dtype=bool)
    present[row, slot] = True
    dots[~(present[:, :, None] & present[:, None, :])] = 1.0
    return ids[dots.min(axis=(1, 2)) < np.cos(np.radians(angle_deg))]


def _targets(V, quads, mesh, h, found, *, reach, angle_deg):
    """The crease vertices within ``reach`` h of a crease (m,) and where each goes (m, 3): the
    closest crease point, or for the nearest to each corner within reach the corner."""
    sharp = crease_vertices(V, quads, angle_deg=angle_deg) if len(found.edges) else np.zeros(0, dtype=np.int64)
    if len(sharp) == 0:
        return sharp, np.zeros((0, 3))
    P = mesh.vertices
    a, b = P[found.edges[:, 0]], P[found.edges[:, 1]]
    half = 0.5 * float(np.linalg.norm(b - a, axis=1).max())
    target = nearest_on_segments(V[sharp], a, b, reach * h + half)[0]  # the vertex itself beyond reach
    if len(found.corners):
        d, j = cKDTree(V[sharp]).query(P[found.corners])
        near = np.flatnonzero(d <= reach * h)
        near = near[np.argsort(-d[near], kind="stable")]  # a vertex nearest two corners takes the nearer
        target[j[near]] = P[found.corners[near]]
    gap = np.linalg.norm(target - V[sharp], axis=1)
    keep = (gap > 1e-9 * h) & (gap <= reach * h)
    return sharp[keep], target[keep]


def snap_to_features(vertices, hexes, mesh, *, hex_size, reach=0.5, keep_quality=0.2,
                     tolerance=BOUNDARY_TOLERANCE, coverage_tolerance=COVERAGE_TOLERANCE,
                     angle_deg=SHARP_DEVIATION_DEG, rounds=12):
    """Move the hex mesh's crease vertices onto the domain's creases and corners.

    Parameters
    ----------
    vertices : (n, 3); hexes : (m, 8) VTK order; mesh : tetmesh.TetMesh, the domain
    hex_size : h
    reach : a crease vertex moves only onto a crease point (or corner) at most this many h away
    keep_quality : no move takes a hex's minimum scaled Jacobian below this and below its value
        before
    tolerance : the judge's boundary tolerance in h (no quad within it is taken beyond it)
    coverage_tolerance : the judge's volume tolerance (all moves are undone if the hex volume
        would leave it, or move farther out of it)
    angle_deg : creases of the domain and of the hex mesh bend by more than this
    rounds : at most this many rounds of undoing

    Returns
    -------
    FeatureSnap
    """
    V = np.asarray(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    h = float(hex_size)
    found = feature_distances(V, hexes, mesh, angle_deg=angle_deg)
    _, *met_before = found.met(tolerance * h)
    if len(found.edges) == 0:  # no crease to snap to
        return FeatureSnap(vertices=V, candidates=0, moved=0, curves_met=(0, 0),
                           corners_met=(int(met_before[1].sum()),) * 2)
    quads = boundary_quads(hexes)[0]
    ids, target = _targets(V, quads, mesh, h, found, reach=reach, angle_deg=angle_deg)
    unchanged = FeatureSnap(vertices=V, candidates=int(len(ids)), moved=0,
                            curves_met=(int(met_before[0].sum()),) * 2, corners_met=(int(met_before[1].sum()),) * 2)
    if len(ids) == 0:
        return unchanged
    guard = _Guard(V, hexes, quads, mesh, found, ids, met_before, h=h, reach=reach, keep_quality=keep_quality,
                   tolerance=tolerance, angle_deg=angle_deg)
    active = np.ones(len(ids), dtype=bool)
    for _ in range(rounds):  # all moves, then undo the ones the guard blames until it blames none
        bad, _ = guard(target, active)
        if not (active & bad).any():
            break
        active &= ~bad
    else:
        return unchanged
    # a move undone with its hex's others may pass alone: retry them in rounds, each of moves that
    # share no hex (the nearest to its crease first among those of a hex)
    tried = active.copy()
    rank = np.linalg.norm(target - V[ids], axis=1)
    for _ in range(rounds):
        pick = _independent(~tried, rank, guard.hexes_of)
        if not pick.any():
            break
        bad, _ = guard(target, active | pick)
        active |= pick & ~bad
        tried |= pick
    if not active.any():
        return unchanged
    W = V.copy()
    W[ids[active]] = target[active]
    _, met = guard(target, active)
    if np.any(met_before[0] & ~met[0]) or np.any(met_before[1] & ~met[1]):
        return unchanged
    total = float(mesh.total_volume)
    before = abs(float(hex_volumes(V, hexes).sum()) / total - 1)
    now = abs(float(hex_volumes(W, hexes).sum()) / total - 1)
    if now > coverage_tolerance and now > before:
        return unchanged
    return FeatureSnap(vertices=W, candidates=int(len(ids)), moved=int(active.sum()),
                       curves_met=(int(met_before[0].sum()), int(met[0].sum())),
                       corners_met=(int(met_before[1].sum()), int(met[1].sum())))


def _independent(free, rank, hexes_of):
    """(m,) bool: the ``free`` moves of lowest ``rank`` among the free moves of each of their hexes
    (``hexes_of``: a sparse (moves, hexes) incidence), ties to the lower index: no two share a hex."""
    key = np.empty(len(rank))
    key[np.lexsort((np.arange(len(rank)), rank))] = np.arange(len(rank))  # distinct, in rank order
    key[~free] = np.inf
    inc = hexes_of.tocoo()
    lowest = np.full(hexes_of.shape[1], np.inf)
    np.minimum.at(lowest, inc.col, key[inc.row])
    beaten = np.zeros(len(rank), dtype=bool)
    beaten[inc.row[key[inc.row] > lowest[inc.col]]] = True
    return free & ~beaten


class _Guard:
    """Which moves (of the crease vertices ``ids`` to their targets) to undo, given the active ones:
    ``guard(target, active) -> (bad (m,) bool, (curves met, corners met) bool arrays)``."""

    def __init__(self, V, hexes, quads, mesh, found, ids, met_before, *, h, reach, keep_quality, tolerance,
                 angle_deg):
        self.V, self.hexes, self.quads, self.mesh, self.found, self.ids = V, hexes, quads, mesh, found, ids
        # a move changes the hex edges within one edge of the vertex, so a feature it loses lies
        # within an edge's length, the move and the tolerance of where the vertex was
        edges = quads[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2)
        longest = float(np.linalg.norm(V[edges[:, 1]] - V[edges[:, 0]], axis=1).max()) if len(edges) else 0.0
        self.limit, self.near = tolerance * h, longest + (reach + tolerance) * h
        self.keep, self.angle_deg = keep_quality, angle_deg
        self.met_before = met_before  # (curves, corners) met before any move
        self.touched_hexes = np.flatnonzero(np.isin(hexes, ids).any(axis=1))
        self.touched_quads = np.flatnonzero(np.isin(quads, ids).any(axis=1))
        self.sj_before = scaled_jacobians(V, hexes[self.touched_hexes]).min(axis=1)
        self.dist_before = quad_surface_distances(V, quads[self.touched_quads], mesh.vertices, mesh.boundary_faces)
        position = np.full(len(V), -1)
        position[ids] = np.arange(len(ids))
        local = position[hexes[self.touched_hexes]]  # (t, 8) the move at each corner, or -1
        row, corner_of = np.nonzero(local >= 0)
        self.hexes_of = sp.csr_matrix((np.ones(len(row)), (local[row, corner_of], row)),
                                      shape=(len(ids), len(self.touched_hexes)))

    def __call__(self, target, active):
        V, hexes, quads, mesh, found, ids = self.V, self.hexes, self.quads, self.mesh, self.found, self.ids
        W = V.copy()
        W[ids[active]] = target[active]
        bad = np.zeros(len(V), dtype=bool)
        sj = scaled_jacobians(W, hexes[self.touched_hexes]).min(axis=1)
        bad[hexes[self.touched_hexes[(sj < self.keep) & (sj < self.sj_before - 1e-12)]].ravel()] = True
        dist = quad_surface_distances(W, quads[self.touched_quads], mesh.vertices, mesh.boundary_faces)
        bad[quads[self.touched_quads[(dist > self.limit) & (dist > self.dist_before + 1e-12)]].ravel()] = True
        edge, curve, corner = feature_distances(W, hexes, mesh, angle_deg=self.angle_deg).met(self.limit)
        curve_before, corner_before = self.met_before
        lost_edges = np.flatnonzero(curve_before[found.curve] & ~curve[found.curve] & ~edge)
        lost_corners = found.corners[corner_before & ~corner]
        if len(lost_edges) or len(lost_corners):  # the moves within reach of a feature lost
            P = mesh.vertices
            lost = np.concatenate([P[found.edges[lost_edges].ravel()], P[found.edges[lost_edges]].mean(axis=1),
                                   P[lost_corners]])
            pairs = cKDTree(V[ids]).sparse_distance_matrix(cKDTree(lost), self.near, output_type="ndarray")
            bad[ids[pairs["i"].astype(np.int64)]] = True
        return active & bad[ids], (curve, corner)
