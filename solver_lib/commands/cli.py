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

from .. import fieldio, pipeline
from ..core.atomic_files import check_output_path
from ..core.validation import MeshWarning
from ..mesh import io as mesh_io
from ..mesh.tetrahedralize import tetrahedralize
from ..mesh.weld import tet_mesh
from .arguments import add_solve_options, exit_status, solve_options
from . import hexmesh as hexmesh_command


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
        if issubclass(category, MeshWarning):
            args.warnings.append(str(message))

    try:
        with warnings.catch_warnings(), _terminate_as_interrupt():
            warnings.simplefilter("always", MeshWarning)
            warnings.showwarning = show
            return hexmesh_command.run(args) if args.command == "hexmesh" else _solve(args)
    except (ValueError, OSError, MemoryError, KeyboardInterrupt) as exc:
        return exit_status(exc)


def check_outputs(args):
    """Check every output path of ``solve`` and the options that would produce nothing."""
    outputs = [("--out", args.out, ".npz"), ("--summary", args.summary, ".json"),
               ("--curves-obj", args.curves_obj, ".obj"), ("--streamlines-obj", args.streamlines_obj, ".obj"),
               ("--hex-out", args.hex_out, fieldio.HEX_MESH_SUFFIXES)]
    hexmesh_command.check_solve_options(args)
    outputs = [(option, path, suffix) for option, path, suffix in outputs if path is not None]
    for option in ("--curves-obj", "--streamlines-obj"):
        if not args.singularities and getattr(args, option[2:].replace("-", "_")) is not None:
            raise ValueError(f"{option} needs the singular curves, which --no-singularities skips: drop one of them")
    seen = {}
    for option, path, suffix in outputs:
        check_output_path(path, option, suffix)
        key = os.path.realpath(path)
        if key in seen:
            raise ValueError(f"{seen[key]} and {option} name the same file {path}")
        seen[key] = option


def _streamlines(result):
    from ..analysis.streamlines import frame_streamlines, seeds_near_curves

    if result.singular is None or not result.singular.curves:
        raise ValueError("--streamlines-obj needs singular curves to seed from (none were found or extraction was skipped)")
    seeds = seeds_near_curves(result.singular.curves, vertices=result.vertices, tets=result.tets)
    return frame_streamlines(result.vertices, result.tets, result.rotations, seeds).polylines


def _solve(args):
    from ..core.atomic_files import atomic_path

    options = solve_options(args)
    check_outputs(args)
    progress = None if args.quiet else _progress_printer(sys.stderr)
    t0 = time.perf_counter()
    vertices, cells, kind = mesh_io.read_input(args.input)
    seconds = {"load": time.perf_counter() - t0}
    if kind == "surface":
        if args.hex_out:
            hexmesh_command.check_hex_size_against(vertices, args)
        if progress is not None:
            progress("tetrahedralize", 0, None, None)
        t0 = time.perf_counter()
        mesh = tetrahedralize(vertices, cells, **options.surface_kwargs())
        seconds["tetrahedralize"] = time.perf_counter() - t0
    else:
        mesh = tet_mesh(vertices, cells)
    if args.hex_out:  # a hex request the mesh cannot take is refused before the field is solved
        hex_kwargs = hexmesh_command.checked_hex_request(mesh, args)
    try:
        result = pipeline.solve(mesh, progress=progress, **options.solve_kwargs())
    except MemoryError as exc:
        raise MemoryError(f"{str(exc) or 'allocation failed'} (solving on {mesh.n_vertices:,} vertices, "
                          f"{mesh.n_tets:,} tets); use a larger --tet-size") from None
    result.stage_seconds = {**seconds, **result.stage_seconds}
    streamlines = _streamlines(result) if args.streamlines_obj else None
    hexes = None
    if args.hex_out:
        hexes = hexmesh_command.hex_mesh_of_field(mesh, result.rotations, **hex_kwargs,
                                                  progress=hexmesh_command.stage_printer(args.quiet))
    summary = pipeline.summary(result)
    summary["warnings"] = list(args.warnings)
    if hexes is not None:
        summary["hex_mesh"] = hexes.report.as_dict()

    # Every file appears only once all of them have been written (a failure leaves none).
    with contextlib.ExitStack() as stack:
        fieldio.save_npz(result, stack.enter_context(atomic_path(args.out)))
        if args.summary:
            with open(stack.enter_context(atomic_path(args.summary)), "w") as fh:
                json.dump(summary, fh, indent=2)
        if args.curves_obj:
            fieldio.write_obj(stack.enter_context(atomic_path(args.curves_obj)), result.singular.curves,
                              comment="FrameField singular curves")
        if args.streamlines_obj:
            fieldio.write_obj(stack.enter_context(atomic_path(args.streamlines_obj)), streamlines,
                              comment="FrameField streamlines of the frame axes")
        if hexes is not None:
            fieldio.write_hex_mesh(stack.enter_context(atomic_path(args.hex_out)), hexes.vertices,
                                   hexes.hexes, hexes.scaled_jacobian.min(axis=1),
                                   cell_flags={"off_surface": hexes.cell_flags["off_surface"]})
    if not args.quiet:
        print(pipeline.format_summary(summary), file=sys.stderr)
        if hexes is not None:
            print(hexmesh_command.format_report(hexes.report), file=sys.stderr)
    return 0 if hexes is None or hexes.report.validity.valid else hexmesh_command.EXIT_NOT_VALID
