"""Real surfaces to a field: what simplifying the surface before fTetWild buys, end to end.

For each surface (a file by path; a libigl tutorial model read from a fetched git directory; or a
generated bumpy torus of a given triangle count) and each mode (``after``: the default, the
surface simplified before fTetWild; ``before``: ``--no-simplify``), in its own process, prints:
input triangles, the triangles fTetWild is given, seconds of the simplification (wall and CPU) and
of fTetWild (wall, and fTetWild's CPU), tet vertices and tets, seconds of the field alone
(``pipeline.solve``; wall and CPU), seconds to a field with default settings (``tetrahedralize``
then ``pipeline.solve``, as ``pipeline.solve_surface`` does; wall, and the CPU seconds of the
process and its fTetWild child, the figure to compare on a loaded machine), the wall seconds from
launching the surface's process to its field (``e2e``: interpreter start, imports and reading
included), peak resident memory (the larger of the solver process and fTetWild's child), the
field energy and the sampled two-sided
distance of the tet mesh's boundary to the input over fTetWild's envelope, and the tets' smallest
dihedral angle. ``--stop-energy`` and ``--max-opt-passes`` set fTetWild's optimization (its defaults
otherwise).

    python scripts/bench_surfaces.py --torus 2000 8000 32000 \\
        --libigl bunny.off fertility.off elephant.obj --modes after before

Models are never copied into the project: ``--libigl`` reads them with ``git show`` from
``--libigl-git`` (a ``fetch`` of github:libigl/libigl-tutorial-data).
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import _common

LIBIGL_GIT = Path("/work/.mirror/libigl+libigl-tutorial-data/repo/.git")
#: the parent's time.time() at launching a ``--one`` process, for its end-to-end seconds
LAUNCH_ENV = "BENCH_SURFACES_LAUNCHED"


def bumpy_torus(n_triangles):
    """A deterministic closed torus with bumps, about ``n_triangles`` triangles: (vertices, triangles)."""
    nv = max(6, int(round(np.sqrt(n_triangles / 2 / 3))))
    nu = max(6, int(round(n_triangles / 2 / nv)))
    u, v = np.meshgrid(np.arange(nu) * 2 * np.pi / nu, np.arange(nv) * 2 * np.pi / nv, indexing="ij")
    r = 0.35 * (1 + 0.12 * np.sin(5 * u) * np.cos(3 * v) + 0.05 * np.cos(11 * u + 2 * v))
    vertices = np.stack([(1 + r * np.cos(v)) * np.cos(u), (1 + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices.reshape(-1, 3), triangles


def suzanne(subdivisions):
    """Blender's Suzanne (bpy), subdivided ``subdivisions`` times, triangulated: (vertices, triangles)."""
    import bpy  # noqa: F401 - before bmesh, which bpy provides
    import bmesh

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bpy.data.meshes.new("suzanne")
    bm = bmesh.new()
    bmesh.ops.create_monkey(bm)
    for _ in range(subdivisions):
        bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True)
    bmesh.ops.triangulate(bm, faces=bm.faces[:])
    bm.to_mesh(mesh)
    bm.free()
    vertices = np.array([v.co[:] for v in mesh.vertices])
    triangles = np.array([p.vertices[:] for p in mesh.polygons], dtype=np.int64)
    return vertices, triangles


def load_surface(spec, libigl_git):
    """(name, vertices, triangles) of ``torus:N``, ``suzanne:S`` (S subdivisions), ``libigl:NAME`` or
    a file path."""
    from solver_lib.mesh.io import read_input

    kind, _, value = spec.partition(":")
    if kind == "suzanne":
        return ("suzanne",) + suzanne(int(value or 0))
    if kind == "torus":
        v, f = bumpy_torus(int(value))
        return f"torus{len(f)}", v, f
    if kind == "libigl":
        data = subprocess.run(["git", f"--git-dir={libigl_git}", "show", f"HEAD:{value}"], check=True,
                              capture_output=True).stdout
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / value
            path.write_bytes(data)
            v, f, _ = read_input(path)
        return Path(value).stem, v, f
    v, f, _ = read_input(spec)
    return Path(spec).stem, v, f


def run_one(spec, mode, libigl_git, tetwild_options=None):
    """One surface and mode, in this process: a dict of figures. tetwild_options: keyword options of
    ``tetrahedralize`` (``stop_energy``, ``max_opt_passes``)."""
    from solver_lib import pipeline
    from solver_lib.core.validation import MeshWarning
    from solver_lib.mesh.surface_distance import hausdorff_distance
    from solver_lib.mesh.tetmesh import min_dihedral_angles_deg
    from solver_lib.mesh.tetrahedralize import envelope_for, tetrahedralize
    from solver_lib import options

    name, vertices, triangles = load_surface(spec, libigl_git)
    stats = {}
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        mesh = tetrahedralize(vertices, triangles, tet_size=options.DEFAULT_TET_SIZE,
                              max_tets=options.DEFAULT_MAX_TETS, simplify=mode == "after", stats=stats,
                              **(tetwild_options or {}))
    t1, cpu1 = time.perf_counter(), time.process_time()
    result = pipeline.solve(mesh)
    total = time.perf_counter() - t0
    launched = float(os.environ.get(LAUNCH_ENV, "nan"))
    end_to_end = time.time() - launched  # from the parent's launch of this process: start, imports, reading
    field_cpu = time.process_time() - cpu1
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    own = resource.getrusage(resource.RUSAGE_SELF)
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, children.ru_maxrss) * 1024
    diag = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    envelope = envelope_for(options.DEFAULT_TET_SIZE) * diag
    to_input, from_input = hausdorff_distance(mesh.vertices, mesh.boundary_faces, vertices, triangles, resolution=3)
    return {"surface": name, "mode": mode, "triangles": int(len(triangles)),
            "tetwild_triangles": stats["simplified_triangles"], "simplify_s": stats["simplify_seconds"],
            "simplify_cpu_s": stats["simplify_cpu_seconds"],
            "tetwild_s": stats["tetwild_seconds"], "tetwild_cpu_s": children.ru_utime + children.ru_stime,
            "tetrahedralize_s": t1 - t0, "tet_vertices": int(len(mesh.vertices)), "tets": int(mesh.n_tets),
            "field_s": total - (t1 - t0), "field_cpu_s": field_cpu, "total_s": total, "end_to_end_s": end_to_end,
            "total_cpu_s": own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime,
            "peak_mib": peak / 2 ** 20, "energy": float(result.energy),
            "boundary_to_input": to_input / envelope, "input_to_boundary": from_input / envelope,
            "min_dihedral_deg": float(min_dihedral_angles_deg(mesh.vertices, mesh.tets).min())}


