"""Reading, writing and generating tetrahedral meshes.

Supported inputs for :func:`load_mesh`:

* Medit ``.mesh`` (ASCII; 1-based indices; sections ``Vertices`` and ``Tetrahedra`` are read, any
  other section such as ``Triangles`` or ``Edges`` is skipped; ``#`` comments and blank lines allowed).
* TetGen ``.node`` + ``.ele`` (pass either file or their common stem; index base 0 or 1 is read from
  the first index in the ``.node`` file).
* ``.vtk``, ``.vtu``, ``.msh`` through meshio (``tetra`` cells; a file holding only surface
  triangles is tetrahedralized like a surface).
* Surfaces ``.obj``, ``.stl``, ``.ply``, ``.off`` through meshio (polygons are fan-triangulated),
  tetrahedralized with fTetWild (pytetwild).
"""

import contextlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from ._validation import as_float_array
from .tetmesh import ZERO_VOLUME_RTOL, TetMesh

__all__ = ["load_mesh", "tetrahedralize", "save_medit", "read_medit", "read_tetgen", "read_meshio"]

MESHIO_VOLUME_SUFFIXES = (".vtk", ".vtu", ".msh")
SURFACE_SUFFIXES = (".obj", ".stl", ".ply", ".off")
# Results of open surfaces thinner than this fraction of the bbox diagonal are rejected as sheets.
OPEN_SHEET_THICKNESS_FAC = 0.05
SUPPORTED = (".mesh", ".node", ".ele") + MESHIO_VOLUME_SUFFIXES + SURFACE_SUFFIXES

# A keyword is a token starting with a letter (digits inside numbers such as 1e-5 do not qualify).
_KEYWORD = re.compile(r"(?<![\w.+\-])[A-Za-z]\w*")
_COMMENT = re.compile(r"#[^\n]*")


