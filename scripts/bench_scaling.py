"""Scaling benchmark: ``pipeline.solve`` (mmbo+rtr) on deterministic compact balls of growing size.

The balls come from ``mesh_generation.ball_mesh`` (the same mesh on every run, min dihedral angle
printed). Each (size, variety, linear solver) runs in a subprocess of its own, so its peak resident
memory is that run's. Prints per run the stage seconds, mMBO iterations and seconds per iteration,
the energy and peak memory; then the fitted log-log slopes of time against vertices (whole solve and
per mMBO iteration), and, where the exact diffusion solver (``linear_solver="direct"``: sparse LU
of the interior block per time step) was also run, its energy and time. Writes scaling.png and
the rows as scaling.json into --out (``--out docs/figures`` refreshes the README's plot).

Usage: python scripts/bench_scaling.py [--vertices 6000 30000 60000 120000]
       [--varieties octahedral odeco] [--odeco-vertices N ...] [--reference-max 8000] [--out DIR]
       python scripts/bench_scaling.py --plot rows.json [more.json ...] [--out DIR]
"""

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import _common
from solver_lib import options


def worker(divisions, variety, linear_solver):
    """One run; prints a JSON line."""
    from solver_lib import pipeline
    from solver_lib.mesh.generation import ball_mesh, dihedral_angles

    t = time.perf_counter()
    mesh = ball_mesh(divisions)
    mesh_seconds = time.perf_counter() - t
    angles = dihedral_angles(mesh)
    t = time.perf_counter()
    result = pipeline.solve(mesh, variety=variety, method="mmbo+rtr", seed=0, linear_solver=linear_solver)
    seconds = time.perf_counter() - t
    mmbo = [h for h in result.history if h["stage"] == "mmbo" and h["iteration"] > 0]
    rtr = [h for h in result.history if h["stage"] == "rtr" and h["iteration"] > 0]
    print(json.dumps({
        "divisions": divisions, "variety": variety, "linear_solver": linear_solver,
        "vertices": mesh.n_vertices, "tets": mesh.n_tets, "mesh_seconds": mesh_seconds,
        "min_dihedral": float(angles.min()), "max_dihedral": float(angles.max()),
        "seconds": seconds, "stage_seconds": result.stage_seconds, "energy": result.energy,
        "mmbo_iterations": len(mmbo), "mmbo_seconds_per_iteration": result.stage_seconds["mmbo"] / max(len(mmbo), 1),
        "cg_iterations_mean": float(np.mean([h["cg_iterations"] for h in mmbo])) if mmbo else 0.0,
        "rtr_iterations": len(rtr),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }))


