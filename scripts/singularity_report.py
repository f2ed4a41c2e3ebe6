"""Singular structure of optimized fields on the paper's meshes (the prism and the spheres).

Runs ``pipeline.solve`` (default octahedral mmbo+rtr, seed 0) on each mesh and prints the counts
and types of singular curves, junctions and dangling ends; for the prism also the angle between
its longest curve and the prism axis. With --curves, writes each mesh's singular curves as
<mesh>.obj into --out.

    python scripts/singularity_report.py                       # prism + three spheres
    python scripts/singularity_report.py --mesh prism          # one
    python scripts/singularity_report.py --mesh prism sphere_r0.10 --curves --out out/curves
"""

import time

import numpy as np

import _common
from solver_lib import pipeline
from solver_lib.fieldio import write_obj
from solver_lib.mesh import io as mesh_io


def principal_axis(points):
    centred = points - points.mean(axis=0)
    return np.linalg.svd(centred, full_matrices=False)[2][0]


def main():
    parser = _common.parser(__file__, __doc__)
    _common.add_mesh(parser, default=["prism", "sphere_r0.17", "sphere_r0.14", "sphere_r0.12"], many=True)
    _common.add_method(parser)
    _common.add_variety(parser)
    _common.add_seed(parser)
    parser.add_argument("--curves", action="store_true", help="write each mesh's singular curves as .obj into --out")
    _common.add_out(parser, __file__)
    args = _common.parse_args(parser)

    print(f"{'mesh':14s} {'verts':>6s} {'energy':>10s} {'curves':>6s} {'val3':>5s} {'val5':>5s} {'irreg':>5s} "
          f"{'junct':>5s} {'loops':>5s} {'dangl':>5s} {'sec':>6s}")
    for path in args.mesh:
        name = _common.mesh_name(path)
        t0 = time.perf_counter()
        mesh = mesh_io.load_mesh(path)
        result = pipeline.solve(mesh, variety=args.variety, method=args.method, seed=args.seed,
                                progress=lambda *a: None)
        s = result.singular.summary()
        print(f"{name:14s} {mesh.n_vertices:6d} {result.energy:10.4f} {s['curves']:6d} {s['valence3_curves']:5d} "
              f"{s['valence5_curves']:5d} {s['irregular_curves']:5d} {s['junctions']:5d} {s['closed_loops']:5d} "
              f"{s['dangling_ends']:5d} {time.perf_counter() - t0:6.1f}", flush=True)
        if name == "prism" and result.singular.curves:
            # the paper's prism: equilateral triangle in the xy plane extruded along z
            extent = np.array([0.0, 0.0, 1.0])
            longest = max(range(len(result.singular.curves)), key=lambda i: result.singular.curve_lengths[i])
            curve = result.singular.curves[longest]
            direction = principal_axis(curve)
            angle = np.degrees(np.arccos(min(1.0, abs(float(direction @ extent)))))
            centroid = np.array([(mesh.vertices[:, 0].min() + mesh.vertices[:, 0].max()) / 2, mesh.vertices[:, 1].min() + np.ptp(mesh.vertices[:, 1]) / 3, 0])
            centre_offset = float(np.abs(curve[:, :2] - centroid[:2]).max())
            print(f"  prism: longest curve type {result.singular.curve_types[longest]}, length "
                  f"{result.singular.curve_lengths[longest]:.3f} (prism length along axis "
                  f"{np.ptp(mesh.vertices @ extent):.3f}), angle to prism axis {angle:.2f} deg, "
                  f"max distance from the prism's centre line {centre_offset:.4f}, ends {result.singular.curve_end_kinds[longest]}")
        if args.curves:
            write_obj(args.out / f"{name}.obj", result.singular.curves)


if __name__ == "__main__":
    main()
