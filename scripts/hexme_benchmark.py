"""HexMe benchmark: the share of tet meshes that give a valid hex mesh, with mmbo+rtr and Ray fields.

HexMe (cgg-bern/hex-me-if-you-can, MIT) ships CAD models (``original/``) and gmsh options
(``meta/<id><kind>_<extra>.yaml``), not the tet meshes; they are regenerated here with gmsh
(single-threaded, so the meshes are deterministic) and cached under ``out/cache/hexme/``. Each
mesh x field method runs in its own process with a time limit: tet mesh, field
(``pipeline.solve``), hex mesh (``hexmesh.hex_mesh``, default hex size), whose ``validity`` stage is
the judge (``hexmesh.quality.judge_validity``). Results are appended to ``--results`` (JSON,
rewritten atomically after every run) and a rerun resumes: runs already there are skipped.

    python scripts/hexme_benchmark.py --hexme DIR [--category simple nasty industrial] [--kind u]
        [--names s01u_cube ...] [--limit N] [--methods mmbo+rtr ray] [--max-vertices 50000]
        [--timeout 900] [--jobs 1] [--results FILE] [--fields DIR] [--table] [--features]
    python scripts/hexme_benchmark.py --extra cube prism ball:16 part:box_hole ...

``--hexme DIR`` is a checkout of the HexMe repository (or a bare git directory of it, whose files
are read with ``git show``). ``--extra`` runs meshes that are not HexMe's: ``cube`` (gmsh unit
cube), ``prism`` (the shared prism), ``ball:K`` (``generation.ball_mesh(K)``), ``part:NAME``
(``cad_parts.PARTS``, or ``part:all``). ``--table`` only prints the table of the results file.
Printed: per run, verdict, reason, hexes, min / mean SJ (of the per-hex minimum), coverage,
seconds per stage, peak memory; then the success rate per method and the failures counted by
the stage to blame, and, where the hex mesher retried at other hex sizes (``hex_mesh(retries=)``),
the rate at the asked size alone and each retried mesh's outcome. Each hex mesh is kept as
``OUT/meshes/<name>_<method>.vtk`` with its cell flags. Each row also says how the hex mesh meets
the crease curves and corners (``hexmesh.features``); ``--features`` measures that on the kept
meshes of rows from before it was reported.
"""

import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

import _common
import cad_parts

CATEGORIES = {"s": "simple", "n": "nasty", "i": "industrial"}
METHODS = ("mmbo+rtr", "ray")
#: industrial meshes above this many vertices are out of the target scope
DEFAULT_MAX_VERTICES = 50_000


# ----------------------------------------------------------------------------------- the dataset
class HexMe:
    """The HexMe files: a checkout folder or a bare git directory."""

    def __init__(self, root):
        self.root = Path(root)
        self.bare = not (self.root / "meta").is_dir()
        if self.bare and not (self.root / "HEAD").exists():
            raise ValueError(f"{root} is neither a HexMe checkout (no meta/) nor a git directory")

    def names(self):
        if self.bare:
            out = subprocess.run(["git", "--git-dir", str(self.root), "ls-tree", "--name-only", "HEAD", "meta/"],
                                 check=True, capture_output=True, text=True).stdout.split()
            files = [Path(p).name for p in out]
        else:
            files = [p.name for p in (self.root / "meta").glob("*.yaml")]
        # meta/<id><kind>_<extra>.yaml; kind 'o' files describe the CAD model
        return sorted(f[:-5] for f in files if re.match(r"^[sni]\d\d[cub]_", f))

    def read(self, path):
        if self.bare:
            return subprocess.run(["git", "--git-dir", str(self.root), "show", f"HEAD:{path}"], check=True,
                                  capture_output=True).stdout
        return (self.root / path).read_bytes()


def _yaml(text):
    import yaml

    return yaml.safe_load(text)


def hexme_tet_mesh(hexme, name, cache):
    """``(vertices, tets)`` of HexMe mesh ``name`` (e.g. ``s01u_cube``), from the cache or gmsh."""
    path = Path(cache) / f"{name}.npz"
    if path.exists():
        data = np.load(path)
        return data["vertices"], data["tets"]
    if hexme is None:
        raise ValueError(f"{name} is not in the tet mesh cache {cache}: give --hexme to make it")
    meta = _yaml(hexme.read(f"meta/{name}.yaml"))
    cad = _yaml(hexme.read(meta["info"]))["original"]
    with tempfile.TemporaryDirectory() as tmp:
        local = Path(tmp) / Path(cad).name
        local.write_bytes(hexme.read(cad))
        vertices, tets = cad_parts.gmsh_tet_mesh(str(local), options=meta["gmsh.option.setNumber"])
    from solver_lib.core.atomic_files import atomic_path

    os.makedirs(cache, exist_ok=True)
    with atomic_path(str(path)) as tmp:
        np.savez(tmp, vertices=vertices, tets=tets)
    return vertices, tets


