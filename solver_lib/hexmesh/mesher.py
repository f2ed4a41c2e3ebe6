"""Frame field -> hex mesh as a table of stages (:data:`STAGES`), run in order by :func:`hex_mesh`.

frames (per-tet frames, matchings, straightening) -> cut (combing, reduced cut, alignment of
singular vertices) -> parametrization (seamless map) -> rounding (integer map) -> untangle_map
(the map's flipped tets untangled, :mod:`foldover`) -> extraction (hex cells) -> fit_boundary
(boundary vertices onto the surface) -> untangle (hex vertices out of inverted hexes) -> straddle
(boundary quads on curved parts straddle the surface rather than lie inscribed, and those a little
off it are pulled onto it) -> rim_snap (only when quads are still off, and no hex is inverted or
the few inverted lie next to them, :func:`_snap_may_mend`: their far corners snapped onto the
surface, the corners of edges across creases onto the creases, :mod:`rim_snap`) -> feature_snap
(only when no quad is off and no hex inverted: the hex mesh's crease vertices onto the creases and
corners beside them, :mod:`feature_snap`) -> validity
(the judge's verdict, :func:`quality.judge_validity`, and the stage to blame,
:func:`diagnosis.failure_cause`). Each stage reads and extends one :class:`_Run` and returns its
typed report (:mod:`.report`).

A verdict that is not valid can hang on a knife edge: where the grid's planes cut a rim decides
whether a boundary quad lands on the surface. So when the first attempt (at the asked hex size)
is a near miss (:data:`RETRY_NEAR_MISS`), :func:`hex_mesh` runs the stages again at the sizes of
:data:`options.HEX_RETRY_FACTORS` (at most ``retries`` of them) and keeps the first valid
attempt, else the best (:func:`_rank`). Which attempts run depends only on the verdicts, never on
the clock, so one field always gives one hex mesh.
"""

import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..core.cube_symmetry import AXIS as _AXIS
from ..core.rotations import check_rotations
from ..mesh.tetmesh import TetMesh
from ..options import DEFAULT_HEX_RETRIES, HEX_RETRY_FACTORS
from . import cut as cut_mod
from .budget import check_request, default_hex_size
from .align import align_singular_vertices
from .boundary_fit import fit_boundary, pull_quads_to_surface, straddle_surface
from .closest import closest_points_on_triangles
from .diagnosis import failure_cause
from .extract import extract_hexes
from .feature_snap import snap_to_features
from .features import match_features
from .fins import drop_stacked_hexes, zip_folded_quads
from .foldover import untangle_map
from .parametrization import SOLVERS, build_problem
from .quality import BOUNDARY_TOLERANCE, judge_validity, quality_stats, scaled_jacobians
from .report import (AttemptReport, CutReport, ExtractionReport, FeatureSnapReport, FramesReport, HexMeshReport,
                     ParametrizationReport, RimSnapReport, RoundingReport, StraddleReport, UntangleReport,
                     ValidityReport)
from .rim_snap import snap_may_mend, snap_off_corners
from .rounding import round_map
from .straighten import straighten_singular_edges
from .tet_frames import (EDGE_TYPE_NAMES, GROUP, classify_edges, edge_holonomy, edge_stars, face_matchings, tet_frames)
from .untangle import boundary_quad_vertices, on_surface, untangle_hexes
from .untangle_slab import split_pinches, untangle_hexes_slab

__all__ = ["HexMeshResult", "hex_mesh", "default_hex_size", "STAGES", "STAGE_NAMES", "Stage", "RETRY_NEAR_MISS",
           "SPLIT_MAX_INVERTED"]

#: only a near miss is retried: a first attempt with no cells, or with at most this share of its
#: hex count in inverted hexes plus boundary quads off the surface (HexMe n14u, 1.6 %: valid at
#: 1.08 h). Retries at 4-8 % other sizes never rescued a mesh with more (n01u, n08u, n10u: 5-10 %,
#: each retry as bad and up to three times the first attempt's minutes; docs/hexmesh.md)
RETRY_NEAR_MISS = 0.02
#: the untangle stage splits the pinched vertices of the hexes it left inverted and solves again
#: (:func:`untangle_slab.split_pinches`) only where at most this many are inverted: the near misses (HexMe n08u 3
#: to none, n04u 9 to 4), not the large tangles whose slab solves already take minutes
SPLIT_MAX_INVERTED = 20


