"""Scaling benchmark: ``pipeline.solve`` (mmbo+rtr) on deterministic compact balls of growing size.

The balls come from ``mesh_generation.ball_mesh`` (the same mesh on every run, min dihedral angle
printed). Each (size, variety, linear solver) runs in a subprocess of its own, so its peak resident
memory is that run's, with one BLAS thread as in every process of the product. Prints per run the
stage seconds, mMBO iterations and seconds per iteration, the energy and peak memory; then the
fitted log-log slopes of time against vertices (whole solve and per mMBO iteration), and, where
the exact diffusion solver (``linear_solver="direct"``: sparse LU of the interior block per time
step) was also run, its energy and time. Writes scaling.png (with --hex: the field and the hex stage side
by side, seconds and peak memory) and the rows as scaling.json (hex_scaling.json) into
--out (``--out docs/figures`` refreshes docs/figures/scaling.png).
The machine's speed is measured before and after the runs (``_common.machine_yardstick``: ms per
fixed CG-like step), so figures of different hours can be compared.

With ``--hex``, the octahedral field of every size is saved and hex meshed (``hexmesh.hex_mesh``,
iterative map solver) in a process of its own, so the hex stage's peak memory is its own: prints
per size the hex stage's seconds (per stage), hexes, peak memory, the rounding's solves and the
hex verdict, and the log-log slopes of the hex stage against vertices; ``--hex-reference-max N``
also runs the exact direct solver (``solver="direct"``) up to N vertices, to compare hexes and
times. ``--hex-md FILE`` writes that table and the slopes as markdown.

Usage: python scripts/bench_scaling.py [--vertices 6000 30000 60000 120000]
       [--varieties octahedral odeco] [--odeco-vertices N ...] [--reference-max 8000] [--out DIR]
       [--hex] [--hex-reference-max 7000] [--hex-md FILE]
       python scripts/bench_scaling.py --plot rows.json [more.json ...] [--out DIR]
"""

import argparse
import datetime
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _common
from solver_lib import options
from solver_lib.core.threads import ONE_BLAS_THREAD


def worker(divisions, variety, linear_solver, field_out=None):
    """One run; prints a JSON line (and saves the field to ``field_out`` if given)."""
    from solver_lib import fieldio, pipeline
    from solver_lib.mesh.generation import ball_mesh, dihedral_angles

    t = time.perf_counter()
    mesh = ball_mesh(divisions)
    mesh_seconds = time.perf_counter() - t
    angles = dihedral_angles(mesh)
    t = time.perf_counter()
    result = pipeline.solve(mesh, variety=variety, method="mmbo+rtr", seed=0, linear_solver=linear_solver)
    seconds = time.perf_counter() - t
    if field_out:
        fieldio.save_npz(result, field_out)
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


