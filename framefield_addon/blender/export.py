"""Export a computed field: npz, frames as text and singular curves as .obj (``solver_lib.fieldio``'s
schema and writers); and a hex mesh as .vtk / .vtu / .mesh / Abaqus .inp / Gmsh .msh
(``fieldio.write_hex_mesh``, through meshio). The arrays come from the result objects (packed in
the .blend), so Export works after the file was saved and reopened."""

from . import hexmesh_results, results
from ..solver_lib import fieldio
from ..solver_lib.core.atomic_files import atomic_path, check_output_path


def export_paths(npz_path):
    """(field npz, frames txt, curves obj) paths for the chosen npz path."""
    stem = npz_path[:-4] if npz_path.lower().endswith(".npz") else npz_path
    return stem + ".npz", stem + "_frames.txt", stem + "_singular.obj"


def check_export_path(npz_path):
    """Raise ValueError unless the three files can be written (before any work)."""
    if not npz_path:
        raise ValueError("no export file given")
    check_output_path(npz_path, "export file", ".npz")
    for path, suffix in zip(export_paths(npz_path)[1:], (".txt", ".obj")):
        check_output_path(path, "export file", suffix)


def export_results(source, npz_path):
    """Write the field npz at npz_path plus <stem>_frames.txt and <stem>_singular.obj.

    Returns the list of written paths. Raises ValueError when there is nothing to export or a
    path cannot be written; each file appears complete or not at all.
    """
    field = results.field_object(source)
    arrays = results.unpack_field(field) if field is not None else None
    if arrays is None:
        name = source.name if source is not None else "the active object"
        raise ValueError(f"no computed field for '{name}': run Compute first")
    check_export_path(npz_path)
    npz, frames, curves = export_paths(npz_path)
    fieldio.save_arrays(npz, arrays)
    fieldio.write_frames(frames, arrays["coeffs"])
    groups = {kind: [line for line in lines if len(line) >= 2]
              for kind, lines in fieldio.curves_by_type(arrays).items()}
    fieldio.write_obj(curves, groups, comment="FrameField singular curves")
    return [npz, frames, curves]


def export_hex_mesh(source, path):
    """Write source's hex mesh (world space, VTK order, per-hex min scaled Jacobian) atomically. -> path"""
    from ..solver_lib.fieldio import HEX_MESH_SUFFIXES, write_hex_mesh

    arrays = hexmesh_results.hex_arrays(source)
    if arrays is None:
        name = source.name if source is not None else "the active object"
        raise ValueError(f"no hex mesh for '{name}': run Hex Mesh first")
    if not path:
        raise ValueError("no export file given")
    check_output_path(path, "hex mesh file", HEX_MESH_SUFFIXES)
    vertices, hexes, sj_min = arrays
    write_hex_mesh(path, vertices, hexes, sj_min)
    return path
