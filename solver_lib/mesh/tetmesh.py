"""Validated tetrahedral meshes with the combinatorics and boundary geometry the solvers need.

Conventions
-----------
* ``vertices`` (n, 3) float64, ``tets`` (m, 4) int64 with positive orientation:
  ``det([v1 - v0, v2 - v0, v3 - v0]) > 0``.
* Local face ``i`` of a tet is the triangle opposite its vertex ``i``, listed in ``LOCAL_FACES``
  so that for a positively oriented tet its right-hand normal points out of the tet.
* Unreferenced input vertices are dropped; ``vertex_map[i]`` is the input index of kept vertex ``i``.
* Everything is computed vectorized over tets/faces/edges and cached on first use.
"""

from functools import cached_property

import itertools
import warnings

import numpy as np
import scipy.sparse as sp

from ..core.validation import MeshWarning, as_float_array, check_choice
from .topology import (LOCAL_EDGES, LOCAL_FACES, check_tets, edge_topology, face_edge_topology, face_topology,
                       mean_edge_length, unique_integer_rows)

__all__ = ["TetMesh", "box_mesh", "flat_tets", "dihedral_angles_deg", "min_dihedral_angles_deg", "LOCAL_FACES",
           "LOCAL_EDGES"]


# A tet with |volume| <= FLAT_TET_RTOL * (its longest edge)**3 is flat to rounding: its FE gradients
# are meaningless. Judged by the tet's own size, so small well-shaped tets next to large ones pass.
FLAT_TET_RTOL = 1e-12
# Tets whose smallest dihedral angle is below this are slivers (warned about: they distort the
# operators); a mesh that is mostly slivers is refused.
SLIVER_ANGLE_DEG = 1.0
SLIVER_REFUSE_FRACTION = 0.5
# Volumes (extent^3) must stay normal float64 numbers, with five decades to spare below for
# small tets; inside this range pipeline.solve works at any scale (it rescales internally).
MIN_EXTENT = 1e-101
MAX_EXTENT = 1e102
# 45 deg: fTetWild/TetGen tessellations of smooth parts stay below it on the sample meshes,
# while machined edges (90 deg and more) are found.
DEFAULT_CREASE_ANGLE_DEG = 45.0


def _signed_volumes(vertices, tets):
    return _signed_volumes_points(vertices[tets])


def _longest_edges(p):
    """(m,) longest edge of tets with corner points p (m, 4, 3)."""
    d = p[:, LOCAL_EDGES[:, 1]] - p[:, LOCAL_EDGES[:, 0]]
    return np.sqrt(np.einsum("mei,mei->me", d, d).max(1))


def flat_tets(vertices, tets):
    """(m,) bool: tets whose volume is zero to rounding against their own longest edge cubed."""
    vertices = np.asarray(vertices, dtype=np.float64)
    p = vertices[np.asarray(tets)]
    p = p - p.mean(1, keepdims=True)  # per tet: no cancellation far from the origin
    return np.abs(_signed_volumes_points(p)) <= FLAT_TET_RTOL * _longest_edges(p) ** 3


def _signed_volumes_points(p):
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def dihedral_angles_deg(vertices, tets):
    """(m, 6) interior dihedral angles of each tet, in degrees (70.53 for a regular tet).

    Column k is the angle between the faces opposite vertices i and j, for (i, j) the k-th pair
    of ``np.triu_indices(4, 1)``: the angle at the edge that joins the other two vertices.
    """
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(tets)]
    p = p - p.mean(1, keepdims=True)
    q = p[:, LOCAL_FACES]  # (m, 4 faces, 3 corners, 3)
    n = np.cross(q[:, :, 1] - q[:, :, 0], q[:, :, 2] - q[:, :, 0])
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    i, j = np.triu_indices(4, 1)
    # faces i and j meet at the edge between the other two corners; the interior angle there is
    # pi - angle(n_i, n_j) (outward normals; an inverted tet flips both, which changes nothing)
    cos = np.einsum("mki,mki->mk", n[:, i], n[:, j])
    return np.degrees(np.pi - np.arccos(np.clip(cos, -1.0, 1.0)))


def min_dihedral_angles_deg(vertices, tets):
    """(m,) smallest of the six interior dihedral angles of each tet, in degrees."""
    return dihedral_angles_deg(vertices, tets).min(1)


