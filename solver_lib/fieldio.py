"""The files of a computed frame field: one npz schema, one OBJ polyline writer, frames as text.

The CLI, the add-on's worker, the add-on's result reader and its Export all go through here, so
a field file written by any of them reads the same everywhere.

Field npz (:func:`field_arrays`, :func:`save_npz`)
    ``vertices`` (n, 3) float64, ``tets`` (m, 4) int64 (0-based), ``rotations`` (n, 3, 3) (columns
    are the frame axes), ``scales`` (n, 3), ``coeffs`` (n, 9) octahedral or (n, 15) odeco,
    ``boundary`` (n,) bool, ``constrained`` (n,) bool, ``normals`` (n, 3), ``energy_density`` (n,),
    ``energy`` (), ``variety`` () str, ``method`` () str, ``seed`` () int64, ``history_energy``
    (h,) (NaN where a stage reported none), ``history_stage`` (h,) str, ``stop_reason_stage`` (s,)
    str and ``stop_reason`` (s,) str (why each optimizer stage stopped, in stage order); odeco fields
    add ``anisotropy`` (n,).

Singular structure (:func:`curve_arrays`, present when it was computed)
    Curve ``i`` is ``singular_curve_points[singular_curve_offsets[i]:singular_curve_offsets[i + 1]]``:
    ``singular_curve_points`` (P, 3) float64, ``singular_curve_offsets`` (C + 1,) int64,
    ``singular_curve_types`` (C,) str (``analysis.singular_curves.CURVE_TYPES``),
    ``singular_curve_lengths`` (C,), ``singular_curve_end_kinds`` (C, 2) str,
    ``singular_faces`` (k, 3) int64, ``singular_face_types`` (k,) str, ``singular_junctions`` (j, 3).

OBJ (:func:`write_obj`)
    Polylines as ``v`` and ``l`` lines (1-based), optionally in named ``o`` groups.

Frames text (:func:`write_frames`)
    One frame's coefficients per line, ``%.9g``, after a ``#`` header line.

Every writer writes atomically: the file appears complete or not at all.
"""

import os

import numpy as np

from .core.atomic_files import atomic_open, atomic_path
from .core.validation import as_float_array

__all__ = ["CURVE_PREFIX", "field_arrays", "curve_arrays", "pack_polylines", "unpack_polylines",
           "curves_by_type", "save_arrays", "save_npz", "load_npz", "write_obj", "write_frames",
           "HEX_MESH_FORMATS", "HEX_MESH_SUFFIXES", "load_field", "write_hex_mesh"]

#: Prefix of the singular-structure keys of a field npz.
CURVE_PREFIX = "singular_"


def pack_polylines(polylines):
    """Polylines as one point array and offsets.

    Parameters
    ----------
    polylines : list of (p_i, 3) float

    Returns
    -------
    points : (P, 3) float64
        All points, polyline after polyline.
    offsets : (C + 1,) int64
        Polyline ``i`` is ``points[offsets[i]:offsets[i + 1]]``.
    """
    lines = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in polylines]
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in lines])]).astype(np.int64)
    points = np.concatenate(lines, axis=0) if lines else np.zeros((0, 3))
    return points, offsets


