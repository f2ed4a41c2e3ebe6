"""Singular structure of a vertex-based frame field on a tetrahedral mesh.

Inputs are plain arrays: ``vertices`` (n, 3), ``tets`` (m, 4) int (positively oriented), and
``rotations`` (n, 3, 3) whose columns are the frame axes at each vertex.

Matching
    For a mesh edge (a, b) the matching is the cube symmetry ``g`` (one of the 24 elements of
    :func:`rotations.cube_group`) minimising ``|R_a - R_b g|_F``, i.e. maximising
    ``trace(R_a^T R_b g)``. ``R_b g`` is the frame at b that is "the same" as the frame at a, so
    ``g`` transports a -> b. Matchings are computed once per undirected edge (lo, hi) and the
    reverse direction uses the inverse (transpose), so ``g_ab = g_ba^-1`` holds exactly.

Holonomy
    For a triangle (a, b, c) (vertex indices sorted) walked a -> b -> c -> a, the transported
    frame returns to a as ``R_a H`` with ``H = g_ca g_bc g_ab`` (a cube-group element in the frame
    of a). In world space the loop rotates the frame by ``W = R_a H R_a^T``; its axis is
    ``R_a axis(H)``. Replacing any vertex frame by an equivalent one ``R_v g_v`` conjugates ``H``
    and leaves ``W`` unchanged, so the whole result is invariant.

Sign convention (valence)
    Orient the triangle's loop counterclockwise about the unit normal ``n`` (right-hand rule,
    ``n ~ (p_b - p_a) x (p_c - p_a)`` for the walk a -> b -> c). Going once around a singular
    curve whose tangent is ``n``, the frame turns by ``phi`` about ``n``.

    * ``phi = +90 deg``  -> **valence 3** (three hexahedra around the singular edge),
    * ``phi = -90 deg``  -> **valence 5**,
    * anything else (180 deg, 120 deg, or a rotation axis far from the normal) -> **irregular**.

    The sign does not depend on which way the curve is oriented: reversing the tangent also
    reverses the loop, and ``-phi`` about ``-n`` is the same rotation.

    Derivation via the 2D analogy: a planar cross field that turns by ``+90 deg`` while one walks
    counterclockwise once around a point has index +1/4, and in a quad mesh a vertex of valence v
    has index ``(4 - v) / 4``, so index +1/4 is valence 3 (e.g. the 8 corners of a cube's quad
    mesh, 8 x 1/4 = Euler characteristic 2) and index -1/4 is valence 5. Extruding along z gives
    the 3D statement. Constructed check (tests/test_singularities.py): the field
    ``R(x) = Rz(atan2(y, x) / 4)`` turns by +90 deg about +z going counterclockwise around the
    z axis and is reported as one ``valence3`` curve along the z axis; ``Rz(-atan2(y, x) / 4)`` is
    reported as ``valence5``.

Singular curves
    Holonomies are computed on all faces, boundary faces included. A non-identity holonomy marks
    a singular face. With consistent matchings every tet has 0, 2, 3 or 4 singular faces (the
    boundary of a tet is a sphere, so one non-trivial face loop cannot be alone). Curves join
    singular-face centroids through the centroids of the tets that contain them. A curve ends
    where it leaves through a singular boundary face ("boundary"), at a tet with 3 or more
    singular faces ("junction"), or at a tet with a single singular face ("interior": a dangling
    end, which indicates a defect), or it closes into a loop (end kinds ``("loop", "loop")``,
    first point repeated at the end).

    ``SingularStructure.faces`` lists the singular *interior* faces (the triangles the issue asks
    about); singular boundary faces, where curves exit, are in ``boundary_faces``.
"""

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..core.validation import as_float_array
from ..core.rotations import check_rotations, cube_group, log_so3

__all__ = [
    "FACE_TYPE_NAMES", "CURVE_TYPES", "END_KINDS", "SingularStructure",
    "tet_faces", "face_edges", "edge_matchings", "matchings", "face_holonomies", "classify_faces",
    "extract_singularities", "assemble_curves", "to_flat", "write_obj", "smooth_polyline",
    "resample_polyline", "polyline_length", "anisotropy", "field_report",
]

#: Face type codes used internally: index into this tuple.
FACE_TYPE_NAMES = ("regular", "valence3", "valence5", "irregular")
CURVE_TYPES = ("valence3", "valence5", "irregular")
END_KINDS = ("boundary", "junction", "interior", "loop")

