"""Calibrate the hex stage's budget: ``hexmesh.budget.estimate`` against the hexes
``hexmesh.hex_mesh`` makes and the peak resident memory of its process.

For each ball (``mesh.generation.ball_mesh``, deterministic) the octahedral field is solved once;
then each hex size, ``--factors`` times the default (the mean tet edge), is hex meshed in a fresh
process with one BLAS thread and no retry. Small factors give many hexes per tet, where the
budget's per-hex term decides. Prints per run the tets, the estimated and made hexes, the
estimated and measured peak memory, their ratio (below 1: the estimate is an upper bound, as the
refusal needs), the seconds and the load.

    python scripts/bench_hex_budget.py --divisions 12 20 --factors 1 0.5 0.25 0.15
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common
from solver_lib.core.threads import ONE_BLAS_THREAD

_CASE = r"""
import json, os, resource, time
from solver_lib.fieldio import load_field
from solver_lib.hexmesh import budget, default_hex_size, hex_mesh
mesh, rotations = load_field({path!r})
h = {factor!r} * default_hex_size(mesh)
estimate = budget.estimate(mesh, h)
t0 = time.perf_counter()
result = hex_mesh(mesh, rotations, hex_size=h, retries=0, max_memory_bytes=0)
print(json.dumps({{"tets": mesh.n_tets, "hex_size": h, "estimated_hexes": estimate.hexes,
                  "hexes": int(len(result.hexes)), "estimated_mb": estimate.memory_bytes / 2 ** 20,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "seconds": time.perf_counter() - t0, "verdict": result.report.validity.verdict,
                  "load": os.getloadavg()[0]}}))
"""


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    _common.add_seed(parser)
    parser.add_argument("--divisions", type=int, nargs="+", default=[12, 20],
                        help="ball_mesh divisions ((d + 1)^3 vertices, 6 d^3 tets)")
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 0.5, 0.25],
                        help="hex sizes as multiples of the default hex size")
    args = _common.parse_args(parser, argv)

    from solver_lib import pipeline
    from solver_lib.fieldio import save_npz
    from solver_lib.mesh.generation import ball_mesh

    print(f"# {time.strftime('%Y-%m-%d %H:%M:%S %Z')}, load {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores")
    print(f"{'tets':>7} {'h':>8} {'est hex':>9} {'hexes':>9} {'est MB':>8} {'peak MB':>8} {'peak/est':>8} "
          f"{'s':>7} {'load':>5}  verdict")
    with tempfile.TemporaryDirectory() as tmp:
        for divisions in args.divisions:
            path = str(Path(tmp) / f"ball{divisions}.npz")
            save_npz(pipeline.solve(ball_mesh(divisions), seed=args.seed, singularities=False), path)
            for factor in args.factors:
                out = subprocess.run([sys.executable, "-c", _CASE.format(path=path, factor=factor)],
                                     capture_output=True, text=True, env={**os.environ, **ONE_BLAS_THREAD})
                if out.returncode != 0:
                    raise RuntimeError(f"ball {divisions} at {factor} h failed:\n{out.stderr}")
                r = json.loads(out.stdout.strip().splitlines()[-1])
                print(f"{r['tets']:>7} {r['hex_size']:>8.4f} {r['estimated_hexes']:>9} {r['hexes']:>9} "
                      f"{r['estimated_mb']:>8.0f} {r['peak_mb']:>8.0f} {r['peak_mb'] / r['estimated_mb']:>8.2f} "
                      f"{r['seconds']:>7.1f} {r['load']:>5.1f}  {r['verdict']}", flush=True)


if __name__ == "__main__":
    main()
