"""Command line: ``python -m solver_lib solve INPUT [options]``.

Bad input ends with a one-line ``error: ...`` message on stderr and exit status 2, never a
traceback. Progress lines (stage, iteration, energy, tau) go to stderr unless ``--quiet``.
"""

import argparse
import json
import sys
import time

from . import pipeline
from .hexmesh import command as hexmesh_command


def _progress_printer(stream, min_interval=0.25):
    last = {"t": 0.0, "stage": None}

    def report(stage, iteration, energy, tau):
        now = time.monotonic()
        if stage == last["stage"] and now - last["t"] < min_interval:
            return
        last["t"], last["stage"] = now, stage
        tau_text = "" if tau is None else f"  tau={tau:.3e}"
        energy_text = "" if energy is None else f"  energy={energy:.6e}"
        print(f"[{stage}] iteration {iteration}{energy_text}{tau_text}", file=stream, flush=True)

    return report


def add_solve_options(parser):
    """The options shared by every command that computes a field (``solve``, ``batch``)."""
    parser.add_argument("--variety", choices=pipeline.VARIETIES, default="octahedral")
    parser.add_argument("--method", choices=pipeline.METHODS, default="mmbo+rtr")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-iterations", type=int, default=pipeline.DEFAULT_MAX_ITERATIONS,
                        help="iteration cap per optimization stage")
    parser.add_argument("--refine-budget", type=int, default=None,
                        help="RTR iterations for the blur-and-polish rounds after RTR (0: none; "
                             "default: scaled to the mesh size)")
    parser.add_argument("--tet-size", type=float, default=0.05,
                        help="target tet edge length for surfaces, relative to the bounding-box diagonal")
    parser.add_argument("--crease-mode", choices=("exclude", "tangent", "none"), default="exclude",
                        help="boundary vertices on sharp creases: exclude from alignment, align to the crease tangent, or treat like any boundary vertex")
    parser.add_argument("--crease-angle", type=float, default=pipeline.DEFAULT_CREASE_ANGLE,
                        help="dihedral angle (degrees) beyond which a boundary edge is a crease")
    parser.add_argument("--no-singularities", action="store_true", help="skip singular curve extraction")


def solve_options(args):
    """Validated ``pipeline.solve`` keyword arguments from parsed :func:`add_solve_options` options."""
    if args.max_iterations < 1:
        raise ValueError("--max-iterations must be at least 1")
    if args.refine_budget is not None and args.refine_budget < 0:
        raise ValueError("--refine-budget must be >= 0")
    if not 0 < args.tet_size < 1:
        raise ValueError("--tet-size must be between 0 and 1 (a fraction of the bounding-box diagonal)")
    return {"variety": args.variety, "method": args.method, "seed": args.seed,
            "max_iterations": args.max_iterations, "singularities": not args.no_singularities,
            "crease_mode": args.crease_mode, "crease_angle_deg": args.crease_angle,
            "refine_budget": args.refine_budget}


def build_parser():
    parser = argparse.ArgumentParser(prog="python -m solver_lib", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="compute a frame field on a tet mesh or a closed surface")
    solve.add_argument("input", help="tet mesh (.mesh, .node/.ele, .vtk, .vtu, .msh) or closed surface (.obj, .stl, .ply)")
    add_solve_options(solve)
    solve.add_argument("--out", default="field.npz", help="output .npz (default field.npz)")
    solve.add_argument("--summary", help="write a JSON summary (sizes, energy, iterations, seconds per stage)")
    solve.add_argument("--curves-obj", help="write the singular curves as a Wavefront .obj of polylines")
    solve.add_argument("--streamlines-obj",
                       help="write integral curves of the frame axes, seeded near the singular curves, as .obj polylines")
    solve.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    hexmesh_command.add_parser(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return hexmesh_command.run(args) if args.command == "hexmesh" else _solve(args)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def _write_streamlines(path, result):
    from .singularities import write_obj
    from .streamlines import frame_streamlines, seeds_near_curves

    if result.singular is None or not result.singular.curves:
        raise ValueError("--streamlines-obj needs singular curves to seed from (none were found or extraction was skipped)")
    seeds = seeds_near_curves(result.singular.curves, vertices=result.vertices, tets=result.tets)
    lines = frame_streamlines(result.vertices, result.tets, result.rotations, seeds)
    write_obj(path, lines.polylines)


def _solve(args):
    from . import mesh_io

    options = solve_options(args)
    progress = None if args.quiet else _progress_printer(sys.stderr)
    t0 = time.perf_counter()
    mesh = mesh_io.load_mesh(args.input, edge_length_fac=args.tet_size)
    load_seconds = time.perf_counter() - t0
    result = pipeline.solve(mesh, progress=progress, **options)
    result.stage_seconds = {"load": load_seconds, **result.stage_seconds}
    pipeline.save_npz(result, args.out)
    summary = pipeline.summary(result)
    if args.summary:
        with open(args.summary, "w") as fh:
            json.dump(summary, fh, indent=2)
    if args.curves_obj and result.singular is not None:
        from .singularities import write_obj

        write_obj(args.curves_obj, result.singular.curves)
    if args.streamlines_obj:
        _write_streamlines(args.streamlines_obj, result)
    if not args.quiet:
        print(pipeline.format_summary(summary), file=sys.stderr)
    return 0
