"""Paper Fig. 10: energy vs iteration of MBO (several tau), mMBO and RTR on one model (PNG).

Usage: python scripts/fig10_convergence.py [--mesh PATH] [--out DIR] [--seed 0] [--iterations 100]
Writes fig10_convergence.png into --out; progress is printed to stderr.
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import _common  # noqa: E402
from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import random_initialization
from solver_lib.optimize.mbo import run_mbo
from solver_lib.mesh.io import load_mesh
from solver_lib.optimize.rtr import run_rtr  # noqa: E402


def progress(stage, k, energy, tau):
    print(f"{stage} {k} E={energy:.6g}" + (f" tau={tau:.3g}" if tau else ""), file=sys.stderr, flush=True)


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    _common.add_mesh(ap, default="sphere_r0.12")
    _common.add_out(ap, __file__)
    _common.add_seed(ap)
    ap.add_argument("--iterations", type=int, default=100)
    args = _common.parse_args(ap, argv)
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
    ax.set_title(f"{args.mesh.name} ({problem.n_vertices} vertices)")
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
    path = args.out / "fig10_convergence.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")
    for label, hist in runs.items():
        print(f"{label:22s} final E = {hist[-1]['energy']:.6g} after {hist[-1]['iteration']} iterations")


if __name__ == "__main__":
    main()
