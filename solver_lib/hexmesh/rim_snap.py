"""The last resort for boundary quads left off the surface at rims: their far corners snapped onto it.

After the fit, the untangling and the pulls, the boundary quads still off the surface on HexMe's
near misses are mostly quads with three corners on the surface and one 0.7-1 h inside the domain:
the concave corner of a grid step where the grid meets a curved rim at 45 degrees (s09u's arch),
or the tip of a fold where two boundary quads share three corners (s11u's cylinder). The boundary
fit leaves such a corner where it is because its quads seem to face into the domain (rims of
holes) and moving it alone inverts its hexes. :func:`snap_off_corners` moves those corners to
their closest surface points, then lets the hexes around them recover: the greedy untangling with
the surface vertices near the snapped corners sliding on the surface, the slab untangling
(:func:`untangle_slab.untangle_hexes_slab`), and the near-miss pulls
(:func:`boundary_fit.pull_quads_to_surface`).

The far corners are taken cluster by cluster (corners joined by shared hexes), each in a piece of
the mesh around it (the hexes within a few vertex rings), so that a rim that cannot be mended
does not cost the others theirs: a cluster's move is kept only when, over the hexes and boundary
quads it changes (the only ones whose verdict can change), it leaves no more inverted hexes and
fewer quads off the surface, and the hex volume stays within the judge's coverage tolerance (or
no farther from the domain's volume than it was). So a mesh with none off is never touched, and
the judge's counts never get worse.
"""

from dataclasses import dataclass

import numpy as np

from .boundary_fit import pull_quads_to_surface
from .closest import closest_points_on_triangles
from .quality import (BOUNDARY_TOLERANCE, COVERAGE_TOLERANCE, boundary_quads, hex_volumes, quad_surface_distances,
                      scaled_jacobians)
from .untangle import boundary_quad_vertices, untangle_hexes
from .untangle_slab import grow_rings, hex_components, untangle_hexes_slab

__all__ = ["snap_off_corners", "RimSnap"]

#: vertex rings around a cluster's corners that the greedy untangling may move
MOVE_RINGS = 2
#: vertex rings around a cluster's corners whose hexes form the piece it is mended in (the slab
#: untangling moves the vertices within two rings of the hexes left inverted, so the piece reaches
#: past them: a move that still reaches its edge is judged on the whole mesh all the same)
PIECE_RINGS = 6


@dataclass(frozen=True)
class RimSnap:
    """vertices (n, 3); clusters of far corners tried and kept (int); snapped corners (int, of the
    clusters kept); quads off the surface and inverted hexes before and after (int)."""

    vertices: np.ndarray
    clusters: int
    kept: int
    snapped: int
    off_before: int
    off_after: int
    inverted_before: int
    inverted_after: int


def _clusters(hexes, ids, n):
    """The corners ``ids`` in groups joined by shared hexes: a list of int arrays, in order of
    their smallest vertex id."""
    mark = np.zeros(n, dtype=bool)
    mark[ids] = True
    label = hex_components(hexes, mark, n)[ids]
    order = np.argsort(label, kind="stable")
    groups = np.split(ids[order], np.flatnonzero(np.diff(label[order])) + 1)
    return sorted(groups, key=lambda g: int(g.min()))


def _relax(W, piece, mesh, h, move, on_boundary, *, greedy, tolerance):
    """The hexes ``piece`` (p, 8) around the snapped corners recover: the greedy untangling of the
    vertices ``move`` (n,) bool (those on boundary quads sliding on the surface) if ``greedy``,
    the slab untangling, then the near-miss pulls. W (n, 3) is not changed; returns a new array."""
    sv, st = mesh.vertices, mesh.boundary_faces
    if greedy:
        slide = on_boundary & move
        W = untangle_hexes(W, piece, fixed=~move | on_boundary, slide=slide,
                           project=lambda p: closest_points_on_triangles(p, sv, st)[0],
                           surface=(sv, st), tolerance=tolerance * h)[0]
    W = untangle_hexes_slab(W, piece, hex_size=h, surface=(sv, st), tolerance=tolerance)[0]
    return pull_quads_to_surface(W, piece, mesh, hex_size=h, tolerance=tolerance)[0]