def unpack_polylines(points, offsets):
    """Inverse of :func:`pack_polylines`: list of C (p_i, 3) float64 views into ``points``."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    offsets = np.asarray(offsets, dtype=np.int64).reshape(-1)
    if len(offsets) == 0 or offsets[0] != 0 or offsets[-1] != len(points) or np.any(np.diff(offsets) < 0):
        raise ValueError(f"polyline offsets must rise from 0 to the point count {len(points)}, "
                         f"got {offsets[:3].tolist()}...{offsets[-1:].tolist()}")
    return [points[a:b] for a, b in zip(offsets[:-1], offsets[1:])]


def curve_arrays(structure):
    """The npz arrays of a singular structure (see the module docstring).

    Parameters
    ----------
    structure : analysis.singular_curves.SingularStructure

    Returns
    -------
    dict of str -> ndarray
        The ``singular_*`` keys.
    """
    points, offsets = pack_polylines(structure.curves)
    p = CURVE_PREFIX
    return {
        p + "curve_points": points,
        p + "curve_offsets": offsets,
        p + "curve_types": np.array(list(structure.curve_types), dtype="<U9").reshape(-1),
        p + "curve_lengths": np.asarray(structure.curve_lengths, dtype=np.float64).reshape(-1),
        p + "curve_end_kinds": np.array(list(structure.curve_end_kinds), dtype="<U8").reshape(-1, 2),
        p + "faces": np.asarray(structure.faces, dtype=np.int64).reshape(-1, 3),
        p + "face_types": np.asarray(structure.face_types, dtype="<U9").reshape(-1),
        p + "junctions": np.asarray(structure.junctions, dtype=np.float64).reshape(-1, 3),
    }


def curves_by_type(arrays):
    """The singular curves of field arrays, grouped by type.

    Parameters
    ----------
    arrays : mapping of str -> ndarray
        A field npz's arrays (:func:`load_npz`, or the add-on's packed copy).

    Returns
    -------
    dict of str -> list of (p, 3) float64
        Curve type -> raw polylines, types in order of first appearance; empty when the arrays
        hold no singular structure.
    """
    p = CURVE_PREFIX
    if p + "curve_points" not in arrays:
        return {}
    lines = unpack_polylines(arrays[p + "curve_points"], arrays[p + "curve_offsets"])
    types = [str(t) for t in np.asarray(arrays[p + "curve_types"]).reshape(-1)]
    if len(types) != len(lines):
        raise ValueError(f"{len(types)} curve types for {len(lines)} singular curves")
    grouped = {}
    for kind, line in zip(types, lines):
        grouped.setdefault(kind, []).append(line)
    return grouped


def field_arrays(result):
    """The npz arrays of a computed field (see the module docstring).

    Parameters
    ----------
    result : pipeline.FieldResult
        Anything with its attributes (vertices, tets, rotations, scales, coeffs, boundary,
        constrained, normals, energy_density, energy, variety, method, seed, history, stop_reasons,
        singular).

    Returns
    -------
    dict of str -> ndarray
    """
    from .varieties import as_variety
    from .varieties.odeco import anisotropy

    arrays = {
        "vertices": result.vertices, "tets": result.tets.astype(np.int64), "rotations": result.rotations,
        "scales": result.scales, "coeffs": result.coeffs, "boundary": result.boundary,
        "constrained": result.constrained, "normals": result.normals,
        "energy_density": result.energy_density, "energy": np.float64(result.energy),
        "variety": np.str_(str(result.variety)), "method": np.str_(result.method), "seed": np.int64(result.seed),
        "history_energy": np.array([np.nan if h.get("energy") is None else h["energy"] for h in result.history]),
        "history_stage": np.array([h["stage"] for h in result.history], dtype=str),
        "stop_reason_stage": np.array(list(result.stop_reasons), dtype=str),
        "stop_reason": np.array(list(result.stop_reasons.values()), dtype=str),
    }
    if as_variety(result.variety).has_weights:
        arrays["anisotropy"] = anisotropy(result.coeffs)
    if result.singular is not None:
        arrays.update(curve_arrays(result.singular))
    return arrays


def save_arrays(path, arrays):
    """Write arrays as a compressed .npz, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Must end in ``.npz`` (numpy would append it silently otherwise).
    arrays : mapping of str -> array_like
    """
    if not os.fspath(path).lower().endswith(".npz"):
        raise ValueError(f"{path}: an .npz file name is needed (numpy would append .npz silently)")
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)


def save_npz(result, path):
    """Write a computed field (:func:`field_arrays`) as .npz at ``path``, atomically."""
    save_arrays(path, field_arrays(result))


def load_npz(path):
    """Read a field .npz into a dict of arrays (no pickles)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def write_obj(path, polylines, *, comment="FrameField polylines"):
    """Write polylines as a Wavefront .obj with ``v`` and ``l`` lines, atomically.

    Parameters
    ----------
    path : str or os.PathLike
    polylines : list of (p, 3) float, or dict of str -> list of (p, 3) float
        A dict writes one ``o <name>`` group per key. A polyline of fewer than two points adds
        its vertices but no ``l`` line.
    comment : str
        Text of the first line (after ``# ``).
    """
    groups = polylines if isinstance(polylines, dict) else {None: polylines}
    groups = {name: [as_float_array(p, f"polylines[{i}]", (3,)).reshape(-1, 3) for i, p in enumerate(lines)]
              for name, lines in groups.items()}
    out = [f"# {comment}"]
    start = 1
    for name, lines in groups.items():
        if name is not None:
            out.append(f"o {name}")
        for p in lines:
            out.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in p)
            if len(p) >= 2:
                out.append("l " + " ".join(str(i) for i in range(start, start + len(p))))
            start += len(p)
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(out) + "\n")


