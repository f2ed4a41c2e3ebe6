"""Mesh files: reading tet meshes and surfaces, writing Medit, and :func:`load_mesh`.

Supported inputs for :func:`load_mesh`:

* Medit ``.mesh`` (ASCII; 1-based indices; sections ``Vertices`` and ``Tetrahedra`` are read, any
  other section such as ``Triangles`` or ``Edges`` is skipped; ``#`` comments and blank lines allowed).
* TetGen ``.node`` + ``.ele`` (pass either file or their common stem; index base 0 or 1 is read from
  the first index in the ``.node`` file).
* ``.vtk``, ``.vtu``, ``.msh`` through meshio (``tetra`` cells; a file holding only surface
  triangles is tetrahedralized like a surface).
* Surfaces ``.obj``, ``.stl``, ``.ply``, ``.off`` through meshio (polygons are fan-triangulated),
  tetrahedralized with fTetWild by :func:`tetrahedralize.tetrahedralize`.

Tet meshes are welded (:func:`weld.tet_mesh`) before they become a :class:`TetMesh`.
"""

import re
from pathlib import Path

import numpy as np

from .. import options
from .tetrahedralize import DEFAULT_MAX_TETS, tetrahedralize
from .weld import tet_mesh

__all__ = ["load_mesh", "read_input", "save_medit", "read_medit", "read_tetgen", "read_meshio", "SUPPORTED"]

MESHIO_VOLUME_SUFFIXES = (".vtk", ".vtu", ".msh")
SURFACE_SUFFIXES = (".obj", ".stl", ".ply", ".off")
SUPPORTED = (".mesh", ".node", ".ele") + MESHIO_VOLUME_SUFFIXES + SURFACE_SUFFIXES

# A keyword is a token starting with a letter (digits inside numbers such as 1e-5 do not qualify).
# nor do the float spellings nan / inf / infinity, which are values to report, not section names.
_KEYWORD = re.compile(r"(?<![\w.+\-])(?!(?:nan|inf|infinity)(?![\w.]))[A-Za-z]\w*", re.IGNORECASE)
_COMMENT = re.compile(r"#[^\n]*")


def read_input(path):
    """Read a mesh file without building anything: ``(vertices (n, 3), cells, kind)``.

    ``kind`` is ``"tets"`` (cells (m, 4), 0-based) or ``"surface"`` (cells (k, 3) triangles).
    Raises ValueError for a missing file, an unknown extension or a malformed file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".node", ".ele") or (suffix == "" and path.with_suffix(".node").exists()):
        vertices, tets = read_tetgen(path)
        return vertices, tets, "tets"
    if not path.exists():
        raise ValueError(f"mesh file not found: {path}")
    if not path.is_file():
        raise ValueError(f"not a file: {path}")
    if suffix == ".mesh":
        vertices, tets = read_medit(path)
        return vertices, tets, "tets"
    if suffix in MESHIO_VOLUME_SUFFIXES or suffix in SURFACE_SUFFIXES:
        vertices, tets, triangles = read_meshio(path)
        if len(tets):
            return vertices, tets, "tets"
        if len(triangles):
            return vertices, triangles, "surface"
        raise ValueError(f"{path} contains neither tetrahedra nor surface polygons")
    raise ValueError(
        f"unsupported mesh format {suffix or '(no extension)'!r} for {path}; supported: {', '.join(SUPPORTED)}"
    )


def load_mesh(path, *, tet_size=options.DEFAULT_TET_SIZE, optimize=True, max_tets=DEFAULT_MAX_TETS, epsilon=None,
              weld=True):
    """Load a tetrahedral mesh (or tetrahedralize a surface) from ``path`` into a TetMesh.

    Tet meshes go through :func:`tet_mesh` (coincident vertices welded); surfaces through
    :func:`tetrahedralize` with ``tet_size``, ``optimize``, ``max_tets`` and ``epsilon``.
    Raises ValueError for a missing file, an unknown extension or a malformed file.
    """
    vertices, cells, kind = read_input(path)
    if kind == "surface":
        return tetrahedralize(vertices, cells, tet_size=tet_size, optimize=optimize,
                              max_tets=max_tets, epsilon=epsilon, weld=weld)
    return tet_mesh(vertices, cells, weld=weld)


# ------------------------------------------------------------------------------------------ Medit
def _numbers(text, what, path):
    try:
        return np.array(text.split(), dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{path}: non-numeric entry in {what} ({exc})") from None


def read_medit(path):
    """Parse an ASCII Medit .mesh file -> (vertices (n, 3) float64, tets (m, 4) int64, 0-based)."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc}") from None
    text = _COMMENT.sub("", text)
    matches = list(_KEYWORD.finditer(text))
    sections = {}
    for k, match in enumerate(matches):
        end = matches[k + 1].start() if k + 1 < len(matches) else len(text)
        sections.setdefault(match.group(0).lower(), text[match.end():end])
    if "vertices" not in sections:
        raise ValueError(f"{path}: no Vertices section (is it a Medit .mesh file?)")
    if "tetrahedra" not in sections:
        raise ValueError(f"{path}: no Tetrahedra section (a surface-only Medit file is not supported)")
    dim = 3
    if "dimension" in sections:
        d = _numbers(sections["dimension"], "Dimension", path)
        if len(d) != 1 or d[0] != 3:
            raise ValueError(f"{path}: only Dimension 3 is supported, got {sections['dimension'].strip()!r}")
    vertices = _medit_block(sections["vertices"], dim + 1, "Vertices", path)[:, :dim]
    tets = _medit_block(sections["tetrahedra"], 5, "Tetrahedra", path)[:, :4]
    _check_finite_rows(vertices, "Vertices", "vertex", path)
    _check_finite_rows(tets, "Tetrahedra", "tetrahedron", path)
    if np.any(tets != np.round(tets)):
        raise ValueError(f"{path}: non-integer vertex index in Tetrahedra")
    return vertices, tets.astype(np.int64) - 1


