"""Speed-up of ``python -m solver_lib batch`` over serial ``solve`` runs, on the twelve ARFF spheres.

    python scripts/bench_batch.py [--mesh PATH ...] [--data DIR] [--workers 2] [-- SOLVE OPTIONS...]

Runs ``solve`` once per mesh, one after another (each a fresh process, as a user's shell loop
would), then one ``batch`` over the same meshes on a local cluster of ``--workers`` processes.
Prints per-mesh seconds (wall clock of the serial process; stage seconds of the batch's solve),
the totals, the speed-up (serial total / batch wall clock, cluster start-up included) and whether
every batch npz is byte-identical to its serial one. Solve options after ``--`` go to both
(default: the solver's defaults).
"""

import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common


def _run(cmd):
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return seconds


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    solve_options = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    parser = _common.parser(__file__, __doc__)
    _common.add_mesh(parser, default="spheres", many=True)
    parser.add_argument("--workers", type=int, default=2)
    args = _common.parse_args(parser, argv)
    meshes = args.mesh
    python = sys.executable
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        tmp = Path(tmp)
        serial = {}
        for i, mesh in enumerate(meshes):
            out = tmp / f"serial-{i}.npz"
            serial[mesh] = (_run([python, "-m", "solver_lib", "solve", str(mesh), *solve_options, "--quiet",
                                  "--out", str(out)]), out)
            print(f"serial {mesh.name}: {serial[mesh][0]:.1f} s", file=sys.stderr, flush=True)
        batch_dir = tmp / "batch"
        batch_wall = _run([python, "-m", "solver_lib", "batch", *map(str, meshes), "--out-dir", str(batch_dir),
                           "--workers", str(args.workers), "--quiet", *solve_options])
        with open(batch_dir / "report.csv", newline="") as fh:
            rows = {Path(r["input"]): r for r in csv.DictReader(fh)}

        print(f"{'mesh':<22}{'vertices':>9}{'serial s':>10}{'batch s':>9}{'peak MiB':>10}  npz")
        identical = 0
        for mesh in meshes:
            row = rows[mesh.resolve()]
            same = (batch_dir / f"{row['name']}.npz").read_bytes() == serial[mesh][1].read_bytes()
            identical += same
            print(f"{mesh.name:<22}{row['vertices']:>9}{serial[mesh][0]:>10.1f}{float(row['seconds_total']):>9.1f}"
                  f"{float(row['peak_rss_mib']):>10.0f}  {'identical' if same else 'DIFFERS'}")
    serial_total = sum(s for s, _ in serial.values())
    print(f"serial total {serial_total:.1f} s (one process per mesh, in turn); batch on {args.workers} workers "
          f"{batch_wall:.1f} s wall (cluster start included); speed-up {serial_total / batch_wall:.2f}x; "
          f"{identical}/{len(meshes)} npz byte-identical")
    print(f"solve options: {' '.join(solve_options) or '(defaults)'}; {os.cpu_count()} cores, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end")


if __name__ == "__main__":
    main()
