"""Picture of hex meshes kept by the HexMe benchmark: boundary quads coloured by the judge's flags.

Each panel is one ``OUT/meshes/<name>_<method>.vtk`` of ``scripts/hexme_benchmark.py``: boundary
quads of hexes with a quad off the domain's surface (``off_surface``) in red, of inverted hexes in
black, the others by their hex's minimum scaled Jacobian (grey to blue). The title gives the
verdict from the results file.

    python scripts/fig_hexme_results.py [--names s01u_cube s17u_sphere ...] [--method mmbo+rtr]
        [--meshes out/hexme_benchmark/meshes] [--results out/hexme_benchmark/results.json ...]
        [--figure docs/figures/hexme_results.png]
"""

import json
import sys
from pathlib import Path

import numpy as np

import _common
from solver_lib.hexmesh.quality import boundary_quads


def frame_axes(ax, points):
    """A 3D panel around ``points`` (n, 3): equal scales, no axes, the view of every HexMe figure."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set_axis_off()
    ax.view_init(elev=25, azim=-60)


def save_figure(fig, path, title):
    """The figure with its title, laid out and written to ``path`` (folders made)."""
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import meshio
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    p = _common.parser(__file__, __doc__)
    root = _common.default_out_dir("hexme_benchmark")
    p.add_argument("--names", nargs="+")
    p.add_argument("--method", default="mmbo+rtr")
    p.add_argument("--meshes", type=Path, default=root / "meshes")
    p.add_argument("--results", type=Path, nargs="+", default=[root / "results.json", root / "extra.json"])
    p.add_argument("--figure", type=Path, default=_common.PROJECT_ROOT / "docs" / "figures" / "hexme_results.png")
    args = p.parse_args(argv)
    rows = {}
    for path in args.results:
        if path.exists():
            rows.update({(r["name"].replace(":", "_"), r["method"]): r for r in json.loads(path.read_text())})
    files = sorted(args.meshes.glob(f"*_{args.method}.vtk"))
    if args.names:
        files = [f for f in files if any(f.name.startswith(n) for n in args.names)]
    if not files:
        raise SystemExit(f"no hex meshes in {args.meshes}")
    cols = min(3, len(files))
    rows_n = -(-len(files) // cols)
    fig = plt.figure(figsize=(4.2 * cols, 4.2 * rows_n))
    cmap = plt.get_cmap("Blues")
    for k, path in enumerate(files):
        m = meshio.read(path)
        hexes = m.cells_dict["hexahedron"]
        data = {name: np.asarray(v[0]) for name, v in m.cell_data.items()}
        quads, owner, _ = boundary_quads(hexes)
        sj = data["scaled_jacobian_min"][owner]
        colours = cmap(0.25 + 0.45 * np.clip(sj, 0, 1))
        colours[data["off_surface"][owner] > 0] = (0.85, 0.1, 0.1, 1)
        colours[data["inverted"][owner] > 0] = (0, 0, 0, 1)
        ax = fig.add_subplot(rows_n, cols, k + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(m.points[quads], facecolors=colours, edgecolors=(0, 0, 0, 0.25),
                                             linewidths=0.2))
        frame_axes(ax, m.points)
        name = path.stem[: -len(args.method) - 1]
        row = rows.get((name, args.method))
        verdict = "" if row is None else ("valid" if row["valid"] else f"NOT VALID ({row['criterion']})")
        cover = "" if row is None or row.get("coverage") is None else f", cover {100 * row['coverage']:.1f}%"
        ax.set_title(f"{name}\n{len(hexes)} hexes: {verdict}{cover}", fontsize=9)
    save_figure(fig, args.figure, f"{args.method} field; red: off the surface, black: inverted, blue: min SJ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