def run(divisions, variety, linear_solver):
    out = subprocess.run([sys.executable, __file__, "--worker", str(divisions), variety, linear_solver],
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"worker failed ({divisions}, {variety}, {linear_solver}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def slope(rows, key):
    n = np.array([r["vertices"] for r in rows], dtype=float)
    y = np.array([key(r) for r in rows], dtype=float)
    return float(np.polyfit(np.log(n), np.log(y), 1)[0]) if len(rows) > 1 else float("nan")


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for variety, marker in (("octahedral", "o"), ("odeco", "s")):
        for solver, style in (("iterative", "-"), ("direct", ":")):
            sel = [r for r in rows if r["variety"] == variety and r["linear_solver"] == solver]
            if not sel:
                continue
            n = [r["vertices"] for r in sel]
            label = f"{variety}, {solver}"
            axes[0].plot(n, [r["seconds"] for r in sel], marker + style, label=label)
            axes[1].plot(n, [r["mmbo_seconds_per_iteration"] for r in sel], marker + style, label=label)
    for ax, title in zip(axes, ("mmbo+rtr solve (s)", "seconds per mMBO iteration")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("vertices (compact ball)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = _common.parser(__file__, __doc__)
    ap.add_argument("--vertices", type=int, nargs="+", default=[6000, 30000, 60000, 120000])
    ap.add_argument("--varieties", nargs="+", default=list(options.VARIETIES), choices=options.VARIETIES)
    ap.add_argument("--odeco-vertices", type=int, nargs="+", default=None,
                    help="sizes for odeco (default: --vertices)")
    ap.add_argument("--reference-max", type=int, default=8000,
                    help="also run the exact (direct) diffusion solver up to this many vertices")
    _common.add_out(ap, __file__)
    ap.add_argument("--plot", type=Path, nargs="+", default=None, metavar="JSON",
                    help="only plot the rows of scaling.json files (one plot for all)")
    ap.add_argument("--worker", nargs=3, metavar=("DIVISIONS", "VARIETY", "SOLVER"), help=argparse.SUPPRESS)
    args = _common.parse_args(ap, argv)
    png = args.out / "scaling.png"
    if args.worker:
        worker(int(args.worker[0]), args.worker[1], args.worker[2])
        return
    if args.plot:
        plot([row for path in args.plot for row in json.loads(path.read_text())], png)
        print(f"wrote {png}")
        return
    from solver_lib.mesh.generation import ball_divisions_for

    rows = []
    header = (f"{'variety':10s} {'solver':9s} {'vertices':>8s} {'tets':>7s} {'dihedral':>11s} {'total s':>8s} "
              f"{'ops':>5s} {'mmbo':>6s} {'it':>3s} {'s/it':>6s} {'CG':>5s} {'rtr':>6s} {'it':>3s} {'refine':>6s} "
              f"{'sing':>5s} {'energy':>10s} {'peak MB':>8s}")
    print(header)
    for variety in args.varieties:
        targets = args.odeco_vertices if variety == "odeco" and args.odeco_vertices else args.vertices
        for target in targets:
            divisions = ball_divisions_for(target)
            solvers = ["iterative"] + (["direct"] if (divisions + 1) ** 3 <= args.reference_max else [])
            for solver in solvers:
                r = run(divisions, variety, solver)
                rows.append(r)
                st = r["stage_seconds"]
                print(f"{variety:10s} {solver:9s} {r['vertices']:8d} {r['tets']:7d} "
                      f"{r['min_dihedral']:5.1f}-{r['max_dihedral']:5.1f} {r['seconds']:8.1f} "
                      f"{st.get('operators', 0):5.1f} {st.get('mmbo', 0):6.1f} {r['mmbo_iterations']:3d} "
                      f"{r['mmbo_seconds_per_iteration']:6.3f} {r['cg_iterations_mean']:5.1f} {st.get('rtr', 0):6.1f} "
                      f"{r['rtr_iterations']:3d} {st.get('refine', 0):6.1f} {st.get('singularities', 0):5.1f} "
                      f"{r['energy']:10.6g} {r['peak_rss_mb']:8.0f}", flush=True)
    print()
    for variety in args.varieties:
        sel = [r for r in rows if r["variety"] == variety and r["linear_solver"] == "iterative"]
        print(f"{variety}: log-log slope of time vs vertices: whole solve {slope(sel, lambda r: r['seconds']):.2f}, "
              f"per mMBO iteration {slope(sel, lambda r: r['mmbo_seconds_per_iteration']):.2f}, "
              f"mMBO stage {slope(sel, lambda r: r['stage_seconds']['mmbo']):.2f}, "
              f"RTR stage {slope(sel, lambda r: r['stage_seconds']['rtr']):.2f}")
        for ref in (r for r in rows if r["variety"] == variety and r["linear_solver"] == "direct"):
            it = next(r for r in sel if r["vertices"] == ref["vertices"])
            print(f"  {ref['vertices']} vertices: energy iterative {it['energy']:.9g} vs direct {ref['energy']:.9g} "
                  f"({100 * (it['energy'] / ref['energy'] - 1):+.3f} %), time {it['seconds']:.1f} s vs {ref['seconds']:.1f} s, "
                  f"per mMBO iteration {it['mmbo_seconds_per_iteration']:.3f} s vs {ref['mmbo_seconds_per_iteration']:.3f} s")
    plot(rows, png)
    (args.out / "scaling.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {png} and {args.out / 'scaling.json'}")


if __name__ == "__main__":
    main()