# Local faces of a tet (v0, v1, v2, v3): face i is opposite vertex i.
_TET_LOCAL_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])


# ----------------------------------------------------------------------------- group tables

def _group_tables():
    """Cube group G (24,3,3), multiplication table mult[i, j] = index(G_i G_j), inverse table,
    angle (24,) in radians and unit axis (24, 3) in the frame's coordinates (zeros for identity)."""
    G = cube_group()
    # Signed permutation matrices with integer entries: encode as base-3 keys for exact lookup.
    weights = 3 ** np.arange(9)

    def keys(M):
        return (np.rint(M).astype(np.int64).reshape(M.shape[:-2] + (9,)) + 1) @ weights

    key_to_index = {int(k): i for i, k in enumerate(keys(G))}
    prod = np.einsum("iab,jbc->ijac", G, G)
    mult = np.vectorize(key_to_index.__getitem__)(keys(prod)).astype(np.int64)
    inverse = np.vectorize(key_to_index.__getitem__)(keys(np.swapaxes(G, 1, 2))).astype(np.int64)
    w = log_so3(G)
    angle = np.linalg.norm(w, axis=1)
    axis = np.where(angle[:, None] > 1e-9, w / np.maximum(angle, 1e-300)[:, None], 0.0)
    return G, mult, inverse, angle, axis


_G, _MULT, _INV, _ANGLE, _AXIS = _group_tables()
_IS_QUARTER = np.isclose(_ANGLE, np.pi / 2)


# ----------------------------------------------------------------------------- validation

def _check_tets(tets, n_vertices, name="tets"):
    arr = np.asarray(tets)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must have shape (m, 4), got {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{name} must contain integer vertex indices (got dtype {arr.dtype})")
    arr = arr.astype(np.int64)
    if arr.min() < 0 or arr.max() >= n_vertices:
        raise ValueError(
            f"{name} index out of range: indices must be in [0, {n_vertices - 1}], "
            f"got min {int(arr.min())}, max {int(arr.max())}"
        )
    s = np.sort(arr, axis=1)
    if np.any(s[:, 1:] == s[:, :-1]):
        raise ValueError(f"{name} has {int(np.count_nonzero(np.any(s[:, 1:] == s[:, :-1], axis=1)))} tet(s) with repeated vertices")
    return arr


def _check_inputs(vertices, tets, rotations):
    vertices = as_float_array(vertices, "vertices", (3,), allow_single=False)
    if vertices.ndim != 2:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    rotations = check_rotations(rotations, "rotations")
    if rotations.ndim != 3 or rotations.shape[0] != vertices.shape[0]:
        raise ValueError(
            f"rotations must have shape (n, 3, 3) with n = {vertices.shape[0]} vertices, got {rotations.shape}"
        )
    tets = _check_tets(tets, vertices.shape[0])
    return vertices, tets, rotations


# ----------------------------------------------------------------------------- topology

def tet_faces(tets, n_vertices=None):
    """Unique triangles of a tet mesh.

    Returns ``faces`` (F, 3) int64 with sorted vertex indices, ``face_tets`` (F, 2) int64 (the
    tets on either side; -1 in column 1 for boundary faces) and ``tet_face_ids`` (m, 4) (face i of
    a tet is opposite its local vertex i).
    """
    tets = np.asarray(tets, dtype=np.int64)
    m = tets.shape[0]
    n = int(tets.max()) + 1 if n_vertices is None else int(n_vertices)
    local = np.sort(tets[:, _TET_LOCAL_FACES], axis=2).reshape(-1, 3)  # (4m, 3)
    keys = (local[:, 0] * n + local[:, 1]) * n + local[:, 2]
    uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    faces = local[first]
    count = np.bincount(inverse, minlength=uniq.size)
    if count.max() > 2:
        raise ValueError(f"tets are not a manifold mesh: {int(np.count_nonzero(count > 2))} face(s) shared by more than two tets")
    owner = np.repeat(np.arange(m), 4)
    order = np.argsort(inverse, kind="stable")
    face_tets = np.full((uniq.size, 2), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    face_tets[:, 0] = owner[order[starts]]
    two = count == 2
    face_tets[two, 1] = owner[order[starts[two] + 1]]
    return faces, face_tets, inverse.reshape(m, 4)


def face_edges(faces, n_vertices):
    """Unique undirected edges of triangles with sorted vertices.

    Returns ``edges`` (E, 2) with edges[:, 0] < edges[:, 1] and ``face_edge_ids`` (F, 3): the edges
    (a, b), (b, c), (a, c) of each face (a, b, c).
    """
    faces = np.asarray(faces, dtype=np.int64)
    pairs = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [0, 2]]], axis=1).reshape(-1, 2)
    keys = pairs[:, 0] * int(n_vertices) + pairs[:, 1]
    uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return pairs[first], inverse.reshape(-1, 3)


