"""Hex extraction from an integer-grid map.

Each hex cell is a unit cube of the parameter lattice. Its centre, a half-integer point, lies in
the parametric image of (generically) one tet; we find the centres in every tet's image, then
locate the eight corners by walking from the centre along the straight parameter segment to each
corner, tet by tet, crossing faces with their transitions (``u' = R u + t`` on cut faces).

Grid points
    The corners found from different cells are one grid point (one hex vertex) when their
    positions coincide, or when their walks end on the same lattice point of the same chart (the
    tets joined by faces without a transition) closer than ``same_point_merge`` hex sizes: copies
    of a corner beyond the surface extrapolated from different tets, and copies found in two
    sheets where the map folds near a flipped tet, lie apart although they are the same grid
    point (``separated_copies`` counts them). Where a chart wraps around a singular curve, the
    copies found in the domain on the two sides of its cut have different lattice points, related
    by the cut's transition; two such copies closer than ``wrapped_merge`` h, whose keys the
    transition of a cut face within ``wrapped_face_reach`` h maps one to the other, are one grid
    point (else a crack of boundary quads inside the domain is left), as are same-key copies up to
    ``crack_merge`` h apart (off by default); both only where that makes two boundary quads one (a
    key alone is ambiguous where a chart overlaps itself). Two corners of one cell are never joined.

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
    tet the walk crossed (extrapolated; ``extrapolated_vertices`` counts them). Besides their
    lattice point, such a corner joins a corner closer than ``outside_merge`` hex sizes (its copy
    across a cut, whose lattice point differs by the transition) unless that joins two corners of
    one cell (where the map squashes cells to less than ``outside_merge`` h, joining by distance
    alone dropped them as "coincident corners" and left notches in the boundary layer). The
    boundary fitting (:mod:`boundary_fit`) then moves them onto the surface, so the boundary
    keeps no notch.

Degenerate regions
    A walk stops before a tet whose map is flipped or degenerate (``det(grad u) <= 0``). Such a
    blocked corner takes the position of its copies found by other cells' walks (joined as
    above; ``blocked_point_merge`` may reach farther); a cell is skipped, and counted by reason,
    when its centre lies only in such tets, when a blocked corner has no copy found by another walk
    that near ("walk through a flipped tet"), when a corner walk does not arrive within
    ``MAX_STEPS`` tets, or when two of its corners coincide.
    The mesher's ``untangle_map`` stage (:mod:`foldover`) removes flipped tets first; tets its
    constraints keep flat remain (a few cells on the HexMe meshes, e.g. 4 of about 5000 on
    s09u_bridge). Nothing is output silently broken; inverted but complete cells are kept and
    show in the quality.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.spatial import cKDTree

from ..mesh.topology import unique_integer_rows
from .quality import HEX_CORNER_OFFSETS, HEX_FACES
from .refill import fill_cavities, fill_lost_cells
from .wrapped import closing_links, lift_by_key, wrapped_pairs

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
    of the nearest tet (the boundary fitting moves them onto the surface), separated_copies:
    vertices whose copies from different cells lay farther apart than the merge tolerance and
    were joined as one grid point, cell_tets (k,) and cell_centres (k, 3): the tet whose chart
    holds each hex's parameter centre, and that centre (-1 and NaN for the filled cells),
    filled_cells: hexes added where one cell is missing (:mod:`refill`), clamped_corners: corners
    whose extrapolation reached beyond ``extrapolation_reach`` (placed where their walk stopped)."""

    vertices: np.ndarray
    hexes: np.ndarray
    skipped: dict = field(default_factory=dict)
    non_manifold_faces: int = 0
    extrapolated_vertices: int = 0
    separated_copies: int = 0
    cell_tets: np.ndarray = None
    cell_centres: np.ndarray = None
    filled_cells: int = 0
    clamped_corners: int = 0


