"""Hex quality: scaled Jacobian at the eight corners, VTK / Medit vertex order, and the one judge
of a valid hex mesh (:func:`judge_validity`, its verdict a :class:`Validity`).

VTK order: 0-3 the bottom face counterclockwise seen from the top, 4-7 the top face above them,
i.e. parameter offsets (0,0,0) (1,0,0) (1,1,0) (0,1,0) (0,0,1) (1,0,1) (1,1,1) (0,1,1).
"""

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..core.vectors import cross
from ..mesh.topology import unique_integer_rows

__all__ = ["HEX_CORNER_OFFSETS", "HEX_FACES", "HEX_EDGES", "scaled_jacobians", "quality_stats", "hex_edge_valences",
           "hex_volumes", "point_triangle_distances", "surface_distances", "quad_samples", "quad_normals",
           "quad_surface_distances", "boundary_quads", "Validity", "judge_validity",
           "BOUNDARY_TOLERANCE", "COVERAGE_TOLERANCE"]

HEX_CORNER_OFFSETS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                               [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)
#: the three neighbours of each corner in right-handed order
_CORNER_NEIGHBOURS = np.array([[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7],
                               [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]])
#: quad faces with outward right-hand normals
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
HEX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                      [0, 4], [1, 5], [2, 6], [3, 7]])


def scaled_jacobians(vertices, hexes):
    """Scaled Jacobian at each corner, (m, 8): ``det(e1, e2, e3) / (|e1| |e2| |e3|)`` of the three
    edges leaving the corner. 1 for a cube, <= 0 for an inverted corner; 0 for a zero-length edge.

    vertices : (n, 3); hexes : (m, 8) int in VTK order.
    """
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(hexes, dtype=np.int64)]  # (m, 8, 3)
    e = p[:, _CORNER_NEIGHBOURS] - p[:, :, None, :]  # (m, 8, 3, 3)
    det = np.einsum("mci,mci->mc", e[:, :, 0], cross(e[:, :, 1], e[:, :, 2]))
    norms = np.linalg.norm(e, axis=-1).prod(axis=-1)
    return np.divide(det, norms, out=np.zeros_like(det), where=norms > 0)


def quality_stats(sj):
    """Summary of per-corner scaled Jacobians (m, 8): per-hex min, and over hexes min / mean of
    the per-hex minimum, mean over all corners, fractions of hexes with min SJ > 0.5 and > 0."""
    sj = np.asarray(sj, dtype=np.float64).reshape(-1, 8)
    if len(sj) == 0:
        return {"hexes": 0, "min": float("nan"), "mean_min": float("nan"), "mean": float("nan"),
                "frac_above_0.5": float("nan"), "frac_above_0": float("nan")}
    hmin = sj.min(axis=1)
    return {"hexes": int(len(sj)), "min": float(hmin.min()), "mean_min": float(hmin.mean()),
            "mean": float(sj.mean()), "frac_above_0.5": float(np.mean(hmin > 0.5)),
            "frac_above_0": float(np.mean(hmin > 0))}


