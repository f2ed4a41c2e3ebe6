"""Quality bar: mmbo+rtr vs the Ray et al. 2016 baseline on the paper's tet meshes.

Both through ``pipeline.solve`` with the same geometric Laplacian, energy, boundary constraints and
seed; Ray runs L-BFGS to convergence (cap ``pipeline.RAY_MAX_ITERATIONS``). Prints a table
(mesh, n, E_ray, E_mmbo+rtr, ratio, seconds).

Usage: python scripts/compare_with_ray.py [--meshes NAME ...] [--quick] [--seed 0] [--data DIR]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver_lib import pipeline
from solver_lib.mesh.io import load_mesh

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "arff"  # ../shared from the project root
SPHERES = {f"sphere_r{r / 100:.2f}": f"spheres/sphere_r{r / 100:.2f}.mesh" for r in range(17, 5, -1)}
MESHES = {**SPHERES, "prism": "prism/prism.node", "gear": "78322_gear.2.mesh", "genus3": "genus3.mesh",
          "hilbert": "53754_hilbert.mesh"}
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
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="+", choices=list(MESHES), default=None)
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", type=Path, default=DATA)
    args = ap.parse_args(argv)
    names = args.meshes or (QUICK if args.quick else list(MESHES))
    print(f"{'mesh':14s} {'n':>7s} {'E_ray':>14s} {'E_mmbo+rtr':>14s} {'ratio':>9s} {'t_ray s':>8s} {'t_ours s':>8s}")
    worse = 0
    for name in names:
        mesh, e, t = compare(args.data / MESHES[name], args.seed)
        flag = "" if e["mmbo+rtr"] <= e["ray"] else "  <-- worse"
        worse += bool(flag)
        print(f"{name:14s} {mesh.n_vertices:7d} {e['ray']:14.9g} {e['mmbo+rtr']:14.9g} {e['mmbo+rtr'] / e['ray']:9.6f} "
              f"{t['ray']:8.1f} {t['mmbo+rtr']:8.1f}{flag}", flush=True)
    print(f"mmbo+rtr no higher than ray on {len(names) - worse} of {len(names)} meshes")


if __name__ == "__main__":
    main()