def _merge_points(points, tol):
    """Labels (k,) joining points closer than tol, and the representative index of each label."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    k = len(points)
    labels = _components(k, _pairs_within(points, tol))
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
    """Straight walk from p (in tet t's chart) to q; returns (tet, barycentric of q, status, q in
    that tet's chart, barycentric of the stop) with status 0 arrived, 1 left the domain (tet and
    barycentric coordinates, some negative, of the last tet inside), 2 crossed a flipped/degenerate
    tet, 3 step limit; the stop is the point where a walk of status 1 or 2 left the last tet (on its
    face), in that tet's barycentric coordinates (zero for the others)."""
    w = len(t)
    t = t.copy()
    p = p.copy()
    q = q.copy()
    status = np.full(w, -1, dtype=np.int64)
    lam_out = np.zeros((w, 4))
    lam_stop = np.zeros((w, 4))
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
        lam_stop[active[out]] = ch.bary(ta[out], exit_p[out])
        bad = ~out & ~ch.positive[np.where(out, 0, nbr)]
        status[active[bad]] = 2
        lam_out[active[bad]] = ch.bary(ta[bad], q[active[bad]])
        lam_stop[active[bad]] = ch.bary(ta[bad], exit_p[bad])
        go = ~out & ~bad
        a = active[go]
        t[a], p[a], q[a] = nbr[go], np_[go], nq[go]
        active = a
    status[status < 0] = 3
    return t, lam_out, status, q, lam_stop


