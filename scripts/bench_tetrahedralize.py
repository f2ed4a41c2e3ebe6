"""fTetWild's envelope against time and accuracy: tetrahedralize surfaces at several envelopes.

For each surface (the boundary of a shared tet mesh, by path) and envelope epsilon (fraction of the
bounding-box diagonal) prints the seconds of ``tetrahedralize``, the tet count, the
volume error against the surface's divergence volume and a two-sided Hausdorff distance between the
input surface and the result's boundary (both densely sampled), as fractions of the diagonal.

    python scripts/bench_tetrahedralize.py --mesh gear --tet-size 0.05 --epsilon 1e-3 2e-3 5e-3 1e-2
"""

import time
import warnings

import numpy as np

import _common
from solver_lib.core.validation import MeshWarning
from solver_lib.mesh import io as mesh_io
from solver_lib.mesh.surface_distance import hausdorff_distance
from solver_lib.mesh.tetrahedralize import enclosed_volume, tetrahedralize


def hausdorff(a_vertices, a_triangles, b_vertices, b_triangles):
    """Two-sided: samples of each surface against the other surface's triangles."""
    return max(hausdorff_distance(a_vertices, a_triangles, b_vertices, b_triangles))


def subdivide(vertices, triangles):
    """Split every triangle into four at its edge midpoints (same surface, 4x the triangles)."""
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = len(vertices) + inverse.reshape(-1, 3)
    vertices = np.vstack([vertices, vertices[unique].mean(1)])
    a, b, c = triangles.T
    ab, bc, ca = mid.T
    return vertices, np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def main():
    parser = _common.parser(__file__, __doc__)
    _common.add_mesh(parser, many=True, required=True)
    parser.add_argument("--tet-size", type=float, nargs="+", default=[0.05])
    parser.add_argument("--epsilon", type=float, nargs="+", default=[1e-3, 2e-3, 5e-3, 1e-2])
    parser.add_argument("--subdivide", type=int, default=0,
                        help="split each triangle into 4 this many times first (a denser tessellation)")
    args = _common.parse_args(parser)
    print(f"{'surface':<22}{'triangles':>10}{'tet size':>9}{'epsilon':>9}{'seconds':>9}{'tets':>9}"
          f"{'volume err':>11}{'hausdorff':>10}", flush=True)
    for path in args.mesh:
        source = mesh_io.load_mesh(path)
        v, f = np.array(source.vertices), np.array(source.boundary_faces)
        for _ in range(args.subdivide):
            v, f = subdivide(v, f)
        diag = float(np.linalg.norm(v.max(0) - v.min(0)))
        volume = enclosed_volume(v, f)
        name = path.name
        for size in args.tet_size:
            for eps in args.epsilon:
                t0 = time.perf_counter()
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", MeshWarning)
                        mesh = tetrahedralize(v, f, tet_size=size, epsilon=eps)
                except ValueError as exc:
                    print(f"{name:<22}{len(f):>10}{size:>9g}{eps:>9g}  refused: {exc}", flush=True)
                    continue
                seconds = time.perf_counter() - t0
                err = mesh.total_volume / volume - 1
                h = hausdorff(v, f, mesh.vertices, mesh.boundary_faces) / diag
                print(f"{name:<22}{len(f):>10}{size:>9g}{eps:>9g}{seconds:>9.1f}{mesh.n_tets:>9}"
                      f"{err * 100:>10.2f}%{h:>10.2e}", flush=True)


if __name__ == "__main__":
    main()