def hex_edge_valences(hexes):
    """Unique edges of a hex mesh with the number of hexes around each.

    Returns ``edges`` (E, 2) sorted vertex pairs, ``valence`` (E,) and ``interior`` (E,) bool: no
    boundary quad (a quad of one hex only) contains the edge. Interior edges of valence != 4 are
    the irregular edges of the hex mesh.
    """
    hexes = np.asarray(hexes, dtype=np.int64)
    n = int(hexes.max()) + 1 if len(hexes) else 0
    e = np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1)
    keys = e[:, 0] * n + e[:, 1]
    uniq, inverse, valence = np.unique(keys, return_inverse=True, return_counts=True)
    edges = np.stack([uniq // max(n, 1), uniq % max(n, 1)], axis=1)
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, qinv, qcount = unique_integer_rows(np.sort(quads, axis=1), return_inverse=True, return_counts=True)
    boundary_quads = quads[qcount[qinv.reshape(-1)] == 1]
    interior = np.ones(len(uniq), dtype=bool)
    if len(boundary_quads):
        be = np.sort(boundary_quads[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), axis=1)
        interior[np.searchsorted(uniq, be[:, 0] * n + be[:, 1])] = False
    return edges, valence, interior


# ------------------------------------------------------------------------------ the judge of validity
#: a boundary quad of a valid mesh lies on the domain's surface within this fraction of h (see
#: docs/hexmesh_validity.md: a missing or notched cell exposes quads about h deep, a quad on a
#: surface of radius R >= 2.5 h strays at most h^2 / 4R <= 0.1 h)
BOUNDARY_TOLERANCE = 0.1
#: a valid mesh's hex volume is within this fraction of the tet mesh's volume
COVERAGE_TOLERANCE = 0.01
#: bilinear sample points of a quad, (s, t) in [0, 1]^2: corners, edge midpoints, centre
_QUAD_SAMPLES = np.array([(s, t) for t in (0.0, 0.5, 1.0) for s in (0.0, 0.5, 1.0)])
#: 2-point Gauss rule on [0, 1]: det J of a trilinear map has degree 2 per variable, so 2^3
#: points integrate it exactly
_GAUSS = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


def hex_volumes(vertices, hexes):
    """Signed volume of each trilinear hex (m,), exact (2 x 2 x 2 Gauss rule on det J); negative
    for an inside-out hex. vertices (n, 3), hexes (m, 8) VTK order."""
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(hexes, dtype=np.int64)]  # (m, 8, 3)
    o = HEX_CORNER_OFFSETS.astype(np.float64)
    vol = np.zeros(len(p))
    for x in _GAUSS:
        for y in _GAUSS:
            for z in _GAUSS:
                q = np.array([x, y, z])
                # d/dq_k of the trilinear shape functions prod_j (o_j q_j + (1 - o_j)(1 - q_j))
                w = np.where(o == 1, q, 1 - q)  # (8, 3)
                dw = np.where(o == 1, 1.0, -1.0)
                grads = np.stack([dw[:, k] * np.prod(np.delete(w, k, axis=1), axis=1) for k in range(3)], 1)
                jac = np.einsum("mci,ck->mik", p, grads)  # (m, 3, 3)
                vol += np.linalg.det(jac) / 8.0
    return vol


def _segment_distances(p, a, b):
    # the judge's own point-segment distance: it imports nothing of the stages it judges
    ab = b - a
    t = np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    return np.linalg.norm(a + np.clip(t, 0, 1)[:, None] * ab - p, axis=1)


def point_triangle_distances(points, a, b, c):
    """Exact Euclidean distance from each point (k, 3) to its triangle (a, b, c each (k, 3)): the
    distance to the plane where the point projects inside, else to the nearest edge."""
    points, a, b, c = (np.asarray(x, dtype=np.float64) for x in (points, a, b, c))
    n = cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)
    d = points - a
    # barycentric coordinates of the projection (Cramer on the triangle's plane)
    u = np.einsum("ij,ij->i", cross(d, c - a), n)  # weight of b times nn
    v = np.einsum("ij,ij->i", cross(b - a, d), n)  # weight of c times nn
    inside = (nn > 0) & (u >= 0) & (v >= 0) & (u + v <= nn)
    edge = np.minimum(np.minimum(_segment_distances(points, a, b), _segment_distances(points, b, c)),
                      _segment_distances(points, c, a))
    plane = np.abs(np.einsum("ij,ij->i", d, n)) / np.sqrt(np.where(nn > 0, nn, 1.0))
    return np.where(inside, plane, edge)