class TetMesh:
    """A validated tetrahedral mesh; build it with :meth:`from_arrays` (same as the constructor).

    Attributes
    ----------
    vertices : (n, 3) float64
    tets : (m, 4) int64, positively oriented
    vertex_map : (n,) int64, index of each kept vertex in the input vertex array
    n_flipped : int, number of input tets that were inverted and fixed by swapping two indices
    """

    def __init__(self, vertices, tets):
        vertices = as_float_array(vertices, "vertices", (3,), allow_single=False)
        if vertices.ndim != 2:
            raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
        n_in = len(vertices)
        tets = check_tets(tets, n_in)

        used = np.zeros(n_in, dtype=bool)
        used[tets.reshape(-1)] = True
        vertex_map = np.flatnonzero(used)
        new_index = np.full(n_in, -1, dtype=np.int64)
        new_index[vertex_map] = np.arange(len(vertex_map))
        vertices = vertices[vertex_map]
        tets = new_index[tets]

        lo, hi = vertices.min(0), vertices.max(0)
        widest = float(np.max(hi - lo))
        diag = widest * float(np.linalg.norm((hi - lo) / widest)) if 0 < widest < np.inf else widest
        if not MIN_EXTENT <= diag <= MAX_EXTENT:
            raise ValueError(
                f"mesh coordinates span {diag:.3g} (bounding-box diagonal): outside "
                f"[{MIN_EXTENT:g}, {MAX_EXTENT:g}], where volumes and areas overflow; rescale the mesh")
        # Shape checks in a unit-size copy: independent of the scale and offset of the input.
        unit = (vertices - 0.5 * (lo + hi)) / diag
        vol_unit = _signed_volumes(unit, tets)
        flat = flat_tets(unit, tets)
        if np.any(flat):
            raise ValueError(
                f"{int(np.count_nonzero(flat))} of {len(tets)} tets are flat (volume <= "
                f"{FLAT_TET_RTOL:g} x longest edge^3): the operators are undefined on them; "
                "remesh or remove them")
        angles = min_dihedral_angles_deg(unit, tets)
        slivers = angles < SLIVER_ANGLE_DEG
        n_slivers = int(np.count_nonzero(slivers))
        if n_slivers:
            text = (f"{n_slivers} of {len(tets)} tets are slivers (smallest dihedral angle below "
                    f"{SLIVER_ANGLE_DEG:g} deg, worst {angles.min():.3g} deg)")
            if n_slivers >= SLIVER_REFUSE_FRACTION * len(tets):
                raise ValueError(f"{text}: the operators would be meaningless on such a mesh; remesh it")
            warnings.warn(f"{text}: they distort the operators and raise the energy; remesh to remove them",
                          MeshWarning, stacklevel=3)
        vol = vol_unit * diag ** 3
        inverted = vol < 0
        tets[inverted] = tets[inverted][:, [0, 1, 3, 2]]

        self.vertices = vertices
        self.tets = tets
        self.vertex_map = vertex_map
        self.n_flipped = int(np.count_nonzero(inverted))
        self.volumes = np.abs(vol)
        self.bbox_diagonal = diag
        for arr in (self.vertices, self.tets, self.vertex_map, self.volumes):
            arr.flags.writeable = False
        # Builds the faces now, so that a non-manifold tet soup is rejected at construction.
        self._face_data

    @classmethod
    def from_arrays(cls, vertices, tets):
        """Validate (n, 3) vertices and (m, 4) tets (0-based) into a TetMesh.

        Raises ValueError for NaN/inf coordinates, wrong shapes, non-integer or out-of-range indices,
        no tets, a vertex repeated in a tet, zero-volume tets, or a face shared by more than two tets.
        Inverted tets are fixed; unreferenced vertices are dropped (see ``vertex_map``).
        """
        return cls(vertices, tets)

    def __repr__(self):
        return (
            f"TetMesh({self.n_vertices} vertices, {self.n_tets} tets, "
            f"{len(self.boundary_faces)} boundary faces, volume {self.volumes.sum():.4g})"
        )

    def similar(self, scale, offset=(0.0, 0.0, 0.0)):
        """The same mesh with vertices ``(vertices - offset) * scale`` (scale > 0).

        Connectivity (faces, edges, boundary) is shared, not rebuilt; geometry is recomputed.
        """
        scale = float(scale)
        if not scale > 0.0:
            raise ValueError(f"scale must be positive, got {scale}")
        new = object.__new__(TetMesh)
        for key in ("tets", "vertex_map", "n_flipped", "_face_data", "_edge_data", "boundary_vertices",
                    "connected_components", "_boundary_edge_data"):
            if key in self.__dict__:
                new.__dict__[key] = self.__dict__[key]
        new.vertices = (self.vertices - np.asarray(offset, dtype=np.float64)) * scale
        new.volumes = np.abs(_signed_volumes(new.vertices, self.tets))
        new.bbox_diagonal = self.bbox_diagonal * scale
        for arr in (new.vertices, new.volumes):
            arr.flags.writeable = False
        return new

    @property
    def n_vertices(self):
        return len(self.vertices)

    @property
    def n_tets(self):
        return len(self.tets)

    @property
    def total_volume(self):
        return float(self.volumes.sum())

    # ---------------------------------------------------------------- combinatorics
    @cached_property
    def _face_data(self):
        faces, face_tets, tet_faces = face_topology(self.tets, self.n_vertices)
        boundary = np.flatnonzero(face_tets[:, 1] < 0)
        owner = face_tets[boundary, 0]
        local = np.argmax(tet_faces[owner] == boundary[:, None], axis=1)
        boundary_faces = self.tets[owner[:, None], LOCAL_FACES[local]]
        return faces, face_tets, tet_faces, boundary, boundary_faces

    @property
    def faces(self):
        """(f, 3) unique triangles, each row sorted ascending."""
        return self._face_data[0]

    @property
    def face_tets(self):
        """(f, 2) the tets on either side of each face; the second is -1 on the boundary."""
        return self._face_data[1]

    @property
    def tet_faces(self):
        """(m, 4) index into ``faces`` of the face opposite each tet vertex."""
        return self._face_data[2]

    @property
    def boundary_face_indices(self):
        """(k,) indices into ``faces`` of the boundary faces, same order as ``boundary_faces``."""
        return self._face_data[3]

    @property
    def boundary_faces(self):
        """(k, 3) boundary triangles oriented so their right-hand normal points out of the volume."""
        return self._face_data[4]

    @cached_property
    def _edge_data(self):
        return edge_topology(self.tets, self.n_vertices)

    @property
    def edges(self):
        """(e, 2) unique edges, each row sorted ascending."""
        return self._edge_data[0]

    @cached_property
    def mean_edge_length(self):
        """Mean length of the unique edges (each counted once)."""
        return mean_edge_length(self.vertices, edges=self.edges)

    @property
    def tet_edges(self):
        """(m, 6) index into ``edges`` of each tet's local edge ``LOCAL_EDGES[j]``."""
        return self._edge_data[1]

    @cached_property
    def face_edges(self):
        """(f, 3) index into ``edges`` of each face's edges (0, 1), (1, 2) and (0, 2)."""
        return face_edge_topology(self.faces, self.n_vertices)[1]

    @cached_property
    def boundary_vertices(self):
        """(n,) bool, True on vertices of boundary faces."""
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[self.boundary_faces.reshape(-1)] = True
        mask.flags.writeable = False
        return mask

    @cached_property
    def boundary_face_normals(self):
        """(k, 3) outward unit normals of ``boundary_faces``."""
        area_normals = self.boundary_area_normals
        return area_normals / np.linalg.norm(area_normals, axis=1, keepdims=True)

    @cached_property
    def boundary_area_normals(self):
        """(k, 3) outward normals of ``boundary_faces`` with length = triangle area."""
        p = self.vertices[self.boundary_faces]
        return 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])

    @cached_property
    def vertex_normals(self):
        """(n, 3) outward area-weighted unit normals at boundary vertices; zero rows inside.

        A boundary vertex whose incident area normals cancel exactly keeps a zero row.
        """
        an = self.boundary_area_normals
        acc = np.zeros((self.n_vertices, 3))
        for c in range(3):
            acc[:, c] = np.bincount(self.boundary_faces.reshape(-1), weights=np.repeat(an[:, c], 3), minlength=self.n_vertices)
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        out = np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)
        out.flags.writeable = False
        return out

    @cached_property
    def connected_components(self):
        """(n_components, labels (n,)) of the vertex graph."""
        import scipy.sparse.csgraph as csgraph

        e = self.edges
        adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(self.n_vertices,) * 2)
        return csgraph.connected_components(adj, directed=False)

    # ---------------------------------------------------------------- sharp features
    @cached_property
    def _boundary_edge_data(self):
        """Boundary edges (b, 2), per-edge count of boundary faces, and the two faces of manifold edges."""
        bf = self.boundary_faces
        k = len(bf)
        half = np.sort(bf[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)  # (3k, 2)
        edges, inverse, counts = unique_integer_rows(half, return_inverse=True, return_counts=True)
        order = np.argsort(inverse, kind="stable")
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        face_of_half = np.repeat(np.arange(k), 3)
        pair = np.full((len(edges), 2), -1, dtype=np.int64)
        pair[:, 0] = face_of_half[order[starts]]
        two = counts == 2
        pair[two, 1] = face_of_half[order[starts[two] + 1]]
        return edges, counts, pair

    @property
    def boundary_edge_faces(self):
        """``(edges (b, 2), faces (b, 2))``: the boundary edges and the two boundary faces at each
        (indices into ``boundary_faces``); the second is -1 on edges not on exactly two faces."""
        edges, _, pair = self._boundary_edge_data
        return edges, pair

    def dihedral_deviation_deg(self):
        """(b,) angle in degrees between the normals of the two boundary faces at each boundary edge.

        0 means flat. Returned together with the edges: ``(edges (b, 2), angles (b,))``. Edges on a
        non-manifold boundary (not exactly two boundary faces) get 180.
        """
        edges, counts, pair = self._boundary_edge_data
        n = self.boundary_face_normals
        angles = np.full(len(edges), 180.0)
        two = counts == 2
        cos = np.einsum("ij,ij->i", n[pair[two, 0]], n[pair[two, 1]])
        angles[two] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        return edges, angles

    def crease_edges(self, *, angle_deg=DEFAULT_CREASE_ANGLE_DEG):
        """(c, 2) boundary edges whose dihedral angle deviates from flat by more than ``angle_deg``.

        The deviation is the angle between the outward normals of the two adjacent boundary faces
        (0 on a flat patch, 90 on a cube edge). Non-manifold boundary edges always count as creases.
        """
        angle_deg = float(angle_deg)
        if not 0.0 <= angle_deg < 180.0:
            raise ValueError(f"crease angle must be in [0, 180) degrees, got {angle_deg}")
        edges, angles = self.dihedral_deviation_deg()
        return edges[angles > angle_deg]

    def alignment(self, *, crease_mode="exclude", crease_angle_deg=DEFAULT_CREASE_ANGLE_DEG):
        """Boundary alignment constraints for a frame field.

        Returns ``(constrained (n,) bool, directions (n, 3))``: constrained vertices must have one
        frame axis along ``directions`` (unit rows; zero rows where unconstrained).

        * Smooth boundary vertices: aligned to their outward vertex normal.
        * Crease vertices (on 1 or 2 crease edges, see :meth:`crease_edges`):
          ``crease_mode="exclude"`` leaves them unconstrained; ``"tangent"`` aligns them to the crease
          tangent, the unit edge directions of their crease edges summed with signs made consistent;
          ``"none"`` ignores creases (every boundary vertex aligned to its normal).
        * Corner vertices (more than 2 crease edges) are unconstrained in modes exclude and tangent.
        """
        check_choice(crease_mode, "crease_mode", ("exclude", "tangent", "none"))
        n = self.n_vertices
        constrained = self.boundary_vertices.copy()
        directions = np.array(self.vertex_normals)
        if crease_mode == "none":
            return constrained, directions
        creases = self.crease_edges(angle_deg=crease_angle_deg)
        n_crease = np.bincount(creases.reshape(-1), minlength=n)
        on_crease = n_crease > 0
        corner = n_crease > 2
        if crease_mode == "exclude":
            constrained[on_crease] = False
        else:
            d = self.vertices[creases[:, 1]] - self.vertices[creases[:, 0]]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            vid = creases.reshape(-1)  # each edge contributes its direction to both endpoints
            contrib = np.repeat(d, 2, axis=0)
            reference = np.zeros((n, 3))
            reference[vid] = contrib  # any one incident edge direction serves as the sign reference
            sign = np.where(np.einsum("ij,ij->i", contrib, reference[vid]) < 0, -1.0, 1.0)
            tangent = np.zeros((n, 3))
            np.add.at(tangent, vid, contrib * sign[:, None])
            tnorm = np.linalg.norm(tangent[on_crease], axis=1, keepdims=True)
            directions[on_crease] = tangent[on_crease] / tnorm
            constrained[on_crease] = True
        constrained[corner] = False
        directions[~constrained] = 0.0
        return constrained, directions


def box_mesh(divisions=1, lower=(0.0, 0.0, 0.0), upper=(1.0, 1.0, 1.0)):
    """Axis-aligned box split into a grid of cells, each cut into the 6 Kuhn tets around its diagonal.

    ``divisions`` is an int or (nx, ny, nz). The triangulation is conforming (every cell is cut
    the same way), so it is a deterministic test mesh that needs no mesher: (nx+1)(ny+1)(nz+1)
    vertices, 6 nx ny nz tets.
    """
    nx, ny, nz = np.broadcast_to(np.asarray(divisions, dtype=np.int64), (3,))
    if min(nx, ny, nz) < 1:
        raise ValueError(f"divisions must be positive, got {divisions}")
    lower = as_float_array(lower, "lower", (3,))
    upper = as_float_array(upper, "upper", (3,))
    if np.any(upper <= lower):
        raise ValueError(f"upper {upper} must exceed lower {lower} in every coordinate")
    grid = np.stack(np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij"), -1)
    vertices = lower + grid.reshape(-1, 3) / [nx, ny, nz] * (upper - lower)
    cells = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    strides = np.array([(ny + 1) * (nz + 1), nz + 1, 1])
    tets = []
    for perm in itertools.permutations(range(3)):  # 6 monotone corner paths 000 -> 111
        steps = np.cumsum(np.vstack([np.zeros(3, np.int64), np.eye(3, dtype=np.int64)[list(perm)]]), axis=0)
        tets.append((cells[:, None, :] + steps[None]) @ strides)
    return TetMesh.from_arrays(vertices, np.concatenate(tets))