def extra_tet_mesh(name, data_dir):
    """``(vertices, tets)`` of an ``--extra`` mesh name."""
    from solver_lib.mesh.generation import ball_mesh
    from solver_lib.mesh.io import load_mesh

    if name == "cube":
        return cad_parts.part_mesh("cube")
    if name.startswith("part:"):
        return cad_parts.part_mesh(name[5:])
    if name.startswith("ball:"):
        m = ball_mesh(int(name[5:]))
    else:
        m = load_mesh(_common.resolve_mesh(name, Path(data_dir))[0])
    return m.vertices, m.tets


# --------------------------------------------------------------------------- one run (child side)
def run_one(name, method, *, hexme, cache, data_dir, seed, save=None, fields=None):
    """The result row of one mesh and field method (runs in the child process); with ``save`` (a
    folder) the hex mesh is written there as ``<name>_<method>.vtk`` with its cell flags; with
    ``fields`` (a folder) the field is read from ``<name>_<method>.npz`` there when that file holds
    this tet mesh, else solved and stored there (so a rerun of the hex stage skips the field)."""
    from solver_lib import pipeline
    from solver_lib.hexmesh import hex_mesh
    from solver_lib.mesh.tetmesh import TetMesh

    seconds = {}
    t0 = time.perf_counter()
    if hexme is not None and re.match(r"^[sni]\d\d[cub]_", name):
        vertices, tets = hexme_tet_mesh(HexMe(hexme), name, cache)
    else:
        vertices, tets = extra_tet_mesh(name, data_dir)
    mesh = TetMesh.from_arrays(vertices, tets)
    seconds["tet_mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rotations, field_seconds = _cached_field(fields, name, method, mesh, seed)
    if rotations is None:
        rotations = pipeline.solve(mesh, method=method, seed=seed).rotations
        field_seconds = time.perf_counter() - t0
        _store_field(fields, name, method, mesh, rotations, seed, field_seconds)
    seconds["field"] = field_seconds  # of the solve, also when the field came from the cache
    result = hex_mesh(mesh, rotations)
    seconds.update(result.report.seconds)
    v = result.report.validity
    if save is not None and len(result.hexes):
        from solver_lib.fieldio import write_hex_mesh

        os.makedirs(save, exist_ok=True)
        write_hex_mesh(os.path.join(save, f"{name.replace(':', '_')}_{method}.vtk"), result.vertices, result.hexes,
                       result.scaled_jacobian.min(axis=1), cell_flags={"off_surface": result.cell_flags["off_surface"]})
    return {"name": name, "method": method, "vertices": mesh.n_vertices, "tets": mesh.n_tets,
            "valid": v.valid, "criterion": v.criterion, "reason": v.reason, "failed_stage": v.failed_stage,
            "cause": v.cause, "hexes": v.hexes, "sj_min": v.min_scaled_jacobian, "sj_mean": v.mean_scaled_jacobian,
            "coverage": v.coverage, "inverted_hexes": v.inverted_hexes, "max_boundary_distance": v.max_boundary_distance,
            "boundary_faces_off_surface": v.boundary_faces_off_surface, "hex_size": result.report.hex_size,
            "flipped_tets_continuous": result.report["parametrization"].flipped_tets,
            "flipped_tets_rounded": result.report["rounding"].flipped_tets,
            "skipped_cells": result.report["extraction"].skipped_cells,
            "attempts": [asdict(a) for a in result.report.attempts],
            "chosen_attempt": result.report.chosen_attempt, "features": asdict(result.report.features),
            "seconds": {k: round(s, 2) for k, s in seconds.items()}}


def add_features(rows, meshes, args):
    """Measure ``features`` (``hexmesh.features.match_features``) for the rows without it (runs
    from before it was reported) on their kept hex meshes in ``meshes``; rows whose mesh file is
    missing or holds another hex count are left as they are. Returns how many were measured."""
    import meshio

    from solver_lib.hexmesh.features import match_features
    from solver_lib.mesh.tetmesh import TetMesh

    measured = 0
    for r in rows:
        path = meshes / f"{r['name'].replace(':', '_')}_{r['method']}.vtk"
        if r.get("features") is not None or not r.get("hexes") or not path.exists():
            continue
        kept = meshio.read(path)
        hexes = kept.get_cells_type("hexahedron")
        if len(hexes) != r["hexes"]:
            continue
        if re.match(r"^[sni]\d\d[cub]_", r["name"]):
            vertices, tets = hexme_tet_mesh(HexMe(args.hexme) if args.hexme else None, r["name"], args.cache)
        else:
            vertices, tets = extra_tet_mesh(r["name"], args.data)
        found = match_features(kept.points, hexes, TetMesh.from_arrays(vertices, tets),
                               hex_size=r["hex_size"])
        r["features"] = asdict(found)
        measured += 1
    return measured


def _field_path(fields, name, method):
    return Path(fields) / f"{name.replace(':', '_')}_{method}.npz"


def _cached_field(fields, name, method, mesh, seed):
    """(rotations (n, 3, 3), seconds the solve took) stored for this mesh, method and seed, or
    (None, None)."""
    if fields is None or not _field_path(fields, name, method).exists():
        return None, None
    data = np.load(_field_path(fields, name, method))
    same = (data["vertices"].shape == mesh.vertices.shape and np.array_equal(data["vertices"], mesh.vertices)
            and np.array_equal(data["tets"], mesh.tets) and int(data["seed"]) == seed)
    return (data["rotations"], float(data["seconds"])) if same else (None, None)


def _store_field(fields, name, method, mesh, rotations, seed, seconds):
    if fields is None:
        return
    from solver_lib.core.atomic_files import atomic_path

    os.makedirs(fields, exist_ok=True)
    with atomic_path(str(_field_path(fields, name, method))) as tmp:
        np.savez(tmp, vertices=mesh.vertices, tets=mesh.tets, rotations=rotations, seed=seed, seconds=seconds)


def _child_main(args):
    if args.one_method == "tet_mesh":  # only make (and cache) the tet mesh: the scope needs its size
        vertices, _ = hexme_tet_mesh(HexMe(args.hexme), args.one, args.cache)
        Path(args.one_out).write_text(json.dumps({"vertices": len(vertices)}))
        return 0
    row = run_one(args.one, args.one_method, hexme=args.hexme, cache=args.cache, data_dir=args.data, seed=args.seed,
                  save=args.out / "meshes", fields=args.fields)
    Path(args.one_out).write_text(json.dumps(row))
    return 0


# ------------------------------------------------------------------------------ the parent side
def _run_child(cmd, timeout):
    """Run ``cmd`` on one BLAS thread, as the CLI and the add-on run (``solver_lib.core.threads``):
    (exit code or None when killed at the time limit, peak RSS MiB, stderr tail)."""
    from solver_lib.core.threads import ONE_BLAS_THREAD

    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                env={**os.environ, **ONE_BLAS_THREAD})
        start, killed = time.monotonic(), False
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - start > timeout:
                proc.kill()
                _, status, usage = os.wait4(proc.pid, 0)
                killed = True
                break
            time.sleep(0.2)
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = [line for line in err.read().decode(errors="replace").splitlines() if line.strip()][-1:]
    return (None if killed else proc.returncode), round(usage.ru_maxrss / 1024, 1), (tail[0] if tail else "")


