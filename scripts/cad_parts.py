"""Deterministic CAD-like parts meshed with gmsh, and gmsh tet meshes of CAD files (benchmark only).

gmsh (``requirements-dev.txt``) is imported lazily: the extension never needs it.

    python scripts/cad_parts.py [--out DIR]     # writes DIR/<part>.mesh for every part of PARTS

* :data:`PARTS`: name -> ``(builder, tet size)``; a builder adds one OpenCASCADE solid to the
  current gmsh model (boxes with holes, L-brackets, cylinders with fillets, a unit cube).
* :func:`part_mesh` ``(name, *, size_factor=1) -> (vertices (n, 3), tets (m, 4))``.
* :func:`gmsh_tet_mesh` ``(build, *, options) -> (vertices, tets)``: any gmsh model (a builder
  function, or a CAD file path: .geo, .step/.stp, .brep), meshed with single-threaded gmsh with the
  ``Mesh.*`` options given (the HexMe meta files' ``gmsh.option.setNumber`` lists).
"""

import os
import sys

import numpy as np

__all__ = ["PARTS", "part_mesh", "gmsh_tet_mesh"]


def _box_with_hole(occ, *, lx=2.0, ly=1.5, lz=0.8, r=0.35):
    box = occ.addBox(0, 0, 0, lx, ly, lz)
    hole = occ.addCylinder(lx / 2, ly / 2, -0.1, 0, 0, lz + 0.2, r)
    occ.cut([(3, box)], [(3, hole)])


def _box_with_two_holes(occ):
    box = occ.addBox(0, 0, 0, 3.0, 1.2, 0.8)
    holes = [(3, occ.addCylinder(x, 0.6, -0.1, 0, 0, 1.0, 0.3)) for x in (0.8, 2.2)]
    occ.cut([(3, box)], holes)


def _l_bracket(occ, *, a=2.0, t=0.5, w=1.0):
    base = occ.addBox(0, 0, 0, a, w, t)
    wall = occ.addBox(0, 0, 0, t, w, a)
    occ.fuse([(3, base)], [(3, wall)])


def _l_bracket_hole(occ):
    _l_bracket(occ)
    occ.synchronize()
    solid = occ.getEntities(3)
    hole = occ.addCylinder(1.35, 0.5, -0.1, 0, 0, 0.7, 0.25)
    occ.cut(solid, [(3, hole)])


def _filleted_cylinder(occ, *, r=0.6, height=1.5, fillet=0.2):
    cyl = occ.addCylinder(0, 0, 0, 0, 0, height, r)
    occ.synchronize()
    edges = [tag for dim, tag in occ.getEntities(1)]
    occ.fillet([cyl], edges, [fillet])


def _cube(occ):
    occ.addBox(0, 0, 0, 1, 1, 1)


#: name -> (builder(occ), tet size); the sizes give a few thousand vertices each
PARTS = {
    "cube": (_cube, 0.1),
    "box_hole": (_box_with_hole, 0.12),
    "box_two_holes": (_box_with_two_holes, 0.12),
    "l_bracket": (_l_bracket, 0.14),
    "l_bracket_hole": (_l_bracket_hole, 0.14),
    "cylinder_fillet": (_filleted_cylinder, 0.1),
}


def gmsh_tet_mesh(build, *, options):
    """Tet mesh of a gmsh model: ``(vertices (n, 3) float, tets (m, 4) int, 0-based)``.

    build : callable(occ) adding OpenCASCADE solids, or a path to a .geo / .step / .stp / .brep
    options : list of {gmsh option name: number} (or a dict), set before meshing;
        ``General.NumThreads`` is forced to 1 (deterministic output, shared CPU)
    """
    import gmsh

    gmsh.initialize([], False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("part")
        if callable(build):
            build(gmsh.model.occ)
            gmsh.model.occ.synchronize()
        else:
            path = os.fspath(build)
            if path.endswith(".geo"):
                gmsh.merge(path)
            elif path.lower().endswith((".step", ".stp", ".brep")):
                gmsh.model.occ.importShapes(path)
                gmsh.model.occ.synchronize()
            else:
                raise ValueError(f"unsupported CAD format: {path}")
        items = options.items() if isinstance(options, dict) else [kv for o in options for kv in o.items()]
        for key, value in items:
            gmsh.option.setNumber(key, value)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        types, _, nodes = gmsh.model.mesh.getElements(3)
        tets = [n.reshape(-1, 4) for t, n in zip(types, nodes) if t == 4]
        if not tets:
            raise ValueError("gmsh made no tetrahedra")
        tets = np.concatenate(tets).astype(np.int64)
        index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
        index[tags.astype(np.int64)] = np.arange(len(tags))
        vertices = coords.reshape(-1, 3)
        used, tets = np.unique(index[tets], return_inverse=True)  # drop nodes of no tet
        return vertices[used].copy(), tets.reshape(-1, 4)
    finally:
        gmsh.finalize()


def part_mesh(name, *, size_factor=1.0):
    """``(vertices, tets)`` of the part ``name`` of :data:`PARTS`, tet size times ``size_factor``."""
    try:
        build, size = PARTS[name]
    except KeyError:
        raise ValueError(f"unknown part {name!r}; parts: {', '.join(PARTS)}") from None
    h = size * size_factor
    return gmsh_tet_mesh(build, options={"Mesh.CharacteristicLengthMin": h, "Mesh.CharacteristicLengthMax": h,
                                         "Mesh.Algorithm": 6, "Mesh.Algorithm3D": 1})


def main(argv=None):
    import _common
    from solver_lib.mesh.io import save_medit
    from solver_lib.mesh.tetmesh import TetMesh

    p = _common.parser(__file__, __doc__)
    _common.add_out(p, __file__)
    args = _common.parse_args(p, argv)
    os.makedirs(args.out, exist_ok=True)
    for name in PARTS:
        v, t = part_mesh(name)
        save_medit(TetMesh.from_arrays(v, t), os.path.join(args.out, f"{name}.mesh"))
        print(f"{name}: {len(v)} vertices, {len(t)} tets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