# ----------------------------------------------------------------------------- matching / holonomy

def matchings(rotations_a, rotations_b):
    """Cube-group index g (into :func:`rotations.cube_group`) with ``R_b g`` closest to ``R_a``.

    ``rotations_a``, ``rotations_b``: (E, 3, 3). Returns (E,) int64. Maximises
    ``trace(R_a^T R_b g)`` over the 24 symmetries with one einsum.
    """
    Ra = np.asarray(rotations_a, dtype=np.float64)
    Rb = np.asarray(rotations_b, dtype=np.float64)
    M = np.einsum("eki,ekj->eij", Ra, Rb)  # R_a^T R_b
    scores = np.einsum("eij,gji->eg", M, _G)  # trace(M g)
    return np.argmax(scores, axis=1)


def edge_matchings(rotations, edges):
    """Matching of each undirected edge (lo, hi): index of g with ``R_hi g ~ R_lo`` (transport lo -> hi).

    The reverse direction hi -> lo is the inverse element ``_INV[g]``.
    """
    edges = np.asarray(edges, dtype=np.int64)
    return matchings(rotations[edges[:, 0]], rotations[edges[:, 1]])


def face_holonomies(rotations, faces, n_vertices=None):
    """Holonomy of each triangle (a, b, c) with sorted vertices, walked a -> b -> c -> a.

    Returns (F,) cube-group indices of ``H = g_ca g_bc g_ab`` in the frame of vertex a
    (0 = identity = regular face).
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = rotations.shape[0] if n_vertices is None else n_vertices
    edges, fe = face_edges(faces, n)
    g = edge_matchings(rotations, edges)
    g_ab, g_bc, g_ac = g[fe[:, 0]], g[fe[:, 1]], g[fe[:, 2]]
    return _MULT[_INV[g_ac], _MULT[g_bc, g_ab]]


def classify_faces(vertices, rotations, faces, holonomy, max_axis_angle_deg=80.0):
    """Face type codes (F,) int8 indexing :data:`FACE_TYPE_NAMES`.

    A +-90 deg holonomy whose world axis ``R_a axis(H)`` makes an angle of at most
    ``max_axis_angle_deg`` with the line of the face normal is valence 3 (positive rotation about
    the loop's normal) or valence 5 (negative); other non-identity holonomies are irregular.
    """
    faces = np.asarray(faces, dtype=np.int64)
    types = np.zeros(faces.shape[0], dtype=np.int8)
    singular = holonomy != 0
    types[singular] = 3
    quarter = np.flatnonzero(singular & _IS_QUARTER[holonomy])
    if quarter.size:
        f = faces[quarter]
        p = vertices[f]
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        axis_world = np.einsum("fij,fj->fi", rotations[f[:, 0]], _AXIS[holonomy[quarter]])
        c = np.einsum("fi,fi->f", axis_world, normal)
        aligned = np.abs(c) >= np.cos(np.deg2rad(max_axis_angle_deg))
        types[quarter[aligned & (c > 0)]] = 1
        types[quarter[aligned & (c < 0)]] = 2
    return types


# ----------------------------------------------------------------------------- curves

@dataclass
class SingularStructure:
    """Singular structure of a frame field.

    faces : (k, 3) int64            singular interior faces (sorted vertex indices)
    face_types : (k,) str           one of "valence3", "valence5", "irregular"
    curves : list of (p, 3) float   polylines (face and tet centroids alternating)
    curve_types : list of str       one of :data:`CURVE_TYPES` (majority of the curve's face types)
    curve_lengths : (C,) float
    curve_end_kinds : list of (str, str)  each in {"boundary", "junction", "interior"}, or ("loop", "loop")
    junctions : (j, 3) float        centroids of tets with 3 or more singular faces
    boundary_faces : (b, 3) int64   singular boundary faces (where curves leave the domain)
    face_holonomy : (k,) int64      cube-group index of each singular interior face's holonomy
    """

    faces: np.ndarray
    face_types: np.ndarray
    curves: list
    curve_types: list
    curve_lengths: np.ndarray
    curve_end_kinds: list
    junctions: np.ndarray
    boundary_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    face_holonomy: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def summary(self):
        """JSON-ready dict: counts and total lengths per curve type, junctions, dangling ends."""
        out = {
            "singular_faces": int(len(self.faces)),
            "singular_boundary_faces": int(len(self.boundary_faces)),
            "curves": int(len(self.curves)),
            "junctions": int(len(self.junctions)),
            "closed_loops": int(sum(1 for e in self.curve_end_kinds if e[0] == "loop")),
            "dangling_ends": int(sum(e.count("interior") for e in self.curve_end_kinds)),
            "total_length": float(np.sum(self.curve_lengths)) if len(self.curves) else 0.0,
        }
        lengths = np.asarray(self.curve_lengths, dtype=np.float64)
        types = np.asarray(self.curve_types, dtype=object)
        for t in CURVE_TYPES:
            sel = types == t if len(types) else np.zeros(0, dtype=bool)
            out[f"{t}_curves"] = int(np.count_nonzero(sel))
            out[f"{t}_length"] = float(lengths[sel].sum()) if np.any(sel) else 0.0
        return out


def assemble_curves(face_tets, singular_faces, face_type_codes, face_centroids, tet_centroids):
    """Join singular faces into polylines through the tets that contain them.

    face_tets : (F, 2) int, -1 in column 1 for boundary faces.
    singular_faces : (s,) indices of singular faces (interior and boundary).
    face_type_codes : (s,) int codes (:data:`FACE_TYPE_NAMES`) of those faces.
    face_centroids : (s, 3) centroids of those faces; tet_centroids : (m, 3).

    Returns (curves, curve_types, curve_lengths, curve_end_kinds, junction_tets). Only a Python
    loop over the singular faces: the work is proportional to the singular set.
    """
    singular_faces = np.asarray(singular_faces, dtype=np.int64)
    ft = np.asarray(face_tets, dtype=np.int64)[singular_faces]  # (s, 2)
    s = singular_faces.size
    tets_flat = ft.ravel()
    inner = tets_flat >= 0
    degree = Counter(tets_flat[inner].tolist())
    tet_to_local = {}
    for local, (t0, t1) in enumerate(ft.tolist()):
        tet_to_local.setdefault(t0, []).append(local)
        if t1 >= 0:
            tet_to_local.setdefault(t1, []).append(local)
    used = np.zeros(s, dtype=bool)
    curves, types, lengths, ends = [], [], [], []

    def end_kind_of_tet(t):
        return "junction" if degree[t] >= 3 else "interior"

    def walk(first, prev_tet, points, start_kind):
        f = first
        used[f] = True
        members = [f]
        while True:
            points.append(face_centroids[f])
            t0, t1 = ft[f]
            other = t1 if t0 == prev_tet else t0
            if other < 0:
                end = "boundary"
                break
            points.append(tet_centroids[other])
            if degree[other] != 2:
                end = end_kind_of_tet(other)
                break
            a, b = tet_to_local[other]
            nxt = b if a == f else a
            if used[nxt]:  # back at the start of a closed loop
                points.append(face_centroids[nxt])
                end = "loop"
                break
            used[nxt] = True
            members.append(nxt)
            f, prev_tet = nxt, other
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        curves.append(pts)
        lengths.append(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))
        ends.append((start_kind, end))
        counts = Counter(int(face_type_codes[i]) for i in members)
        best = max(counts.values())
        winners = [c for c, k in counts.items() if k == best]
        types.append(FACE_TYPE_NAMES[winners[0]] if len(winners) == 1 else "irregular")

    # Open curves: start from every endpoint (boundary faces, junction and dangling tets).
    for local in np.flatnonzero(ft[:, 1] < 0).tolist():
        if not used[local]:
            walk(local, -1, [], "boundary")
    for t in sorted(tet_to_local):
        if degree[t] == 2:
            continue
        for local in tet_to_local[t]:
            if not used[local]:
                walk(local, t, [tet_centroids[t]], end_kind_of_tet(t))
    # What is left consists of closed loops through degree-2 tets.
    for local in range(s):
        if not used[local]:
            curves_before = len(curves)
            walk(local, ft[local, 1], [], "loop")
            assert len(curves) == curves_before + 1
    junction_tets = np.array(sorted(t for t, d in degree.items() if d >= 3), dtype=np.int64)
    return curves, types, np.asarray(lengths, dtype=np.float64), ends, junction_tets


def extract_singularities(vertices, tets, rotations, faces=None, face_tets=None, max_axis_angle_deg=80.0):
    """Singular faces and curves of the frame field ``rotations`` (n, 3, 3) on (vertices, tets).

    ``faces`` (F, 3) and ``face_tets`` (F, 2) (-1 for the missing tet of boundary faces) may be
    passed if already computed (e.g. by ``tetmesh``); otherwise they are derived from ``tets``.
    ``max_axis_angle_deg``: largest angle between a +-90 deg holonomy axis and the face normal
    line for the face to count as valence 3/5 rather than irregular.
    Returns a :class:`SingularStructure`.
    """
    vertices, tets, rotations = _check_inputs(vertices, tets, rotations)
    n = vertices.shape[0]
    if (faces is None) != (face_tets is None):
        raise ValueError("pass both faces and face_tets, or neither")
    if faces is None:
        faces, face_tets, _ = tet_faces(tets, n)
    else:
        faces = np.asarray(faces)
        face_tets = np.asarray(face_tets)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
        if face_tets.shape != (faces.shape[0], 2):
            raise ValueError(f"face_tets must have shape ({faces.shape[0]}, 2), got {face_tets.shape}")
        faces = np.sort(faces.astype(np.int64), axis=1)
        face_tets = face_tets.astype(np.int64)
        if faces.min() < 0 or faces.max() >= n:
            raise ValueError(f"faces index out of range [0, {n - 1}]")
        if face_tets.min() < -1 or face_tets.max() >= tets.shape[0]:
            raise ValueError(f"face_tets index out of range [-1, {tets.shape[0] - 1}]")
        # Put the -1 of boundary faces in column 1.
        swap = face_tets[:, 0] < 0
        face_tets[swap] = face_tets[swap][:, ::-1]
        if np.any(face_tets[:, 0] < 0):
            raise ValueError("face_tets has a face with no tet")
    holonomy = face_holonomies(rotations, faces, n)
    codes = classify_faces(vertices, rotations, faces, holonomy, max_axis_angle_deg)
    singular = np.flatnonzero(holonomy != 0)
    face_centroids = vertices[faces[singular]].mean(axis=1)
    tet_centroids = vertices[tets].mean(axis=1)
    curves, curve_types, lengths, ends, junction_tets = assemble_curves(
        face_tets, singular, codes[singular], face_centroids, tet_centroids
    )
    interior = singular[face_tets[singular, 1] >= 0]
    boundary = singular[face_tets[singular, 1] < 0]
    return SingularStructure(
        faces=faces[interior],
        face_types=np.array([FACE_TYPE_NAMES[c] for c in codes[interior]], dtype="<U9").reshape(-1),
        curves=curves,
        curve_types=curve_types,
        curve_lengths=lengths,
        curve_end_kinds=ends,
        junctions=tet_centroids[junction_tets].reshape(-1, 3),
        boundary_faces=faces[boundary].reshape(-1, 3),
        face_holonomy=holonomy[interior],
    )


# ----------------------------------------------------------------------------- output

def to_flat(structure):
    """Flat arrays for npz/JSON: ``singular_curve_points`` (P, 3), ``singular_curve_offsets`` (C+1,)
    (curve i is points[offsets[i]:offsets[i+1]]), ``singular_curve_types`` (C,) str, plus lengths,
    end kinds (C, 2) str, faces, face types and junctions."""
    curves = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in structure.curves]
    offsets = np.concatenate([[0], np.cumsum([len(c) for c in curves])]).astype(np.int64)
    points = np.concatenate(curves, axis=0) if curves else np.zeros((0, 3))
    return {
        "singular_curve_points": points,
        "singular_curve_offsets": offsets,
        "singular_curve_types": np.array(list(structure.curve_types), dtype="<U9").reshape(-1),
        "singular_curve_lengths": np.asarray(structure.curve_lengths, dtype=np.float64).reshape(-1),
        "singular_curve_end_kinds": np.array(list(structure.curve_end_kinds), dtype="<U8").reshape(-1, 2),
        "singular_faces": np.asarray(structure.faces, dtype=np.int64).reshape(-1, 3),
        "singular_face_types": np.asarray(structure.face_types, dtype="<U9").reshape(-1),
        "singular_junctions": np.asarray(structure.junctions, dtype=np.float64).reshape(-1, 3),
    }


def resample_polyline(points, spacing):
    """Polyline (p, 3) resampled at uniform arc length, about ``spacing`` apart; endpoints kept.

    A closed loop (first point repeated at the end) stays closed.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 2:
        return pts.copy()
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if arc[-1] <= 0.0 or not spacing > 0.0:
        return pts.copy()
    count = max(2, int(np.ceil(arc[-1] / spacing)) + 1)
    t = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(t, arc, pts[:, k]) for k in range(3)], axis=1)