def extract_hexes(mesh, corner_uv, face_R, face_t, *, hex_size=None, outside_merge=0.35, same_point_merge=1.0,
                  found_point_merge=3.0, wrapped_merge=1.0, wrapped_face_reach=2.0, crack_merge=0.0,
                  blocked_point_merge=0.0, extrapolation_reach=3.0):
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
        this times ``hex_size`` to each other or to a corner in the domain are one vertex, unless
        that joins two corners of one cell
    same_point_merge : corners whose walks end on the same lattice point of the same chart are
        one vertex when closer than this times ``hex_size`` (the copies of a grid point beyond
        the surface, extrapolated from different tets, lie apart)
    found_point_merge : a corner beyond the surface (or behind a flat tet) whose lattice point and
        chart another cell's walk found in the domain joins the nearest such copy closer than this
        times ``hex_size`` (next to squashed tets the extrapolation lands up to a few h away)
    blocked_point_merge : the same for a corner whose walk a flat or flipped tet stopped, up to
        this times ``hex_size`` if larger (else its cell is skipped: "walk through a flipped tet");
        off by default: 6 recovered s12u's lost cell (18 -> 14 quads off) but inverted n14u's
    wrapped_merge : two corners in the domain closer than this times ``hex_size`` whose keys the
        transition of a cut face near them maps one to the other are one vertex: copies found on
        either side of a cut where a chart wraps around a singular curve (0 turns it off)
    wrapped_face_reach : the cut faces whose transitions count for a corner lie within this times
        ``hex_size`` of it
    extrapolation_reach : a corner beyond the surface or behind a flat tet is placed by the affine
        map of the last tet its walk crossed, but at most this times ``hex_size`` from the point
        where the walk left that tet (else at that point; ``HexExtraction.clamped_corners``)
    crack_merge : corners in the domain with the same key closer than this times ``hex_size``
        are one vertex where that closes a crack (as the wrapped links: two boundary quads made one);
        off by default: 3 closed s09u's crack (10 -> 6 quads off) but folded cells on n14u (12 -> 22)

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
    tend, lam_end, status, q_end, lam_stop = _walk(ch, tt, pp, qq)
    status = status.reshape(n_cells, 8)
    # a cell whose centre is in the domain is kept when some corners are beyond its boundary, and
    # when a corner's walk is blocked by a flipped tet but another cell's walk finds that corner
    cell_status = np.where((status == 1) | (status == 2), 0, status).max(axis=1)
    if np.any(cell_status == 3):
        skipped["walk did not arrive"] = int(np.count_nonzero(cell_status == 3))
    good = cell_status == 0
    cell_t, cell_c = t[good], c[good]
    slots = np.repeat(good, 8)
    corner_world = ch.world(tend[slots], lam_end[slots])
    outside = (status[good] == 1).reshape(-1)
    blocked = (status[good] == 2).reshape(-1)
    if hex_size is None:
        inner = ~(status[good] == 1).any(axis=1)
        cw = corner_world.reshape(-1, 8, 3)[inner]
        hex_size = float(np.median(np.linalg.norm(cw[:, 1] - cw[:, 0], axis=1))) if len(cw) else 0.0
    # the affine map of a nearly flat tet sends a corner beyond it by 1 / (its smallest singular
    # value) (s16u_torus: 229 h); a corner placed farther than the reach from where its walk left
    # the last tet is put there instead, on that tet's face
    stop_world = ch.world(tend[slots], lam_stop[slots])
    beyond_reach = (outside | blocked) & (np.linalg.norm(corner_world - stop_world, axis=1)
                                          > extrapolation_reach * hex_size)
    corner_world[beyond_reach] = stop_world[beyond_reach]
    # the grid point of each corner: its lattice point in the chart of the tet its walk ended in
    chart = _chart_ids(mesh, face_R, face_t)
    keys = np.concatenate([chart[tend[slots], None].astype(np.float64), np.round(q_end[slots], 6)], axis=1)
    wrapped = wrapped_pairs(mesh, chart, face_R, face_t, corner_world, keys, tol=wrapped_merge * hex_size,
                            face_reach=wrapped_face_reach * hex_size)
    vlabels = _corner_vertices(corner_world, outside | blocked, keys, np.repeat(np.arange(int(good.sum())), 8),
                               tol=tol, outside_tol=outside_merge * hex_size,
                               same_point_tol=same_point_merge * hex_size,
                               found_tol=found_point_merge * hex_size, wrapped=wrapped,
                               crack_tol=crack_merge * hex_size, blocked=blocked,
                               blocked_tol=blocked_point_merge * hex_size,
                               cell_corners=np.arange(8 * int(good.sum())).reshape(-1, 8))
    # a blocked corner's position is known only from a copy found by an unblocked walk
    found = np.zeros(int(vlabels.max()) + 1 if len(vlabels) else 0, dtype=bool)
    found[vlabels[~blocked]] = True
    lost = ~found[vlabels].reshape(-1, 8).all(axis=1)
    lost_corners = np.zeros((0, 8), dtype=np.int64)  # the lost cells' corners' vertices (-1: none)
    if lost.any():
        skipped["walk through a flipped tet"] = int(np.count_nonzero(lost))
        keep = np.repeat(~lost, 8)
        cell_t, cell_c = cell_t[~lost], cell_c[~lost]
        corner_world, outside, blocked = corner_world[keep], outside[keep], blocked[keep]
        old, lost_corners = np.unique(vlabels[keep]), vlabels.reshape(-1, 8)[lost]
        if len(old):
            at = np.minimum(np.searchsorted(old, lost_corners), len(old) - 1)
            lost_corners = np.where((old[at] == lost_corners) & found[lost_corners], at, -1)
        else:  # every cell lost: no vertex is left for their corners
            lost_corners = np.full_like(lost_corners, -1)
        _, vlabels = np.unique(vlabels[keep], return_inverse=True)
        vlabels = vlabels.reshape(-1)
    hexes = vlabels.reshape(-1, 8)
    vertices = _vertex_positions(corner_world, outside | blocked, vlabels)
    spread = np.zeros(len(vertices))
    np.maximum.at(spread, vlabels, np.linalg.norm(corner_world - vertices[vlabels], axis=1))
    separated = int(np.count_nonzero(spread > tol))
    # vertices placed by extrapolation only (no copy of theirs was found in the domain)
    found_inside = np.zeros(len(vertices), dtype=bool)
    found_inside[vlabels[~outside & ~blocked]] = True
    s = np.sort(hexes, axis=1)
    repeated = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if repeated.any():
        skipped["coincident corners"] = int(np.count_nonzero(repeated))
        hexes = hexes[~repeated]
        cell_t, cell_c = cell_t[~repeated], cell_c[~repeated]
        used = np.unique(hexes)
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        vertices, hexes, found_inside = vertices[used], remap[hexes], found_inside[used]
        lost_corners = np.where(lost_corners >= 0, remap[np.maximum(lost_corners, 0)], -1)
    filled = fill_cavities(vertices, hexes)
    if len(lost_corners):  # notches of lost cells whose other corners are known (:mod:`refill`)
        filled = np.concatenate([filled, fill_lost_cells(vertices, np.concatenate([hexes, filled]), lost_corners)])
    if len(filled):
        hexes = np.concatenate([hexes, filled])
        cell_t = np.concatenate([cell_t, np.full(len(filled), -1, dtype=cell_t.dtype)])
        cell_c = np.concatenate([cell_c, np.full((len(filled), 3), np.nan)])
    quads = np.sort(hexes[:, HEX_FACES].reshape(-1, 4), axis=1)
    if len(quads):
        _, counts = unique_integer_rows(quads, return_counts=True)
        non_manifold = int(np.count_nonzero(counts > 2))
    else:
        non_manifold = 0
    return HexExtraction(vertices=vertices, hexes=hexes.astype(np.int64), skipped=skipped,
                         non_manifold_faces=non_manifold,
                         extrapolated_vertices=int(np.count_nonzero(~found_inside)),
                         separated_copies=separated, cell_tets=cell_t, cell_centres=cell_c,
                         filled_cells=int(len(filled)), clamped_corners=int(np.count_nonzero(beyond_reach)))


