"""Benchmark mmbo+rtr on one mesh with a stage breakdown (load, operators, lambda_1, init, mmbo, rtr).

Usage: python scripts/bench_solver.py [MESH] [--variety octahedral|odeco|both] [--seed 0]
       [--mbo-iterations 30] [--mbo-tol 1e-3]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver_lib import fem  # noqa: E402
from solver_lib.field_problem import FieldProblem  # noqa: E402
from solver_lib.initialization import random_initialization  # noqa: E402
from solver_lib.mbo import run_mbo  # noqa: E402
from solver_lib.mesh_io import load_mesh  # noqa: E402
from solver_lib.rtr import run_rtr  # noqa: E402

DEFAULT_MESH = "/work/shared/data/arff/53754_hilbert.mesh"


def bench(path, variety, seed, mbo_iterations, mbo_tol, quiet=False):
    stages = {}
    t = time.perf_counter()
    mesh = load_mesh(path)
    stages["load"] = time.perf_counter() - t
    t = time.perf_counter()
    L = fem.stiffness_matrix(mesh)
    M = fem.mass_matrix(mesh)
    problem = FieldProblem(mesh, variety, L=L, M=M)
    stages["operators"] = time.perf_counter() - t
    t = time.perf_counter()
    problem.lambda_1
    stages["lambda_1"] = time.perf_counter() - t
    t = time.perf_counter()
    q0 = random_initialization(problem, seed)
    stages["init"] = time.perf_counter() - t

    def progress(stage, k, energy, tau):
        if not quiet:
            print(f"  {stage} {k:4d} E={energy:.6g}" + (f" tau={tau:.3g}" if tau else ""), file=sys.stderr)

    t = time.perf_counter()
    m = run_mbo(problem, q0, "mmbo", max_iterations=mbo_iterations, tol=mbo_tol, progress=progress)
    stages["mmbo"] = time.perf_counter() - t
    t = time.perf_counter()
    r = run_rtr(problem, m.coeffs, progress=progress)
    stages["rtr"] = time.perf_counter() - t
    return problem, stages, m, r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mesh", nargs="?", default=DEFAULT_MESH)
    ap.add_argument("--variety", default="both", choices=["octahedral", "odeco", "both"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mbo-iterations", type=int, default=30)
    ap.add_argument("--mbo-tol", type=float, default=1e-3)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    varieties = ["octahedral", "odeco"] if args.variety == "both" else [args.variety]
    for variety in varieties:
        problem, stages, m, r = bench(args.mesh, variety, args.seed, args.mbo_iterations, args.mbo_tol, args.quiet)
        total = sum(stages.values())
        print(f"{Path(args.mesh).name}  {variety}  n={problem.n_vertices}  tets={problem.mesh.n_tets}")
        for k, v in stages.items():
            print(f"  {k:10s} {v:8.2f} s")
        print(f"  {'total':10s} {total:8.2f} s")
        print(f"  mmbo: {len(m.history) - 1} iterations, E {m.history[0]['energy']:.6g} -> {m.energy:.6g}")
        print(f"  rtr : {len(r.history) - 1} iterations, E -> {r.energy:.6g}, |grad| "
              f"{r.history[0]['grad_norm']:.3g} -> {r.history[-1]['grad_norm']:.3g}, converged={r.converged}")


if __name__ == "__main__":
    main()
