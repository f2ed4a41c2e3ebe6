"""Command line: ``python -m solver_lib solve INPUT [options]``.

Bad input ends with a one-line ``error: ...`` message on stderr and exit status 2, never a
traceback; running out of memory exits with 3, an interrupt (Ctrl-C) with 130. Every output path
is checked before any work, and outputs appear only once all of them are written. Findings about
the input (holes filled, vertices welded, slivers) are ``warning: ...`` lines on stderr. Progress
lines (stage, iteration, energy, tau) go to stderr unless ``--quiet``.
"""

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
import time
import warnings

from . import mesh_io, pipeline
from .atomic_files import check_output_path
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


SEED_MAX = pipeline.SEED_MAX


def add_solve_options(parser):
    """The options shared by every command that computes a field (``solve``, ``batch``)."""
    parser.add_argument("--variety", choices=pipeline.VARIETIES, default="octahedral")
    parser.add_argument("--method", choices=pipeline.METHODS, default="mmbo+rtr")
    parser.add_argument("--seed", type=int, default=0, help=f"random initialization seed, 0..{SEED_MAX}")
    parser.add_argument("--max-iterations", type=int, default=pipeline.DEFAULT_MAX_ITERATIONS,
                        help="iteration cap per optimization stage")
    parser.add_argument("--refine-budget", type=int, default=None,
                        help="RTR iterations for the blur-and-polish rounds after RTR (0: none; "
                             "default: scaled to the mesh size)")
    parser.add_argument("--tet-size", type=float, default=0.05,
                        help="target tet edge length for surfaces, relative to the bounding-box diagonal")
    parser.add_argument("--max-tets", type=int, default=mesh_io.DEFAULT_MAX_TETS,
                        help="refuse surfaces whose estimated tet count at --tet-size exceeds this "
                             f"(default {mesh_io.DEFAULT_MAX_TETS:,})")
    parser.add_argument("--envelope", type=float, default=None,
                        help="how far (fraction of the bounding-box diagonal) fTetWild may move a "
                             "surface; default a tenth of --tet-size, at most 0.005")
    parser.add_argument("--crease-mode", choices=("exclude", "tangent", "none"), default="exclude",
                        help="boundary vertices on sharp creases: exclude from alignment, align to the crease tangent, or treat like any boundary vertex")
    parser.add_argument("--crease-angle", type=float, default=pipeline.DEFAULT_CREASE_ANGLE,
                        help="dihedral angle (degrees) beyond which a boundary edge is a crease")
    parser.add_argument("--no-singularities", action="store_true", help="skip singular curve extraction")


def solve_options(args):
    """Validated ``pipeline.solve`` keyword arguments from parsed :func:`add_solve_options` options.

    Also checks the surface options that :func:`tetrahedralize_options` returns.
    """
    if args.max_iterations < 1:
        raise ValueError("--max-iterations must be at least 1")
    if args.refine_budget is not None and args.refine_budget < 0:
        raise ValueError("--refine-budget must be >= 0")
    if not 0 <= args.seed <= SEED_MAX:
        raise ValueError(f"--seed must be between 0 and {SEED_MAX} (2^32 - 1), got {args.seed}")
    if not 0 <= args.crease_angle < 180:
        raise ValueError(f"--crease-angle must be in [0, 180) degrees, got {args.crease_angle:g}")
    tetrahedralize_options(args)
    return {"variety": args.variety, "method": args.method, "seed": args.seed,
            "max_iterations": args.max_iterations, "singularities": not args.no_singularities,
            "crease_mode": args.crease_mode, "crease_angle_deg": args.crease_angle,
            "refine_budget": args.refine_budget}


def tetrahedralize_options(args):
    """Validated ``mesh_io.tetrahedralize`` / ``pipeline.solve_surface`` keyword arguments:
    ``edge_length_fac``, ``max_tets``, ``epsilon``."""
    if not 0 < args.tet_size < 1:
        raise ValueError("--tet-size must be between 0 and 1 (a fraction of the bounding-box diagonal)")
    if args.max_tets < 1:
        raise ValueError("--max-tets must be at least 1")
    if args.envelope is not None and not 0 < args.envelope < 0.5:
        raise ValueError(f"--envelope must be between 0 and 0.5 (a fraction of the bounding-box diagonal), "
                         f"got {args.envelope:g}")
    return {"edge_length_fac": args.tet_size, "max_tets": args.max_tets, "epsilon": args.envelope}


