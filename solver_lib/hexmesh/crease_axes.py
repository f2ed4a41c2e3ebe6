"""Which map axis each boundary face holds constant, so that the two faces of a sharp crease differ.

The parametrization holds one map coordinate constant on every boundary face: by default the one
along the frame axis nearest the face's normal. A hex mesh meets a crease of interior dihedral
angle below 135 degrees with one hex edge (a 90 degree corner in the map), so the faces on its two
sides must hold different coordinates. On an acute crease (dihedral < 90, e.g. HexMe's transition
prism, 15-50 degrees) the normals of both faces are nearest the same axis, and with one coordinate
constant on both, the map cannot open the wedge between them and collapses.

:func:`boundary_axes` starts from the nearest axes. Two faces across an edge *clash* when they
hold the same world axis across a sharp crease, or hold it with their normals on opposite sides
of it (one plane seen from both sides: a fold). Where nothing clashes nothing changes. Otherwise
faces are grouped into patches (joined across flat edges where their axes agree), and a greedy
descent changes whole patches to another axis while a change shortens the clashing length,
taking the change that loses the least per length removed: alignment lost (area times the drop of
``|F^T n|``) plus seams made (axis changes across flat edges, h per unit length). A patch takes
only an axis its normals are not nearly perpendicular to. If the changes cannot remove every
clash, they are undone and the smaller patch of each clashing pair is left without plane
constraints (freed): a coordinate left free bends the map's boundary off its plane there, which
costs cells near it instead of collapsing the whole map.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ..mesh.tetmesh import DEFAULT_CREASE_ANGLE_DEG

__all__ = ["boundary_axes", "SHARP_DEVIATION_DEG", "SMOOTH_DEVIATION_DEG", "MIN_CHANGED_ALIGNMENT"]

#: creases whose normals are farther apart than this (interior dihedral below 135 degrees) are met
#: by one hex edge, so their two faces need different axes
SHARP_DEVIATION_DEG = DEFAULT_CREASE_ANGLE_DEG
#: a patch (the faces whose axis changes together) spans edges whose normals are at most this far
#: apart: a patch stops at a feature line even where the feature is not sharp
SMOOTH_DEVIATION_DEG = 10.0
#: a patch changes only to an axis at most ~78 degrees from its normals on average (the wedge's
#: 16 degree sides hold y at 0.28); a field aligned to the faces leaves their other axes in the
#: plane (about 0), and holding one of those constant collapses the map across the patch
MIN_CHANGED_ALIGNMENT = 0.2


def boundary_axes(mesh, faces, frames, *, hex_size, sharp_deg=SHARP_DEVIATION_DEG, smooth_deg=SMOOTH_DEVIATION_DEG,
                  min_alignment=MIN_CHANGED_ALIGNMENT):
    """The map axis (0, 1, 2) each boundary face holds constant, and the faces left free.

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    faces : (k,) indices into ``mesh.boundary_faces`` of the faces that get a plane constraint
    frames : (k, 3, 3) the combed frame (columns are axes) of each face's tet
    hex_size : h; a seam of length L on a flat stretch weighs as much as alignment lost on an area
        of ``h L`` (one row of hexes along it)
    sharp_deg : edges whose two normals are farther apart than this are sharp creases
    smooth_deg : edges whose normals are at most this far apart are flat: a patch joins faces
        across them, and a change of axis across them is a seam
    min_alignment : a patch may change to an axis only where its area-weighted mean ``|F^T n|``
        on that axis is at least this

    Returns
    -------
    axis : (k,) int, the axis of each face
    free : (k,) bool, faces of patches no change could separate from a sharp neighbour (to get no
        plane constraint)
    """
    faces = np.asarray(faces, dtype=np.int64)
    frames = np.asarray(frames, dtype=float)
    k = len(faces)
    normals = mesh.boundary_face_normals[faces]
    alignment = np.abs(np.einsum("fji,fj->fi", frames, normals))  # (k, 3) |F^T n|
    axis = np.argmax(alignment, axis=1) if k else np.zeros(0, dtype=np.int64)
    free = np.zeros(k, dtype=bool)
    if k == 0:
        return axis, free
    # boundary edges between two constrained faces, as local indices
    local = np.full(len(mesh.boundary_faces), -1, dtype=np.int64)
    local[faces] = np.arange(k)
    edges, pair = mesh.boundary_edge_faces
    two = pair[:, 1] >= 0
    edges, pair = edges[two], pair[two]
    a, b = local[pair[:, 0]], local[pair[:, 1]]
    keep = (a >= 0) & (b >= 0)
    a, b, edges = a[keep], b[keep], edges[keep]
    cos = np.einsum("ij,ij->i", normals[a], normals[b])
    sharp = cos < np.cos(np.radians(sharp_deg))
    flat = cos >= np.cos(np.radians(smooth_deg))

    def same_axis(la, lb, ea, eb):  # the world directions of axis la of faces ea and lb of eb agree
        return np.abs(np.einsum("ij,ij->i", frames[ea, :, la], frames[eb, :, lb])) > np.sqrt(0.5)

    def clash(la, lb, ea, eb, sharp_e):
        """Faces ea, eb (across an edge) holding axes la, lb fold the map: one axis across a sharp
        crease, or one axis with the normals on opposite sides of it (the two planes would be one
        plane seen from both sides)."""
        da, db = frames[ea, :, la], frames[eb, :, lb]
        dot = np.einsum("ij,ij->i", da, db)
        side = (np.einsum("ij,ij->i", normals[ea], da) * np.einsum("ij,ij->i", normals[eb], db) * dot)
        return (np.abs(dot) > np.sqrt(0.5)) & (sharp_e | (side < 0))

    if not np.any(clash(axis[a], axis[b], a, b, sharp)):
        return axis, free
    # patches: faces joined across flat edges that hold the same nearest axis
    join = flat & same_axis(axis[a], axis[b], a, b)
    graph = sp.coo_matrix((np.ones(int(join.sum())), (a[join], b[join])), shape=(k, k))
    n_patches, patch = csgraph.connected_components(graph, directed=False)
    area = np.linalg.norm(mesh.boundary_area_normals[faces], axis=1)
    # option l of patch p: every face of p takes its axis nearest the world direction of axis l of
    # the patch's largest face (one world direction for the whole patch)
    order = np.lexsort((-area, patch))
    root = order[np.searchsorted(patch[order], np.arange(n_patches))]
    options = np.argmax(np.abs(np.einsum("fji,fjl->fli", frames, frames[root[patch]])), axis=2)  # (k, 3)
    # the option each patch holds now: the one that gives its root face its nearest axis (and
    # every face its own nearest axis, also where its frame is turned from the root's)
    choice = np.argmax(options[root] == axis[root][:, None], axis=1)
    options[np.arange(k), choice[patch]] = axis
    initial = choice
    best = alignment.max(axis=1)
    lost = area[:, None] * (best[:, None] - np.take_along_axis(alignment, options, axis=1))
    cost = np.stack([np.bincount(patch, weights=lost[:, l], minlength=n_patches) for l in range(3)], axis=1)
    # an option whose axis lies nearly in the patch (mean |n . axis| below the minimum) would hold
    # constant a coordinate the patch spans: the map collapses across it
    held = np.take_along_axis(alignment, options, axis=1)
    mean_held = np.stack([np.bincount(patch, weights=area * held[:, l], minlength=n_patches) for l in range(3)], axis=1)
    allowed = mean_held >= min_alignment * np.bincount(patch, weights=area, minlength=n_patches)[:, None]
    # the edges that count: sharp ones (clash where both faces hold one axis) and flat ones between
    # patches (a seam where the axes differ)
    counted = sharp | (patch[a] != patch[b])
    ea, eb, is_sharp, is_flat = a[counted], b[counted], sharp[counted], flat[counted]
    length = np.linalg.norm(np.diff(mesh.vertices[edges[counted]], axis=1)[:, 0], axis=1)
    pa, pb = patch[ea], patch[eb]
    # each counted edge listed under both its patches
    inc_patch = np.concatenate([pa, pb])
    inc_edge = np.tile(np.arange(len(ea)), 2)
    order = np.argsort(inc_patch, kind="stable")
    inc_patch, inc_edge = inc_patch[order], inc_edge[order]
    start = np.searchsorted(inc_patch, np.arange(n_patches + 1))

    def badness(e, choice):
        """(sharp clash length, seam length) of edges e under the patch options ``choice``."""
        la, lb = options[ea[e], choice[pa[e]]], options[eb[e], choice[pb[e]]]
        folds = clash(la, lb, ea[e], eb[e], is_sharp[e])
        seam = is_flat[e] & ~same_axis(la, lb, ea[e], eb[e])
        return float(length[e][folds].sum()), float(length[e][seam].sum())

    def clashing(choice):
        """(c,) bool: the counted edges that clash under the patch options ``choice``."""
        return clash(options[ea, choice[pa]], options[eb, choice[pb]], ea, eb, is_sharp)

    # greedy descent: while a patch change shortens the clashing length, make the one that loses
    # the least (h per length of seam made, plus alignment) per length of clash removed
    for _ in range(3 * n_patches):
        now = clashing(choice)
        if not now.any():
            break
        best_move = None
        for p in np.unique(np.concatenate([pa[now], pb[now]])):
            e = inc_edge[start[p]:start[p + 1]]
            c0, s0 = badness(e, choice)
            for l in range(3):
                if l == choice[p] or not allowed[p, l]:
                    continue
                trial = choice.copy()
                trial[p] = l
                c1, s1 = badness(e, trial)
                if c1 < c0:
                    key = (hex_size * (s1 - s0) + cost[p, l] - cost[p, choice[p]]) / (c0 - c1)
                    if best_move is None or key < best_move[0]:
                        best_move = (key, p, l)
        if best_move is None:
            break
        choice = choice.copy()
        choice[best_move[1]] = best_move[2]
    if clashing(choice).any():
        choice = initial
    # (no set of changes separates every sharp crease: the nearest axes, freed where they clash)
    axis = options[np.arange(k), choice[patch]]
    folds = clash(options[ea, choice[pa]], options[eb, choice[pb]], ea, eb, is_sharp)
    if folds.any():
        # the smaller patch of each clashing pair gets no plane constraint
        patch_area = np.bincount(patch, weights=area, minlength=n_patches)
        side = np.where(patch_area[pa[folds]] <= patch_area[pb[folds]], pa[folds], pb[folds])
        free = np.isin(patch, side)
    return axis, free
