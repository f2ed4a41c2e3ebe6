"""Boundary ends of singular curves that run along the surface.

A singular curve that touches the boundary tangentially (its rotation axis along the surface)
admits no integer-grid map there (Liu and Bommes 2023): with the boundary plane of the faces
around its end, the map folds the tets between the curve and the surface; without it, the cells
there leave the surface and the boundary fit squashes them. :func:`tangential_end_faces` finds
those faces; :func:`parametrization.build_problem` (``tangential_ends``) frees them or keeps their
planes, by default whichever folds the continuous map less.
"""

import numpy as np

__all__ = ["tangential_end_faces", "FLIP_DET", "TANGENTIAL_FLIP_SLACK"]

#: a tet is strictly flipped when det(h grad u) is below minus this (flat boundary tets are not)
FLIP_DET = 1e-3
#: build_problem(tangential_ends="auto") keeps the planes at tangential curve ends when the flipped
#: tets grow at most to this share (+2) of their count without them (measured on HexMe: 0.9-1.1x
#: where keeping helps, 5-75x where it folds the map)
TANGENTIAL_FLIP_SLACK = 1.25


def tangential_end_faces(mesh, frames, faces_idx, singular_edges, free_vertices, min_alignment):
    """(f,) bool over the boundary faces ``faces_idx`` that touch free vertices: those where the
    singular curves ending there run along the surface.

    A face qualifies when its normal is within ``min_alignment`` of a frame axis of its tet, and
    for each of its free vertices, every singular edge ending there is on-axis (a row of
    ``singular_edges``: tet, lo, hi, axis) with its world rotation axis more than 45 degrees from
    that frame axis. Free vertices with no on-axis singular edge (irregular or off-axis curves)
    keep their faces free."""
    f = len(faces_idx)
    if f == 0 or singular_edges is None or not len(singular_edges):
        return np.zeros(f, dtype=bool)
    se = np.asarray(singular_edges, dtype=np.int64)
    free_vertices = np.asarray(free_vertices, dtype=bool)
    w = frames[se[:, 0], :, se[:, 3]]  # (s, 3) world rotation axes
    ends = np.concatenate([se[:, 1], se[:, 2]])
    axes = np.concatenate([w, w])
    on_free = free_vertices[ends]
    ends, axes = ends[on_free], axes[on_free]
    has_row = np.zeros(mesh.n_vertices, dtype=bool)
    has_row[ends] = True
    tb = mesh.face_tets[faces_idx, 0]
    normals = mesh.boundary_face_normals[np.searchsorted(mesh.boundary_face_indices, faces_idx)]
    align = np.einsum("fji,fj->fi", frames[tb], normals)
    best = np.argmax(np.abs(align), axis=1)
    ok = np.abs(align[np.arange(f), best]) >= min_alignment
    plane_axis = frames[tb, :, best]  # (f, 3) world direction of the held coordinate
    corners = mesh.faces[faces_idx]  # (f, 3)
    free_c = free_vertices[corners]
    ok &= np.all(~free_c | has_row[corners], axis=1)
    # every (face, free corner, singular edge ending at that corner) must run along the surface
    order = np.argsort(ends, kind="stable")
    ends, axes = ends[order], axes[order]
    start = np.searchsorted(ends, corners[free_c], side="left")
    count = np.searchsorted(ends, corners[free_c], side="right") - start
    face_of = np.repeat(np.arange(f)[:, None], 3, axis=1)[free_c]
    pair_face = np.repeat(face_of, count)
    pair_end = np.repeat(start - np.cumsum(count) + count, count) + np.arange(count.sum())
    cos = np.abs(np.einsum("pi,pi->p", plane_axis[pair_face], axes[pair_end]))
    across = np.zeros(f, dtype=bool)
    across[pair_face[cos >= np.sqrt(0.5)]] = True
    return ok & ~across
