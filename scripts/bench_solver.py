"""Benchmark the product entry point ``pipeline.solve`` on one mesh, with a stage breakdown.

Prints, per variety: load time, ``result.stage_seconds`` (operators, init, mmbo, rtr, singularities,
...), the total, and per optimizer stage the iteration count, energy, mean seconds per iteration,
CG iterations (MBO stages) and the final gradient norm (RTR).

Usage: python scripts/bench_solver.py [--mesh PATH] [--variety octahedral|odeco|both]
       [--method mmbo+rtr] [--seed 0] [--mbo-tol TOL] [--mbo-iterations N] [--no-singularities]
       [--quiet]
(``--mbo-tol`` / ``--mbo-iterations`` default to the pipeline's own choices.)
"""

import sys
import time
from pathlib import Path

import _common
from solver_lib import options, pipeline
from solver_lib.mesh.io import load_mesh


def stage_report(history):
    """Per stage (in order): dict with iterations, energy, seconds/iteration, CG iterations, |grad|."""
    stages = {}
    for h in history:
        stages.setdefault(h["stage"], []).append(h)
    out = {}
    for name, entries in stages.items():
        steps = [h for h in entries if h.get("iteration", 0) > 0]
        seconds = [h["seconds"] for h in entries if h.get("seconds") is not None]
        grads = [h["grad_norm"] for h in entries if h.get("grad_norm") is not None]
        cg = [h["cg_iterations"] for h in steps if h.get("cg_iterations") is not None]
        out[name] = {
            "iterations": len(steps),
            "energy": entries[-1].get("energy"),
            "seconds_per_iteration": (seconds[-1] - seconds[0]) / len(steps) if steps and len(seconds) > 1 else None,
            "cg_iterations": (min(cg), sum(cg) / len(cg), max(cg)) if cg else None,
            "grad_norm": (grads[0], grads[-1]) if grads else None,
        }
    return out


def bench(path, variety, method, seed, mbo_tol, mbo_iterations, singularities, quiet):
    t = time.perf_counter()
    mesh = load_mesh(path)
    load_seconds = time.perf_counter() - t

    def progress(stage, k, energy, tau):
        if not quiet and energy is not None:
            print(f"  {stage} {k:4d} E={energy:.6g}" + (f" tau={tau:.3g}" if tau else ""), file=sys.stderr)

    t = time.perf_counter()
    result = pipeline.solve(mesh, variety=variety, method=method, seed=seed, progress=progress,
                            singularities=singularities, mbo_tol=mbo_tol, mbo_max_iterations=mbo_iterations)
    solve_seconds = time.perf_counter() - t
    return mesh, load_seconds, solve_seconds, result


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    _common.add_mesh(ap, default="hilbert")
    _common.add_variety(ap, both=True)
    _common.add_method(ap)
    _common.add_seed(ap)
    ap.add_argument("--mbo-tol", type=float, default=None)
    ap.add_argument("--mbo-iterations", type=int, default=None)
    ap.add_argument("--no-singularities", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = _common.parse_args(ap, argv)
    varieties = list(options.VARIETIES) if args.variety == "both" else [args.variety]
    for variety in varieties:
        mesh, load_seconds, solve_seconds, result = bench(
            args.mesh, variety, args.method, args.seed, args.mbo_tol, args.mbo_iterations,
            not args.no_singularities, args.quiet)
        print(f"{Path(args.mesh).name}  {variety}  {args.method}  n={mesh.n_vertices}  tets={mesh.n_tets}  "
              f"constrained={int(result.constrained.sum())}")
        print(f"  {'load':14s} {load_seconds:8.2f} s")
        for name, seconds in result.stage_seconds.items():
            print(f"  {name:14s} {seconds:8.2f} s")
        print(f"  {'solve total':14s} {solve_seconds:8.2f} s   (+ load {load_seconds + solve_seconds:.2f} s)")
        for name, r in stage_report(result.history).items():
            if name == "init":
                continue
            line = f"  {name}: {r['iterations']} iterations, E {r['energy']:.6g}"
            if r["seconds_per_iteration"] is not None:
                line += f", {r['seconds_per_iteration']:.3f} s/iteration"
            if r["cg_iterations"] is not None:
                lo, mean, hi = r["cg_iterations"]
                line += f", CG {lo}/{mean:.1f}/{hi} (min/mean/max)"
            if r["grad_norm"] is not None:
                line += f", |grad| {r['grad_norm'][0]:.3g} -> {r['grad_norm'][1]:.3g}"
            print(line)
        print(f"  final energy {result.energy:.6g}")


if __name__ == "__main__":
    main()