def _check_finite_rows(rows, section, row_name, path):
    bad = ~np.all(np.isfinite(rows), axis=1)
    if np.any(bad):
        where = np.flatnonzero(bad)
        first = ", ".join(str(i + 1) for i in where[:5]) + (", ..." if len(where) > 5 else "")
        kinds = sorted({"NaN" if np.isnan(x) else "infinite" for x in rows[bad].reshape(-1) if not np.isfinite(x)})
        raise ValueError(f"{path}: {section} section has {' and '.join(kinds)} values in "
                         f"{len(where)} {row_name}{'s' if len(where) > 1 else ''} (number {first}, 1-based)")


def _medit_block(section, width, what, path):
    values = _numbers(section, what, path)
    if len(values) == 0:
        raise ValueError(f"{path}: {what} section has no count")
    count = values[0]
    if count != int(count) or count < 0:
        raise ValueError(f"{path}: bad {what} count {count}")
    count = int(count)
    if len(values) - 1 != count * width:
        raise ValueError(
            f"{path}: {what} section should hold {count} rows of {width} numbers, found {len(values) - 1} numbers"
        )
    return values[1:].reshape(count, width)


def save_medit(mesh, path):
    """Write ``mesh`` (TetMesh) as ASCII Medit: Vertices, boundary Triangles, Tetrahedra (1-based, ref 0).

    Written atomically: the file appears complete or not at all."""
    from ..core.atomic_files import atomic_open

    with atomic_open(Path(path), "w") as f:
        f.write("MeshVersionFormatted 1\nDimension 3\n")
        f.write(f"Vertices\n{mesh.n_vertices}\n")
        np.savetxt(f, np.column_stack([mesh.vertices, np.zeros(mesh.n_vertices)]), fmt="%.17g %.17g %.17g %d")
        bf = mesh.boundary_faces
        f.write(f"Triangles\n{len(bf)}\n")
        np.savetxt(f, np.column_stack([bf + 1, np.zeros(len(bf), dtype=np.int64)]), fmt="%d")
        f.write(f"Tetrahedra\n{mesh.n_tets}\n")
        np.savetxt(f, np.column_stack([mesh.tets + 1, np.zeros(mesh.n_tets, dtype=np.int64)]), fmt="%d")
        f.write("End\n")


