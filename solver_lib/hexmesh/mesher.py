"""Frame field -> hex mesh: per-tet frames, cut, seamless map, rounding, extraction, quality."""

import time
from dataclasses import dataclass, field

import numpy as np

from ..core.rotations import check_rotations
from ..options import HexOptions
from . import cut as cut_mod
from .extract import extract_hexes
from .parametrization import build_problem
from .quality import quality_stats, scaled_jacobians
from .align import align_singular_vertices
from .rounding import round_map
from .straighten import straighten_singular_edges
from .untangle import boundary_quad_vertices, on_surface, untangle_hexes
from .tet_frames import (EDGE_TYPE_NAMES, GROUP, classify_edges, edge_holonomy, edge_stars, face_matchings, tet_frames)

__all__ = ["HexMeshResult", "hex_mesh", "default_hex_size"]


@dataclass
class HexMeshResult:
    """A hex mesh and how it was made.

    vertices (n, 3), hexes (k, 8) VTK / Medit order, scaled_jacobian (k, 8) per corner,
    corner_uv (m, 4, 3) the rounded map per tet corner, singular_edges (s, 2) vertex pairs of the
    tet mesh's singular edges with singular_edge_types (s,) str, report (JSON-ready dict),
    stage_seconds (dict).
    """

    vertices: np.ndarray
    hexes: np.ndarray
    scaled_jacobian: np.ndarray
    corner_uv: np.ndarray
    singular_edges: np.ndarray
    singular_edge_types: np.ndarray
    report: dict = field(default_factory=dict)
    stage_seconds: dict = field(default_factory=dict)


def default_hex_size(mesh):
    """Mean edge length of the tet mesh."""
    return mesh.mean_edge_length


def _face_edge_ids(mesh):
    n = mesh.n_vertices
    keys = mesh.edges[:, 0] * n + mesh.edges[:, 1]
    f = mesh.faces
    pairs = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [0, 2]]], axis=1)
    return np.searchsorted(keys, pairs[..., 0] * n + pairs[..., 1])