def _chart_ids(mesh, face_R, face_t):
    """(m,) chart of each tet: the components of tets joined by faces with the identity transition."""
    ft = mesh.face_tets
    glued = (ft[:, 1] >= 0) & np.all(face_R == np.eye(3), axis=(1, 2)) & np.all(face_t == 0, axis=1)
    m = mesh.n_tets
    g = sp.coo_matrix((np.ones(int(glued.sum())), (ft[glued, 0], ft[glued, 1])), shape=(m, m))
    return csgraph.connected_components(g, directed=False)[1]


def _pairs_within(points, tol):
    if len(points) < 2 or tol <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    return cKDTree(points).query_pairs(tol, output_type="ndarray").astype(np.int64)


def _components(n, pairs):
    if len(pairs) == 0:
        return np.arange(n)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return csgraph.connected_components(g, directed=False)[1]


def _conflicted(labels, cells):
    """(labels.max() + 1,) bool: the label holds two corners of one cell."""
    order = np.lexsort((cells, labels))
    l, c = labels[order], cells[order]
    dup = (l[1:] == l[:-1]) & (c[1:] == c[:-1])
    bad = np.zeros(labels.max() + 1 if len(labels) else 0, dtype=bool)
    bad[l[1:][dup]] = True
    return bad


def _nearest_found(lifted, outside, found_tol):
    """(p, 2) links of each extrapolated point (``outside``) to the nearest point in the domain of
    its own slab of ``lifted`` (the same lattice point) within ``found_tol``."""
    out, inside = np.flatnonzero(outside), np.flatnonzero(~outside)
    if len(out) == 0 or len(inside) == 0 or found_tol <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    d, j = cKDTree(lifted[inside]).query(lifted[out], distance_upper_bound=found_tol)
    hit = np.isfinite(d)
    return np.stack([out[hit], inside[j[hit]]], axis=1).astype(np.int64)


