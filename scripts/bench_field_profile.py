"""Field-solve profile: where ``pipeline.solve`` spends its time on compact balls and shared meshes.

Each case runs in a subprocess of its own (so one run's caches and memory do not touch the next).
A case is a generated compact ball (``mesh.generation.ball_mesh``, ``--vertices``) or a tet mesh
(``--mesh``). Prints per case the vertex count, the stage seconds, the total (wall clock, and the
process CPU time, which a loaded machine distorts less), the 1-minute load average at its end, the
energy and the RTR / mMBO iteration counts; with ``--profile``, also the functions with the most own time and
the most cumulative time (cProfile, which adds some overhead). Ends with the log-log slope of the
total time against the vertex count over the balls. ``--json`` writes the rows.

The children run with one BLAS thread, as every process of the product does
(``core.threads.ONE_BLAS_THREAD``): the same bits as the CLI, and no OpenBLAS worker threads that
spin on the core the solver's own threads use.

Usage: python scripts/bench_field_profile.py [--vertices 2000 8000 31000] [--mesh prism gear genus3]
       [--variety octahedral] [--method mmbo+rtr] [--profile] [--top 25] [--json rows.json]
"""

import argparse
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import time

import numpy as np

import _common
from solver_lib.core.threads import ONE_BLAS_THREAD


def worker(kind, value, variety, method, profile, top):
    """One solve; prints the profile (if asked) then one JSON line."""
    from solver_lib import pipeline

    t = time.perf_counter()
    if kind == "ball":
        from solver_lib.mesh.generation import ball_divisions_for, ball_mesh

        mesh = ball_mesh(ball_divisions_for(int(value)))
        name = f"ball {mesh.n_vertices}"
    else:
        from solver_lib.mesh.io import load_mesh

        mesh = load_mesh(value)
        name = _common.mesh_name(value)
    mesh_seconds = time.perf_counter() - t
    profiler = cProfile.Profile() if profile else None
    cpu = time.process_time()
    t = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    result = pipeline.solve(mesh, variety=variety, method=method, seed=0, singularities=False)
    if profiler is not None:
        profiler.disable()
    seconds = time.perf_counter() - t
    cpu = time.process_time() - cpu
    if profiler is not None:
        for key in ("tottime", "cumulative"):
            text = io.StringIO()
            pstats.Stats(profiler, stream=text).sort_stats(key).print_stats(top)
            lines = text.getvalue().splitlines()
            start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("ncalls"))
            print(f"--- {name}: top {top} by {key}")
            print("\n".join(lines[start:start + top + 1]))
    counts = result.iterations
    print(json.dumps({"load": os.getloadavg()[0], "name": name, "kind": kind, "vertices": mesh.n_vertices, "tets": mesh.n_tets,
                      "mesh_seconds": mesh_seconds, "seconds": seconds, "cpu_seconds": cpu, "energy": result.energy,
                      "stage_seconds": result.stage_seconds, "iterations": counts,
                      "stop_reasons": result.stop_reasons}))


def run(kind, value, args):
    cmd = [sys.executable, __file__, "--worker", kind, str(value), "--variety", args.variety,
           "--method", args.method, "--top", str(args.top)] + (["--profile"] if args.profile else [])
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **ONE_BLAS_THREAD})
    if out.returncode != 0:
        raise RuntimeError(f"worker failed ({kind} {value}):\n{out.stderr}")
    lines = out.stdout.strip().splitlines()
    if args.profile:
        print("\n".join(lines[:-1]))
    return json.loads(lines[-1])


def slope(rows, key="seconds"):
    if len(rows) < 2:
        return float("nan")
    n = np.log([r["vertices"] for r in rows])
    return float(np.polyfit(n, np.log([r[key] for r in rows]), 1)[0])


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    ap.add_argument("--vertices", type=int, nargs="*", default=[2000, 8000, 31000],
                    help="compact balls with about this many vertices (default: %(default)s)")
    _common.add_mesh(ap, many=True)
    _common.add_variety(ap)
    _common.add_method(ap)
    ap.add_argument("--profile", action="store_true", help="print cProfile's top functions per case")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "VALUE"), help=argparse.SUPPRESS)
    args = _common.parse_args(ap, argv)
    if args.worker:
        worker(args.worker[0], args.worker[1], args.variety, args.method, args.profile, args.top)
        return
    cases = [("ball", v) for v in args.vertices] + [("mesh", p) for p in (args.mesh or [])]
    rows = []
    for kind, value in cases:
        row = run(kind, value, args)
        rows.append(row)
        stages = "  ".join(f"{k} {v:.2f}" for k, v in row["stage_seconds"].items())
        iters = ", ".join(f"{k} {v}" for k, v in row["iterations"].items())
        print(f"{row['name']:>14}: {row['vertices']:7d} vertices  {row['seconds']:8.2f} s "
              f"(cpu {row['cpu_seconds']:8.2f} s, load {row['load']:.1f})  "
              f"energy {row['energy']:.6f}  [{stages}]  ({iters})", flush=True)
    balls = [r for r in rows if r["kind"] == "ball"]
    if len(balls) > 1:
        print(f"log-log slope over the balls: wall {slope(balls):.2f}, cpu {slope(balls, 'cpu_seconds'):.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
