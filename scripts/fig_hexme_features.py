"""Picture of how kept HexMe hex meshes meet their creases: each crease edge of the tet mesh in
green where it lies along hex edges (``hexmesh.features``, within 0.1 h), red where not; the hex
mesh's boundary quads in light grey. With ``--snap`` a second row shows the same meshes after
``feature_snap.snap_to_features`` (for meshes kept before the mesher had that stage).

    python scripts/fig_hexme_features.py --names n09u_pyramid s06u_dodecahedron ... \\
        --meshes DIR [DIR ...] --results FILE [FILE ...] --cache DIR [--snap] [--figure PNG]
"""

import json
import sys
from pathlib import Path

import numpy as np

import _common
import hexme_benchmark
from fig_hexme_results import frame_axes, save_figure
from solver_lib.hexmesh.feature_snap import snap_to_features
from solver_lib.hexmesh.features import feature_distances, match_features
from solver_lib.hexmesh.quality import BOUNDARY_TOLERANCE, boundary_quads
from solver_lib.mesh.tetmesh import TetMesh


def _panel(fig, where, V, hexes, mesh, h, title):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    quads = boundary_quads(hexes)[0]
    found = feature_distances(V, hexes, mesh)
    met = found.edge_distance <= BOUNDARY_TOLERANCE * h
    ax = fig.add_subplot(*where, projection="3d")
    ax.add_collection3d(Poly3DCollection(V[quads], facecolors=(0.85, 0.85, 0.85, 0.35), edgecolors=(0, 0, 0, 0.15),
                                         linewidths=0.2))
    segments = mesh.vertices[found.edges]
    colours = np.where(met[:, None], [[0.1, 0.6, 0.15, 1.0]], [[0.85, 0.1, 0.1, 1.0]])
    ax.add_collection3d(Line3DCollection(segments, colors=colours, linewidths=2.0))
    frame_axes(ax, V)
    f = match_features(V, hexes, mesh, hex_size=h)
    ax.set_title(f"{title}\ncurves {f.curves_met}/{f.curves}, corners {f.corners_met}/{f.corners}", fontsize=9)


def main(argv=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import meshio

    p = _common.parser(__file__, __doc__)
    p.add_argument("--names", nargs="+", required=True, help="HexMe mesh names (valid rows)")
    p.add_argument("--method", default="mmbo+rtr")
    p.add_argument("--meshes", type=Path, nargs="+", required=True, help="folders of kept hex meshes")
    p.add_argument("--results", type=Path, nargs="+", required=True, help="results files (for the hex sizes)")
    p.add_argument("--cache", type=Path, default=_common.cache_dir("hexme"), help="tet mesh cache folder")
    p.add_argument("--snap", action="store_true", help="add a row with the feature snap applied")
    p.add_argument("--figure", type=Path, default=_common.PROJECT_ROOT / "docs" / "figures" / "hexme_features.png")
    args = p.parse_args(argv)
    rows = {}
    for path in args.results:
        rows.update({r["name"]: r for r in json.loads(path.read_text()) if r["method"] == args.method})
    missing = [n for n in args.names if n not in rows]
    if missing:
        raise SystemExit(f"no {args.method} row for {', '.join(missing)} in the results")
    n_rows, cols = 2 if args.snap else 1, len(args.names)
    fig = plt.figure(figsize=(3.6 * cols, 3.8 * n_rows))
    for k, name in enumerate(args.names):
        files = [d / f"{name}_{args.method}.vtk" for d in args.meshes if (d / f"{name}_{args.method}.vtk").exists()]
        if not files:
            raise SystemExit(f"no kept hex mesh of {name} in {', '.join(map(str, args.meshes))}")
        kept = meshio.read(files[-1])
        V, hexes = kept.points, kept.get_cells_type("hexahedron")
        mesh = TetMesh.from_arrays(*hexme_benchmark.hexme_tet_mesh(None, name, args.cache))
        h = rows[name]["hex_size"]
        _panel(fig, (n_rows, cols, k + 1), V, hexes, mesh, h, f"{name}, kept")
        if args.snap:
            snapped = snap_to_features(V, hexes, mesh, hex_size=h).vertices
            _panel(fig, (n_rows, cols, cols + k + 1), snapped, hexes, mesh, h, f"{name}, feature snap")
    save_figure(fig, args.figure, f"{args.method} field; crease edges green: along hex edges (0.1 h), red: not")
    return 0


if __name__ == "__main__":
    sys.exit(main())
