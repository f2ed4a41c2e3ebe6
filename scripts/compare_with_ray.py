"""Quality bar: mmbo+rtr vs the Ray et al. 2016 baseline on the paper's tet meshes.

Both through ``pipeline.solve`` with the same geometric Laplacian, energy, boundary constraints and
seed; Ray runs L-BFGS to convergence (cap ``pipeline.RAY_MAX_ITERATIONS``). Prints a table
(mesh, n, E_ray, E_mmbo+rtr, ratio, seconds).

Usage: python scripts/compare_with_ray.py [--mesh NAME|PATH ...] [--quick] [--seed 0] [--data DIR]
"""

import time

import _common
from solver_lib import pipeline
from solver_lib.mesh.io import load_mesh

QUICK = ["sphere_r0.17", "sphere_r0.12", "gear"]


def compare(path, seed):
    mesh = load_mesh(path)
    times, energies = {}, {}
    for method in ("ray", "mmbo+rtr"):
        t = time.perf_counter()
        result = pipeline.solve(mesh, method=method, seed=seed, singularities=False)
        times[method] = time.perf_counter() - t
        energies[method] = result.energy
    return mesh, energies, times


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    _common.add_mesh(ap, default=list(_common.SHARED_MESHES), many=True)
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    _common.add_seed(ap)
    args = _common.parse_args(ap, argv)
    paths = [p for name in QUICK for p in _common.resolve_mesh(name, args.data)] if args.quick else args.mesh
    print(f"{'mesh':14s} {'n':>7s} {'E_ray':>14s} {'E_mmbo+rtr':>14s} {'ratio':>9s} {'t_ray s':>8s} {'t_ours s':>8s}")
    worse = 0
    for path in paths:
        name = _common.mesh_name(path)
        mesh, e, t = compare(path, args.seed)
        flag = "" if e["mmbo+rtr"] <= e["ray"] else "  <-- worse"
        worse += bool(flag)
        print(f"{name:14s} {mesh.n_vertices:7d} {e['ray']:14.9g} {e['mmbo+rtr']:14.9g} {e['mmbo+rtr'] / e['ray']:9.6f} "
              f"{t['ray']:8.1f} {t['mmbo+rtr']:8.1f}{flag}", flush=True)
    print(f"mmbo+rtr no higher than ray on {len(paths) - worse} of {len(paths)} meshes")


if __name__ == "__main__":
    main()
