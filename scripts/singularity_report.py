"""Singular structure of optimized fields on the paper's meshes (issue: prism and spheres bars).

Runs ``pipeline.solve`` (default octahedral mmbo+rtr, seed 0) on each mesh and prints the counts
and types of singular curves, junctions and dangling ends; for the prism also the angle between
its longest curve and the prism axis.

    python scripts/singularity_report.py                       # prism + three spheres
    python scripts/singularity_report.py --meshes prism        # one
    python scripts/singularity_report.py --data ../shared/data/arff --obj-dir out/curves
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from solver_lib.mesh import io as mesh_io
from solver_lib import options, pipeline
from solver_lib.fieldio import write_obj

DEFAULT_DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data", "arff")
MESHES = {
    "prism": "prism/prism.node",
    "sphere_r0.17": "spheres/sphere_r0.17.mesh",
    "sphere_r0.14": "spheres/sphere_r0.14.mesh",
    "sphere_r0.12": "spheres/sphere_r0.12.mesh",
    "sphere_r0.10": "spheres/sphere_r0.10.mesh",
}


def principal_axis(points):
    centred = points - points.mean(axis=0)
    return np.linalg.svd(centred, full_matrices=False)[2][0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=DEFAULT_DATA)
    parser.add_argument("--meshes", nargs="+", default=["prism", "sphere_r0.17", "sphere_r0.14", "sphere_r0.12"],
                        choices=sorted(MESHES))
    parser.add_argument("--method", default="mmbo+rtr", choices=options.FIELD_METHODS)
    parser.add_argument("--variety", default="octahedral", choices=options.VARIETIES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--obj-dir", help="write each mesh's singular curves as .obj here")
    args = parser.parse_args()

    print(f"{'mesh':14s} {'verts':>6s} {'energy':>10s} {'curves':>6s} {'val3':>5s} {'val5':>5s} {'irreg':>5s} "
          f"{'junct':>5s} {'loops':>5s} {'dangl':>5s} {'sec':>6s}")
    for name in args.meshes:
        t0 = time.perf_counter()
        mesh = mesh_io.load_mesh(os.path.join(args.data, MESHES[name]))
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
        if args.obj_dir:
            os.makedirs(args.obj_dir, exist_ok=True)
            write_obj(os.path.join(args.obj_dir, f"{name}.obj"), result.singular.curves)


if __name__ == "__main__":
    main()
