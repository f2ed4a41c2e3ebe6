"""Hex meshes from the mmbo+rtr field and the Ray et al. field on the same tet meshes.

For each shape and field: hex count, min and mean scaled Jacobian (SJ, per-hex minimum), the
fraction of hexes with SJ > 0.5 and > 0, flipped tets of the rounded map, skipped cells and
seconds per stage; then a side-by-side picture (a slice through each hex mesh coloured by SJ,
and SJ histograms) in the spirit of the paper's Figs. 15-17.

    python scripts/hex_compare.py [--mesh prism sphere_r0.12 gear genus3 hilbert] [--hex-size-factor 1.0]
                                  [--out DIR] [--name hex_compare] [--fields DIR]

writes DIR/NAME.png and DIR/NAME.json. The shared meshes are read by path (``--data``); they are
not needed by the tests.
"""

import json
import os
import sys
import time

import numpy as np

import _common
from solver_lib import fieldio, pipeline
from solver_lib.core.atomic_files import atomic_open, atomic_path, check_output_path
from solver_lib.hexmesh import default_hex_size, hex_mesh
from solver_lib.hexmesh.quality import HEX_FACES
from solver_lib.mesh.io import load_mesh

SHAPES = ["prism", "sphere_r0.12", "gear", "genus3", "hilbert"]
METHODS = ("mmbo+rtr", "ray")


def field_rotations(mesh, method, cache=None):
    """(rotations (n, 3, 3), seconds of the solve); with ``cache`` (a .npz path) a field solved on
    the same tet mesh before is read back with its recorded seconds."""
    if cache is not None and os.path.exists(cache):
        data = fieldio.load_npz(cache)
        if np.array_equal(data["tets"], mesh.tets) and np.allclose(data["vertices"], mesh.vertices):
            return data["rotations"], float(data["seconds"])
    t0 = time.perf_counter()
    field = pipeline.solve(mesh, method=method)
    seconds = time.perf_counter() - t0
    if cache is not None:
        fieldio.save_arrays(cache, {"vertices": mesh.vertices, "tets": mesh.tets, "rotations": field.rotations,
                                    "seconds": seconds})
    return field.rotations, seconds


def run_one(mesh, method, hex_size, cache=None):
    rotations, solve_seconds = field_rotations(mesh, method, cache)
    result = hex_mesh(mesh, rotations, hex_size=hex_size)
    rep = result.report
    row = {"method": method, "field_seconds": round(solve_seconds, 1), **{k: rep["quality"][k] for k in (
        "hexes", "min", "mean_min", "frac_above_0.5", "frac_above_0")},
        "flipped_tets_continuous": rep["parametrization"]["flipped_tets"],
        "flipped_tets": rep["rounding"]["flipped_tets"],
        "skipped_cells": int(sum(rep["extraction"]["skipped_cells"].values())),
        "skipped_by_reason": rep["extraction"]["skipped_cells"], "unrounded": rep["rounding"]["unrounded"],
        "rounding_solves": rep["rounding"]["solves"],
        "singular_edges": rep["singular_edges"], "seconds": rep["seconds"],
        "hex_seconds": round(sum(rep["seconds"].values()), 2)}
    return row, result


