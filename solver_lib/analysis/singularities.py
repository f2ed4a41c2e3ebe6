"""Singular structure of a vertex-based frame field on a tetrahedral mesh.

Inputs are plain arrays: ``vertices`` (n, 3), ``tets`` (m, 4) int (positively oriented), and
``rotations`` (n, 3, 3) whose columns are the frame axes at each vertex.

Matching
    For a mesh edge (a, b) the matching is the cube symmetry ``g`` (one of the 24 elements of
    :data:`cube_symmetry.GROUP`) minimising ``|R_a - R_b g|_F``, i.e. maximising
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

Singular faces
    Holonomies are computed on all faces, boundary faces included. A non-identity holonomy marks
    a singular face. With consistent matchings every tet has 0, 2, 3 or 4 singular faces (the
    boundary of a tet is a sphere, so one non-trivial face loop cannot be alone). The singular
    faces are joined into curves by :func:`singular_curves.assemble_curves`.
    ``SingularStructure.faces`` lists the singular *interior* faces; singular boundary faces,
    where curves exit, are in ``boundary_faces``.
"""

import numpy as np

from ..core.cube_symmetry import AXIS, INVERSE, IS_QUARTER_TURN, PRODUCT, matchings
from ..core.rotations import check_rotations
from ..core.validation import as_float_array
from ..mesh.topology import check_tets, face_edge_topology, face_topology
from .singular_curves import FACE_TYPE_NAMES, SingularStructure, assemble_curves

__all__ = ["check_frame_field", "edge_matchings", "face_holonomies", "classify_faces",
           "extract_singularities"]


def check_frame_field(vertices, tets, rotations):
    """Validate a vertex frame field on tet arrays.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int
    rotations : (n, 3, 3) float

    Returns
    -------
    vertices : (n, 3) float64
    tets : (m, 4) int64
    rotations : (n, 3, 3) float64

    Raises ValueError for wrong shapes, non-finite coordinates, matrices that are not rotations,
    or tets that :func:`mesh.topology.check_tets` refuses.
    """
    vertices = as_float_array(vertices, "vertices", (3,), allow_single=False)
    if vertices.ndim != 2:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    rotations = check_rotations(rotations, "rotations")
    if rotations.ndim != 3 or rotations.shape[0] != vertices.shape[0]:
        raise ValueError(
            f"rotations must have shape (n, 3, 3) with n = {vertices.shape[0]} vertices, got {rotations.shape}"
        )
    return vertices, check_tets(tets, vertices.shape[0]), rotations


def edge_matchings(rotations, edges):
    """Matching of each undirected edge (lo, hi): the group element transporting lo -> hi.

    Parameters
    ----------
    rotations : (n, 3, 3) float
    edges : (E, 2) int

    Returns
    -------
    (E,) int64
        Index ``g`` into :data:`cube_symmetry.GROUP` with ``R_hi g ~ R_lo``; the reverse
        direction hi -> lo is ``INVERSE[g]``.
    """
    edges = np.asarray(edges, dtype=np.int64)
    return matchings(rotations[edges[:, 0]], rotations[edges[:, 1]])


def face_holonomies(rotations, faces, *, n_vertices=None):
    """Holonomy of each triangle (a, b, c) with sorted vertices, walked a -> b -> c -> a.

    Parameters
    ----------
    rotations : (n, 3, 3) float
    faces : (F, 3) int, each row sorted ascending
    n_vertices : int, optional
        Default ``len(rotations)``.

    Returns
    -------
    (F,) int64
        Group indices of ``H = g_ca g_bc g_ab`` in the frame of vertex a (0, the identity, on a
        regular face).
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = rotations.shape[0] if n_vertices is None else n_vertices
    edges, fe = face_edge_topology(faces, n)
    g = edge_matchings(rotations, edges)
    g_ab, g_bc, g_ac = g[fe[:, 0]], g[fe[:, 1]], g[fe[:, 2]]
    return PRODUCT[INVERSE[g_ac], PRODUCT[g_bc, g_ab]]


def classify_faces(vertices, rotations, faces, holonomy, *, max_axis_angle_deg=80.0):
    """Type of each face from its holonomy.

    Parameters
    ----------
    vertices : (n, 3) float
    rotations : (n, 3, 3) float
    faces : (F, 3) int, each row sorted ascending
    holonomy : (F,) int, from :func:`face_holonomies`
    max_axis_angle_deg : float
        A +-90 deg holonomy whose world axis ``R_a axis(H)`` is within this angle of the line of
        the face normal is valence 3 (positive rotation about the loop's normal) or valence 5
        (negative); other non-identity holonomies are irregular.

    Returns
    -------
    (F,) int8
        Codes indexing :data:`FACE_TYPE_NAMES`.
    """
    faces = np.asarray(faces, dtype=np.int64)
    types = np.zeros(faces.shape[0], dtype=np.int8)
    singular = holonomy != 0
    types[singular] = 3
    quarter = np.flatnonzero(singular & IS_QUARTER_TURN[holonomy])
    if quarter.size:
        f = faces[quarter]
        p = vertices[f]
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        axis_world = np.einsum("fij,fj->fi", rotations[f[:, 0]], AXIS[holonomy[quarter]])
        c = np.einsum("fi,fi->f", axis_world, normal)
        aligned = np.abs(c) >= np.cos(np.deg2rad(max_axis_angle_deg))
        types[quarter[aligned & (c > 0)]] = 1
        types[quarter[aligned & (c < 0)]] = 2
    return types


def extract_singularities(vertices, tets, rotations, *, faces=None, face_tets=None, max_axis_angle_deg=80.0):
    """Singular faces and curves of a vertex frame field on a tet mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int
    rotations : (n, 3, 3) float
        Frame of each vertex (columns are the axes).
    faces, face_tets : (F, 3) int and (F, 2) int, optional
        The mesh's unique faces and the tets on either side (-1 for the missing tet of boundary
        faces), if already computed (``TetMesh.faces``, ``TetMesh.face_tets``); give both or
        neither.
    max_axis_angle_deg : float
        See :func:`classify_faces`.

    Returns
    -------
    SingularStructure
    """
    vertices, tets, rotations = check_frame_field(vertices, tets, rotations)
    n = vertices.shape[0]
    if (faces is None) != (face_tets is None):
        raise ValueError("pass both faces and face_tets, or neither")
    if faces is None:
        faces, face_tets, _ = face_topology(tets, n)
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
    holonomy = face_holonomies(rotations, faces, n_vertices=n)
    codes = classify_faces(vertices, rotations, faces, holonomy, max_axis_angle_deg=max_axis_angle_deg)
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
