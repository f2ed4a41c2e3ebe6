"""Hex extraction from an integer-grid map.

Each hex cell is a unit cube of the parameter lattice. Its centre, a half-integer point, lies in
the parametric image of (generically) one tet; we find the centres in every tet's image, then
locate the eight corners by walking from the centre along the straight parameter segment to each
corner, tet by tet, crossing faces with their transitions (``u' = R u + t`` on cut faces). The
corners found from different cells are the same grid point when their positions coincide.

Tolerance policy
    After rounding, the integer constraints hold to ~1e-10, and grid points that lie on a tet's
    face, edge or vertex are tested with barycentric coordinates ``>= -BARY_EPS`` (1e-7, in a
    parameter space whose tets have size ~1), so a point on a shared face is found from either
    side. Points (cell centres, corners) closer than ``MERGE_RTOL`` times the bounding-box diagonal
    in space are one point.

Cells at the boundary
    A cell is kept when its centre lies in the domain. Where the map's boundary is not on an
    integer plane (boundary faces left without a plane constraint) some of its corners lie beyond
    the surface: their walk leaves the domain, and they are placed by the affine map of the last
    tet the walk crossed (extrapolated; ``extrapolated_vertices`` counts them). Such corners are
    one vertex when closer than ``outside_merge`` hex sizes. The boundary fitting
    (:mod:`boundary_fit`) then moves them onto the surface, so the boundary keeps no notch.

Degenerate regions
    A cell is skipped, and counted by reason, when its centre lies only in tets whose map is
    flipped or degenerate (``det(grad u) <= 0``), when a corner walk crosses such a tet or does
    not arrive within ``MAX_STEPS`` tets, or when two of its corners coincide. The mesher's
    ``untangle_map`` stage (:mod:`foldover`) removes flipped tets first; tets its constraints keep
    flat have a flat image on the boundary, which walks inside the domain rarely cross (none on
    the benchmark meshes). Nothing is output silently broken; inverted but complete cells are kept
    and show in the quality.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.spatial import cKDTree

from .quality import HEX_CORNER_OFFSETS, HEX_FACES

__all__ = ["HexExtraction", "extract_hexes", "BARY_EPS", "MERGE_RTOL", "MAX_STEPS"]

BARY_EPS = 1e-7
MERGE_RTOL = 1e-7
MAX_STEPS = 200
DET_TOL = 1e-12


@dataclass
class HexExtraction:
    """vertices (n, 3), hexes (k, 8) VTK order, skipped: dict reason -> count of skipped cells,
    non_manifold_faces: quads in > 2 hexes (the map's flipped tets are in the mesher's report),
    extrapolated_vertices: vertices beyond the domain's boundary, placed by extrapolating the map
    of the nearest tet (the boundary fitting moves them onto the surface)."""

    vertices: np.ndarray
    hexes: np.ndarray
    skipped: dict = field(default_factory=dict)
    non_manifold_faces: int = 0
    extrapolated_vertices: int = 0


def _merge_points(points, tol):
    """Labels (k,) joining points closer than tol, and the representative index of each label."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    k = len(points)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(k, k)) if len(pairs) else sp.coo_matrix((k, k))
    _, labels = csgraph.connected_components(g, directed=False)
    first = np.full(labels.max() + 1, k, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(k))
    return labels, first


class _Charts:
    """Parametric tets and face transitions for point location and walks."""

    def __init__(self, mesh, corner_uv, face_R, face_t):
        self.mesh = mesh
        self.U = corner_uv  # (m, 4, 3)
        E = np.swapaxes(corner_uv[:, 1:] - corner_uv[:, :1], 1, 2)  # columns U_k - U_0
        ok = np.linalg.det(E) > DET_TOL
        self.positive = ok
        inv = np.zeros_like(E)
        inv[ok] = np.linalg.inv(E[ok])
        self.inv = inv
        self.face_R = face_R
        self.face_t = face_t

    def bary(self, t, q):
        l = np.einsum("kij,kj->ki", self.inv[t], q - self.U[t, 0])
        return np.concatenate([1.0 - l.sum(axis=1, keepdims=True), l], axis=1)

    def world(self, t, lam):
        return np.einsum("kc,kci->ki", lam, self.mesh.vertices[self.mesh.tets[t]])

    def cross(self, t, k, points):
        """Move parameter points (list of (w, 3)) from tets t across their local face k."""
        f = self.mesh.tet_faces[t, k]
        ft = self.mesh.face_tets[f]
        nbr = np.where(ft[:, 0] == t, ft[:, 1], ft[:, 0])
        forward = ft[:, 0] == t
        R, tr = self.face_R[f], self.face_t[f]
        out = []
        for p in points:
            fw = np.einsum("kij,kj->ki", R, p) + tr
            bw = np.einsum("kji,kj->ki", R, p - tr)
            out.append(np.where(forward[:, None], fw, bw))
        return nbr, out