@dataclass
class HexMeshResult:
    """A hex mesh and how it was made.

    vertices (n, 3), hexes (k, 8) VTK / Medit order, scaled_jacobian (k, 8) per corner,
    corner_uv (m, 4, 3) the rounded map per tet corner, singular_edges (s, 2) vertex pairs of the
    tet mesh's singular edges with singular_edge_types (s,) str, report (:class:`HexMeshReport`;
    ``report.as_dict()`` is its JSON form; ``report.validity`` the verdict), stage_seconds (dict),
    cell_flags (dict name -> (k,) bool: ``inverted`` hexes, ``off_surface`` hexes with a boundary
    quad off the domain's surface; written as cell data by ``fieldio.write_hex_mesh``).
    """

    vertices: np.ndarray
    hexes: np.ndarray
    scaled_jacobian: np.ndarray
    corner_uv: np.ndarray
    singular_edges: np.ndarray
    singular_edge_types: np.ndarray
    report: HexMeshReport
    stage_seconds: dict
    cell_flags: dict = None


class _Run:
    """What the stages share: the inputs and options, then what each stage adds."""

    def __init__(self, mesh, rotations, *, hex_size, batch_fraction, straighten, align, free_singular_ends,
                 untangle, untangle_map=True, fit_boundary=True, solver="iterative", check=None):
        self.mesh, self.rotations, self.hex_size = mesh, rotations, hex_size
        self.batch_fraction, self.straighten, self.align = batch_fraction, straighten, align
        self.free_singular_ends, self.untangle = free_singular_ends, untangle
        self.untangle_map, self.fit_boundary = untangle_map, fit_boundary
        self.solver, self.check = solver, check  # the map's linear solver; cancellation hook


def _frames(run):
    mesh = run.mesh
    run.frames = tet_frames(mesh.tets, run.rotations)
    matching = face_matchings(run.frames, mesh.face_tets)
    run.stars = edge_stars(mesh)
    holonomy = edge_holonomy(run.stars, mesh.face_tets, matching)
    run.face_edges = mesh.face_edges
    before, moves = int(np.count_nonzero(holonomy)), 0
    if run.straighten:
        matching, holonomy, moves = straighten_singular_edges(mesh, run.frames, run.stars, matching, holonomy,
                                                              run.face_edges)
    run.matching, run.holonomy = matching, holonomy
    return FramesReport(singular_edges_before=before, straightening_moves=int(moves))


def _cut(run):
    mesh, stars = run.mesh, run.stars
    centroids = mesh.vertices[mesh.tets].mean(axis=1)
    cut = cut_mod.comb(centroids, mesh.face_tets, run.matching)
    n_tree_cut = int(cut.cut.sum())
    cut = cut_mod.reduce_cut(cut, run.face_edges, stars.interior & (run.holonomy == 0))
    combed = run.frames @ GROUP[cut.combing]
    combed_holonomy = edge_holonomy(stars, mesh.face_tets, cut.matching)
    types, axis = classify_edges(mesh.vertices, combed, stars, combed_holonomy)
    singular = np.flatnonzero(types > 0)
    on_axis = singular[axis[singular] >= 0]
    run.singular_rows = np.stack([stars.start_node[on_axis] // 6, stars.edges[on_axis, 0],
                                  stars.edges[on_axis, 1], axis[on_axis]], axis=1)
    aligned = 0
    if run.align and len(singular):
        start_tet = stars.start_node[singular] // 6
        axes_world = np.einsum("eij,ej->ei", combed[start_tet], _AXIS[combed_holonomy[singular]])
        moved = align_singular_vertices(mesh.vertices, mesh.tets, stars.edges[singular], axes_world,
                                        ~mesh.boundary_vertices)
        aligned = int(np.count_nonzero(np.any(moved != mesh.vertices, axis=1)))
        run.mesh = TetMesh.from_arrays(moved, mesh.tets)
    run.cut, run.combed, run.types, run.singular = cut, combed, types, singular
    return CutReport(spanning_tree_complement=n_tree_cut, reduced=int(cut.cut.sum()),
                     singular_edges={name: int(np.count_nonzero(types == i))
                                     for i, name in enumerate(EDGE_TYPE_NAMES) if i},
                     off_axis=int(len(singular) - len(on_axis)), aligned_vertices=aligned)


