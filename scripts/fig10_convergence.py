"""Paper Fig. 10: energy vs iteration of MBO (several tau), mMBO and RTR on one model (PNG).

Usage: python scripts/fig10_convergence.py [MESH] [--out figures/fig10_convergence.png] [--seed 0]
Progress is printed to stderr.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import random_initialization
from solver_lib.optimize.mbo import run_mbo
from solver_lib.mesh.io import load_mesh
from solver_lib.optimize.rtr import run_rtr

DEFAULT = str(Path(__file__).resolve().parents[2] / "shared" / "data" / "arff" / "spheres" / "sphere_r0.12.mesh")


def progress(stage, k, energy, tau):
    print(f"{stage} {k} E={energy:.6g}" + (f" tau={tau:.3g}" if tau else ""), file=sys.stderr, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mesh", nargs="?", default=DEFAULT)
    ap.add_argument("--out", type=Path, default=Path("figures/fig10_convergence.png"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=100)
    args = ap.parse_args(argv)
    problem = FieldProblem(load_mesh(args.mesh), "octahedral")
    q0 = random_initialization(problem, seed=args.seed)
    runs = {}
    for mult in (0.1, 1.0, 10.0):
        r = run_mbo(problem, q0, variant="mbo", tau_mult=mult, max_iterations=args.iterations, tol=0.0, progress=progress)
        runs[f"MBO tau={mult:g}/lambda_1"] = r.history
    mmbo = run_mbo(problem, q0, variant="mmbo", max_iterations=args.iterations, tol=0.0, progress=progress)
    runs["mMBO"] = mmbo.history
    rtr = run_rtr(problem, q0, max_iterations=args.iterations, progress=progress)
    runs["RTR"] = rtr.history
    # RTR refining a short mMBO run (the default mmbo+rtr): superlinear convergence at the end
    short = run_mbo(problem, q0, variant="mmbo", max_iterations=30, tol=1e-3, progress=progress)
    polish = run_rtr(problem, short.coeffs, max_iterations=args.iterations, progress=progress)
    offset = short.history[-1]["iteration"]
    runs["mMBO+RTR"] = short.history + [{**h, "iteration": h["iteration"] + offset} for h in polish.history[1:]]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for label, hist in runs.items():
        ax.plot([h["iteration"] for h in hist], [h["energy"] for h in hist], label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel("Dirichlet energy")
    ax.set_yscale("log")
    ax.set_title(f"{Path(args.mesh).name} ({problem.n_vertices} vertices)")
    ax.legend()
    ax2.semilogy([h["iteration"] for h in rtr.history], [h["grad_norm"] for h in rtr.history], ".-",
                 label="RTR from random init")
    ax2.semilogy([h["iteration"] for h in polish.history], [h["grad_norm"] for h in polish.history], "k.-",
                 label=f"RTR after {offset} mMBO iterations")
    ax2.set_xlabel("RTR iteration")
    ax2.set_ylabel("Riemannian gradient norm")
    ax2.set_title("RTR gradient norm")
    ax2.legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    for label, hist in runs.items():
        print(f"{label:22s} final E = {hist[-1]['energy']:.6g} after {hist[-1]['iteration']} iterations")


if __name__ == "__main__":
    main()