def _cell_centres(ch):
    """Half-integer points inside each positive tet's parametric image: (tet, centre) arrays."""
    U = ch.U
    lo = np.ceil(U.min(axis=1) - 0.5 - BARY_EPS).astype(np.int64)
    hi = np.floor(U.max(axis=1) - 0.5 + BARY_EPS).astype(np.int64)
    n = np.clip(hi - lo + 1, 0, None)
    total = n.prod(axis=1)
    total[~ch.positive] = 0
    t = np.repeat(np.arange(len(U)), total)
    local = np.arange(total.sum()) - np.repeat(np.cumsum(total) - total, total)
    nn = n[t]
    i = local // (nn[:, 1] * nn[:, 2])
    j = (local // nn[:, 2]) % nn[:, 1]
    k = local % nn[:, 2]
    c = lo[t] + np.stack([i, j, k], axis=1) + 0.5
    lam = ch.bary(t, c)
    inside = lam.min(axis=1) >= -BARY_EPS
    return t[inside], c[inside], lam[inside]


def _walk(ch, t, p, q):
    """Straight walk from p (in tet t's chart) to q; returns (tet, barycentric of q, status)
    with status 0 arrived, 1 left the domain (tet and barycentric coordinates, some negative, of
    the last tet inside), 2 crossed a flipped/degenerate tet, 3 step limit."""
    w = len(t)
    t = t.copy()
    p = p.copy()
    q = q.copy()
    status = np.full(w, -1, dtype=np.int64)
    lam_out = np.zeros((w, 4))
    active = np.arange(w)
    for _ in range(MAX_STEPS):
        if active.size == 0:
            break
        ta = t[active]
        lq = ch.bary(ta, q[active])
        arrived = lq.min(axis=1) >= -BARY_EPS
        done = active[arrived]
        status[done] = 0
        lam_out[done] = lq[arrived]
        keep = ~arrived
        active, ta, lq = active[keep], ta[keep], lq[keep]
        if active.size == 0:
            break
        lp = ch.bary(ta, p[active])
        denom = lp - lq
        s = np.where(lq < -BARY_EPS, np.clip(lp, 0.0, None) / np.where(denom > 0, denom, 1.0), np.inf)
        k = np.argmin(s, axis=1)
        sk = s[np.arange(len(k)), k]
        exit_p = p[active] + np.clip(sk, 0.0, 1.0)[:, None] * (q[active] - p[active])
        nbr, (np_, nq) = ch.cross(ta, k, [exit_p, q[active]])
        out = nbr < 0
        # a corner beyond the domain's boundary: extrapolated by the affine map of the last tet
        status[active[out]] = 1
        lam_out[active[out]] = ch.bary(ta[out], q[active[out]])
        bad = ~out & ~ch.positive[np.where(out, 0, nbr)]
        status[active[bad]] = 2
        go = ~out & ~bad
        a = active[go]
        t[a], p[a], q[a] = nbr[go], np_[go], nq[go]
        active = a
    status[status < 0] = 3
    return t, lam_out, status


def extract_hexes(mesh, corner_uv, face_R, face_t, *, hex_size=None, outside_merge=0.35):
    """Hex cells of an integer-grid map.

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    corner_uv : (m, 4, 3) parameter values at each tet's corners
    face_R : (F, 3, 3), face_t : (F, 3) transition ``u_t1 = R u_t0 + t`` per face (t0, t1) =
        ``mesh.face_tets[f]``; identity and zero on glued faces
    hex_size : float, the map's hex edge length in space (default: the median edge of the cells
        whose corners all lie in the domain)
    outside_merge : corners beyond the domain's boundary (where the map's boundary is not on an
        integer plane) are extrapolated from the last tet of their walk; such corners closer than
        this times ``hex_size`` to each other or to a corner in the domain are one vertex

    Returns
    -------
    HexExtraction
    """
    ch = _Charts(mesh, corner_uv, face_R, face_t)
    tol = MERGE_RTOL * mesh.bbox_diagonal
    skipped = {}
    t, c, lam = _cell_centres(ch)
    centre_world = ch.world(t, lam)
    _, first = _merge_points(centre_world, tol)  # a centre on a shared face is found from both sides
    t, c = t[first], c[first]
    n_cells = len(t)
    corners_q = c[:, None, :] - 0.5 + HEX_CORNER_OFFSETS[None]  # (k, 8, 3)
    tt = np.repeat(t, 8)
    pp = np.repeat(c, 8, axis=0)
    qq = corners_q.reshape(-1, 3)
    tend, lam_end, status = _walk(ch, tt, pp, qq)
    status = status.reshape(n_cells, 8)
    # a cell whose centre is in the domain is kept when some corners are beyond its boundary
    cell_status = np.where(status == 1, 0, status).max(axis=1)
    for code, name in {2: "walk through a flipped tet", 3: "walk did not arrive"}.items():
        cnt = int(np.count_nonzero(cell_status == code))
        if cnt:
            skipped[name] = cnt
    good = cell_status == 0
    corner_world = ch.world(tend, lam_end).reshape(n_cells, 8, 3)[good].reshape(-1, 3)
    outside = (status[good] == 1).reshape(-1)
    if hex_size is None:
        inner = ~(status[good] == 1).any(axis=1)
        cw = corner_world.reshape(-1, 8, 3)[inner]
        hex_size = float(np.median(np.linalg.norm(cw[:, 1] - cw[:, 0], axis=1))) if len(cw) else 0.0
    vlabels = _merge_corners(corner_world, outside, tol, outside_merge * hex_size)
    _, vfirst = np.unique(vlabels, return_index=True)
    hexes = vlabels.reshape(-1, 8)
    vertices = corner_world[vfirst]
    s = np.sort(hexes, axis=1)
    repeated = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if repeated.any():
        skipped["coincident corners"] = int(np.count_nonzero(repeated))
        hexes = hexes[~repeated]
        used = np.unique(hexes)
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        vertices, hexes = vertices[used], remap[hexes]
    quads = np.sort(hexes[:, HEX_FACES].reshape(-1, 4), axis=1)
    if len(quads):
        _, counts = np.unique(quads, axis=0, return_counts=True)
        non_manifold = int(np.count_nonzero(counts > 2))
    else:
        non_manifold = 0
    return HexExtraction(vertices=vertices, hexes=hexes.astype(np.int64), skipped=skipped,
                         non_manifold_faces=non_manifold,
                         extrapolated_vertices=int(len(np.unique(vlabels[outside]))))


def _merge_corners(points, outside, tol, outside_tol):
    """Vertex labels (k,) 0..n-1 of corner points (k, 3): corners in the domain (``~outside``)
    closer than ``tol`` are one vertex; an extrapolated corner joins the nearest such vertex within
    ``outside_tol``, else the extrapolated corners within ``outside_tol`` of each other are one."""
    labels = np.zeros(len(points), dtype=np.int64)
    inside = np.flatnonzero(~outside)
    lab_in, first_in = _merge_points(points[inside], tol)
    labels[inside] = lab_in
    n = len(first_in)
    out = np.flatnonzero(outside)
    if out.size == 0:
        return labels
    to_inside = np.full(out.size, -1, dtype=np.int64)
    if n and outside_tol > 0:
        dist, nearest = cKDTree(points[inside[first_in]]).query(points[out], distance_upper_bound=outside_tol)
        to_inside = np.where(np.isfinite(dist), nearest, -1)
    rest = out[to_inside < 0]
    labels[out[to_inside >= 0]] = to_inside[to_inside >= 0]
    lab_out, _ = _merge_points(points[rest], max(outside_tol, tol))
    labels[rest] = n + lab_out
    _, labels = np.unique(labels, return_inverse=True)
    return labels.reshape(-1)