def run_in_child(name, method, args):
    """One run in its own process under the time limit; a row even when it fails."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "row.json"
        cmd = [sys.executable, __file__, "--one", name, "--one-method", method, "--one-out", str(out),
               "--cache", str(args.cache), "--data", str(args.data), "--seed", str(args.seed), "--out", str(args.out)]
        if args.fields is not None:
            cmd += ["--fields", str(args.fields)]
        if args.hexme is not None:
            cmd += ["--hexme", str(args.hexme)]
        t0 = time.monotonic()
        code, peak, tail = _run_child(cmd, args.timeout)
        wall = round(time.monotonic() - t0, 1)
        if code == 0 and out.exists():
            row = json.loads(out.read_text())
        else:
            why = f"time limit of {args.timeout:g} s" if code is None else f"crashed (status {code}): {tail}"
            row = {"name": name, "method": method, "valid": False, "criterion": "run", "reason": why,
                   "failed_stage": "run", "cause": why, "hexes": 0}
    row.update(peak_mib=peak, wall_seconds=wall)
    return row


def load_results(path):
    return json.loads(Path(path).read_text()) if Path(path).exists() else []


def save_results(path, rows):
    from solver_lib.core.atomic_files import atomic_open

    os.makedirs(Path(path).parent, exist_ok=True)
    with atomic_open(str(path)) as fh:
        json.dump(rows, fh, indent=1)


def select_hexme(names, args):
    letters = {c[0] for c in args.category}
    picked = [n for n in names if n[0] in letters and n[3] in args.kind]
    if args.names:
        picked = [n for n in picked if n in args.names or n[:3] in args.names]
    return picked


def _f(x, fmt):
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def _met(row, what):
    """``"met/all"`` of a row's feature curves or corners, or "-" for rows without features."""
    f = row.get("features")
    return "-" if not f else f"{f[what + '_met']}/{f[what]}"