def _corner_vertices(points, outside, keys, cells, *, tol, outside_tol, same_point_tol, found_tol=0.0,
                     wrapped=None, crack_tol=0.0, cell_corners=None, blocked=None, blocked_tol=0.0):
    """Vertex labels (k,) 0..n-1 of corner points (k, 3).

    Links, from the most trusted: corners in the domain closer than ``tol`` (the same point of the
    map); corners with the same ``keys`` row (chart, lattice point) closer than ``same_point_tol``
    (copies of a grid point extrapolated from different tets, or reached in two sheets of a map
    folded near a flipped tet); an extrapolated corner and the nearest corner in the domain with
    its ``keys`` row closer than ``found_tol`` (a walk that left the domain, or a flat tet stopped,
    next to squashed tets, whose affine extrapolation lands far from the grid point another cell's
    walk found), or than ``blocked_tol`` for the corners ``blocked`` (k,) bool a flat tet stopped
    (3.04 h off on s12u); an extrapolated corner and any corner closer than ``outside_tol`` (copies
    across a cut); ``wrapped`` (p, 2) links and same-``keys`` corners closer than ``crack_tol``,
    both in the domain (else cells inverted in the fit on s11u/s15u) and only where they close a
    crack between boundary quads of the cells ``cell_corners`` (c, 8) (:func:`wrapped.closing_links`;
    by key alone distinct grid points near a singular curve were joined on n08u). A set of links
    that would join two corners of one cell (``cells`` (k,): distinct grid points) is dropped in
    the components it would join so."""
    k = len(points)
    inside = np.flatnonzero(~outside)
    exact = inside[_pairs_within(points[inside], tol)]
    # same lattice point: points lifted into separate slabs per key, so pairs only form within one
    _, key_id = np.unique(keys, axis=0, return_inverse=True)
    lifted, _ = lift_by_key(points, key_id.reshape(-1), max(same_point_tol, found_tol, crack_tol, blocked_tol))
    same = _pairs_within(lifted, same_point_tol)
    found = _nearest_found(lifted, outside, found_tol)
    if blocked is not None and blocked_tol > found_tol:
        far = _nearest_found(lifted, outside, blocked_tol)
        found = np.concatenate([found, far[blocked[far[:, 0]]]])
    near = _pairs_within(points, outside_tol)
    near = near[outside[near].any(axis=1)]
    pairs = exact
    wrapped = np.zeros((0, 2), dtype=np.int64) if wrapped is None else wrapped
    # copies of a grid point left apart on two sides of a crack (same key, or related by a cut)
    crack = np.concatenate([wrapped, _pairs_within(lifted, crack_tol) if crack_tol > same_point_tol else wrapped[:0]])
    crack = crack[~outside[crack].any(axis=1)]
    for extra in (same, found, near, crack):
        if extra is crack and len(extra):
            if cell_corners is None:
                raise ValueError("crack links need cell_corners (the crack they close is checked)")
            extra = extra[closing_links(extra, _components(k, pairs), cell_corners)]
        trial = np.concatenate([pairs, extra])
        labels = _components(k, trial)
        bad = _conflicted(labels, cells)
        if bad.any():
            extra = extra[~bad[labels[extra[:, 0]]]]
            trial = np.concatenate([pairs, extra])
        pairs = trial
    return _components(k, pairs)


def _vertex_positions(points, outside, labels):
    """(n, 3) position of each vertex label: the mean of its copies found in the domain (apart only
    where the map folds), else of its extrapolated copies."""
    n = int(labels.max()) + 1 if len(labels) else 0
    w = np.where(outside, 0.0, 1.0)
    has_inside = np.bincount(labels, weights=w, minlength=n) > 0
    w = np.where(has_inside[labels], w, 1.0)
    tot = np.bincount(labels, weights=w, minlength=n)
    return np.stack([np.bincount(labels, weights=w * points[:, i], minlength=n) for i in range(3)], 1) / tot[:, None]