HEADER = (f"{'surface':<14}{'mode':<7}{'tris':>7}{'fTW tris':>9}{'simp s':>7}{'s cpu':>6}{'fTW s':>7}{'fTW cpu':>8}"
          f"{'tet v':>7}{'tets':>7}{'field s':>8}{'f cpu':>6}{'total s':>8}{'cpu s':>7}{'e2e s':>7}{'MiB':>6}{'energy':>10}{'bnd/eps':>8}{'min dih':>8}")


def format_row(r):
    return (f"{r['surface']:<14}{r['mode']:<7}{r['triangles']:>7}{r['tetwild_triangles']:>9}{r['simplify_s']:>7.2f}"
            f"{r.get('simplify_cpu_s', float('nan')):>6.2f}{r['tetwild_s']:>7.1f}{r['tetwild_cpu_s']:>8.1f}{r['tet_vertices']:>7}{r['tets']:>7}"
            f"{r.get('field_s', float('nan')):>8.1f}{r.get('field_cpu_s', float('nan')):>6.1f}{r['total_s']:>8.1f}"
            f"{r.get('total_cpu_s', float('nan')):>7.1f}{r.get('end_to_end_s', float('nan')):>7.1f}"
            f"{r['peak_mib']:>6.0f}{r['energy']:>10.5g}{max(r['boundary_to_input'], r['input_to_boundary']):>8.2f}"
            f"{r.get('min_dihedral_deg', float('nan')):>8.1f}")


def main():
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--surface", nargs="*", default=[], metavar="PATH", help="surface files (.obj .off .ply .stl)")
    parser.add_argument("--libigl", nargs="*", default=[], metavar="NAME",
                        help="libigl tutorial models by file name, read from --libigl-git")
    parser.add_argument("--libigl-git", type=Path, default=LIBIGL_GIT, help="(default: %(default)s)")
    parser.add_argument("--torus", nargs="*", type=int, default=[], metavar="N",
                        help="generated bumpy tori of about N triangles")
    parser.add_argument("--suzanne", nargs="*", type=int, default=[], metavar="S",
                        help="Blender's Suzanne (needs bpy) subdivided S times (0: as Blender adds it)")
    parser.add_argument("--modes", nargs="+", choices=("after", "before"), default=["after", "before"])
    parser.add_argument("--stop-energy", type=float, help="fTetWild's stop energy (default: tetrahedralize's)")
    parser.add_argument("--max-opt-passes", type=int, help="fTetWild's optimization passes at most (default: tetrahedralize's)")
    parser.add_argument("--timeout", type=float, default=900, help="seconds per surface and mode")
    parser.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    parser.add_argument("--one", nargs=2, metavar=("SPEC", "MODE"), help=argparse_hidden())
    args = parser.parse_args()
    tetwild_options = {k: v for k, v in (("stop_energy", args.stop_energy), ("max_opt_passes", args.max_opt_passes))
                       if v is not None}
    if args.one:
        print(json.dumps(run_one(args.one[0], args.one[1], args.libigl_git, tetwild_options)))
        return
    specs = ([f"suzanne:{n}" for n in args.suzanne] + [f"torus:{n}" for n in args.torus]
             + [f"libigl:{n}" for n in args.libigl] + list(args.surface))
    if not specs:
        parser.error("give at least one --surface, --libigl, --torus or --suzanne")
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    print(f"# {stamp}, load {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores", flush=True)
    print(HEADER, flush=True)
    rows = []
    for spec in specs:
        for mode in args.modes:
            load = os.getloadavg()[0]
            try:
                command = [sys.executable, __file__, "--one", spec, mode, "--libigl-git", str(args.libigl_git)]
                command += [f"--{k.replace('_', '-')}={v}" for k, v in tetwild_options.items()]
                proc = subprocess.run(command, capture_output=True, text=True, timeout=args.timeout,
                                      env={**os.environ, LAUNCH_ENV: repr(time.time())})
            except subprocess.TimeoutExpired:
                print(f"{spec:<14}{mode:<7} timed out after {args.timeout:g} s", flush=True)
                continue
            if proc.returncode != 0:
                print(f"{spec:<14}{mode:<7} failed: {proc.stderr.strip().splitlines()[-1:]}", flush=True)
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            row["load"] = load
            rows.append(row)
            print(format_row(row) + f"  (load {load:.1f})", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


def argparse_hidden():
    import argparse

    return argparse.SUPPRESS


if __name__ == "__main__":
    main()
