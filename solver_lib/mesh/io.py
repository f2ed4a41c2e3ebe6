"""Reading, writing and generating tetrahedral meshes.

Supported inputs for :func:`load_mesh`:

* Medit ``.mesh`` (ASCII; 1-based indices; sections ``Vertices`` and ``Tetrahedra`` are read, any
  other section such as ``Triangles`` or ``Edges`` is skipped; ``#`` comments and blank lines allowed).
* TetGen ``.node`` + ``.ele`` (pass either file or their common stem; index base 0 or 1 is read from
  the first index in the ``.node`` file).
* ``.vtk``, ``.vtu``, ``.msh`` through meshio (``tetra`` cells; a file holding only surface
  triangles is tetrahedralized like a surface).
* Surfaces ``.obj``, ``.stl``, ``.ply``, ``.off`` through meshio (polygons are fan-triangulated),
  tetrahedralized with fTetWild (pytetwild) by :func:`tetrahedralize`: normalized to a unit box,
  budgeted (:func:`estimate_tet_count`), run in a child process, checked against the surface.

Non-fatal findings (holes filled, vertices welded, sliver tets) are :class:`MeshWarning` warnings.
"""

import re
import warnings
from pathlib import Path

import numpy as np

from .. import options
from ..core.validation import MeshWarning, as_float_array
from .tetmesh import TetMesh, flat_tets

__all__ = ["load_mesh", "read_input", "tetrahedralize", "save_medit", "read_medit", "read_tetgen",
           "read_meshio", "MeshWarning", "weld_vertices", "surface_topology", "enclosed_volume",
           "estimate_tet_count", "estimate_memory_bytes", "envelope_for", "tet_mesh", "DEFAULT_MAX_TETS"]

MESHIO_VOLUME_SUFFIXES = (".vtk", ".vtu", ".msh")
SURFACE_SUFFIXES = (".obj", ".stl", ".ply", ".off")
# Results of open surfaces thinner than this fraction of the bbox diagonal are rejected as sheets.
OPEN_SHEET_THICKNESS_FAC = 0.05
SUPPORTED = (".mesh", ".node", ".ele") + MESHIO_VOLUME_SUFFIXES + SURFACE_SUFFIXES

#: Refuse to tetrahedralize when the estimated tet count exceeds this (``max_tets``).
DEFAULT_MAX_TETS = options.DEFAULT_MAX_TETS
#: fTetWild's tet count ~ a V / (regular tet volume) + b A / (equilateral triangle area) at the
#: target edge: least-squares fit over 5 shapes and tet sizes 0.05-0.015 (README).
TET_COUNT_PER_VOLUME = 1.04
TET_COUNT_PER_AREA = 0.375
#: Peak memory model of fTetWild plus the solver (calibrated, README).
MEMORY_BASE_BYTES = 100 * 2 ** 20
MEMORY_BYTES_PER_TET = 5000
#: fTetWild's envelope as a fraction of the target edge length, and its bounds (README).
ENVELOPE_PER_EDGE = 0.1
MIN_ENVELOPE = 1e-4
MAX_ENVELOPE = 5e-3
#: A closed surface's tetrahedralization may differ in volume by this fraction plus the envelope.
VOLUME_RTOL = 0.02
#: Vertices closer than this fraction of the bbox diagonal are the same vertex.
WELD_TOL_FAC = 1e-9
#: Sample points times triangles for the winding-number volume of open surfaces.
WINDING_SAMPLE_WORK = 2e7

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