def _parametrization(run):
    mesh, free = run.mesh, None
    if run.free_singular_ends and len(run.singular):
        ends = run.stars.edges[run.singular].ravel()
        free = np.zeros(mesh.n_vertices, dtype=bool)
        free[ends[mesh.boundary_vertices[ends]]] = True
    run.problem = build_problem(mesh, run.combed, run.cut, hex_size=run.hex_size, singular_edges=run.singular_rows,
                                free_boundary_vertices=free, solver=run.solver, check=run.check)
    run.continuous = run.problem.solve(probes=2, solver=run.solver, check=run.check)
    det = np.linalg.det(run.problem.jacobians(run.continuous.x))
    tangential = run.problem.tangential_planes or {"faces": 0, "kept": False}
    crease = run.problem.crease_rule or {"faces": 0, "kept": True}
    return ParametrizationReport(unknowns=int(run.problem.A.shape[1]),
                                 reduced_unknowns=int(run.problem.basis.shape[1]),
                                 constraints=int(run.problem.C.shape[0]), integer_forms=int(run.problem.forms.shape[0]),
                                 residual=run.continuous.residual, iterations=int(run.continuous.iterations),
                                 flipped_tets=int(np.count_nonzero(det <= 0)),
                                 boundary_vertices_freed=0 if free is None else int(free.sum()),
                                 tangential_end_faces=tangential["faces"],
                                 tangential_planes_kept=tangential["faces"] if tangential["kept"] else 0,
                                 crease_rule_faces=crease["faces"], crease_rule_kept=crease["kept"])


def _rounding(run):
    run.rounded = round_map(run.problem, run.continuous, batch_fraction=run.batch_fraction, solver=run.solver,
                            check=run.check)
    det = np.linalg.det(run.problem.jacobians(run.rounded.x))
    r = run.rounded
    return RoundingReport(rounds=r.rounds, solves=r.solves, unrounded=r.unrounded, residual=r.residual,
                          form_error=r.form_error, flipped_tets=int(np.count_nonzero(det <= 0)))


def _untangle_map(run):
    # the rounded map's flipped tets, untangled with every constraint held (:mod:`foldover`)
    result = untangle_map(run.problem, run.rounded, mesh=run.mesh, hex_size=run.hex_size)
    run.rounded = replace(run.rounded, x=result.x)
    return result.report


def _extraction(run):
    mesh, problem, x = run.mesh, run.problem, run.rounded.x
    F = len(mesh.faces)
    face_R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
    face_t = np.zeros((F, 3))
    face_R[problem.cut_faces] = problem.cut_rotation
    tr = problem.translations(x)
    snapped = np.abs(tr - np.rint(tr)) <= 1e-6
    face_t[problem.cut_faces] = np.where(snapped, np.rint(tr), tr)
    run.corner_uv = x[problem.groups]
    run.extraction = extract_hexes(mesh, run.corner_uv, face_R, face_t, hex_size=run.hex_size)
    run.hex_vertices = run.extraction.vertices
    return ExtractionReport(skipped_cells=run.extraction.skipped,
                            non_manifold_faces=run.extraction.non_manifold_faces,
                            extrapolated_vertices=int(run.extraction.extrapolated_vertices),
                            non_integer_translations=int(np.count_nonzero(~snapped.all(axis=1))),
                            separated_copies=int(run.extraction.separated_copies),
                            filled_cells=int(run.extraction.filled_cells),
                            clamped_corners=int(run.extraction.clamped_corners))


