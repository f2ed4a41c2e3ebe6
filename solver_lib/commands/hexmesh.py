"""``python -m solver_lib hexmesh FIELD.npz --hex-size H --out mesh.vtk|.mesh``, and the
``--hex-out`` / ``--hex-size`` options of ``solve``.

Reads a field written by ``python -m solver_lib solve`` (vertices, tets, rotations), builds the
hex mesh and writes it through meshio (VTK ``hexahedron`` / Medit ``Hexahedra``) atomically, with
the per-hex minimum scaled Jacobian and the flags of bad cells (``inverted``, ``off_surface``) as
cell data. Prints the verdict of the judge (``valid`` or ``NOT VALID: reason``, and the stage to
blame), the hex count, quality and degeneracies.

Exit status: 0 for a valid mesh; :data:`EXIT_NOT_VALID` (4) when the mesh is not valid: the best
mesh is still written (with its bad cells flagged) and the report says why, but a script must not
take it for a usable mesh. A run with no cell at all writes no mesh (there is none), only the
report, and also exits with 4. Errors keep their statuses (2 bad input, 3 out of memory).
"""

import json
import os
import sys

import numpy as np

from ..fieldio import HEX_MESH_SUFFIXES, load_field, write_hex_mesh
from ..options import HexOptions
from .arguments import add_hex_options, hex_options

__all__ = ["add_parser", "run", "format_report", "add_solve_options", "check_solve_options",
           "hex_mesh_of_field", "stage_printer", "format_verdict", "no_cells_message", "EXIT_NOT_VALID",
           "hex_options", "checked_hex_request", "check_hex_size_against"]

#: exit status of ``hexmesh`` for a mesh the judge finds not valid
EXIT_NOT_VALID = 4


def add_parser(sub):
    """Register the ``hexmesh`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("hexmesh", help="hex mesh from a field .npz (integer-grid map + hex extraction)")
    p.add_argument("field", help="field .npz written by the solve command")
    add_hex_options(p)
    p.add_argument("--out", required=True, help="output hex mesh (" + ", ".join(HEX_MESH_SUFFIXES) + ")")
    p.add_argument("--report", help="write the JSON report (counts, quality, degeneracies, seconds)")
    p.add_argument("--quiet", action="store_true", help="no stage lines on stderr")
    return p


def add_solve_options(parser):
    """``--hex-out`` and the hex mesher's options (``--hex-size``, ``--hex-retries``) on the ``solve`` subcommand."""
    parser.add_argument("--hex-out", help="also build the hex mesh of the solved field and write it here "
                                          f"({', '.join(HEX_MESH_SUFFIXES)}), as the hexmesh command does")
    add_hex_options(parser)


def check_solve_options(args):
    """Raise ValueError for bad hex mesher options, or options given without ``--hex-out``."""
    given = [option.flag for option in HexOptions.schema() if getattr(args, option.name) != option.default]
    if given and args.hex_out is None:
        raise ValueError(f"{', '.join(given)} needs --hex-out (the hex mesh it sizes)")
    hex_options(args)


def checked_hex_request(mesh, args):
    """The mesher's keyword options of ``args`` (``HexOptions.kwargs("hex")``) for the TetMesh
    ``mesh``, after the checks the mesher makes before any work (``budget.check_request``: the hex
    size against the domain, the hex count and memory); ValueError with the estimate otherwise."""
    from ..hexmesh.budget import check_request

    options = hex_options(args).kwargs("hex")
    check_request(mesh, options["hex_size"])
    return options


def check_hex_size_against(vertices, args):
    """ValueError when ``args``' hex size is too small for the extent of ``vertices`` (m, 3): a
    surface's, checked before it is tetrahedralized (the budget needs the tets)."""
    hex_options(args).validate(diagonal=float(np.linalg.norm(np.ptp(np.asarray(vertices, dtype=float), axis=0))))


def hex_mesh_of_field(mesh, rotations, *, progress=None, allow_empty=False, **options):
    """:func:`hexmesh.mesher.hex_mesh` of the field ``rotations`` (n, 3, 3) on the TetMesh ``mesh``
    with the keyword ``options`` (``HexOptions.kwargs("hex")``: hex_size, retries); ValueError
    naming the stage and the cause if no hex cell comes out (unless ``allow_empty``)."""
    from ..hexmesh.mesher import hex_mesh

    result = hex_mesh(mesh, rotations, progress=progress, **options)
    if len(result.hexes) == 0 and not allow_empty:
        raise ValueError(no_cells_message(result.report))
    return result


def no_cells_message(report):
    """The sentence a run with no hex cell ends with: the stage to blame and why."""
    v = report.validity
    return f"no hex cells: the {v.failed_stage} stage failed: {v.cause}"


def stage_printer(quiet):
    """The progress callback of the commands: one ``[hexmesh] stage`` line on stderr per stage."""
    return None if quiet else (lambda stage: print(f"[hexmesh] {stage}", file=sys.stderr, flush=True))