def markdown_table(rows):
    """The results as a Markdown table (for docs/hexmesh_validity.md)."""
    lines = ["| mesh | field | vertices | verdict | hexes | SJ min | SJ mean | coverage | max dist (h) | field s | hex s "
             "| MiB | curves met | corners met | failed stage: reason |", "|" + "---|" * 15]
    for r in rows:
        sec = r.get("seconds", {})
        hex_s = sum(v for k, v in sec.items() if k not in ("tet_mesh", "field"))
        lines.append(f"| {r['name']} | {r['method']} | {_f(r.get('vertices'), 'd')} | "
                     f"{'valid' if r['valid'] else 'NOT VALID'} | {r.get('hexes', 0)} | {_f(r.get('sj_min'), '.3f')} | "
                     f"{_f(r.get('sj_mean'), '.3f')} | {_f(r.get('coverage'), '.3f')} | "
                     f"{_f(r.get('max_boundary_distance'), '.2f')} | {_f(sec.get('field'), '.1f')} | "
                     f"{_f(hex_s, '.1f')} | {_f(r.get('peak_mib'), '.0f')} | {_met(r, 'curves')} | "
                     f"{_met(r, 'corners')} | {'' if r['valid'] else r['failed_stage'] + ': ' + r['reason']} |")
    return "\n".join(lines)


def print_table(rows):
    head = (f"{'mesh':28s} {'method':9s} {'verts':>6s} {'verdict':9s} {'hexes':>6s} {'SJmin':>6s} {'SJmean':>6s} "
            f"{'cover':>6s} {'bdist':>5s} {'MiB':>6s} {'field s':>7s} {'hex s':>6s} {'curves':>7s} {'corners':>7s}  "
            f"stage / reason")
    print(head)
    for r in rows:
        sec = r.get("seconds", {})
        hex_s = sum(v for k, v in sec.items() if k not in ("tet_mesh", "field"))
        print(f"{r['name'][:28]:28s} {r['method']:9s} {_f(r.get('vertices'), '6d'):>6s} "
              f"{'valid' if r['valid'] else 'NOT':9s} {r.get('hexes', 0):6d} {_f(r.get('sj_min'), '6.3f'):>6s} "
              f"{_f(r.get('sj_mean'), '6.3f'):>6s} {_f(r.get('coverage'), '6.3f'):>6s} "
              f"{_f(r.get('max_boundary_distance'), '5.2f'):>5s} {_f(r.get('peak_mib'), '6.0f'):>6s} "
              f"{_f(sec.get('field'), '7.1f'):>7s} {_f(hex_s, '6.1f'):>6s} {_met(r, 'curves'):>7s} "
              f"{_met(r, 'corners'):>7s}  {'' if r['valid'] else r['failed_stage'] + ': ' + r['reason']}")
    print()
    for method in sorted({r["method"] for r in rows}):
        mine = [r for r in rows if r["method"] == method]
        valid = sum(r["valid"] for r in mine)
        stages = {}
        for r in mine:
            if not r["valid"]:
                key = f"{r['failed_stage']} ({r['criterion']})"
                stages[key] = stages.get(key, 0) + 1
        print(f"{method}: {valid} of {len(mine)} valid ({100 * valid / max(len(mine), 1):.1f}%); failures by stage: "
              + (", ".join(f"{k} {v}" for k, v in sorted(stages.items(), key=lambda kv: -kv[1])) or "none"))
        measured = [r["features"] for r in mine if r["valid"] and r.get("features")]
        if measured:
            met = sum(f["curves_met"] == f["curves"] and f["corners_met"] == f["corners"] for f in measured)
            print(f"  features: of {len(measured)} valid meshes measured, {met} have every crease curve on hex "
                  f"edges and every corner on a hex vertex; curves {sum(f['curves_met'] for f in measured)} of "
                  f"{sum(f['curves'] for f in measured)}, corners {sum(f['corners_met'] for f in measured)} of "
                  f"{sum(f['corners'] for f in measured)}")
        retried = [r for r in mine if len(r.get("attempts", ())) > 1]
        if retried:  # rows of older runs have no attempts
            first = sum(r["attempts"][0]["valid"] if r.get("attempts") else r["valid"] for r in mine)
            print(f"  at the asked hex size alone: {first} of {len(mine)} valid; retried at other sizes: "
                  + ", ".join(f"{r['name'][:3]} ({'valid at ' + format(r['attempts'][r['chosen_attempt']]['factor'], 'g') + ' h' if r['valid'] else 'not valid'})"
                              for r in retried))


