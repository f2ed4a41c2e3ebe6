"""The command-line options shared by every command that computes a field (``solve``, ``batch``),
and their checks. Names and defaults come from :mod:`options`."""

import sys

from .. import options

#: exit statuses of every command: bad input or an I/O error, out of memory, interrupted (Ctrl-C)
EXIT_BAD_INPUT, EXIT_OUT_OF_MEMORY, EXIT_INTERRUPTED = 2, 3, 130


def add_solve_options(parser):
    """The options shared by every command that computes a field (``solve``, ``batch``)."""
    parser.add_argument("--variety", choices=options.VARIETIES, default=options.DEFAULT_VARIETY)
    parser.add_argument("--method", choices=options.FIELD_METHODS, default=options.DEFAULT_METHOD)
    parser.add_argument("--seed", type=int, default=options.DEFAULT_SEED,
                        help=f"random initialization seed, 0..{options.SEED_MAX}")
    parser.add_argument("--max-iterations", type=int, default=options.DEFAULT_MAX_ITERATIONS,
                        help="iteration cap per optimization stage")
    parser.add_argument("--refine-budget", type=int, default=None,
                        help="RTR iterations for the blur-and-polish rounds after RTR (0: none; "
                             "default: scaled to the mesh size)")
    parser.add_argument("--tet-size", type=float, default=options.DEFAULT_TET_SIZE,
                        help="target tet edge length for surfaces, relative to the bounding-box diagonal")
    parser.add_argument("--max-tets", type=int, default=options.DEFAULT_MAX_TETS,
                        help="refuse surfaces whose estimated tet count at --tet-size exceeds this "
                             f"(default {options.DEFAULT_MAX_TETS:,})")
    parser.add_argument("--envelope", type=float, default=None,
                        help="how far (fraction of the bounding-box diagonal) fTetWild may move a "
                             "surface; default a tenth of --tet-size, at most 0.005")
    parser.add_argument("--crease-mode", choices=options.CREASE_MODES, default=options.DEFAULT_CREASE_MODE,
                        help="boundary vertices on sharp creases: exclude from alignment, align to the crease tangent, or treat like any boundary vertex")
    parser.add_argument("--crease-angle", type=float, default=options.DEFAULT_CREASE_ANGLE,
                        help="dihedral angle (degrees) beyond which a boundary edge is a crease")
    parser.add_argument("--no-singularities", action="store_true", help="skip singular curve extraction")


def solve_options(args):
    """Validated ``pipeline.solve`` keyword arguments from parsed :func:`add_solve_options` options
    (the surface options are :func:`tetrahedralize_options`')."""
    if args.max_iterations < 1:
        raise ValueError("--max-iterations must be at least 1")
    if args.refine_budget is not None and args.refine_budget < 0:
        raise ValueError("--refine-budget must be >= 0")
    if not 0 <= args.seed <= options.SEED_MAX:
        raise ValueError(f"--seed must be between 0 and {options.SEED_MAX} (2^32 - 1), got {args.seed}")
    if not 0 <= args.crease_angle < 180:
        raise ValueError(f"--crease-angle must be in [0, 180) degrees, got {args.crease_angle:g}")
    return {"variety": args.variety, "method": args.method, "seed": args.seed,
            "max_iterations": args.max_iterations, "singularities": not args.no_singularities,
            "crease_mode": args.crease_mode, "crease_angle_deg": args.crease_angle,
            "refine_budget": args.refine_budget}


def tetrahedralize_options(args):
    """Validated ``mesh.tetrahedralize.tetrahedralize`` / ``pipeline.solve_surface`` keyword arguments:
    ``tet_size``, ``max_tets``, ``epsilon``."""
    if not 0 < args.tet_size < 1:
        raise ValueError("--tet-size must be between 0 and 1 (a fraction of the bounding-box diagonal)")
    if args.max_tets < 1:
        raise ValueError("--max-tets must be at least 1")
    if args.envelope is not None and not 0 < args.envelope < 0.5:
        raise ValueError(f"--envelope must be between 0 and 0.5 (a fraction of the bounding-box diagonal), "
                         f"got {args.envelope:g}")
    return {"tet_size": args.tet_size, "max_tets": args.max_tets, "epsilon": args.envelope}


def exit_status(exc, *, interrupted="error: interrupted (no output written)"):
    """Print the one-line message a command ends with for ``exc`` and return its exit status.

    ValueError / OSError (bad input, unwritable output) -> 2, MemoryError -> 3,
    KeyboardInterrupt -> 130 with the message ``interrupted``; anything else is re-raised.
    """
    if isinstance(exc, KeyboardInterrupt):
        print(interrupted, file=sys.stderr)
        return EXIT_INTERRUPTED
    if isinstance(exc, MemoryError):
        print(f"error: out of memory: {exc}", file=sys.stderr)
        return EXIT_OUT_OF_MEMORY
    if isinstance(exc, (ValueError, OSError)):
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    raise exc