def _fit_boundary(run):
    # boundary hex vertices onto the domain's surface, then smoothed (:mod:`boundary_fit`)
    fitted = fit_boundary(run.hex_vertices, run.extraction.hexes, run.mesh, hex_size=run.hex_size)
    # then the copies of grid points where two boundary quads fold onto each other (fins, cracks) join
    run.hex_vertices, hexes, _, kept = zip_folded_quads(fitted.vertices, run.extraction.hexes, hex_size=run.hex_size)
    run.extraction = replace(run.extraction, vertices=run.extraction.vertices[kept], hexes=hexes)
    return fitted.report


def _untangle(run):
    # first, of two hexes on one side of a quad of three (overlapping: no move makes the mesh
    # valid), the cap goes (:func:`fins.drop_stacked_hexes`)
    run.hex_vertices, stacked_hexes, dropped, kept = drop_stacked_hexes(run.hex_vertices, run.extraction.hexes)
    if dropped:
        run.extraction = replace(run.extraction, vertices=run.extraction.vertices[kept], hexes=stacked_hexes)
    mesh, hexes = run.mesh, run.extraction.hexes
    before = quality_stats(scaled_jacobians(run.hex_vertices, hexes))
    # vertices on boundary quads stay where they lie on the domain surface; the rims of skipped
    # cells inside the domain may move
    fixed = boundary_quad_vertices(hexes, len(run.hex_vertices))
    fixed[fixed] = on_surface(run.hex_vertices[fixed], mesh.vertices, mesh.boundary_faces,
                              tol=1e-6 * mesh.bbox_diagonal)
    start = run.hex_vertices
    # vertices on the surface may slide along it where their hexes are inverted or poor, as long as
    # their quads stay within the judge's tolerance of it
    run.hex_vertices, _, rounds = untangle_hexes(
        run.hex_vertices, hexes, fixed=fixed, slide=fixed,
        project=lambda p: closest_points_on_triangles(p, mesh.vertices, mesh.boundary_faces)[0],
        surface=(mesh.vertices, mesh.boundary_faces), tolerance=BOUNDARY_TOLERANCE * run.hex_size)
    # the hexes left inverted: their vertices move together, the surface ones within a slab of it
    run.hex_vertices, left, after = untangle_hexes_slab(
        run.hex_vertices, hexes, hex_size=run.hex_size, surface=(mesh.vertices, mesh.boundary_faces))
    kept, split = np.arange(len(start)), 0
    if 0 < after <= SPLIT_MAX_INVERTED:
        V2, H2, kept, after = split_pinches(run.hex_vertices, hexes, hex_size=run.hex_size,
                                            surface=(mesh.vertices, mesh.boundary_faces), inverted=after)
        split, run.hex_vertices = len(V2) - len(run.hex_vertices), V2
        run.extraction = replace(run.extraction, vertices=run.extraction.vertices[kept], hexes=H2)
    moved = int(np.count_nonzero(np.any(run.hex_vertices != start[kept], axis=1)))
    return UntangleReport(moved_vertices=moved, rounds=rounds, min_before=before["min"],
                          frac_above_0_before=before["frac_above_0"], inverted_after_greedy=left,
                          inverted_after=after, split_vertices=split,
                          dropped_hexes=dropped)


def _straddle(run):
    # last, after the untangling (which holds vertices that lie exactly on the surface): quads on
    # curved parts straddle the surface instead of being inscribed (:func:`boundary_fit.straddle_surface`)
    start = run.hex_vertices
    run.hex_vertices, _, max_move = straddle_surface(run.hex_vertices, run.extraction.hexes, run.mesh,
                                                     hex_size=run.hex_size)
    # then the near misses: quads a little off the surface (an edge across a crease or rim) are
    # pulled onto it by their corners (:func:`boundary_fit.pull_quads_to_surface`)
    run.hex_vertices, pulled, off_before, off_after = pull_quads_to_surface(
        run.hex_vertices, run.extraction.hexes, run.mesh, hex_size=run.hex_size)
    moved = int(np.count_nonzero(np.any(run.hex_vertices != start, axis=1)))
    return StraddleReport(moved_vertices=moved, max_move=max_move, pulled_vertices=pulled,
                          quads_off_before_pull=off_before, quads_off_after_pull=off_after)