def load_mesh(path, edge_length_fac=0.05, optimize=True):
    """Load a tetrahedral mesh (or tetrahedralize a surface) from ``path`` into a TetMesh.

    ``edge_length_fac`` (target edge length / bounding-box diagonal) and ``optimize`` are only used
    for surface inputs. Raises ValueError for a missing file, an unknown extension or a malformed file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".node", ".ele") or (suffix == "" and path.with_suffix(".node").exists()):
        vertices, tets = read_tetgen(path)
        return TetMesh.from_arrays(vertices, tets)
    if not path.exists():
        raise ValueError(f"mesh file not found: {path}")
    if not path.is_file():
        raise ValueError(f"not a file: {path}")
    if suffix == ".mesh":
        vertices, tets = read_medit(path)
        return TetMesh.from_arrays(vertices, tets)
    if suffix in MESHIO_VOLUME_SUFFIXES or suffix in SURFACE_SUFFIXES:
        vertices, tets, triangles = read_meshio(path)
        if len(tets):
            return TetMesh.from_arrays(vertices, tets)
        if len(triangles):
            return tetrahedralize(vertices, triangles, edge_length_fac=edge_length_fac, optimize=optimize)
        raise ValueError(f"{path} contains neither tetrahedra nor surface polygons")
    raise ValueError(
        f"unsupported mesh format {suffix or '(no extension)'!r} for {path}; supported: {', '.join(SUPPORTED)}"
    )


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
    if np.any(tets != np.round(tets)):
        raise ValueError(f"{path}: non-integer vertex index in Tetrahedra")
    return vertices, tets.astype(np.int64) - 1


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
    """Write ``mesh`` (TetMesh) as ASCII Medit: Vertices, boundary Triangles, Tetrahedra (1-based, ref 0)."""
    path = Path(path)
    with open(path, "w") as f:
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
    """Parse a TetGen .node/.ele pair (``path`` is either file or the stem) -> (vertices, tets 0-based)."""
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


# ------------------------------------------------------------------------------------------ fTetWild
@contextlib.contextmanager
def _scratch_working_directory():
    """Run inside a temporary working directory: fTetWild writes ``__tracked_surface.stl`` to the
    current directory, which must not litter the user's folder (or a Blender project's)."""
    previous = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="framefield-tetwild-") as scratch:
        os.chdir(scratch)
        try:
            yield
        finally:
            os.chdir(previous)


def tetrahedralize(vertices, triangles, edge_length_fac=0.05, optimize=True):
    """Tetrahedralize the volume enclosed by a triangle surface with fTetWild (pytetwild).

    Parameters
    ----------
    vertices : (n, 3) float
    triangles : (k, 3) int, 0-based
    edge_length_fac : float
        Target edge length as a fraction of the bounding-box diagonal.
    optimize : bool
        Run fTetWild's quality optimization (slower, better tets).

    Raises ValueError for empty input, bad indices, a flat surface, a result with no tets, or an
    open surface whose result is only a thin sheet (mean thickness below max(edge_length_fac, 0.05)
    times the bounding-box diagonal: it encloses no volume). Open surfaces that do bound a region
    (a closed shape with holes) are accepted, as fTetWild fills them by winding number; bowl-like
    surfaces are ambiguous and may go either way.
    """
    import pytetwild

    vertices = as_float_array(vertices, "surface vertices", (3,), allow_single=False)
    triangles = np.asarray(triangles)
    if vertices.ndim != 2 or len(vertices) == 0:
        raise ValueError("surface has no vertices")
    if triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) == 0:
        raise ValueError(f"surface triangles must have shape (k, 3) with k > 0, got {triangles.shape}")
    if triangles.dtype.kind not in "iu":
        raise ValueError(f"surface triangles must be integer indices, got dtype {triangles.dtype}")
    bad = (triangles < 0) | (triangles >= len(vertices))
    if np.any(bad):
        raise ValueError(f"surface triangles contain {int(np.count_nonzero(bad))} indices outside [0, {len(vertices)})")
    edge_length_fac = float(edge_length_fac)
    if not 0.0 < edge_length_fac <= 1.0:
        raise ValueError(f"edge_length_fac must be in (0, 1], got {edge_length_fac}")

    used = vertices[np.unique(triangles)]
    centered = used - used.mean(0)
    singular = np.linalg.svd(centered, compute_uv=False)
    if singular[0] == 0 or singular[-1] <= 1e-9 * singular[0]:
        raise ValueError("surface is flat (all vertices coplanar or collinear): it encloses no volume")

    # The binding only accepts writeable C-contiguous arrays (TetMesh arrays are read-only).
    with _scratch_working_directory():
        out_vertices, out_tets = pytetwild.tetrahedralize(
            np.array(vertices, dtype=np.float64, order="C"),
            np.array(triangles, dtype=np.int32, order="C"),
            edge_length_fac=edge_length_fac,
            optimize=optimize,
            quiet=True,
        )
    out_vertices = np.asarray(out_vertices, dtype=np.float64)
    out_tets = np.asarray(out_tets, dtype=np.int64)
    if len(out_tets) == 0:
        raise ValueError("tetrahedralization produced no tets: the surface encloses no volume (open or flat?)")
    # fTetWild works in exact rationals and may round a sliver to zero volume; such tets carry no
    # volume and would only break the FE operators, so they are dropped.
    p = out_vertices[out_tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0
    diag = np.linalg.norm(out_vertices.max(0) - out_vertices.min(0))
    keep = np.abs(vol) > ZERO_VOLUME_RTOL * diag ** 3
    if not np.any(keep):
        raise ValueError("tetrahedralization produced only zero-volume tets: the surface encloses no volume")
    mesh = TetMesh.from_arrays(out_vertices, out_tets[keep])
    if _is_open(triangles, len(vertices)):
        # fTetWild thickens an open sheet into a slab (measured ~2.6% of the bbox diagonal thick,
        # whatever the edge length); a closed shape with holes (winding number still ~1 inside)
        # gives a result far thicker. Mean thickness: 3 V / A (= 1.5 t for a slab of thickness t).
        area = float(np.linalg.norm(mesh.boundary_area_normals, axis=1).sum())
        mean_thickness = 3.0 * mesh.total_volume / area
        diag = float(np.linalg.norm(used.max(0) - used.min(0)))
        limit = max(edge_length_fac, OPEN_SHEET_THICKNESS_FAC) * diag
        if mean_thickness < limit:
            raise ValueError(
                "surface is open and encloses no volume: its tetrahedralization is only a sheet "
                f"(mean thickness {mean_thickness:.3g} < {limit:.3g}); close the surface's holes"
            )
    return mesh


def _is_open(triangles, n_vertices):
    """True if some undirected edge is used by exactly one triangle."""
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1).astype(np.int64)
    _, counts = np.unique(edges[:, 0] * n_vertices + edges[:, 1], return_counts=True)
    return bool(np.any(counts == 1))