def surface_distances(points, vertices, triangles, *, k=8, upper=None):
    """Exact distance from each point (p, 3) to the triangle surface (vertices (n, 3), triangles
    (t, 3)), (p,).

    The ``k`` triangles whose centroids are nearest give an upper bound ``d0`` of the distance;
    every triangle closer than that has its centroid within ``d0 + r`` (``r`` the largest
    centroid-to-corner distance), so those are the only other candidates (a cKDTree ball query,
    needed only where the ball reaches past the ``k`` nearest). A point far from the surface
    still needs many triangles.

    upper : optional float or (p,) floats. Callers that only compare with a tolerance pass it:
        distances up to ``upper`` are exact, and a point farther than its ``upper`` gets a value
        in (upper, its distance], found without the triangles beyond ``upper``.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles, dtype=np.int64)]  # (t, 3, 3)
    if len(points) == 0 or len(tri) == 0:
        return np.full(len(points), np.inf)
    centroids = tri.mean(axis=1)
    radius = float(np.linalg.norm(tri - centroids[:, None], axis=2).max())
    tree = cKDTree(centroids)
    kk = min(k, len(tri))
    cd, ci = tree.query(points, k=kk)
    cd, ci = cd.reshape(len(points), kk), ci.reshape(len(points), kk)
    t = tri[ci.ravel()]
    out = point_triangle_distances(np.repeat(points, kk, axis=0), t[:, 0], t[:, 1], t[:, 2]).reshape(-1, kk).min(axis=1)
    reach = out + radius
    if upper is not None:
        upper = np.broadcast_to(np.asarray(upper, dtype=np.float64), (len(points),))
        reach = np.minimum(reach, upper + radius)
    need = np.flatnonzero((reach > cd[:, -1]) & (kk < len(tri)))
    if need.size:
        balls = tree.query_ball_point(points[need], r=reach[need], return_sorted=False)
        sizes = np.fromiter(map(len, balls), dtype=np.int64, count=len(balls))
        has = sizes > 0
        if has.any():
            cand = np.fromiter(itertools.chain.from_iterable(balls), dtype=np.int64, count=int(sizes.sum()))
            owner = np.repeat(need, sizes)
            t = tri[cand]
            d = point_triangle_distances(points[owner], t[:, 0], t[:, 1], t[:, 2])
            starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])[has]
            out[need[has]] = np.minimum(out[need[has]], np.minimum.reduceat(d, starts))
    if upper is not None:
        # beyond ``upper`` the triangles outside the ball may be closer than the value found
        beyond = out > upper
        out[beyond] = np.minimum(out[beyond], np.nextafter(upper[beyond], np.inf))
    return out


def quad_samples(P):
    """(q, 9, 3) the judge's bilinear sample points (:data:`_QUAD_SAMPLES`: corners, edge
    midpoints, centre) of quads P (q, 4, 3)."""
    s, t = _QUAD_SAMPLES[:, 0, None], _QUAD_SAMPLES[:, 1, None]
    return ((1 - s) * (1 - t) * P[:, None, 0] + s * (1 - t) * P[:, None, 1] + s * t * P[:, None, 2]
            + (1 - s) * t * P[:, None, 3])


def quad_normals(P):
    """(q, 3) unit normals of quads P (q, 4, 3), from the cross product of their diagonals
    (outward for boundary quads in :data:`HEX_FACES` order)."""
    qn = cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    qn /= np.maximum(np.linalg.norm(qn, axis=1), 1e-300)[:, None]
    return qn


def quad_surface_distances(vertices, quads, surface_vertices, surface_triangles, *, upper=None):
    """(q,) the largest distance from the surface of a quad's nine bilinear samples (corners, edge
    midpoints, centre: the judge's samples, :func:`judge_validity`). quads (q, 4) int; ``upper``
    as in :func:`surface_distances` (quads beyond it get a lower bound that exceeds it)."""
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(quads, dtype=np.int64)]
    samples = quad_samples(p)
    d = surface_distances(samples.reshape(-1, 3), surface_vertices, surface_triangles, upper=upper)
    return d.reshape(samples.shape[:2]).max(axis=1) if len(p) else np.zeros(0)


def boundary_quads(hexes):
    """Quads of exactly one hex (q, 4) in outward order, the hex of each (q,), and the count of
    quads shared by more than two hexes."""
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    if len(quads) == 0:
        return quads, np.zeros(0, dtype=np.int64), 0
    _, inverse, count = unique_integer_rows(np.sort(quads, axis=1), return_inverse=True, return_counts=True)
    single = np.flatnonzero(count[inverse.reshape(-1)] == 1)
    return quads[single], single // 6, int(np.count_nonzero(count > 2))


@dataclass(frozen=True)
class Validity:
    """The verdict of :func:`judge_validity` on a hex mesh.

    valid : bool, every criterion holds; reason : str, the first criterion that fails, in the order
    below ("" if valid); criterion : its short name ("" if valid): ``"cells"`` (no hex at all),
    ``"inverted"`` (a hex with scaled Jacobian <= 0 at a corner), ``"non_manifold"`` (a quad of more
    than two hexes, or a hex repeated), ``"boundary"`` (a boundary quad farther than
    ``boundary_tolerance`` h from the domain's surface), ``"coverage"`` (hex volume off the tet
    volume by more than ``coverage_tolerance``).
    hexes : int; coverage : hex volume / tet volume; inverted_hexes; non_manifold_faces;
    duplicate_hexes (copies beyond the first); boundary_faces; boundary_faces_off_surface;
    max_boundary_distance : largest distance of a boundary quad's sample point from the surface, in
    units of h; max_boundary_distance_abs : the same in mesh units; min_scaled_jacobian and
    mean_scaled_jacobian : of the per-hex minimum; hex_volume, tet_volume; where : (3,) list, the
    location of the first failure (an inverted hex's centre, the farthest boundary quad's centre),
    or None.
    """

    valid: bool
    reason: str
    criterion: str
    hexes: int
    coverage: float
    inverted_hexes: int
    non_manifold_faces: int
    duplicate_hexes: int
    boundary_faces: int
    boundary_faces_off_surface: int
    max_boundary_distance: float
    max_boundary_distance_abs: float
    min_scaled_jacobian: float
    mean_scaled_jacobian: float
    hex_volume: float
    tet_volume: float
    hex_size: float
    boundary_tolerance: float
    coverage_tolerance: float
    where: object = None


def judge_validity(vertices, hexes, mesh, *, hex_size, scaled_jacobian=None, boundary_tolerance=BOUNDARY_TOLERANCE,
                   coverage_tolerance=COVERAGE_TOLERANCE, return_cell_flags=False):
    """Judge whether a hex mesh is a valid mesh of the tet mesh's domain.

    Parameters
    ----------
    vertices : (n, 3) hex vertices; hexes : (m, 8) VTK order
    mesh : tetmesh.TetMesh, the domain (its boundary triangles are the surface, its volume the
        volume to cover)
    hex_size : float, h (the unit of the boundary tolerance)
    scaled_jacobian : (m, 8) per-corner SJ if already computed (:func:`scaled_jacobians`)
    boundary_tolerance : float, the largest distance of a boundary quad from the surface, in h
    coverage_tolerance : float, the largest relative difference of hex and tet volume
    return_cell_flags : bool, also return the bad cells

    Returns
    -------
    Validity, and with ``return_cell_flags`` a dict of (m,) bool: ``inverted`` (SJ <= 0 at a
    corner), ``off_surface`` (a boundary quad farther than the tolerance from the surface)
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    h = float(hex_size)
    sj = scaled_jacobians(vertices, hexes) if scaled_jacobian is None else np.asarray(scaled_jacobian).reshape(-1, 8)
    hmin = sj.min(axis=1) if len(hexes) else np.zeros(0)
    inverted = np.flatnonzero(hmin <= 0)
    _, dup_count = unique_integer_rows(np.sort(hexes, axis=1), return_counts=True)
    duplicates = int((dup_count - 1).sum())
    quads, owner, non_manifold = boundary_quads(hexes)
    samples = quad_samples(vertices[quads])  # (q, 9, 3)
    dist = surface_distances(samples.reshape(-1, 3), mesh.vertices, mesh.boundary_faces).reshape(len(quads), len(_QUAD_SAMPLES))
    quad_dist = dist.max(axis=1) if len(quads) else np.zeros(0)
    off = np.flatnonzero(quad_dist > boundary_tolerance * h)
    hex_volume = float(hex_volumes(vertices, hexes).sum())
    tet_volume = float(mesh.total_volume)
    coverage = hex_volume / tet_volume
    max_dist = float(quad_dist.max()) if len(quads) else 0.0

    failures = []
    if len(hexes) == 0:
        failures.append(("cells", "no hex cells", None))
    if len(inverted):
        failures.append(("inverted", f"{len(inverted)} inverted hexes (scaled Jacobian <= 0; lowest "
                                     f"{hmin.min():.3g})", vertices[hexes[inverted[0]]].mean(axis=0)))
    if non_manifold or duplicates:
        failures.append(("non_manifold", f"{non_manifold} quads shared by more than two hexes, "
                                         f"{duplicates} repeated hexes", None))
    if len(off):
        worst = int(np.argmax(quad_dist))
        failures.append(("boundary", f"{len(off)} of {len(quads)} boundary quads lie off the surface "
                                     f"(> {boundary_tolerance:g} h; farthest {max_dist / h:.2f} h)",
                         vertices[quads[worst]].mean(axis=0)))
    if len(hexes) and abs(coverage - 1) > coverage_tolerance:
        failures.append(("coverage", f"hex volume is {100 * coverage:.1f}% of the domain's "
                                     f"(allowed {100 * (1 - coverage_tolerance):g}-"
                                     f"{100 * (1 + coverage_tolerance):g}%)", None))
    criterion, reason, where = failures[0] if failures else ("", "", None)
    verdict = Validity(valid=not failures, reason=reason, criterion=criterion, hexes=int(len(hexes)),
                    coverage=coverage, inverted_hexes=int(len(inverted)), non_manifold_faces=non_manifold,
                    duplicate_hexes=duplicates, boundary_faces=int(len(quads)),
                    boundary_faces_off_surface=int(len(off)), max_boundary_distance=max_dist / h,
                    max_boundary_distance_abs=max_dist,
                    min_scaled_jacobian=float(hmin.min()) if len(hmin) else float("nan"),
                    mean_scaled_jacobian=float(hmin.mean()) if len(hmin) else float("nan"),
                    hex_volume=hex_volume, tet_volume=tet_volume, hex_size=h,
                    boundary_tolerance=float(boundary_tolerance), coverage_tolerance=float(coverage_tolerance),
                    where=None if where is None else [float(x) for x in where])
    if not return_cell_flags:
        return verdict
    off_surface = np.zeros(len(hexes), dtype=bool)
    off_surface[owner[off]] = True
    return verdict, {"inverted": hmin <= 0, "off_surface": off_surface}