def _rim_snap(run):
    # the last repair, where quads are still off the surface: the far corners of those quads onto
    # it, a cluster kept only where the judge's counts gain (:func:`rim_snap.snap_off_corners`)
    start = run.hex_vertices
    snap = snap_off_corners(run.hex_vertices, run.extraction.hexes, run.mesh, hex_size=run.hex_size)
    run.hex_vertices = snap.vertices
    return RimSnapReport(clusters=snap.clusters, kept=snap.kept, snapped_corners=snap.snapped,
                         moved_vertices=int(np.count_nonzero(np.any(snap.vertices != start, axis=1))),
                         quads_off_before=snap.off_before, quads_off_after=snap.off_after,
                         inverted_before=snap.inverted_before, inverted_after=snap.inverted_after,
                         work=snap.work, out_of_work=snap.out_of_work)


def _snap_may_mend(run):
    """Whether the rim snap runs (:func:`rim_snap.snap_may_mend`)."""
    return snap_may_mend(run.hex_vertices, run.extraction.hexes, run.mesh, hex_size=run.hex_size,
                         quads_off=run.reports["straddle"].quads_off_after_pull)


def _feature_snap_applies(run):
    """Whether the feature snap runs: the boundary was fitted, and no quad is off the surface
    (after the straddle's pull, or the rim snap) and no hex is inverted."""
    last = run.reports.get("rim_snap")
    off = last.quads_off_after if last is not None else run.reports["straddle"].quads_off_after_pull
    return off == 0 and scaled_jacobians(run.hex_vertices, run.extraction.hexes).min(initial=1.0) > 0


def _feature_snap(run):
    # the hex mesh's crease vertices onto the creases and corners beside them, where no hex gets
    # worse below SJ 0.2 and no quad leaves the surface (:func:`feature_snap.snap_to_features`)
    snap = snap_to_features(run.hex_vertices, run.extraction.hexes, run.mesh, hex_size=run.hex_size)
    run.hex_vertices = snap.vertices
    return FeatureSnapReport(candidates=snap.candidates, moved=snap.moved, curves_met_before=snap.curves_met[0],
                             curves_met_after=snap.curves_met[1], corners_met_before=snap.corners_met[0],
                             corners_met_after=snap.corners_met[1])


def _validity(run):
    hexes = run.extraction.hexes
    run.scaled_jacobian = scaled_jacobians(run.hex_vertices, hexes)
    verdict, run.cell_flags = judge_validity(run.hex_vertices, hexes, run.mesh, hex_size=run.hex_size,
                                             scaled_jacobian=run.scaled_jacobian, return_cell_flags=True)
    stage, cause = failure_cause(verdict, run.reports, mesh=run.mesh, problem=run.problem,
                                 x_continuous=run.continuous.x, x_rounded=run.rounded.x, hex_size=run.hex_size)
    return ValidityReport(**vars(verdict), failed_stage=stage, cause=cause)


@dataclass(frozen=True)
class Stage:
    """One step of :func:`hex_mesh`: ``run(run) -> report`` reads and extends the shared
    :class:`_Run`; ``applies(run)`` says whether it runs."""

    run: Callable
    applies: Callable = lambda run: True


#: stage name -> Stage, in run order
STAGES = {
    "frames": Stage(_frames),
    "cut": Stage(_cut),
    "parametrization": Stage(_parametrization),
    "rounding": Stage(_rounding),
    "untangle_map": Stage(_untangle_map, applies=lambda run: run.untangle_map),
    "extraction": Stage(_extraction),
    "fit_boundary": Stage(_fit_boundary, applies=lambda run: run.fit_boundary),
    "untangle": Stage(_untangle, applies=lambda run: run.untangle),
    "straddle": Stage(_straddle, applies=lambda run: run.fit_boundary),
    "rim_snap": Stage(_rim_snap, applies=lambda run: run.fit_boundary
                      and run.reports["straddle"].quads_off_after_pull > 0 and _snap_may_mend(run)),
    "feature_snap": Stage(_feature_snap, applies=lambda run: run.fit_boundary and _feature_snap_applies(run)),
    "validity": Stage(_validity),
}
#: the stage names, in run order (what ``progress`` is called with)
STAGE_NAMES = tuple(STAGES)


