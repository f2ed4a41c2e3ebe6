"""FrameField solver worker: runs ``pipeline.solve_surface`` in a process separate from Blender.

Never imports bpy. Invoked by the add-on as::

    python worker.py --solver-parent DIR --input in.npz --output out.npz --field field.npz
                     [--variety octahedral] [--method mmbo+rtr] [--seed 0]
                     [--edge-length-fac 0.05] [--max-iterations 200] [--no-refine]
                     [--tet-mesh earlier_field.npz]

``DIR`` is the directory that contains the ``solver_lib`` package (the add-on directory);
it is put first on ``sys.path`` so the vendored copy is imported as a top-level package
(solver_lib only uses relative imports, and importing it through the add-on package would
import bpy). ``in.npz`` holds ``vertices`` (n,3) float64 and ``triangles`` (m,3) int32 in
world space. ``--tet-mesh`` solves on the ``vertices``/``tets`` of an earlier field npz instead of
tetrahedralizing the surface (fTetWild is not deterministic, so a rerun on the same surface would
otherwise get different tets). Outputs:

* ``field.npz``: written by ``pipeline.save_npz`` (the file the Export operator copies).
* ``out.npz``: the arrays the add-on displays: vertices, tets, boundary, rotations (n,3,3,
  columns = frame axes), scales (n,3), coeffs, energy_density, energy, curve_points (p,3)
  with curve_offsets (c+1,) delimiting the polylines, curve_types (c,) str, stage names and
  seconds.

stdout carries one JSON object per line: ``{"stage", "iteration", "energy", "tau"}`` for
progress, ``{"done": true}`` at the end; errors go to stderr with exit code 1.
Setting ``FRAMEFIELD_WORKER_TEST_CRASH=1`` makes the worker fail after its first progress
line (used by the tests to exercise crash handling).
"""

import argparse
import json
import os
import sys
import time


def _emit(message):
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def _parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver-parent", required=True)
    parser.add_argument("--input", required=True)
    parser.add_argument("--output", required=True)
    parser.add_argument("--field", required=True)
    parser.add_argument("--variety", default="octahedral")
    parser.add_argument("--method", default="mmbo+rtr")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--edge-length-fac", type=float, default=0.05)
    parser.add_argument("--max-iterations", type=int, default=200)
    parser.add_argument("--no-refine", action="store_true", help="skip the refinement rounds after RTR")
    parser.add_argument("--tet-mesh", help="solve on the tet mesh of this earlier field npz")
    return parser.parse_args(argv)


def _pack_curves(singular):
    """(points (p,3), offsets (c+1,), types (c,)) from a SingularStructure or None."""
    import numpy as np

    curves = [] if singular is None else [np.asarray(c, dtype=np.float64).reshape(-1, 3)
                                          for c in singular.curves]
    types = [] if singular is None else [str(t) for t in singular.curve_types]
    if len(curves) != len(types):
        raise ValueError(f"{len(curves)} singular curves but {len(types)} curve types")
    offsets = np.zeros(len(curves) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(c) for c in curves])
    points = np.concatenate(curves) if curves else np.zeros((0, 3))
    return points, offsets, np.array(types, dtype=np.str_)


def main(argv=None):
    args = _parse_args(sys.argv[1:] if argv is None else argv)
    _emit({"stage": "start", "iteration": 0, "energy": None, "tau": None})
    crash_for_test = os.environ.get("FRAMEFIELD_WORKER_TEST_CRASH") == "1"
    if crash_for_test:
        raise RuntimeError("FRAMEFIELD_WORKER_TEST_CRASH is set: failing on purpose")

    sys.path.insert(0, os.path.abspath(args.solver_parent))
    import numpy as np
    from solver_lib import pipeline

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
        from solver_lib.tetmesh import TetMesh

        earlier = pipeline.load_npz(args.tet_mesh)
        mesh = TetMesh.from_arrays(earlier["vertices"], earlier["tets"])
        result = pipeline.solve(mesh, **options)
    else:
        result = pipeline.solve_surface(vertices, triangles, edge_length_fac=args.edge_length_fac,
                                        **options)
    seconds = time.perf_counter() - started

    pipeline.save_npz(result, args.field)
    points, offsets, types = _pack_curves(result.singular)
    stages = list(result.stage_seconds.items()) if result.stage_seconds else []
    np.savez(
        args.output,
        vertices=np.asarray(result.vertices, dtype=np.float64),
        tets=np.asarray(result.tets, dtype=np.int64),
        boundary=np.asarray(result.boundary, dtype=bool),
        rotations=np.asarray(result.rotations, dtype=np.float64),
        scales=np.asarray(result.scales, dtype=np.float64),
        coeffs=np.asarray(result.coeffs, dtype=np.float64),
        energy_density=np.asarray(result.energy_density, dtype=np.float64),
        energy=np.float64(result.energy),
        curve_points=points, curve_offsets=offsets, curve_types=types,
        stage_names=np.array([s for s, _ in stages], dtype=np.str_),
        stage_seconds=np.array([float(t) for _, t in stages], dtype=np.float64),
        total_seconds=np.float64(seconds),
    )
    _emit({"done": True, "seconds": seconds})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as exc:  # noqa: BLE001 - the parent gets a one-line reason plus the traceback
        import traceback

        traceback.print_exc()
        sys.stderr.write(f"FRAMEFIELD_WORKER_ERROR: {type(exc).__name__}: {exc}\n")
        sys.exit(1)
