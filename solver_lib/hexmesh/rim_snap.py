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

The others have every corner on the surface but an edge (or the middle) cut across a crease
between corners on its two sides, the pulls blocked by the poor hexes around (s06u's
dodecahedron, 0.3 h; the rim of s05u's sphere on the cube, 0.5 h): the corners of that edge are
snapped onto their closest crease points instead (:func:`_crease_groups`), one at a time, and
recover the same way.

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
from .closest import closest_on_segments, closest_points_on_triangles
from .quality import (BOUNDARY_TOLERANCE, COVERAGE_TOLERANCE, boundary_quads, hex_volumes, quad_samples,
                      quad_surface_distances, scaled_jacobians)
from .untangle import boundary_quad_vertices, untangle_hexes
from .untangle_slab import SolveBudget, grow_rings, hex_components, untangle_hexes_slab

__all__ = ["snap_off_corners", "snap_may_mend", "RimSnap"]

#: vertex rings around a cluster's corners that the greedy untangling may move
MOVE_RINGS = 2
#: vertex rings around a cluster's corners whose hexes form the piece it is mended in (the slab
#: untangling moves the vertices within two rings of the hexes left inverted, so the piece reaches
#: past them: a move that still reaches its edge is judged on the whole mesh all the same)
PIECE_RINGS = 6
#: boundary edges whose faces' normals are farther apart than this (degrees) are the creases that
#: the corners of a quad cut across one are snapped onto
CREASE_DEG = 30.0
#: at most this many groups of corners are tried onto creases in all (each try is up to ten
#: recoveries of the piece around, seconds each on HexMe's meshes)
MAX_CREASE_GROUPS = 4
#: :func:`snap_may_mend`'s near miss: inverted hexes plus quads off at most this share of the hexes
NEAR_MISS = 0.01
#: at most this many groups (far corners and creases) are tried in all: each costs seconds to
#: minutes, and the meshes it mends needed a few (s09u 1, s11u 5); HexMe i01u's 13 groups
#: took 700 s and left 32 quads off
MAX_TRIES = 24
#: the work of the recoveries' slab solves (:class:`untangle_slab.SolveBudget`: energy
#: evaluations times the vertices they move, about 50k a second on one core) is at most this in
#: all, and no group is tried once it is spent, so the snap's cost has a bound that does not depend
#: on the machine's speed. The snaps on HexMe's valid meshes spent up to 6.5M (n05u at 1.04 h), the first
#: attempts retried to them up to 15.8M (n05u: 38 quads off to 5) and 10.4M (n14u); i01u's first
#: attempt, unbounded, 700 s for 59 quads off to 32
MAX_WORK = 20_000_000
#: the judge's samples (quality.quad_samples: index 3 t + s for s, t in 0, 1/2, 1) -> the quad corners
#: on whose edge (or middle) each lies
_SAMPLE_CORNERS = [[0], [0, 1], [1], [0, 3], [0, 1, 2, 3], [1, 2], [3], [3, 2], [2]]


@dataclass(frozen=True)
class RimSnap:
    """vertices (n, 3); clusters of far corners tried and kept (int); snapped corners (int, of the
    clusters kept); quads off the surface and inverted hexes before and after (int); the work
    spent (int) and whether the bound on it stopped the tries."""

    vertices: np.ndarray
    clusters: int
    kept: int
    snapped: int
    off_before: int
    off_after: int
    inverted_before: int
    inverted_after: int
    work: int = 0
    out_of_work: bool = False


def _clusters(hexes, ids, n):
    """The corners ``ids`` in groups joined by shared hexes: a list of int arrays, in order of
    their smallest vertex id."""
    mark = np.zeros(n, dtype=bool)
    mark[ids] = True
    label = hex_components(hexes, mark, n)[ids]
    order = np.argsort(label, kind="stable")
    groups = np.split(ids[order], np.flatnonzero(np.diff(label[order])) + 1)
    return sorted(groups, key=lambda g: int(g.min()))


def _closest_on_segments(points, a, b, *, chunk=1 << 18):
    """(p, 3) the closest points of the segments a[i]-b[i] ((s, 3) each) to points (p, 3); the
    point-segment pairs are formed in blocks of about ``chunk``."""
    out = np.empty((len(points), 3))
    step = max(1, chunk // max(len(a), 1))
    for i in range(0, len(points), step):
        p = points[i:i + step, None, :]  # (c, 1, 3)
        foot = closest_on_segments(p, a, b)  # (c, s, 3)
        d = foot - p
        out[i:i + step] = foot[np.arange(len(foot)), np.argmin(np.einsum("csj,csj->cs", d, d), axis=1)]
    return out


def _crease_groups(V, hexes, quads, mesh, h, *, crease_reach, max_groups, skip=(), crease_deg=CREASE_DEG, max_sets=4):
    """The snaps onto the surface's creases, for the boundary quads ``quads`` (q, 4) off the
    surface with every corner within the tolerance of it: an edge (or the middle) cuts across a
    crease between corners on its two sides. The corners of the farthest sample's edge (all four
    for the middle) within ``crease_reach`` h of a crease (boundary edges whose normals are more
    than ``crease_deg`` apart) and not on it are grouped by shared hexes; each group's tries: each
    corner alone onto its closest crease point, nearest first (at most ``max_sets``), then all of
    them; at most ``max_groups`` groups (not among the keys ``skip``), those nearest a crease
    first (each try costs a recovery). Returns a list of (key, cluster (c,) int, [(corners,
    target(W) -> (len(corners), 3))])."""
    if len(quads) == 0:
        return []
    edges, angles = mesh.dihedral_deviation_deg()
    crease = edges[angles > crease_deg]
    if len(crease) == 0:
        return []
    a, b = mesh.vertices[crease[:, 0]], mesh.vertices[crease[:, 1]]
    samples = quad_samples(V[quads])  # (q, 9, 3)
    worst = closest_points_on_triangles(samples.reshape(-1, 3), mesh.vertices, mesh.boundary_faces)[1]
    worst = np.argmax(worst.reshape(len(quads), 9), axis=1)
    ids = np.unique(np.concatenate([quads[i, _SAMPLE_CORNERS[j]] for i, j in enumerate(worst)]))
    gap = np.linalg.norm(_closest_on_segments(V[ids], a, b) - V[ids], axis=1)
    ids, gap = ids[(gap > 1e-6 * h) & (gap <= crease_reach * h)], gap[(gap > 1e-6 * h) & (gap <= crease_reach * h)]
    if ids.size == 0:
        return []
    rank = np.empty(len(V))
    rank[ids] = gap
    groups = []
    clusters = [c for c in _clusters(hexes, ids, len(V)) if ("crease",) + tuple(c.tolist()) not in skip]
    clusters = sorted(clusters, key=lambda c: float(rank[c].min()))[:max_groups]
    for cluster in sorted(clusters, key=lambda c: int(c.min())):
        singles = cluster[np.argsort(rank[cluster], kind="stable")][:max_sets]
        sets = [c[None] for c in singles] + ([cluster] if cluster.size > 1 else [])
        groups.append((("crease",) + tuple(cluster.tolist()), cluster,
                       [(c, lambda W, c=c: _closest_on_segments(W[c], a, b)) for c in sets]))
    return groups


def _relax(W, piece, mesh, h, move, on_boundary, *, greedy, tolerance, budget):
    """The hexes ``piece`` (p, 8) around the snapped corners recover: the greedy untangling of the
    vertices ``move`` (n,) bool (those on boundary quads sliding on the surface) if ``greedy``,
    the slab untangling (its solves drawing on ``budget``, a :class:`untangle_slab.SolveBudget`),
    then the near-miss pulls. W (n, 3) is not changed; returns a new array."""
    sv, st = mesh.vertices, mesh.boundary_faces
    if greedy:
        slide = on_boundary & move
        W = untangle_hexes(W, piece, fixed=~move | on_boundary, slide=slide,
                           project=lambda p: closest_points_on_triangles(p, sv, st)[0],
                           surface=(sv, st), tolerance=tolerance * h)[0]
    W = untangle_hexes_slab(W, piece, hex_size=h, surface=(sv, st), tolerance=tolerance, budget=budget)[0]
    return pull_quads_to_surface(W, piece, mesh, hex_size=h, tolerance=tolerance)[0]


def snap_may_mend(vertices, hexes, mesh, *, hex_size, quads_off, near_miss=NEAR_MISS):
    """Whether :func:`snap_off_corners` should run on a mesh with ``quads_off`` (int) boundary
    quads off the surface: where no hex is inverted; else only on a near miss (inverted hexes plus
    quads off at most ``near_miss`` of the hexes) whose inverted hexes all lie in the pieces the
    snap mends (within :data:`PIECE_RINGS` vertex rings of the quads off), as its recovery can
    untangle those (HexMe n02u at 1.04 h: 1 inverted and 28 quads off -> none and 2). Where many
    stay inverted it made no mesh valid and its slab solves took 100-600 s (n01u-n10u).

    vertices (n, 3), hexes (k, 8) VTK order, mesh the domain (tetmesh.TetMesh), hex_size h."""
    inverted = scaled_jacobians(vertices, hexes).min(axis=1) <= 0
    if not inverted.any():
        return True
    if int(inverted.sum()) + quads_off > near_miss * len(hexes):
        return False
    quads = boundary_quads(hexes)[0]
    off = quad_surface_distances(vertices, quads, mesh.vertices, mesh.boundary_faces) > BOUNDARY_TOLERANCE * hex_size
    mark = np.zeros(len(vertices), dtype=bool)
    mark[quads[off].ravel()] = True
    return bool(grow_rings(hexes, mark, PIECE_RINGS)[hexes[inverted]].any(axis=1).all())


def snap_off_corners(vertices, hexes, mesh, *, hex_size, tolerance=BOUNDARY_TOLERANCE, min_offset=0.05, passes=2,
                     coverage_tolerance=COVERAGE_TOLERANCE, crease_reach=1.5):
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
    no farther than before). The quads off with every corner within ``tolerance`` h (an edge or
    the middle across a crease) try the corners of their farthest sample's edge within ``crease_reach`` h of
    a crease onto it instead (:func:`_crease_groups`, at most :data:`MAX_CREASE_GROUPS` groups
    in all), judged the same way. At most :data:`MAX_TRIES` groups in all, and none once the
    recoveries' slab solves have spent :data:`MAX_WORK`.
    Up to ``passes`` rounds over the quads still off. Returns :class:`RimSnap`.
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
    budget = SolveBudget(MAX_WORK)
    crease_budget = MAX_CREASE_GROUPS
    for _ in range(passes):
        off = np.flatnonzero(dist > tolerance * h)
        if off.size == 0:
            break
        corners = bq[off]  # (q, 4)
        _, cd, _ = closest_points_on_triangles(V[corners.ravel()], sv, st)
        cd = cd.reshape(corners.shape)
        far = cd > min_offset * h
        farthest = far & (cd >= 0.5 * cd.max(axis=1, keepdims=True))
        groups = []  # (key, cluster, [(corners to move, their targets)])
        ids = np.unique(corners[far])
        for cluster in _clusters(hexes, ids, n) if ids.size else []:
            sets = [cluster]
            in_cluster = np.zeros(n, dtype=bool)
            in_cluster[cluster] = True
            few = np.intersect1d(cluster, corners[farthest & in_cluster[corners]])
            if 0 < few.size < cluster.size:
                sets.append(few)
            groups.append((("far",) + tuple(cluster.tolist()), cluster,
                           [(c, lambda W, c=c: closest_points_on_triangles(W[c], sv, st)[0]) for c in sets]))
        # the quads whose corners are all within the tolerance: an edge or the middle is off
        crease = _crease_groups(V, hexes, corners[cd.max(axis=1) <= tolerance * h], mesh, h, crease_reach=crease_reach,
                                max_groups=crease_budget, skip=failed)
        crease_budget -= len(crease)
        groups += crease
        if not groups:
            break
        gained = False
        for key, cluster, sets in groups:
            if key in failed:
                continue
            if tried == MAX_TRIES or budget.exhausted:
                break
            tried += 1
            in_cluster = np.zeros(n, dtype=bool)
            in_cluster[cluster] = True
            move = grow_rings(hexes, in_cluster, MOVE_RINGS)
            piece = hexes[grow_rings(hexes, in_cluster, PIECE_RINGS)[hexes].any(axis=1)]
            best = None
            for chosen, target in sets:
                W0 = V.copy()
                W0[chosen] = target(V)
                for greedy in (True, False):
                    W = _relax(W0, piece, mesh, h, move, on_boundary, greedy=greedy, tolerance=tolerance,
                               budget=budget)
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
        if not gained or budget.exhausted:
            break
    return RimSnap(V, tried, kept, snapped, off_before, int(np.count_nonzero(dist > tolerance * h)),
                   inverted_before, int(np.count_nonzero(hex_min <= 0)), budget.spent, budget.exhausted)