def build_parser():
    parser = argparse.ArgumentParser(prog="python -m solver_lib", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="compute a frame field on a tet mesh or a surface")
    solve.add_argument("input", help="tet mesh (.mesh, .node/.ele, .vtk, .vtu, .msh) or surface (.obj, .stl, .ply, .off)")
    add_solve_options(solve)
    solve.add_argument("--out", default="field.npz", help="output .npz (default field.npz)")
    solve.add_argument("--summary", help="write a JSON summary (sizes, energy, iterations, seconds per stage) to this .json")
    solve.add_argument("--curves-obj", help="write the singular curves as a Wavefront .obj of polylines")
    solve.add_argument("--streamlines-obj",
                       help="write integral curves of the frame axes, seeded near the singular curves, as .obj polylines")
    hexmesh_command.add_solve_options(solve)
    solve.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    from .batch import add_batch_parser

    add_batch_parser(sub)
    hexmesh_command.add_parser(sub)
    return parser


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM (a killed job) cleans up like Ctrl-C: temporary files and fTetWild's child go too."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGTERM"):
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.command == "batch":
        from .batch import run_command

        return run_command(args)
    args.warnings = []  # MeshWarnings, also listed in the --summary

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr, flush=True)
        if issubclass(category, mesh_io.MeshWarning):
            args.warnings.append(str(message))

    try:
        with warnings.catch_warnings(), _terminate_as_interrupt():
            warnings.simplefilter("always", mesh_io.MeshWarning)
            warnings.showwarning = show
            return hexmesh_command.run(args) if args.command == "hexmesh" else _solve(args)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:
        print(f"error: out of memory: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("error: interrupted (no output written)", file=sys.stderr)
        return 130


def check_outputs(args):
    """Check every output path of ``solve`` and the options that would produce nothing."""
    outputs = [("--out", args.out, ".npz"), ("--summary", args.summary, ".json"),
               ("--curves-obj", args.curves_obj, ".obj"), ("--streamlines-obj", args.streamlines_obj, ".obj"),
               ("--hex-out", args.hex_out, hexmesh_command.OUTPUT_SUFFIXES)]
    hexmesh_command.check_solve_options(args)
    outputs = [(option, path, suffix) for option, path, suffix in outputs if path is not None]
    for option in ("--curves-obj", "--streamlines-obj"):
        if args.no_singularities and getattr(args, option[2:].replace("-", "_")) is not None:
            raise ValueError(f"{option} needs the singular curves, which --no-singularities skips: drop one of them")
    seen = {}
    for option, path, suffix in outputs:
        check_output_path(path, option, suffix)
        key = os.path.realpath(path)
        if key in seen:
            raise ValueError(f"{seen[key]} and {option} name the same file {path}")
        seen[key] = option


def _streamlines(result):
    from .streamlines import frame_streamlines, seeds_near_curves

    if result.singular is None or not result.singular.curves:
        raise ValueError("--streamlines-obj needs singular curves to seed from (none were found or extraction was skipped)")
    seeds = seeds_near_curves(result.singular.curves, vertices=result.vertices, tets=result.tets)
    return frame_streamlines(result.vertices, result.tets, result.rotations, seeds).polylines


def _solve(args):
    from .atomic_files import atomic_path

    options = solve_options(args)
    surface_options = tetrahedralize_options(args)
    check_outputs(args)
    progress = None if args.quiet else _progress_printer(sys.stderr)
    t0 = time.perf_counter()
    vertices, cells, kind = mesh_io.read_input(args.input)
    seconds = {"load": time.perf_counter() - t0}
    if kind == "surface":
        if progress is not None:
            progress("tetrahedralize", 0, None, None)
        t0 = time.perf_counter()
        mesh = mesh_io.tetrahedralize(vertices, cells, **surface_options)
        seconds["tetrahedralize"] = time.perf_counter() - t0
    else:
        mesh = mesh_io.tet_mesh(vertices, cells)
    try:
        result = pipeline.solve(mesh, progress=progress, **options)
    except MemoryError as exc:
        raise MemoryError(f"{str(exc) or 'allocation failed'} (solving on {mesh.n_vertices:,} vertices, "
                          f"{mesh.n_tets:,} tets); use a larger --tet-size") from None
    result.stage_seconds = {**seconds, **result.stage_seconds}
    streamlines = _streamlines(result) if args.streamlines_obj else None
    hexes = None
    if args.hex_out:
        hex_progress = None if args.quiet else (lambda stage: print(f"[hexmesh] {stage}", file=sys.stderr, flush=True))
        hexes = hexmesh_command.hex_mesh_of_field(result.vertices, result.tets, result.rotations,
                                                  hex_size=args.hex_size, progress=hex_progress)
    summary = pipeline.summary(result)
    summary["warnings"] = list(getattr(args, "warnings", []))
    if hexes is not None:
        summary["hex_mesh"] = hexes.report

    # Every file appears only once all of them have been written (a failure leaves none).
    from .singularities import write_obj

    with contextlib.ExitStack() as stack:
        pipeline.save_npz(result, stack.enter_context(atomic_path(args.out)))
        if args.summary:
            with open(stack.enter_context(atomic_path(args.summary)), "w") as fh:
                json.dump(summary, fh, indent=2)
        if args.curves_obj:
            write_obj(stack.enter_context(atomic_path(args.curves_obj)), result.singular.curves)
        if args.streamlines_obj:
            write_obj(stack.enter_context(atomic_path(args.streamlines_obj)), streamlines)
        if hexes is not None:
            hexmesh_command.write_hex_mesh(stack.enter_context(atomic_path(args.hex_out)), hexes.vertices,
                                           hexes.hexes, hexes.scaled_jacobian.min(axis=1))
    if not args.quiet:
        print(pipeline.format_summary(summary), file=sys.stderr)
        if hexes is not None:
            print(hexmesh_command.format_report(hexes.report), file=sys.stderr)
    return 0