def _attempt(mesh, rotations, *, hex_size, progress, **settings):
    """One pass of :data:`STAGES` at ``hex_size``: (the :class:`_Run`, its :class:`HexMeshReport`)."""
    run = _Run(mesh, rotations, hex_size=hex_size, **settings)
    report = HexMeshReport(hex_size=hex_size)
    run.reports = report.stages
    for name, stage in STAGES.items():
        if not stage.applies(run):
            continue
        if progress is not None:
            progress(name)
        started = time.perf_counter()
        report.stages[name] = stage.run(run)
        report.seconds[name] = time.perf_counter() - started
    report.quality = quality_stats(run.scaled_jacobian)
    return run, report


def _attempt_report(report, factor):
    v = report.validity
    return AttemptReport(hex_size=report.hex_size, factor=factor, valid=bool(v.valid), reason=v.reason,
                         hexes=int(v.hexes), inverted_hexes=int(v.inverted_hexes),
                         boundary_faces_off_surface=int(v.boundary_faces_off_surface),
                         max_boundary_distance=float(v.max_boundary_distance), seconds=sum(report.seconds.values()),
                         snap_out_of_work="rim_snap" in report and report["rim_snap"].out_of_work)


def _near_miss(attempt):
    """Whether a failed attempt is worth retrying at other hex sizes (:data:`RETRY_NEAR_MISS`); not
    where its rim snap ran out of work: the snaps at the other sizes would spend as much again."""
    bad = attempt.inverted_hexes + attempt.boundary_faces_off_surface
    return attempt.hexes == 0 or (bad <= RETRY_NEAR_MISS * attempt.hexes and not attempt.snap_out_of_work)


def _rank(attempt):
    """The order in which attempts are preferred (lowest first): valid, then with cells, then fewer
    inverted hexes, then fewer boundary quads off the surface; ties keep the earlier attempt."""
    return (not attempt.valid, attempt.hexes == 0, attempt.inverted_hexes, attempt.boundary_faces_off_surface)


def _fits(mesh, hex_size, *, max_hexes, max_memory_bytes):
    """Whether a retry at ``hex_size`` passes the checks the asked size passed."""
    try:
        check_request(mesh, hex_size, max_hexes=max_hexes, max_memory_bytes=max_memory_bytes)
    except ValueError:
        return False
    return True