def smooth_polyline(points, iterations=None, weight=0.5, *, spacing=None, width=None):
    """Smoothed copy of a singular polyline (p, 3) for display; endpoints stay fixed.

    The raw polyline alternates face and tet centroids, so it zigzags and wanders at the scale of
    one tet. It is resampled at ``spacing`` (default: twice the mean segment length, about the
    distance between neighbouring tet centroids) and then ``iterations`` Laplacian steps of
    ``weight`` are applied. Each step widens the smoothing kernel's variance by
    ``weight * spacing**2``; by default ``iterations`` is chosen so that its standard deviation is
    ``width`` (default ``3 * spacing``). A closed loop (first point repeated at the end) is
    smoothed cyclically.
    """
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 3:
        return pts
    if spacing is None:
        spacing = 2.0 * float(np.linalg.norm(np.diff(pts, axis=0), axis=1).mean())
    pts = resample_polyline(pts, spacing)
    if iterations is None:
        width = 3.0 * spacing if width is None else float(width)
        iterations = int(np.ceil((width / spacing) ** 2 / weight)) if spacing > 0 else 0
    if len(pts) < 3:
        return pts
    closed = np.allclose(pts[0], pts[-1])
    core = pts[:-1] if closed else pts
    for _ in range(int(iterations)):
        if closed:
            mean = 0.5 * (np.roll(core, 1, axis=0) + np.roll(core, -1, axis=0))
            core = core + weight * (mean - core)
        else:
            mean = 0.5 * (core[:-2] + core[2:])
            core[1:-1] += weight * (mean - core[1:-1])
    return np.vstack([core, core[:1]]) if closed else core