# ------------------------------------------------------------------------------------------ TetGen
def read_tetgen(path):
    """Parse a TetGen .node/.ele pair (``path`` is either file or the stem).

    Returns ``(vertices (n, 3) float64, tets (m, 4) int64)``, 0-based.
    """
    path = Path(path)
    stem = path.with_suffix("") if path.suffix.lower() in (".node", ".ele") else path
    node_path, ele_path = stem.with_suffix(".node"), stem.with_suffix(".ele")
    for p in (node_path, ele_path):
        if not p.is_file():
            raise ValueError(f"TetGen file not found: {p} (need both .node and .ele)")

    node = _numbers(_COMMENT.sub("", node_path.read_text(errors="replace")), "node file", node_path)
    if len(node) < 4:
        raise ValueError(f"{node_path}: header must be '<#points> <dim> <#attributes> <#markers>'")
    n, dim, n_attr, n_marker = (int(x) for x in node[:4])
    if dim != 3:
        raise ValueError(f"{node_path}: dimension must be 3, got {dim}")
    width = 1 + dim + n_attr + (1 if n_marker else 0)
    if len(node) - 4 != n * width:
        raise ValueError(f"{node_path}: expected {n} rows of {width} numbers, found {len(node) - 4} numbers")
    rows = node[4:].reshape(n, width)
    node_ids = rows[:, 0].astype(np.int64)
    vertices = rows[:, 1:4]

    ele = _numbers(_COMMENT.sub("", ele_path.read_text(errors="replace")), "ele file", ele_path)
    if len(ele) < 3:
        raise ValueError(f"{ele_path}: header must be '<#tets> <nodes per tet> <#attributes>'")
    m, per_tet, n_region = (int(x) for x in ele[:3])
    if per_tet not in (4, 10):
        raise ValueError(f"{ele_path}: nodes per tetrahedron must be 4 or 10, got {per_tet}")
    width = 1 + per_tet + n_region
    if len(ele) - 3 != m * width:
        raise ValueError(f"{ele_path}: expected {m} rows of {width} numbers, found {len(ele) - 3} numbers")
    tet_ids = ele[3:].reshape(m, width)[:, 1:5].astype(np.int64)

    # Node ids are usually base + arange(n) (base 0 or 1); map through a sorted lookup in general.
    base = int(node_ids[0]) if n else 0
    if np.array_equal(node_ids, base + np.arange(n)):
        tets = tet_ids - base
    else:
        order = np.argsort(node_ids)
        pos = np.searchsorted(node_ids[order], tet_ids)
        pos = np.clip(pos, 0, n - 1)
        missing = node_ids[order][pos] != tet_ids
        if np.any(missing):
            raise ValueError(f"{ele_path}: {int(np.count_nonzero(missing))} tet corners reference unknown node ids")
        tets = order[pos]
    return vertices, tets


# ------------------------------------------------------------------------------------------ meshio
def read_meshio(path):
    """Read any meshio file -> (vertices (n, 3), tets (m, 4), triangles (k, 3)), 0-based.

    Tetra blocks (also ``tetra10``, first four nodes) are concatenated; surface triangles are
    collected from triangle/quad/polygon blocks (fan triangulation) for surface-only files.
    """
    import meshio

    path = Path(path)
    try:
        mesh = meshio.read(str(path))
    except Exception as exc:  # meshio raises assorted exception types for malformed files
        raise ValueError(f"cannot read {path} with meshio: {exc}") from None
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f"{path}: points must have shape (n, 3), got {points.shape}")
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(len(points))])
    tets, triangles = [], []
    for block in mesh.cells:
        data = np.asarray(block.data, dtype=np.int64)
        if block.type in ("tetra", "tetra10"):
            tets.append(data[:, :4])
        elif block.type in ("triangle", "quad") or block.type.startswith("polygon"):
            triangles.append(_fan_triangulate(data))
    tets = np.concatenate(tets) if tets else np.zeros((0, 4), dtype=np.int64)
    triangles = np.concatenate(triangles) if triangles else np.zeros((0, 3), dtype=np.int64)
    return points, tets, triangles


def _fan_triangulate(polygons):
    """(p, k) polygons -> (p * (k - 2), 3) triangles (v0, v_j, v_j+1)."""
    k = polygons.shape[1]
    if k < 3:
        return np.zeros((0, 3), dtype=np.int64)
    j = np.arange(1, k - 1)
    tris = np.stack([np.broadcast_to(polygons[:, :1], (len(polygons), k - 2)), polygons[:, j], polygons[:, j + 1]], -1)
    return tris.reshape(-1, 3)