def hex_mesh(mesh, rotations, *, hex_size=None, batch_fraction=0.5, straighten=True, align=True,
             free_singular_ends=True, untangle=True, untangle_map=True, fit_boundary=True, progress=None,
             solver="iterative", check=None, max_hexes=None, max_memory_bytes=None, retries=DEFAULT_HEX_RETRIES):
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
        SJ, surface vertices sliding on the surface (never taking a quad beyond the judge's 0.1 h);
        then move the vertices around the hexes still inverted together, surface vertices within
        at most 0.08 h of the surface (:mod:`untangle`, the stage of that name)
    untangle_map : bool, untangle the rounded map's flipped tets with its constraints held before
        extraction (:mod:`foldover`, the stage ``untangle_map``)
    fit_boundary : bool, move the hex mesh's boundary vertices onto the domain's surface and smooth
        them (:mod:`boundary_fit`, the stage ``fit_boundary``), and at the end move those on curved
        parts along their normals so their quads straddle the surface, and pull the corners of
        quads a little off the surface onto it (the stage ``straddle``); where quads are still off
        and no hex is inverted (or a near miss's few inverted hexes lie next to them,
        :func:`rim_snap.snap_may_mend`), snap their far corners onto it, and the corners of their
        edges across creases onto the creases, where that gains (the stage ``rim_snap``); where
        none is off nor inverted, the crease vertices onto the creases and corners (``feature_snap``)
    progress : callable(stage: str) or None, called with each name of :data:`STAGE_NAMES` as that
        stage starts (may raise to cancel)
    solver : the seamless map's linear solver: "iterative" (constraint elimination, AMG-CG) or
        "direct" (the exact reference; :meth:`parametrization.SeamlessProblem.solve`)
    check : optional callable(), called between the map solvers' iterations (may raise to cancel)
    max_hexes, max_memory_bytes : the run is refused (ValueError, with the estimate) when
        :func:`budget.estimate` says it would make more hexes or need more memory (default: the
        memory available now; see :func:`budget.check_budget`)
    retries : int in 0..len(options.HEX_RETRY_FACTORS), when the attempt at ``hex_size`` is not
        valid but a near miss (no cells, or inverted hexes plus boundary quads off the surface at
        most :data:`RETRY_NEAR_MISS` of its hexes), run the stages again at up to this many of the
        sizes ``hex_size *`` :data:`options.HEX_RETRY_FACTORS` (in that order; sizes the budget
        refuses are left out) and return the first valid attempt,
        else the best (valid, then fewer inverted hexes, then fewer boundary quads off the surface).
        ``report.attempts`` lists every attempt's verdict, ``report.chosen_attempt`` the one
        returned. A valid first attempt is returned as it is. ``report.features`` says how the
        result meets the creases and corners (:func:`features.match_features`).

    Returns
    -------
    HexMeshResult
    """
    rotations = check_rotations(rotations, "rotations")
    if rotations.shape != (mesh.n_vertices, 3, 3):
        raise ValueError(f"rotations must have shape ({mesh.n_vertices}, 3, 3), got {rotations.shape}")
    if not 0 < batch_fraction <= 1:
        raise ValueError(f"batch_fraction must be in (0, 1], got {batch_fraction}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if isinstance(retries, bool) or not isinstance(retries, (int, np.integer)) or not 0 <= retries <= len(HEX_RETRY_FACTORS):
        raise ValueError(f"retries must be an integer in 0..{len(HEX_RETRY_FACTORS)}, got {retries!r}")
    hex_size = check_request(mesh, hex_size, max_hexes=max_hexes, max_memory_bytes=max_memory_bytes).hex_size
    settings = dict(batch_fraction=batch_fraction, straighten=straighten, align=align,
                    free_singular_ends=free_singular_ends, untangle=untangle, untangle_map=untangle_map,
                    fit_boundary=fit_boundary, solver=solver, check=check)
    run, report = _attempt(mesh, rotations, hex_size=hex_size, progress=progress, **settings)
    attempts, chosen = [_attempt_report(report, 1.0)], 0
    for factor in HEX_RETRY_FACTORS[:retries]:
        if attempts[chosen].valid or not _near_miss(attempts[0]):
            break
        size = hex_size * factor
        if not _fits(mesh, size, max_hexes=max_hexes, max_memory_bytes=max_memory_bytes):
            continue
        if check is not None:
            check()
        candidate = _attempt(mesh, rotations, hex_size=size, progress=progress, **settings)
        attempts.append(_attempt_report(candidate[1], factor))
        if _rank(attempts[-1]) < _rank(attempts[chosen]):
            (run, report), chosen = candidate, len(attempts) - 1
    report.attempts, report.chosen_attempt = attempts, chosen
    if len(attempts) > 1:
        report.seconds["other_attempts"] = sum(a.seconds for i, a in enumerate(attempts) if i != chosen)
    hexes, sj = run.extraction.hexes, run.scaled_jacobian
    report.features = match_features(run.hex_vertices, hexes, mesh, hex_size=run.hex_size)
    return HexMeshResult(vertices=run.hex_vertices, hexes=hexes, scaled_jacobian=sj, corner_uv=run.corner_uv,
                         singular_edges=run.stars.edges[run.singular], singular_edge_types=np.array(
                             [EDGE_TYPE_NAMES[c] for c in run.types[run.singular]], dtype="<U9").reshape(-1),
                         report=report, stage_seconds=dict(report.seconds), cell_flags=run.cell_flags)