def _cpu_seconds():
    """User + system CPU seconds of this process (less sensitive to a loaded machine than wall time)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def hex_worker(field_path, solver):
    """The hex stage alone on a saved field; prints a JSON line."""
    from solver_lib.fieldio import load_field
    from solver_lib.hexmesh import hex_mesh

    mesh, rotations = load_field(field_path)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    cpu = _cpu_seconds()
    t = time.perf_counter()
    result = hex_mesh(mesh, rotations, solver=solver)
    seconds = time.perf_counter() - t
    cpu = _cpu_seconds() - cpu
    report = result.report
    print(json.dumps({
        "vertices": mesh.n_vertices, "tets": mesh.n_tets, "solver": solver, "seconds": seconds, "cpu_seconds": cpu,
        "stage_seconds": dict(report.seconds), "hexes": int(len(result.hexes)),
        "frac_above_0": report.quality["frac_above_0"], "sj_min": report.quality["min"],
        "verdict": report.validity.verdict,
        "solves": report["rounding"].solves, "unrounded": report["rounding"].unrounded,
        "cg_iterations": report["parametrization"].iterations,
        "rss_before_mb": before, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "load": os.getloadavg()[0],
    }))


def _subprocess(args, what):
    # one BLAS thread, as in every process of the product (the CLI's bits and timings)
    out = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True,
                         env={**os.environ, **ONE_BLAS_THREAD})
    if out.returncode != 0:
        raise RuntimeError(f"worker failed ({what}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(divisions, variety, linear_solver, field_out=None):
    extra = ["--field-out", str(field_out)] if field_out else []
    return _subprocess(["--worker", str(divisions), variety, linear_solver, *extra],
                       (divisions, variety, linear_solver))


def run_hex(field_path, solver):
    return _subprocess(["--hex-worker", str(field_path), solver], (field_path, solver))


HEX_STAGES = ("frames", "cut", "parametrization", "rounding", "extraction", "untangle")
#: the table's last stage column: every other stage (boundary fit, snaps, the judge, other hex sizes)
OTHER_STAGES = "other"


def hex_table(rows):
    """Markdown lines: one row per hex run, then the slopes."""
    lines = ["| vertices | tets | solver | hex stage s | CPU s | " + " | ".join(HEX_STAGES + (OTHER_STAGES,))
             + " | hexes | SJ > 0 | verdict | solves | CG it | peak MB | load |",
             "|" + "---|" * (13 + len(HEX_STAGES))]
    for r in rows:
        st = r["stage_seconds"]
        other = sum(v for k, v in st.items() if k not in HEX_STAGES)
        lines.append(f"| {r['vertices']} | {r['tets']} | {r['solver']} | {r['seconds']:.1f} | {r['cpu_seconds']:.1f} | "
                     + " | ".join(f"{st.get(k, 0):.1f}" for k in HEX_STAGES) + f" | {other:.1f}"
                     + f" | {r['hexes']} | {100 * r['frac_above_0']:.1f}% | {r['verdict']} | {r['solves']} "
                       f"| {r['cg_iterations']} | {r['peak_rss_mb']:.0f} | {r['load']:.1f} |")
    lines.append("")
    for solver in ("iterative", "direct"):
        sel = [r for r in rows if r["solver"] == solver]
        if len(sel) > 1:
            lines.append(f"- {solver}: log-log slope of time vs vertices: hex stage "
                         f"{slope(sel, lambda r: r['seconds']):.2f} (CPU time {slope(sel, lambda r: r['cpu_seconds']):.2f}), "
                         f"parametrization + rounding "
                         f"{slope(sel, lambda r: r['stage_seconds']['parametrization'] + r['stage_seconds']['rounding']):.2f}, "
                         f"peak memory {slope(sel, lambda r: r['peak_rss_mb']):.2f} "
                         f"({sel[0]['vertices']}-{sel[-1]['vertices']} vertices)")
    return lines


def slope(rows, key):
    n = np.array([r["vertices"] for r in rows], dtype=float)
    y = np.array([key(r) for r in rows], dtype=float)
    return float(np.polyfit(np.log(n), np.log(y), 1)[0]) if len(rows) > 1 else float("nan")


def plot(rows, path):
    """Log-log figure of the rows: the field's (``variety`` rows) and, where there are any, the hex
    stage's (``--hex`` rows) seconds and peak memory against vertices, and seconds per mMBO iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    field_rows = [r for r in rows if "variety" in r]
    hex_rows = [r for r in rows if "variety" not in r]
    panels = ("seconds", "peak MB", "seconds per mMBO iteration") if hex_rows else \
        ("mmbo+rtr solve (s)", "seconds per mMBO iteration")
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4))
    for variety, marker in (("octahedral", "o"), ("odeco", "s")):
        for solver, style in (("iterative", "-"), ("direct", ":")):
            sel = sorted((r for r in field_rows if r["variety"] == variety and r["linear_solver"] == solver),
                         key=lambda r: r["vertices"])
            if not sel:
                continue
            n = [r["vertices"] for r in sel]
            label = f"field, {variety}, {solver}" if hex_rows else f"{variety}, {solver}"
            axes[0].plot(n, [r["seconds"] for r in sel], marker + style, label=label)
            axes[-1].plot(n, [r["mmbo_seconds_per_iteration"] for r in sel], marker + style, label=label)
            if hex_rows:
                axes[1].plot(n, [r["peak_rss_mb"] for r in sel], marker + style, label=label)
    for solver, style in (("iterative", "-"), ("direct", ":")):
        sel = sorted((r for r in hex_rows if r["solver"] == solver), key=lambda r: r["vertices"])
        if sel:
            n = [r["vertices"] for r in sel]
            axes[0].plot(n, [r["seconds"] for r in sel], "^" + style, label=f"hex stage, {solver} map")
            axes[1].plot(n, [r["peak_rss_mb"] for r in sel], "^" + style, label=f"hex stage, {solver} map")
    for ax, title in zip(axes, panels):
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
                    help="only plot the rows of scaling.json and hex_scaling.json files (one plot for all)")
    ap.add_argument("--hex", action="store_true", help="also hex mesh the octahedral field of every size")
    ap.add_argument("--hex-reference-max", type=int, default=0,
                    help="also hex mesh with the exact direct map solver up to this many vertices")
    ap.add_argument("--hex-md", type=Path, default=None, help="write the hex table and slopes as markdown here")
    ap.add_argument("--worker", nargs=3, metavar=("DIVISIONS", "VARIETY", "SOLVER"), help=argparse.SUPPRESS)
    ap.add_argument("--field-out", help=argparse.SUPPRESS)
    ap.add_argument("--hex-worker", nargs=2, metavar=("FIELD", "SOLVER"), help=argparse.SUPPRESS)
    args = _common.parse_args(ap, argv)
    png = args.out / "scaling.png"
    if args.worker:
        worker(int(args.worker[0]), args.worker[1], args.worker[2], args.field_out)
        return
    if args.hex_worker:
        hex_worker(args.hex_worker[0], args.hex_worker[1])
        return
    if args.plot:
        plot([row for path in args.plot for row in json.loads(path.read_text())], png)
        print(f"wrote {png}")
        return
    from solver_lib.mesh.generation import ball_divisions_for

    rows, hex_rows = [], []
    scratch = tempfile.TemporaryDirectory(prefix="bench_scaling_")
    header = (f"{'variety':10s} {'solver':9s} {'vertices':>8s} {'tets':>7s} {'dihedral':>11s} {'total s':>8s} "
              f"{'ops':>5s} {'mmbo':>6s} {'it':>3s} {'s/it':>6s} {'CG':>5s} {'rtr':>6s} {'it':>3s} {'refine':>6s} "
              f"{'sing':>5s} {'energy':>10s} {'peak MB':>8s}")
    yardstick = [_common.machine_yardstick()]
    print(f"machine yardstick at the start: {yardstick[0]:.2f} ms per step (_common.machine_yardstick)")
    print(header)
    for variety in args.varieties:
        targets = args.odeco_vertices if variety == "odeco" and args.odeco_vertices else args.vertices
        for target in targets:
            divisions = ball_divisions_for(target)
            solvers = ["iterative"] + (["direct"] if (divisions + 1) ** 3 <= args.reference_max else [])
            for solver in solvers:
                field = None
                if args.hex and variety == "octahedral" and solver == "iterative":
                    field = Path(scratch.name) / f"ball{divisions}.npz"
                r = run(divisions, variety, solver, field)
                rows.append(r)
                st = r["stage_seconds"]
                print(f"{variety:10s} {solver:9s} {r['vertices']:8d} {r['tets']:7d} "
                      f"{r['min_dihedral']:5.1f}-{r['max_dihedral']:5.1f} {r['seconds']:8.1f} "
                      f"{st.get('operators', 0):5.1f} {st.get('mmbo', 0):6.1f} {r['mmbo_iterations']:3d} "
                      f"{r['mmbo_seconds_per_iteration']:6.3f} {r['cg_iterations_mean']:5.1f} {st.get('rtr', 0):6.1f} "
                      f"{r['rtr_iterations']:3d} {st.get('refine', 0):6.1f} {st.get('singularities', 0):5.1f} "
                      f"{r['energy']:10.6g} {r['peak_rss_mb']:8.0f}", flush=True)
                if field is not None:
                    for hex_solver in ["iterative"] + (["direct"] if r["vertices"] <= args.hex_reference_max else []):
                        h = run_hex(field, hex_solver)
                        hex_rows.append(h)
                        st = h["stage_seconds"]
                        print(f"  hex stage ({hex_solver}): {h['seconds']:.1f} s (parametrization "
                              f"{st['parametrization']:.1f}, rounding {st['rounding']:.1f}), {h['hexes']} hexes, "
                              f"SJ > 0 {100 * h['frac_above_0']:.1f}%, {h['verdict']}, {h['solves']} solves, "
                              f"peak {h['peak_rss_mb']:.0f} MB",
                              flush=True)
    yardstick.append(_common.machine_yardstick())
    print(f"\nmachine yardstick at the end: {yardstick[1]:.2f} ms per step")
    for r in rows + hex_rows:
        r["yardstick_ms"] = yardstick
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
    if hex_rows:
        hex_rows.sort(key=lambda r: (r["solver"], r["vertices"]))
        lines = hex_table(hex_rows)
        print("\n".join(lines))
        (args.out / "hex_scaling.json").write_text(json.dumps(hex_rows, indent=1))
        if args.hex_md:
            head = [f"Measured {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, load average "
                    f"{os.getloadavg()[0]:.1f} at the end (per row: at the run's end), machine yardstick "
                    f"{yardstick[0]:.2f} ms at the start and {yardstick[1]:.2f} ms at the end, command: "
                    f"`python scripts/bench_scaling.py {' '.join(sys.argv[1:])}`", ""]
            args.hex_md.parent.mkdir(parents=True, exist_ok=True)
            args.hex_md.write_text("\n".join(head + lines) + "\n")
    scratch.cleanup()
    plot(rows + hex_rows, png)
    (args.out / "scaling.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {png} and {args.out / 'scaling.json'}")


if __name__ == "__main__":
    main()