def slice_quads(result):
    """Boundary quads of the hexes below the mid height, with the SJ of their hex."""
    v, h = result.vertices, result.hexes
    if len(h) == 0:
        return np.zeros((0, 4, 3)), np.zeros(0)
    c = v[h].mean(axis=1)
    keep = c[:, 2] <= np.median(c[:, 2])
    h, sj = h[keep], result.scaled_jacobian.min(axis=1)[keep]
    quads = h[:, HEX_FACES].reshape(-1, 4)
    key = np.sort(quads, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    single = cnt[inv.reshape(-1)] == 1
    return v[quads[single]], np.repeat(sj, 6)[single]


def draw(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    shapes = list(results)
    fig = plt.figure(figsize=(4.2 * len(METHODS) + 3.2, 3.6 * len(shapes)))
    cmap = plt.get_cmap("RdYlGn")
    for i, shape in enumerate(shapes):
        for j, method in enumerate(METHODS):
            row, result = results[shape][method]
            ax = fig.add_subplot(len(shapes), len(METHODS) + 1, i * (len(METHODS) + 1) + j + 1, projection="3d")
            quads, sj = slice_quads(result)
            if len(quads):
                ax.add_collection3d(Poly3DCollection(quads, facecolors=cmap(np.clip(sj, 0, 1)),
                                                     edgecolors="k", linewidths=0.1))
                lo, hi = result.vertices.min(0), result.vertices.max(0)
                ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
                ax.set_box_aspect(hi - lo)
            ax.view_init(elev=35, azim=-60)
            ax.set_axis_off()
            ax.set_title(f"{shape} / {method}\n{row['hexes']} hexes, SJ>0 {100 * row['frac_above_0']:.1f}%", fontsize=9)
        ax = fig.add_subplot(len(shapes), len(METHODS) + 1, (i + 1) * (len(METHODS) + 1))
        for method in METHODS:
            row, result = results[shape][method]
            ax.hist(result.scaled_jacobian.min(axis=1), bins=40, range=(-1, 1), histtype="step", label=method)
        ax.set_xlabel("per-hex min scaled Jacobian", fontsize=8)
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.tight_layout()

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    _common.add_mesh(parser, default=SHAPES, many=True)
    parser.add_argument("--hex-size-factor", type=float, default=1.0,
                        help="hex size as a multiple of the mean tet edge length")
    _common.add_out(parser, __file__)
    parser.add_argument("--name", default="hex_compare", help="stem of the .png and .json written into --out")
    parser.add_argument("--fields", help="directory that keeps each solved field (<shape>_<field>.npz, with its "
                                         "solve seconds) and reuses it on the next run")
    args = _common.parse_args(parser, argv)
    png, table_json = args.out / f"{args.name}.png", args.out / f"{args.name}.json"
    check_output_path(png, "--out/--name", ".png")
    check_output_path(table_json, "--out/--name", ".json")
    if args.fields:
        os.makedirs(args.fields, exist_ok=True)
    results, table = {}, []
    header = (f"{'shape':12} {'field':9} {'verts':>6} {'hexes':>6} {'SJmin':>7} {'SJmean':>6} {'>0.5':>6} "
              f"{'>0':>6} {'flip':>5} {'skip':>5} {'field s':>7} {'hex s':>6}  stages (s)")
    print(header, flush=True)
    for path in args.mesh:
        shape = _common.mesh_name(path)
        mesh = load_mesh(path)
        h = args.hex_size_factor * default_hex_size(mesh)
        results[shape] = {}
        for method in METHODS:
            cache = os.path.join(args.fields, f"{shape}_{method}.npz") if args.fields else None
            row, result = run_one(mesh, method, h, cache)
            row.update(shape=shape, vertices=mesh.n_vertices, hex_size=h)
            results[shape][method] = (row, result)
            table.append(row)
            stages = " ".join(f"{k} {v:.1f}" for k, v in row["seconds"].items())
            print(f"{shape:12} {method:9} {mesh.n_vertices:6d} {row['hexes']:6d} {row['min']:7.3f} "
                  f"{row['mean_min']:6.3f} {100 * row['frac_above_0.5']:5.1f}% {100 * row['frac_above_0']:5.1f}% "
                  f"{row['flipped_tets']:5d} {row['skipped_cells']:5d} {row['field_seconds']:7.1f} "
                  f"{row['hex_seconds']:6.1f}  {stages}", flush=True)
    with atomic_open(table_json) as fh:
        json.dump(table, fh, indent=2)
    draw(results, png)
    print(f"wrote {png} and {table_json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