def hex_mesh(mesh, rotations, *, hex_size=None, batch_fraction=0.5, straighten=True, align=True,
             free_singular_ends=True, untangle=True, progress=None):
    """Hex mesh guided by a vertex frame field.

    Parameters
    ----------
    mesh : tetmesh.TetMesh
    rotations : (n, 3, 3) frame per vertex (columns are axes), e.g. ``FieldResult.rotations``
    hex_size : float, target hex edge length h (default: :func:`default_hex_size`)
    batch_fraction : float in (0, 1], share of far-from-integer forms rounded per re-solve
    straighten : bool, re-match faces so singular edges follow straighter edge paths
        (:mod:`straighten`)
    align : bool, move interior vertices of singular edges towards the edges' rotation axes
        (:mod:`align`; the hex mesh is interpolated in the moved tet mesh, same domain)
    free_singular_ends : bool, no boundary-plane constraint on the boundary faces around the
        boundary ends of singular edges (where a curve meets the boundary the planes and the
        curve's line over-constrain the map and fold it; the cells there may then leave the
        domain and are skipped)
    untangle : bool, then move interior hex vertices of low-quality hexes towards their
        neighbours' mean where that lowers the count of hexes with SJ <= 0 or raises their lowest
        SJ (:mod:`untangle`, part of the extraction stage; vertices on boundary quads stay)
    progress : callable(stage: str) or None, called as each stage starts (may raise to cancel)

    Returns
    -------
    HexMeshResult
    """
    rotations = check_rotations(rotations, "rotations")
    if rotations.shape != (mesh.n_vertices, 3, 3):
        raise ValueError(f"rotations must have shape ({mesh.n_vertices}, 3, 3), got {rotations.shape}")
    if hex_size is None:
        hex_size = default_hex_size(mesh)
    hex_size = float(HexOptions(hex_size=hex_size).validate(diagonal=mesh.bbox_diagonal).hex_size)
    if not 0 < batch_fraction <= 1:
        raise ValueError(f"batch_fraction must be in (0, 1], got {batch_fraction}")
    seconds = {}
    report = {"hex_size": hex_size}

    def stage(name):
        if progress is not None:
            progress(name)
        seconds[name] = time.perf_counter()

    def end(name):
        seconds[name] = time.perf_counter() - seconds[name]

    stage("frames")
    frames = tet_frames(mesh.tets, rotations)
    matching = face_matchings(frames, mesh.face_tets)
    stars = edge_stars(mesh)
    holonomy = edge_holonomy(stars, mesh.face_tets, matching)
    face_edges = _face_edge_ids(mesh)
    n_singular_raw = int(np.count_nonzero(holonomy))
    if straighten:
        matching, holonomy, moves = straighten_singular_edges(mesh, frames, stars, matching, holonomy, face_edges)
        report["straightening"] = {"singular_edges_before": n_singular_raw, "moves": moves}
    end("frames")

    stage("cut")
    centroids = mesh.vertices[mesh.tets].mean(axis=1)
    cut = cut_mod.comb(centroids, mesh.face_tets, matching)
    n_tree_cut = int(cut.cut.sum())
    cut = cut_mod.reduce_cut(cut, face_edges, stars.interior & (holonomy == 0))
    combed = frames @ GROUP[cut.combing]
    combed_holonomy = edge_holonomy(stars, mesh.face_tets, cut.matching)
    types, axis = classify_edges(mesh.vertices, combed, stars, combed_holonomy)
    singular = np.flatnonzero(types > 0)
    on_axis = singular[axis[singular] >= 0]
    sing_rows = np.stack([stars.start_node[on_axis] // 6, stars.edges[on_axis, 0], stars.edges[on_axis, 1],
                          axis[on_axis]], axis=1)
    if align and len(singular):
        from ..core.cube_symmetry import AXIS as _AXIS
        from ..mesh.tetmesh import TetMesh

        start_tet = stars.start_node[singular] // 6
        axes_world = np.einsum("eij,ej->ei", combed[start_tet], _AXIS[combed_holonomy[singular]])
        moved = align_singular_vertices(mesh.vertices, mesh.tets, stars.edges[singular], axes_world,
                                        ~mesh.boundary_vertices)
        report["aligned_vertices"] = int(np.count_nonzero(np.any(moved != mesh.vertices, axis=1)))
        mesh = TetMesh.from_arrays(moved, mesh.tets)
    report["cut_faces"] = {"spanning_tree_complement": n_tree_cut, "reduced": int(cut.cut.sum())}
    report["singular_edges"] = {name: int(np.count_nonzero(types == i)) for i, name in enumerate(EDGE_TYPE_NAMES) if i}
    report["singular_edges_off_axis"] = int(len(singular) - len(on_axis))
    end("cut")

    stage("parametrization")
    free = None
    if free_singular_ends and len(singular):
        ends = stars.edges[singular].ravel()
        free = np.zeros(mesh.n_vertices, dtype=bool)
        free[ends[mesh.boundary_vertices[ends]]] = True
        report["boundary_vertices_freed"] = int(free.sum())
    problem = build_problem(mesh, combed, cut, hex_size=hex_size, singular_edges=sing_rows,
                            free_boundary_vertices=free)
    continuous = problem.solve(probes=2)
    det0 = np.linalg.det(problem.jacobians(continuous.x))
    report["parametrization"] = {"unknowns": int(problem.A.shape[1]), "reduced_unknowns": int(problem.basis.shape[1]),
                                 "constraints": int(problem.C.shape[0]),
                                 "integer_forms": int(problem.forms.shape[0]), "residual": continuous.residual,
                                 "iterations": int(continuous.iterations),
                                 "flipped_tets": int(np.count_nonzero(det0 <= 0))}
    end("parametrization")

    stage("rounding")
    rounded = round_map(problem, continuous, batch_fraction=batch_fraction)
    x = rounded.x
    det = np.linalg.det(problem.jacobians(x))
    report["rounding"] = {"rounds": rounded.rounds, "solves": rounded.solves, "unrounded": rounded.unrounded,
                          "residual": rounded.residual,
                          "form_error": rounded.form_error, "flipped_tets": int(np.count_nonzero(det <= 0))}
    end("rounding")

    stage("extraction")
    F = len(mesh.faces)
    face_R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
    face_t = np.zeros((F, 3))
    face_R[problem.cut_faces] = problem.cut_rotation
    tr = problem.translations(x)
    snapped = np.abs(tr - np.rint(tr)) <= 1e-6
    face_t[problem.cut_faces] = np.where(snapped, np.rint(tr), tr)
    corner_uv = x[problem.groups]
    ext = extract_hexes(mesh, corner_uv, face_R, face_t)
    report["extraction"] = {"skipped_cells": ext.skipped, "non_manifold_faces": ext.non_manifold_faces,
                            "non_integer_translations": int(np.count_nonzero(~snapped.all(axis=1)))}
    hex_vertices = ext.vertices
    if untangle:
        before = quality_stats(scaled_jacobians(hex_vertices, ext.hexes))
        # vertices on boundary quads stay where they lie on the domain surface; the rims of
        # skipped cells inside the domain may move
        fixed = boundary_quad_vertices(ext.hexes, len(hex_vertices))
        fixed[fixed] = on_surface(hex_vertices[fixed], mesh.vertices, mesh.boundary_faces,
                                  tol=1e-6 * mesh.bbox_diagonal)
        hex_vertices, moved_vertices, untangle_rounds = untangle_hexes(hex_vertices, ext.hexes, fixed=fixed)
        report["untangle"] = {"moved_vertices": moved_vertices, "rounds": untangle_rounds,
                              "frac_above_0_before": before["frac_above_0"], "min_before": before["min"]}
    sj = scaled_jacobians(hex_vertices, ext.hexes)
    report["quality"] = quality_stats(sj)
    end("extraction")
    report["seconds"] = {k: round(v, 3) for k, v in seconds.items()}
    return HexMeshResult(vertices=hex_vertices, hexes=ext.hexes, scaled_jacobian=sj, corner_uv=corner_uv,
                         singular_edges=stars.edges[singular], singular_edge_types=np.array(
                             [EDGE_TYPE_NAMES[c] for c in types[singular]], dtype="<U9").reshape(-1),
                         report=report, stage_seconds=seconds)
