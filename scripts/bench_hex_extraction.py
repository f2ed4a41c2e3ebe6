"""Completeness of the hex mesher's output: hexes, skipped cells, inverted hexes, coverage.

For each mesh: the mmbo+rtr field (cached under ``out/cache/hex_fields/``), then the hex mesher at
the default hex size; prints flipped tets of the rounded map (and after ``untangle_map`` where
that stage runs), hexes, skipped cells by reason, hexes with min scaled Jacobian <= 0, hex volume
over tet volume (coverage), boundary quads that are not on the domain surface (any vertex
farther than 0.05 h from it) and the extraction's ``separated_copies`` (vertices whose copies from
different cells lay apart and were joined), with the seconds of every stage.

    python scripts/bench_hex_extraction.py [--mesh cube prism ball2k ball6k gear genus3] [--json PATH]

``cube`` is ``box_mesh(8)`` at hex size 1/8, ``ballNk`` the generated ball of about N thousand
vertices; other names are the shared meshes of ``_common``.
"""

import json
import os
import time

import numpy as np

import _common
from solver_lib import fieldio, pipeline
from solver_lib.hexmesh import default_hex_size, hex_mesh
from solver_lib.hexmesh.quality import HEX_FACES, hex_volumes
from solver_lib.hexmesh.untangle import on_surface
from solver_lib.mesh.generation import ball_divisions_for, ball_mesh
from solver_lib.mesh.io import load_mesh
from solver_lib.mesh.tetmesh import box_mesh

DEFAULT = ["cube", "prism", "ball2k", "ball6k", "gear", "genus3"]


def named_mesh(name, data):
    """(mesh, hex size) of a bench name."""
    if name == "cube":
        return box_mesh(8), 1 / 8
    if name.startswith("ball") and name.endswith("k"):
        mesh = ball_mesh(ball_divisions_for(1000 * float(name[4:-1])))
        return mesh, default_hex_size(mesh)
    mesh = load_mesh(str(_common.resolve_mesh(name, data)[0]))
    return mesh, default_hex_size(mesh)


def field_rotations(mesh, cache):
    if os.path.exists(cache):
        d = fieldio.load_npz(cache)
        if np.array_equal(d["tets"], mesh.tets) and np.allclose(d["vertices"], mesh.vertices):
            return d["rotations"]
    rotations = pipeline.solve(mesh, method="mmbo+rtr").rotations
    fieldio.save_arrays(cache, {"vertices": mesh.vertices, "tets": mesh.tets, "rotations": rotations})
    return rotations


def inner_boundary_quads(mesh, v, hexes, h):
    """Boundary quads of the hex mesh with a vertex farther than 0.05 h from the domain surface."""
    if len(hexes) == 0:
        return 0
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, inv, cnt = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    bq = quads[cnt[inv.reshape(-1)] == 1]
    used = np.unique(bq)
    ok = np.zeros(len(v), dtype=bool)
    ok[used] = on_surface(v[used], mesh.vertices, mesh.boundary_faces, tol=0.05 * h)
    return int(np.count_nonzero(~ok[bq].all(axis=1)))


def run(name, data):
    mesh, h = named_mesh(name, data)
    cache = _common.cache_dir("hex_fields") / f"{name}.npz"
    cache.parent.mkdir(parents=True, exist_ok=True)
    rotations = field_rotations(mesh, str(cache))
    t0 = time.perf_counter()
    r = hex_mesh(mesh, rotations, hex_size=h)
    seconds = time.perf_counter() - t0
    rep = r.report
    row = {"mesh": name, "vertices": mesh.n_vertices, "tets": mesh.n_tets,
           "flipped_rounded": rep["rounding"].flipped_tets,
           "flipped_after": getattr(rep.stages.get("untangle_map"), "flipped_after", None),
           "hexes": len(r.hexes), "skipped": int(sum(rep["extraction"].skipped_cells.values())),
           "skipped_by_reason": rep["extraction"].skipped_cells,
           "separated_copies": rep["extraction"].separated_copies,
           "inverted": int(np.count_nonzero(r.scaled_jacobian.min(axis=1) <= 0)) if len(r.hexes) else 0,
           "coverage": float(hex_volumes(r.vertices, r.hexes).sum() / mesh.total_volume),
           "inner_boundary_quads": inner_boundary_quads(mesh, r.vertices, r.hexes, h),
           "seconds": round(seconds, 1), "stage_seconds": {k: round(s, 1) for k, s in rep.seconds.items()}}
    return row


def main():
    p = _common.parser(__file__, __doc__)
    _common.add_data(p)
    p.add_argument("--mesh", nargs="+", default=DEFAULT)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    print(f"load: {os.getloadavg()[0]:.1f}")
    print(f"{'mesh':8s} {'verts':>6s} {'flipR':>6s} {'flipU':>6s} {'hexes':>6s} {'skip':>5s} {'inv':>4s} "
          f"{'cover':>6s} {'innerQ':>6s} {'sepC':>5s} {'sec':>6s}  skipped by reason / stage seconds")
    for name in args.mesh:
        row = run(name, args.data)
        rows.append(row)
        print(f"{name:8s} {row['vertices']:6d} {row['flipped_rounded']:6d} {str(row['flipped_after']):>6s} "
              f"{row['hexes']:6d} {row['skipped']:5d} {row['inverted']:4d} {row['coverage']:6.3f} "
              f"{row['inner_boundary_quads']:6d} {row['separated_copies']:5d} {row['seconds']:6.1f}  "
              f"{row['skipped_by_reason']} "
              f"{row['stage_seconds']}", flush=True)
    print(f"load: {os.getloadavg()[0]:.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
