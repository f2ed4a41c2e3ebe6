"""FrameField solver worker: runs ``pipeline.solve_surface`` in a process separate from Blender.

Never imports bpy. Invoked by the add-on (job.py) as::

    python worker.py --solver-parent DIR --input in.npz --field field.npz
                     [--variety V] [--method M] [--seed S]
                     [--tet-size T] [--max-iterations N] [--no-refine]
                     [--max-tets N] [--tet-mesh tets.npz]
    python worker.py --solver-parent DIR --hexmesh-field field.npz --hex-size H --output hexes.npz

``DIR`` is the directory that contains the ``solver_lib`` package (the add-on directory);
it is put first on ``sys.path`` so the vendored copy is imported as a top-level package
(solver_lib only uses relative imports, and importing it through the add-on package would
import bpy). ``in.npz`` holds ``vertices`` (n,3) float64 and ``triangles`` (m,3) int32 in
world space. ``--tet-mesh`` solves on the ``vertices``/``tets`` arrays of that npz instead of
tetrahedralizing the surface (fTetWild is not deterministic, so a rerun on the same surface would
otherwise get different tets). ``field.npz`` is written by ``fieldio.save_npz``.

``--hexmesh-field`` runs the hex mesher (``solver_lib.hexmesh``) on a field npz (``vertices``,
``tets``, ``rotations``) and writes ``vertices``, ``hexes`` (VTK order), ``scaled_jacobian``
and ``report_json`` (the mesher's report) to ``--output``; one progress line per mesher stage.

stdout carries one JSON object per line:

* ``{"stage", "iteration", "energy", "tau"}``: progress (``pipeline`` progress callbacks);
* ``{"warning": text}``: a ``MeshWarning`` about the input (filled holes, welded
  vertices, slivers, ...);
* ``{"done": true, "seconds": s, "stage_seconds": {stage: s}}`` at the end.

Errors go to stderr, the last line ``FRAMEFIELD_WORKER_ERROR: <Type>: <message>``, exit code 1.
Setting ``FRAMEFIELD_WORKER_TEST_CRASH=1`` makes the worker fail after its first progress line,
``FRAMEFIELD_WORKER_TEST_HANG=1`` makes it wait after it (both used by the tests).
"""

import argparse
import json
import os
import sys
import time
import warnings


def _emit(message):
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def _parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver-parent", required=True)
    parser.add_argument("--input")
    parser.add_argument("--field")
    parser.add_argument("--hexmesh-field", help="hex mesh this field npz instead of solving")
    parser.add_argument("--hex-size", type=float, help="target hex edge length (hex mode)")
    parser.add_argument("--output", help="hex mesh npz (hex mode)")
    # Left out, these take solver_lib.options' defaults (read once solver_lib is importable).
    parser.add_argument("--variety")
    parser.add_argument("--method")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--tet-size", type=float)
    parser.add_argument("--max-iterations", type=int)
    parser.add_argument("--no-refine", action="store_true", help="skip the refinement rounds after RTR")
    parser.add_argument("--max-tets", type=int, help="tet budget (default: the solver's)")
    parser.add_argument("--tet-mesh", help="solve on the vertices/tets of this npz")
    args = parser.parse_args(argv)
    needed = ("hex_size", "output") if args.hexmesh_field else ("input", "field")
    missing = [name for name in needed if getattr(args, name) is None]
    if missing:
        parser.error("missing " + ", ".join("--" + name.replace("_", "-") for name in missing))
    return args


def _fill_defaults(args):
    """Solve options not given on the command line take ``solver_lib.options``' defaults."""
    from solver_lib import options

    for name, default in (("variety", options.DEFAULT_VARIETY), ("method", options.DEFAULT_METHOD),
                          ("seed", options.DEFAULT_SEED), ("tet_size", options.DEFAULT_TET_SIZE),
                          ("max_iterations", options.DEFAULT_MAX_ITERATIONS)):
        if getattr(args, name) is None:
            setattr(args, name, default)


def _forward_mesh_warnings(mesh_warning):
    """Send MeshWarnings to the parent as JSON lines; other warnings go to stderr as usual."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, mesh_warning):
            _emit({"warning": str(message)})
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    warnings.simplefilter("always", mesh_warning)


def main(argv=None):
    args = _parse_args(sys.argv[1:] if argv is None else argv)
    _emit({"stage": "start", "iteration": 0, "energy": None, "tau": None})
    if os.environ.get("FRAMEFIELD_WORKER_TEST_CRASH") == "1":
        raise RuntimeError("FRAMEFIELD_WORKER_TEST_CRASH is set: failing on purpose")
    if os.environ.get("FRAMEFIELD_WORKER_TEST_HANG") == "1":
        time.sleep(600)

    sys.path.insert(0, os.path.abspath(args.solver_parent))
    _fill_defaults(args)
    if args.hexmesh_field:
        return _hex_mesh(args)
    import numpy as np
    from solver_lib import fieldio, pipeline
    from solver_lib.core.validation import MeshWarning

    _forward_mesh_warnings(MeshWarning)
    with np.load(args.input) as data:
        vertices = np.asarray(data["vertices"], dtype=np.float64)
        triangles = np.asarray(data["triangles"], dtype=np.int32)

    def progress(stage, iteration, energy, tau):
        _emit({"stage": str(stage), "iteration": int(iteration),
               "energy": None if energy is None else float(energy),
               "tau": None if tau is None else float(tau)})

    started = time.perf_counter()
    options = dict(variety=args.variety, method=args.method, seed=args.seed,
                   max_iterations=args.max_iterations, progress=progress, singularities=True,
                   refine_budget=0 if args.no_refine else None)
    if args.tet_mesh:
        from solver_lib.mesh.tetmesh import TetMesh

        with np.load(args.tet_mesh) as earlier:
            mesh = TetMesh.from_arrays(earlier["vertices"], earlier["tets"])
        result = pipeline.solve(mesh, **options)
    else:
        if args.max_tets is not None:
            options["max_tets"] = args.max_tets
        result = pipeline.solve_surface(vertices, triangles, tet_size=args.tet_size,
                                        **options)
    fieldio.save_npz(result, args.field)
    _emit({"done": True, "seconds": time.perf_counter() - started,
           "stage_seconds": {str(k): float(v) for k, v in (result.stage_seconds or {}).items()}})
    return 0


def _hex_mesh(args):
    import numpy as np
    from solver_lib import fieldio
    from solver_lib.fieldio import load_field
    from solver_lib.hexmesh.mesher import hex_mesh

    started = time.perf_counter()
    mesh, rotations = load_field(args.hexmesh_field)
    result = hex_mesh(mesh, rotations, hex_size=args.hex_size,
                      progress=lambda stage: _emit({"stage": str(stage), "iteration": 0, "energy": None, "tau": None}))
    fieldio.save_arrays(args.output, {"vertices": result.vertices, "hexes": result.hexes,
                                      "scaled_jacobian": result.scaled_jacobian,
                                      "report_json": np.array(json.dumps(result.report.as_dict()))})
    _emit({"done": True, "seconds": time.perf_counter() - started,
           "stage_seconds": {str(k): float(v) for k, v in result.stage_seconds.items()}})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as exc:  # noqa: BLE001 - the parent gets a one-line reason plus the traceback
        import traceback

        traceback.print_exc()
        sys.stderr.write(f"FRAMEFIELD_WORKER_ERROR: {type(exc).__name__}: {exc}\n")
        sys.exit(1)
    except KeyboardInterrupt:
        sys.stderr.write("FRAMEFIELD_WORKER_ERROR: KeyboardInterrupt: interrupted\n")
        sys.exit(130)
