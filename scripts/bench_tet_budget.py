"""Calibrate the tet budget: ``estimate_tet_count`` and ``estimate_memory_bytes`` against
what fTetWild makes and how much memory it takes.

Each case runs ``tetrahedralize`` in a fresh Python process and prints the estimate, the
tet count, their ratio, the seconds, and the peak resident memory of the fTetWild child process
(``getrusage(RUSAGE_CHILDREN)``), next to ``estimate_memory_bytes``.

Shapes: ``ball`` (the bundled sphere_r0.17), ``cube`` and ``slab`` (generated boxes), plus the
boundary surfaces of any ``--mesh`` (e.g. ``--mesh gear``, a CAD-like surface).

    python scripts/bench_tet_budget.py --sizes 0.05 0.03 0.02 [--mesh gear]
"""

import json
import subprocess
import sys

import _common

BALL = _common.PROJECT_ROOT / "tests" / "data" / "arff" / "sphere_r0.17.mesh"

_CASE = r"""
import json, resource, sys, time, warnings
import numpy as np
from solver_lib.core.validation import MeshWarning
from solver_lib.mesh import io as mesh_io
from solver_lib.mesh.tetrahedralize import estimate_memory_bytes, estimate_tet_count, tetrahedralize
from solver_lib.mesh.tetmesh import box_mesh
name, size = {name!r}, {size!r}
if name == "cube":
    source = box_mesh(2)
elif name == "slab":
    source = box_mesh((4, 4, 1), (0, 0, 0), (1, 1, 0.2))
else:
    source = mesh_io.load_mesh({path!r})
v, f = np.array(source.vertices), np.array(source.boundary_faces)
estimate = estimate_tet_count(v, f, tet_size=size)
t0 = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore", MeshWarning)
    mesh = tetrahedralize(v, f, tet_size=size, max_tets=None)
seconds = time.perf_counter() - t0
child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
print(json.dumps({{"estimate": estimate, "tets": mesh.n_tets, "seconds": seconds, "child_rss": child,
                  "model": estimate_memory_bytes(mesh.n_tets)}}))
"""


def main():
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--sizes", type=float, nargs="+", default=[0.05, 0.03, 0.02])
    parser.add_argument("--shapes", nargs="+", default=["ball", "cube", "slab"], choices=["ball", "cube", "slab"])
    _common.add_mesh(parser, many=True)
    args = _common.parse_args(parser)
    shapes = [(s, str(BALL)) for s in args.shapes] + [(p.stem, str(p)) for p in args.mesh or []]
    print(f"{'shape':<6}{'size':>7}{'estimate':>10}{'tets':>10}{'ratio':>7}{'seconds':>9}{'fTetWild MiB':>14}{'model MiB':>11}")
    for name, path in shapes:
        for size in args.sizes:
            code = _CASE.format(name=name, size=size, path=path)
            proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            if proc.returncode:
                print(f"{name:<6}{size:>7g}  failed: {proc.stderr.strip().splitlines()[-1]}", flush=True)
                continue
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            print(f"{name:<6}{size:>7g}{r['estimate']:>10}{r['tets']:>10}{r['tets'] / r['estimate']:>7.2f}"
                  f"{r['seconds']:>9.1f}{r['child_rss'] / 2 ** 20:>14.0f}{r['model'] / 2 ** 20:>11.0f}", flush=True)


if __name__ == "__main__":
    main()