def load_mesh(path, *, tet_size=0.05, optimize=True, max_tets=DEFAULT_MAX_TETS, epsilon=None,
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


def tet_mesh(vertices, tets, *, weld=True):
    """:meth:`TetMesh.from_arrays` after merging coincident vertices (a :class:`MeshWarning` says so).

    An unwelded ("cracked") mesh has every face on the boundary, so every vertex would be held
    to a boundary normal. Tets that welding collapses (a repeated vertex) are dropped, with a warning.
    """
    vertices = as_float_array(vertices, "vertices", (3,), allow_single=False)
    if weld and vertices.ndim == 2:
        tets = np.asarray(tets)
        if tets.ndim == 2 and tets.shape[1] == 4 and len(tets) and tets.dtype.kind in "iu" \
                and tets.min() >= 0 and tets.max() < len(vertices):
            vertices, tets, n_merged = weld_vertices(vertices, tets)
            if n_merged:
                s = np.sort(tets, axis=1)
                collapsed = np.any(s[:, 1:] == s[:, :-1], axis=1)
                dropped = int(np.count_nonzero(collapsed))
                tets = tets[~collapsed]
                warnings.warn(
                    f"welded {n_merged} coincident vertices (closer than {WELD_TOL_FAC:g} of the "
                    "bounding-box diagonal) so that tets sharing them are connected"
                    + (f"; dropped {dropped} tets that collapsed" if dropped else ""),
                    MeshWarning, stacklevel=2)
    return TetMesh.from_arrays(vertices, tets)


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


# ------------------------------------------------------------------------------------------ welding
def weld_vertices(vertices, cells, *, tol_fac=WELD_TOL_FAC):
    """Merge vertices used by ``cells`` closer than ``tol_fac`` times their bounding-box diagonal.

    Parameters
    ----------
    vertices : (n, 3) float
    cells : (m, k) int, 0-based (triangles or tets)
    tol_fac : float

    Returns
    -------
    vertices : (n', 3) float64, the first vertex of every group kept
    cells : (m, k) int64, renumbered (cells may now repeat a vertex)
    n_merged : int, number of input vertices merged into another
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64)
    if len(vertices) < 2:
        return vertices, cells, 0
    used = np.unique(cells)  # unreferenced vertices are neither merged nor counted
    points = vertices[used]
    diag = float(np.linalg.norm(points.max(0) - points.min(0))) if len(points) else 0.0
    pairs = used[cKDTree(points).query_pairs(tol_fac * diag, output_type="ndarray")] if len(points) > 1 else []
    if len(pairs) == 0:
        return vertices, cells, 0
    n = len(vertices)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_groups, labels = connected_components(graph, directed=False)
    first = np.full(n_groups, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    order = np.argsort(first)  # groups numbered by their first vertex keep the input order
    rank = np.empty(n_groups, dtype=np.int64)
    rank[order] = np.arange(n_groups)
    return vertices[first[order]], rank[labels][cells], n - n_groups


# ------------------------------------------------------------------------------------------ surfaces
def surface_topology(triangles, n_vertices):
    """Counts that say whether a triangle surface bounds a volume on its own.

    Returns a dict: ``boundary_edges`` (edges on one triangle), ``nonmanifold_edges`` (on more
    than two), ``shells`` (connected components of triangles sharing a vertex).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    triangles = np.asarray(triangles, dtype=np.int64)
    edges = np.sort(triangles[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges[:, 0] * n_vertices + edges[:, 1], return_counts=True)
    k = len(triangles)
    tri = np.repeat(np.arange(k), 3)
    incidence = coo_matrix((np.ones(3 * k), (tri, triangles.reshape(-1))), shape=(k, n_vertices)).tocsr()
    n_shells, _ = connected_components(incidence @ incidence.T, directed=False)
    return {"boundary_edges": int(np.count_nonzero(counts == 1)),
            "nonmanifold_edges": int(np.count_nonzero(counts > 2)), "shells": int(n_shells)}


def _divergence_volume(vertices, triangles):
    p = vertices[triangles]
    c = p.reshape(-1, 3).mean(0)  # about the centroid: no cancellation far from the origin
    p = p - c
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _winding_number_volume(vertices, triangles, max_work=WINDING_SAMPLE_WORK):
    """Volume where the generalized winding number exceeds 1/2, sampled on a grid in the bbox."""
    lo, hi = vertices.min(0), vertices.max(0)
    per_axis = int(np.clip(round((max_work / len(triangles)) ** (1 / 3)), 6, 24))
    axes = [lo[d] + (np.arange(per_axis) + 0.5) / per_axis * (hi[d] - lo[d]) for d in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    tri = vertices[triangles]
    winding = np.zeros(len(points))
    chunk = max(1, int(4e6 // len(triangles)))
    for start in range(0, len(points), chunk):
        a, b, c = (tri[None, :, j] - points[start:start + chunk, None] for j in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("pti,pti->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pti,pti->pt", a, b) * lc + np.einsum("pti,pti->pt", b, c) * la
               + np.einsum("pti,pti->pt", c, a) * lb)
        winding[start:start + chunk] = np.arctan2(det, den).sum(1) / (2 * np.pi)
    return float(np.count_nonzero(np.abs(winding) > 0.5) / len(points) * np.prod(hi - lo))


def enclosed_volume(vertices, triangles):
    """Volume enclosed by a triangle surface, as fTetWild fills it.

    A closed single-shell manifold surface gives its exact divergence-theorem volume; an open,
    non-manifold or multi-shell one the generalized-winding-number volume sampled on a grid
    (a few percent accurate).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    return _enclosed_volume(vertices, triangles, _is_closed(surface_topology(triangles, len(vertices))))


def _is_closed(topo):
    return topo["boundary_edges"] == 0 and topo["nonmanifold_edges"] == 0 and topo["shells"] == 1


def _enclosed_volume(vertices, triangles, closed):
    return abs(_divergence_volume(vertices, triangles)) if closed else _winding_number_volume(vertices, triangles)


def estimate_tet_count(vertices, triangles, *, tet_size):
    """Estimated number of tets fTetWild makes from a surface at a target edge length.

    A fit in the enclosed volume (:func:`enclosed_volume`) over the volume of a regular tet whose
    edge is ``tet_size`` times the bounding-box diagonal, plus the surface area over an
    equilateral triangle's. fTetWild made 0.75 to 1.9 times this on the measured shapes (README);
    it refines in steps, and more around thin features.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    diag = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    if diag == 0.0:
        return 0
    unit = (vertices - vertices.min(0)) / diag
    return _tet_count(enclosed_volume(unit, triangles), _surface_area(unit, triangles), float(tet_size))


def _surface_area(vertices, triangles):
    p = vertices[triangles]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def _tet_count(volume, area, edge):
    regular_tet = edge ** 3 / (6.0 * np.sqrt(2.0))
    triangle = np.sqrt(3.0) / 4.0 * edge ** 2
    return int(np.ceil(TET_COUNT_PER_VOLUME * volume / regular_tet + TET_COUNT_PER_AREA * area / triangle))


def estimate_memory_bytes(n_tets):
    """Estimated peak resident memory of solving on ``n_tets`` tets (fTetWild's own peak is lower).

    Linear fit to the CLI's peak with the direct solver on balls of 3.6k to 83k tets (README).
    """
    return int(MEMORY_BASE_BYTES + MEMORY_BYTES_PER_TET * int(n_tets))


# ------------------------------------------------------------------------------------------ fTetWild
def envelope_for(tet_size):
    """fTetWild's envelope (fraction of the bbox diagonal) for a target edge length fraction."""
    return float(np.clip(ENVELOPE_PER_EDGE * tet_size, MIN_ENVELOPE, MAX_ENVELOPE))


def tetrahedralize(vertices, triangles, *, tet_size=0.05, max_tets=DEFAULT_MAX_TETS,
                   optimize=True, epsilon=None, weld=True):
    """Tetrahedralize the volume enclosed by a triangle surface with fTetWild (pytetwild).

    The surface is centred and scaled to a unit box for fTetWild and the result mapped back, so
    any finite scale and offset give the same mesh up to similarity.

    Parameters
    ----------
    vertices : (n, 3) float
    triangles : (k, 3) int, 0-based
    tet_size : float
        Target edge length as a fraction of the bounding-box diagonal.
    max_tets : int or None
        Refuse (ValueError, before fTetWild allocates anything) when :func:`estimate_tet_count`
        exceeds it; None for no limit.
    optimize : bool
        Run fTetWild's quality optimization (slower, better tets).
    epsilon : float or None
        fTetWild's envelope: the result's boundary stays within ``epsilon`` times the bbox
        diagonal of the input surface. Default :func:`envelope_for` ``(tet_size)``.
    weld : bool
        Merge coincident vertices first (with a :class:`MeshWarning`).

    Returns
    -------
    TetMesh

    Open, non-manifold or multi-shell surfaces are filled by fTetWild's winding number, with a
    :class:`MeshWarning`; a result that is only a thin sheet (mean thickness below
    max(tet_size, 0.05) times the diagonal) is refused. Raises ValueError for empty input,
    bad indices, a flat surface, a result with no tets or that disagrees with the input's volume
    or bounding box, and when fTetWild crashes; MemoryError when it runs out of memory.
    """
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
    tet_size = float(tet_size)
    if not 0.0 < tet_size <= 1.0:
        raise ValueError(f"tet_size must be in (0, 1], got {tet_size}")
    if max_tets is not None and int(max_tets) < 1:
        raise ValueError(f"max_tets must be at least 1, got {max_tets}")
    epsilon = envelope_for(tet_size) if epsilon is None else float(epsilon)
    if not 0.0 < epsilon < 0.5:
        raise ValueError(f"epsilon (fTetWild's envelope) must be in (0, 0.5), got {epsilon}")

    # Unit box: fTetWild's absolute tolerances break at very small or very offset coordinates.
    used = np.unique(triangles)
    lo, hi = vertices[used].min(0), vertices[used].max(0)
    center, extent = 0.5 * (lo + hi), float(np.max(hi - lo))
    if extent == 0.0:
        raise ValueError("surface is flat (all vertices coplanar or collinear): it encloses no volume")
    unit = (vertices - center) / extent
    triangles = triangles.astype(np.int64)
    if weld:
        unit, triangles, n_merged = weld_vertices(unit, triangles)
        if n_merged:
            warnings.warn(f"welded {n_merged} coincident surface vertices (closer than "
                          f"{WELD_TOL_FAC:g} of the bounding-box diagonal)", MeshWarning, stacklevel=2)
        collapsed = (triangles[:, 0] == triangles[:, 1]) | (triangles[:, 1] == triangles[:, 2]) | (triangles[:, 2] == triangles[:, 0])
        triangles = triangles[~collapsed]
    used = np.unique(triangles)
    centered = unit[used] - unit[used].mean(0)
    singular = np.linalg.svd(centered, compute_uv=False)
    if singular[0] == 0 or singular[-1] <= 1e-9 * singular[0]:
        raise ValueError("surface is flat (all vertices coplanar or collinear): it encloses no volume")
    diag = float(np.linalg.norm(unit[used].max(0) - unit[used].min(0)))

    topo = surface_topology(triangles, len(unit))
    closed = _is_closed(topo)
    if not closed:
        warnings.warn(_open_surface_message(topo), MeshWarning, stacklevel=2)
    volume_in = _enclosed_volume(unit, triangles, closed)
    estimate = _tet_count(volume_in, _surface_area(unit, triangles), tet_size * diag)
    if max_tets is not None and estimate > int(max_tets):
        raise ValueError(
            f"tet size {tet_size:g} of the diagonal would make about {estimate:,} tets "
            f"(about {estimate_memory_bytes(estimate) / 2 ** 30:.1f} GiB), above the limit of "
            f"{int(max_tets):,}: choose a larger tet size, or raise the limit (--max-tets)")

    out_vertices, out_tets = _run_tetwild(unit, triangles, tet_size=tet_size, epsilon=epsilon,
                                          optimize=optimize, estimate=estimate)
    if len(out_tets) == 0:
        raise ValueError("tetrahedralization produced no tets: the surface encloses no volume (open or flat?)")
    # fTetWild works in exact rationals and may round a sliver to zero volume; such tets carry no
    # volume and would only break the FE operators, so they are dropped.
    keep = ~flat_tets(out_vertices, out_tets)
    if not np.any(keep):
        raise ValueError("tetrahedralization produced only zero-volume tets: the surface encloses no volume")
    out_tets = out_tets[keep]
    unit_mesh = TetMesh.from_arrays(out_vertices, out_tets)
    if not closed:
        # fTetWild thickens an open sheet into a slab (measured ~2.6% of the bbox diagonal thick,
        # whatever the edge length); a closed shape with holes (winding number still ~1 inside)
        # gives a result far thicker. Mean thickness: 3 V / A (= 1.5 t for a slab of thickness t).
        area = float(np.linalg.norm(unit_mesh.boundary_area_normals, axis=1).sum())
        mean_thickness = 3.0 * unit_mesh.total_volume / area
        limit = max(tet_size, OPEN_SHEET_THICKNESS_FAC) * diag
        if mean_thickness < limit:
            raise ValueError(
                "surface is open and encloses no volume: its tetrahedralization is only a sheet "
                f"(mean thickness {mean_thickness * extent:.3g} < {limit * extent:.3g}); close the surface's holes")
    _check_against_surface(unit_mesh, unit[used], volume_in, closed, epsilon * diag, extent, tet_size)
    return unit_mesh.similar(extent, -center / extent)


def _open_surface_message(topo):
    parts = []
    if topo["boundary_edges"]:
        parts.append(f"open ({topo['boundary_edges']} boundary edges)")
    if topo["nonmanifold_edges"]:
        parts.append(f"non-manifold ({topo['nonmanifold_edges']} edges on more than two triangles)")
    if topo["shells"] > 1:
        parts.append(f"made of {topo['shells']} separate shells")
    effects = []
    if topo["boundary_edges"] or topo["nonmanifold_edges"]:
        effects.append("closes its holes")
    if topo["shells"] > 1:
        effects.append("merges overlapping shells")
    return ("surface is " + " and ".join(parts) + ": it is filled by fTetWild's winding number, "
            "so the result " + " and ".join(effects))


def _check_against_surface(mesh, surface_points, volume_in, closed, envelope, extent, tet_size):
    """Refuse a tetrahedralization whose bbox (or, for closed surfaces, volume) strays from the input."""
    lo, hi = surface_points.min(0), surface_points.max(0)
    out_lo, out_hi = mesh.vertices.min(0), mesh.vertices.max(0)
    # fTetWild thickens the sheets of an open surface by a few percent of the diagonal, and fills
    # holes to within about a tet
    open_slack = max(tet_size, OPEN_SHEET_THICKNESS_FAC) * float(np.linalg.norm(hi - lo))
    slack = 2.0 * envelope + 1e-9 + (0.0 if closed else open_slack)
    grew = max(float(np.max(lo - out_lo)), float(np.max(out_hi - hi)))
    shrank = max(float(np.max(out_lo - lo)), float(np.max(hi - out_hi)))
    if grew > slack or (closed and shrank > slack):
        raise ValueError(
            f"tetrahedralization does not match the surface: its bounding box is off by up to "
            f"{max(grew, shrank) * extent:.3g} (allowed {slack * extent:.3g}); try a smaller tet size "
            "or a tighter envelope")
    if closed:
        area = float(np.linalg.norm(mesh.boundary_area_normals, axis=1).sum())
        allowed = VOLUME_RTOL * volume_in + 2.0 * envelope * area
        if abs(mesh.total_volume - volume_in) > allowed:
            raise ValueError(
                f"tetrahedralization does not match the surface: volume {mesh.total_volume * extent ** 3:.4g} "
                f"against the surface's {volume_in * extent ** 3:.4g} ({(mesh.total_volume / volume_in - 1) * 100:+.1f}%); "
                "try a smaller tet size or a tighter envelope")


def _run_tetwild(unit_vertices, triangles, *, tet_size, epsilon, optimize, estimate):
    from ._tetwild_process import run_tetwild

    try:
        return run_tetwild(unit_vertices, triangles, edge_length_fac=tet_size, epsilon=epsilon,
                           optimize=optimize)
    except MemoryError:
        raise MemoryError(
            f"fTetWild ran out of memory tetrahedralizing {len(triangles):,} triangles at tet size "
            f"{tet_size:g} (about {estimate:,} tets): choose a larger tet size") from None
    except ValueError as exc:
        raise ValueError(f"{exc} on a surface of {len(triangles):,} triangles at tet size "
                         f"{tet_size:g}; try another tet size, or repair the surface") from None