def format_verdict(validity):
    """Lines of a :class:`hexmesh.report.ValidityReport`: the verdict, then the figures behind it
    and, when not valid, the stage to blame."""
    v = validity
    lines = [f"verdict: {v.verdict}",
             f"  coverage {100 * v.coverage:.2f}% of the tet volume, {v.inverted_hexes} inverted hexes, "
             f"{v.non_manifold_faces} non-manifold quads, {v.boundary_faces_off_surface} of {v.boundary_faces} "
             f"boundary quads off the surface (farthest {v.max_boundary_distance:.3f} h = "
             f"{v.max_boundary_distance_abs:.3g})"]
    if not v.valid:
        where = "" if v.where is None else " at (" + ", ".join(f"{c:.3g}" for c in v.where) + ")"
        lines.append(f"  failed stage: {v.failed_stage}{where}: {v.cause}")
    return lines


def format_rim_snap(snap):
    """One line of a :class:`hexmesh.report.RimSnapReport`."""
    return (f"rim snap: {snap.kept} of {snap.clusters} groups kept, quads off {snap.quads_off_before} -> "
            f"{snap.quads_off_after}, inverted hexes {snap.inverted_before} -> {snap.inverted_after}"
            + (" (stopped at its work bound)" if snap.out_of_work else ""))


def format_report(report):
    """Short text of a :class:`hexmesh.report.HexMeshReport`, the verdict first."""
    q = report.quality
    lines = format_verdict(report.validity) if report.validity is not None else []
    lines.append(f"hexes: {q['hexes']} (hex size {report.hex_size:.4g})")
    if report.features is not None:
        lines.append(f"features: {report.features.summary}")
    if len(report.attempts) > 1:
        lines.append("attempts: " + "; ".join(
            f"{'*' if i == report.chosen_attempt else ''}{a.factor:g} h: "
            f"{'valid' if a.valid else 'not valid (' + a.reason + ')'}" for i, a in enumerate(report.attempts)))
    if q["hexes"]:
        lines.append(f"scaled Jacobian: min {q['min']:.3f}, mean of per-hex min {q['mean_min']:.3f}, "
                     f"> 0.5: {100 * q['frac_above_0.5']:.1f}%, > 0: {100 * q['frac_above_0']:.1f}%")
    s = report["cut"].singular_edges
    lines.append(f"singular edges: valence3 {s['valence3']}, valence5 {s['valence5']}, irregular {s['irregular']}")
    lines.append(f"flipped tets: {report['parametrization'].flipped_tets} continuous, "
                 f"{report['rounding'].flipped_tets} rounded; rounding residual {report['rounding'].residual:.2e}")
    if "untangle_map" in report:
        m = report["untangle_map"]
        lines.append(f"map untangling: flipped tets {m.flipped_before} -> {m.flipped_after} "
                     f"({m.fixed_by_constraints} held flat by the constraints), constraint residual "
                     f"{m.constraint_residual:.1e}")
    extraction = report["extraction"]
    skipped = extraction.skipped_cells
    lines.append("skipped cells: " + (", ".join(f"{k} {v}" for k, v in skipped.items()) if skipped else "none"))
    if "fit_boundary" in report:
        b = report["fit_boundary"]
        lines.append(f"boundary fit: {b.projected_vertices} vertices onto the surface (farthest before "
                     f"{b.max_distance_before:.3f} h, after {b.max_distance_after:.3f} h), {b.rim_vertices} on hole rims")
    if "untangle" in report:
        u = report["untangle"]
        lines.append(f"untangling: {u.moved_vertices} vertices moved; before it SJ min {u.min_before:.3f}, "
                     f"> 0: {100 * u.frac_above_0_before:.1f}%")
    if "rim_snap" in report:
        lines.append(format_rim_snap(report["rim_snap"]))
    if "feature_snap" in report and report["feature_snap"].candidates:
        f = report["feature_snap"]
        lines.append(f"feature snap: {f.moved} of {f.candidates} crease vertices onto the creases; curves met "
                     f"{f.curves_met_before} -> {f.curves_met_after}, corners {f.corners_met_before} -> "
                     f"{f.corners_met_after}")
    if extraction.non_manifold_faces:
        lines.append(f"non-manifold quads: {extraction.non_manifold_faces}")
    lines.append("seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in report.seconds.items()))
    return "\n".join(lines)


def run(args):
    """Run the ``hexmesh`` subcommand; returns the exit status."""
    from ..core.atomic_files import check_output_path

    check_output_path(args.out, "--out", HEX_MESH_SUFFIXES)
    if args.report is not None:
        check_output_path(args.report, "--report", ".json")
        if os.path.realpath(args.report) == os.path.realpath(args.out):
            raise ValueError(f"--out and --report name the same file {args.out}")
    options = hex_options(args)
    mesh, rotations = load_field(args.field)
    result = hex_mesh_of_field(mesh, rotations, **options.kwargs("hex"), progress=stage_printer(args.quiet),
                               allow_empty=True)
    if len(result.hexes):
        write_hex_mesh(args.out, result.vertices, result.hexes, result.scaled_jacobian.min(axis=1),
                       cell_flags={"off_surface": result.cell_flags["off_surface"]})
    if args.report:
        from ..core.atomic_files import atomic_open

        with atomic_open(args.report) as fh:
            json.dump(result.report.as_dict(), fh, indent=2)
    print(format_report(result.report))
    if len(result.hexes) == 0:
        print(f"error: {no_cells_message(result.report)}; no mesh written to {args.out}", file=sys.stderr)
    return 0 if result.report.validity.valid else EXIT_NOT_VALID
