"""Quality bar: mmbo+rtr vs the Ray et al. 2016 baseline on the sample tet meshes.

Same geometric Laplacian, energy and seed for both. Prints a table (mesh, n, E_ray, E_mmbo+rtr, seconds).

Usage: python scripts/compare_with_ray.py [--meshes NAME ...] [--quick] [--seed 0] [--data DIR]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver_lib.field_problem import FieldProblem  # noqa: E402
from solver_lib.initialization import random_initialization  # noqa: E402
from solver_lib.mbo import run_mbo  # noqa: E402
from solver_lib.mesh_io import load_mesh  # noqa: E402
from solver_lib.ray_baseline import run_ray  # noqa: E402
from solver_lib.rtr import run_rtr  # noqa: E402

DATA = Path("/work/shared/data/arff")
MESHES = {
    "sphere_r0.17": "spheres/sphere_r0.17.mesh",
    "sphere_r0.10": "spheres/sphere_r0.10.mesh",
    "sphere_r0.06": "spheres/sphere_r0.06.mesh",
    "prism": "prism/prism.node",
    "gear": "78322_gear.2.mesh",
    "genus3": "genus3.mesh",
    "hilbert": "53754_hilbert.mesh",
}
QUICK = ["sphere_r0.17", "sphere_r0.10", "gear"]


def compare(path, seed, mbo_iterations=30, mbo_tol=1e-3, ray_iterations=500):
    mesh = load_mesh(path)
    problem = FieldProblem(mesh, "octahedral")
    t = time.perf_counter()
    ray = run_ray(problem, seed=seed, laplacian="geometric", max_iterations=ray_iterations)
    t_ray = time.perf_counter() - t
    t = time.perf_counter()
    m = run_mbo(problem, random_initialization(problem, seed), "mmbo", max_iterations=mbo_iterations, tol=mbo_tol)
    r = run_rtr(problem, m.coeffs)
    t_ours = time.perf_counter() - t
    return problem, problem.energy(ray.coeffs), problem.energy(r.coeffs), t_ray, t_ours


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="+", choices=sorted(MESHES), default=None)
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", type=Path, default=DATA)
    args = ap.parse_args(argv)
    names = args.meshes or (QUICK if args.quick else list(MESHES))
    print(f"{'mesh':14s} {'n':>7s} {'E_ray':>12s} {'E_mmbo+rtr':>12s} {'ratio':>7s} {'t_ray s':>8s} {'t_ours s':>8s}")
    for name in names:
        problem, e_ray, e_ours, t_ray, t_ours = compare(args.data / MESHES[name], args.seed)
        flag = "" if e_ours <= e_ray else "  <-- worse"
        print(f"{name:14s} {problem.n_vertices:7d} {e_ray:12.6g} {e_ours:12.6g} {e_ours / e_ray:7.4f} "
              f"{t_ray:8.1f} {t_ours:8.1f}{flag}", flush=True)


if __name__ == "__main__":
    main()