def write_frames(path, coeffs):
    """Write frame coefficients (n, d) as text, one frame per line, atomically."""
    coeffs = np.asarray(coeffs)
    if coeffs.ndim != 2:
        raise ValueError(f"coeffs must have shape (n, d), got {coeffs.shape}")
    with atomic_path(path) as tmp:
        np.savetxt(tmp, coeffs, fmt="%.9g", header=f"{coeffs.shape[1]} coefficients per frame, one frame per line")


#: the hex mesh formats :func:`write_hex_mesh` writes: suffix -> meshio writer (VTK, VTU, Medit,
#: Abaqus with C3D8 elements, Gmsh 4.1)
HEX_MESH_FORMATS = {".vtk": "vtk", ".vtu": "vtu", ".mesh": "medit", ".inp": "abaqus", ".msh": "gmsh"}
HEX_MESH_SUFFIXES = tuple(HEX_MESH_FORMATS)


def load_field(path):
    """(TetMesh, rotations (n, 3, 3)) from a field .npz; clear errors for missing arrays."""
    from .mesh.tetmesh import TetMesh

    if not os.path.isfile(path):
        raise ValueError(f"field file not found: {path}")
    try:
        data = load_npz(path)
    except Exception as exc:
        raise ValueError(f"cannot read {path} as .npz: {exc}") from exc
    missing = [k for k in ("vertices", "tets", "rotations") if k not in data]
    if missing:
        raise ValueError(f"{path} lacks {', '.join(missing)} (write it with the solve command)")
    vertices, tets, rotations = data["vertices"], data["tets"], data["rotations"]
    mesh = TetMesh.from_arrays(vertices, tets)
    if rotations.shape != (len(vertices), 3, 3):
        raise ValueError(f"rotations have shape {rotations.shape}, expected ({len(vertices)}, 3, 3)")
    return mesh, rotations[mesh.vertex_map]


def write_hex_mesh(path, vertices, hexes, min_scaled_jacobian=None, *, cell_flags=None):
    """Write hexes (k, 8) in VTK order with meshio, atomically; the format follows the suffix.

    min_scaled_jacobian : (k,) per-hex minimum SJ, written as cell data ``scaled_jacobian_min``
    with the flag ``inverted`` (SJ <= 0) beside it; cell_flags : dict name -> (k,) bool, more
    flags of bad cells (e.g. the mesher's ``HexMeshResult.cell_flags``), written as 0/1 cell data.
    """
    import meshio

    hexes = np.asarray(hexes, np.int64).reshape(-1, 8)
    flags = {}
    if min_scaled_jacobian is not None:
        sj = np.asarray(min_scaled_jacobian, float).reshape(-1)
        flags["scaled_jacobian_min"] = sj
        flags["inverted"] = (sj <= 0).astype(np.int8)
    for name, flag in (cell_flags or {}).items():
        flag = np.asarray(flag).reshape(-1)
        if len(flag) != len(hexes):
            raise ValueError(f"cell flag {name!r} has {len(flag)} values for {len(hexes)} hexes")
        flags[name] = flag.astype(np.int8)
    file_format = HEX_MESH_FORMATS.get(os.path.splitext(str(path))[1].lower())
    if file_format is None:
        raise ValueError(f"{path}: a hex mesh file must end in one of {', '.join(HEX_MESH_SUFFIXES)}")
    cell_data = {k: [v] for k, v in flags.items()}
    if file_format == "medit":  # one integer reference per cell: the inverted flag, when there is one
        cell_data = {"medit:ref": [flags["inverted"]]} if "inverted" in flags else {}
    elif file_format == "abaqus":  # meshio's Abaqus writer has no cell data
        cell_data = {}
    mesh = meshio.Mesh(np.asarray(vertices, float), [("hexahedron", hexes)], cell_data=cell_data)
    with atomic_path(path) as tmp:
        mesh.write(tmp, file_format=file_format)