def main(argv=None):
    p = _common.parser(__file__, __doc__)
    _common.add_data(p)
    _common.add_out(p, __file__)
    _common.add_seed(p)
    p.add_argument("--hexme", type=Path, help="HexMe checkout or bare git directory")
    p.add_argument("--category", nargs="+", choices=tuple(CATEGORIES.values()),
                   help="HexMe categories (default: all, or none when only --extra is given)")
    p.add_argument("--kind", default="u", help="mesh kinds among c, u, b (default: u)")
    p.add_argument("--names", nargs="+", help="only these meshes (full names or ids such as s01)")
    p.add_argument("--extra", nargs="+", default=[], help="non-HexMe meshes: cube, prism, ball:K, part:NAME, part:all")
    p.add_argument("--limit", type=int, help="at most this many meshes")
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    p.add_argument("--max-vertices", type=int, default=DEFAULT_MAX_VERTICES,
                   help="skip industrial meshes with more vertices (default: %(default)s)")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per run (default: %(default)s)")
    p.add_argument("--jobs", type=int, default=1, help="runs at the same time, each in its own process "
                                                       "(default: %(default)s; times are then taken under "
                                                       "that load)")
    p.add_argument("--results", type=Path, help="results JSON to append to and resume from "
                                                "(default: OUT/results.json)")
    p.add_argument("--cache", type=Path, default=_common.cache_dir("hexme"), help="tet mesh cache folder")
    p.add_argument("--fields", type=Path, help="field cache folder: fields solved before are read from it "
                                               "(same tet mesh and seed), new ones stored, so a rerun of the "
                                               "hex stage skips the field solves")
    p.add_argument("--table", action="store_true", help="only print the table of --results")
    p.add_argument("--features", action="store_true",
                   help="only measure the features (crease curves on hex edges, corners on hex vertices) of "
                        "the rows of --results that have none, on the hex meshes kept beside it, and save")
    p.add_argument("--markdown", action="store_true", help="with --table: as Markdown")
    p.add_argument("--one", help=argparse_hidden())
    p.add_argument("--one-method", help=argparse_hidden())
    p.add_argument("--one-out", help=argparse_hidden())
    args = _common.parse_args(p, argv)
    if args.one:
        return _child_main(args)
    results = args.results or args.out / "results.json"
    rows = load_results(results)
    if args.table:
        print(markdown_table(rows)) if args.markdown else print_table(rows)
        return 0
    if args.features:
        print(f"features measured on {add_features(rows, results.parent / 'meshes', args)} rows", flush=True)
        save_results(results, rows)
        print_table(rows)
        return 0
    names = []
    if args.category is None:
        # --extra alone runs only the extra meshes, not a scan of every HexMe category
        args.category = [] if args.extra and not args.names else list(CATEGORIES.values())
    if args.hexme is not None:
        hexme = HexMe(args.hexme)
        names = select_hexme(hexme.names(), args)
    extra = [n for e in args.extra for n in (
        [f"part:{k}" for k in cad_parts.PARTS if k != "cube"] if e == "part:all" else [e])]
    names = extra + names
    if args.limit is not None:
        names = names[:args.limit]
    done = {(r["name"], r["method"]) for r in rows}
    runs = []
    for name in names:
        if name[0] == "i" and args.hexme is not None and name not in extra:
            # the scope: industrial meshes under the vertex cap; gmsh runs in a child under the limit
            size = run_in_child(name, "tet_mesh", args)
            if "vertices" not in size:
                print(f"{name}: no tet mesh: {size['reason']}", flush=True)
                continue
            if size["vertices"] > args.max_vertices:
                print(f"{name}: {size['vertices']} vertices > {args.max_vertices}, out of scope", flush=True)
                continue
        runs += [(name, method) for method in args.methods if (name, method) not in done]
    lock = threading.Lock()

    def run(task):
        row = run_in_child(*task, args)
        with lock:
            rows.append(row)
            save_results(results, rows)
            print(f"{task[0]} {task[1]}: {'valid' if row['valid'] else 'NOT VALID: ' + row['reason']} "
                  f"({row.get('hexes', 0)} hexes, {row['wall_seconds']} s, {row['peak_mib']} MiB)", flush=True)

    # each run is its own process; the threads only wait for them
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(run, runs))
    print_table(rows)
    return 0


def argparse_hidden():
    import argparse

    return argparse.SUPPRESS


if __name__ == "__main__":
    sys.exit(main())
