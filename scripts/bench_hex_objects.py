"""Time building the Blender hex objects (hexmesh_results.build_hex_objects) and Apply as Mesh
(hexmesh_results.apply_as_mesh) for growing hex counts.

Uses structured n^3 grids of unit hexes on a cube with a synthetic field result (no solver run),
so only the Blender side is timed. Prints hexes, seconds of each and the log-log slopes. The add-on is
found as scripts/batch.py finds it (the enabled extension, else framefield_addon on PYTHONPATH):

    PYTHONPATH=. .venv/bin/python scripts/bench_hex_objects.py [--sizes 10 20 30]
"""

import time

import numpy as np

import _common
from batch import addon_module, import_addon


def grid_hexes(n):
    """vertices ((n+1)^3, 3) in [0, 1]^3 and hexes (n^3, 8) in VTK order."""
    ax = np.linspace(0.0, 1.0, n + 1)
    vertices = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    hexes = np.stack([idx[i + a, j + b, k + c] for a, b, c in corners], axis=-1).reshape(-1, 8)
    return vertices, hexes


def main():
    parser = _common.parser(__file__, __doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 30])
    args = _common.parse_args(parser)
    import bpy

    addon = import_addon()
    hexmesh_results, results = addon_module("blender.hexmesh_results"), addon_module("blender.results")

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.5, 0.5, 0.5))
    source = bpy.context.active_object
    v, tets = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.array([[0, 1, 2, 3]])
    data = {"vertices": v, "tets": tets, "rotations": np.broadcast_to(np.eye(3), (4, 3, 3)).copy(),
            "coeffs": np.zeros((4, 9)), "scales": np.ones((4, 3)), "energy_density": np.zeros(4),
            "boundary": np.ones(4, bool), "energy": np.array(0.0)}
    results.build_results(bpy.context, source, data)
    rows = []
    for n in args.sizes:
        vertices, hexes = grid_hexes(n)
        hex_result = {"vertices": vertices, "hexes": hexes, "scaled_jacobian": np.ones((len(hexes), 8)),
                      "report": {"hex_size": 1.0 / n}}
        started = time.perf_counter()
        hexmesh_results.build_hex_objects(source, hex_result)
        built = time.perf_counter() - started
        started = time.perf_counter()
        applied = hexmesh_results.apply_as_mesh(bpy.context, source)
        rows.append((len(hexes), built, time.perf_counter() - started))
        assert len(applied.data.polygons) == 3 * n * n * (n + 1)  # the distinct faces of an n^3 grid
        print(f"{rows[-1][0]:8d} hexes  build {rows[-1][1]:7.3f} s  apply as mesh {rows[-1][2]:7.3f} s", flush=True)
    if len(rows) > 1:
        x = np.log([r[0] for r in rows])
        for k, name in ((1, "build"), (2, "apply as mesh")):
            slope = np.polyfit(x, np.log([r[k] for r in rows]), 1)[0]
            print(f"{name}: slope (log seconds / log hexes) {slope:.2f}")


if __name__ == "__main__":
    main()