def polyline_length(points):
    """Total length of a polyline (p, 3)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0


def write_obj(path, polylines):
    """Write polylines (list of (p, 3) arrays) as a Wavefront .obj with ``v`` and ``l`` lines."""
    polylines = [as_float_array(p, f"polylines[{i}]", (3,)).reshape(-1, 3) for i, p in enumerate(polylines)]
    lines = ["# polylines written by solver_lib.analysis.singularities.write_obj"]
    for p in polylines:
        lines.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in p)
    start = 1
    for p in polylines:
        if len(p) >= 2:
            lines.append("l " + " ".join(str(i) for i in range(start, start + len(p))))
        start += len(p)
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines) + "\n")


def anisotropy(coeffs15):
    """Odeco anisotropy (paper Fig. 3): norm of the band-2 part (columns 1:6) of (N, 15) coefficients -> (N,)."""
    q = as_float_array(coeffs15, "coeffs15", (15,))
    return np.linalg.norm(q[..., 1:6], axis=-1)


def _stats(x):
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return {"min": 0.0, "mean": 0.0, "max": 0.0}
    return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())}


def field_report(structure, energy=None, energy_density=None, coeffs=None):
    """JSON-ready report: ``structure.summary()`` plus pass-through energy, energy-density
    statistics and, for odeco coefficients (N, 15), anisotropy statistics."""
    report = structure.summary() if structure is not None else {}
    if energy is not None:
        report["energy"] = float(energy)
    if energy_density is not None:
        report["energy_density"] = _stats(as_float_array(energy_density, "energy_density"))
    if coeffs is not None:
        c = np.asarray(coeffs)
        if c.ndim == 2 and c.shape[1] == 15:
            report["anisotropy"] = _stats(anisotropy(c))
        elif not (c.ndim == 2 and c.shape[1] == 9):
            raise ValueError(f"coeffs must have shape (N, 9) or (N, 15), got {c.shape}")
    return report