def snap_off_corners(vertices, hexes, mesh, *, hex_size, tolerance=BOUNDARY_TOLERANCE, min_offset=0.05, passes=2,
                     coverage_tolerance=COVERAGE_TOLERANCE):
    """Snap the far corners of the boundary quads off the surface onto it (module docstring).

    vertices (n, 3), hexes (k, 8) VTK order, mesh the domain (tetmesh.TetMesh), hex_size h. The
    corners farther than ``min_offset`` h from the surface of the quads farther than ``tolerance``
    h from it (the judge's samples, :func:`quality.quad_surface_distances`) are grouped into
    clusters (joined by shared hexes). Per cluster, its corners (all of them, and only those at
    least half as far as the farthest corner of their quad) are moved to their closest surface
    points and the hexes around recover with and without the greedy untangling first; the best
    try (fewest inverted hexes, then fewest quads off, then the highest lowest scaled Jacobian) is
    kept if, over the hexes and quads it changes, it has no more inverted hexes and fewer quads
    off than before, and the hex volume stays within ``coverage_tolerance`` of the domain's (or
    no farther than before). Up to ``passes`` rounds over the quads still off. Returns
    :class:`RimSnap`.
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    h, n = float(hex_size), len(V)
    sv, st = mesh.vertices, mesh.boundary_faces
    if len(hexes) == 0:
        return RimSnap(V, 0, 0, 0, 0, 0, 0, 0)
    bq = boundary_quads(hexes)[0]
    on_boundary = boundary_quad_vertices(hexes, n)
    dist = quad_surface_distances(V, bq, sv, st)
    hex_min = scaled_jacobians(V, hexes).min(axis=1)
    off_before, inverted_before = int(np.count_nonzero(dist > tolerance * h)), int(np.count_nonzero(hex_min <= 0))
    volume, domain = float(hex_volumes(V, hexes).sum()), float(mesh.total_volume)
    tried, kept, snapped = 0, 0, 0
    failed = set()
    for _ in range(passes):
        off = np.flatnonzero(dist > tolerance * h)
        if off.size == 0:
            break
        corners = bq[off]  # (q, 4)
        _, cd, _ = closest_points_on_triangles(V[corners.ravel()], sv, st)
        cd = cd.reshape(corners.shape)
        far = cd > min_offset * h
        farthest = far & (cd >= 0.5 * cd.max(axis=1, keepdims=True))
        ids = np.unique(corners[far])
        if ids.size == 0:
            break
        gained = False
        for cluster in _clusters(hexes, ids, n):
            key = tuple(cluster.tolist())
            if key in failed:
                continue
            tried += 1
            in_cluster = np.zeros(n, dtype=bool)
            in_cluster[cluster] = True
            move = grow_rings(hexes, in_cluster, MOVE_RINGS)
            piece = hexes[grow_rings(hexes, in_cluster, PIECE_RINGS)[hexes].any(axis=1)]
            sets = [cluster]
            few = np.intersect1d(cluster, corners[farthest & in_cluster[corners]])
            if 0 < few.size < cluster.size:
                sets.append(few)
            best = None
            for chosen in sets:
                W0 = V.copy()
                W0[chosen] = closest_points_on_triangles(V[chosen], sv, st)[0]
                for greedy in (True, False):
                    W = _relax(W0, piece, mesh, h, move, on_boundary, greedy=greedy, tolerance=tolerance)
                    changed = np.any(W != V, axis=1)
                    hx = np.flatnonzero(changed[hexes].any(axis=1))
                    qs = np.flatnonzero(changed[bq].any(axis=1))
                    new_min = scaled_jacobians(W, hexes[hx]).min(axis=1)
                    new_dist = quad_surface_distances(W, bq[qs], sv, st)
                    rank = (int(np.count_nonzero(new_min <= 0)), int(np.count_nonzero(new_dist > tolerance * h)),
                            -float(new_min.min()) if len(hx) else 0.0)
                    if best is None or rank < best[0]:
                        best = (rank, W, hx, qs, new_min, new_dist, len(chosen))
            rank, W, hx, qs, new_min, new_dist, count = best
            inverted_was = int(np.count_nonzero(hex_min[hx] <= 0))
            off_was = int(np.count_nonzero(dist[qs] > tolerance * h))
            new_volume = volume + float(hex_volumes(W, hexes[hx]).sum() - hex_volumes(V, hexes[hx]).sum())
            covered = abs(new_volume / domain - 1) <= max(coverage_tolerance, abs(volume / domain - 1))
            if rank[0] > inverted_was or rank[1] >= off_was or not covered:
                failed.add(key)
                continue
            V, volume = W, new_volume
            hex_min[hx], dist[qs] = new_min, new_dist
            kept += 1
            snapped += count
            gained = True
        if not gained:
            break
    return RimSnap(V, tried, kept, snapped, off_before, int(np.count_nonzero(dist > tolerance * h)),
                   inverted_before, int(np.count_nonzero(hex_min <= 0)))
