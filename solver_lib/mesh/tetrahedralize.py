"""Surface to tets: the volume a triangle surface encloses, tetrahedralized with fTetWild.

:func:`tetrahedralize` normalizes the surface to a unit box, refuses work above a tet budget
(:func:`estimate_tet_count`), runs fTetWild (pytetwild) in a child process
(:mod:`.tetwild_process`) and checks the result against the surface (bounding box, volume,
sheets made of open surfaces). Non-fatal findings are :class:`MeshWarning` warnings.
"""

import time
import warnings
from functools import cached_property

import numpy as np

from .. import options
from ..core.validation import MeshWarning, as_float_array
from .tetmesh import TetMesh, flat_tets
from .weld import WELD_TOL_FAC, weld_vertices

__all__ = ["DEFAULT_MAX_TETS", "tetrahedralize", "surface_topology", "enclosed_volume", "estimate_tet_count",
           "tet_count_above",
           "estimate_memory_bytes", "envelope_for"]

#: Refuse to tetrahedralize when the estimated tet count exceeds this (``max_tets``).
DEFAULT_MAX_TETS = options.DEFAULT_MAX_TETS
# Results of open surfaces thinner than this fraction of the bbox diagonal are rejected as sheets.
OPEN_SHEET_THICKNESS_FAC = 0.05
#: fTetWild's tet count ~ a V / (regular tet volume) + b A / (equilateral triangle area) at the
#: target edge: least-squares fit over 5 shapes and tet sizes 0.05-0.015 (docs/benchmarks.md, "Tet budget").
TET_COUNT_PER_VOLUME = 1.04
TET_COUNT_PER_AREA = 0.375
#: Peak memory model of fTetWild plus the solver (calibrated, docs/benchmarks.md, "Tet budget").
MEMORY_BASE_BYTES = 100 * 2 ** 20
MEMORY_BYTES_PER_TET = 5000
#: fTetWild's envelope as a fraction of the target edge length, and its bounds (docs/benchmarks.md, "Tetrahedralization").
ENVELOPE_PER_EDGE = 0.1
MIN_ENVELOPE = 1e-4
MAX_ENVELOPE = 5e-3
#: The input surface is simplified (:func:`.simplify.simplify_surface`) to within this fraction of
#: fTetWild's envelope before fTetWild sees it. fTetWild's own envelope test (stage 2) uses about
#: 0.55 of the envelope it is given (its log's ``eps``), so the two together stay inside it; the
#: tests measure the result's boundary against the input.
SIMPLIFY_SHARE = 0.4
#: fTetWild's quality optimization: passes until the largest tet energy (conformal AMIPS, 3 for a
#: regular tet) is below ``stop_energy``, at most ``max_opt_passes``. fTetWild's own defaults: a
#: larger stop energy gave coarser meshes (up to 28 % fewer tets, the smallest dihedral angle down
#: by 40-63 % on most surfaces) and a cap left worst tets of 1.4-3.1 deg (docs/benchmarks/surfaces.md).
TETWILD_STOP_ENERGY = 10.0
TETWILD_MAX_OPT_PASSES = 80
#: A closed surface's tetrahedralization may differ in volume by this fraction plus the envelope.
VOLUME_RTOL = 0.02
#: Sample points times triangles for the winding-number volume of open surfaces.
WINDING_SAMPLE_WORK = 2e7
# Points times triangles per chunk of the winding numbers: arrays of a few MB, cache-sized.
WINDING_CHUNK_ELEMENTS = 2 ** 17


def surface_topology(triangles, n_vertices):
    """Counts that say whether a triangle surface bounds a volume on its own.

    Parameters
    ----------
    triangles : (k, 3) int, 0-based
    n_vertices : int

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


def _winding_numbers(points, vertices, triangles):
    """Generalized winding numbers (m,) at points (m, 3) of the triangles (k, 3) over vertices (n, 3).

    Each triangle's solid angle by Van Oosterom and Strackee. Every term of its formula at a point
    q is expanded about the corners (e.g. (A - q).(B - q) = A.B - q.A - q.B + q.q, and the
    triple product A.(B x C) - q.(A x B + B x C + C x A)), so a chunk of points costs a few
    (points x 3) @ (3 x triangles) products and element-wise work on (points, triangles) arrays,
    in coordinates centred and scaled to the unit box (no cancellation from a far offset).
    """
    corners = vertices[triangles]
    lo, hi = corners.reshape(-1, 3).min(0), corners.reshape(-1, 3).max(0)
    center, scale = 0.5 * (lo + hi), max(float(np.max(hi - lo)), 1e-300)
    a, b, c = ((corners[:, j] - center) / scale for j in range(3))
    q_all = (np.asarray(points, dtype=np.float64) - center) / scale
    det0 = np.einsum("ij,ij->i", a, np.cross(b, c))
    normal = np.cross(a, b) + np.cross(b, c) + np.cross(c, a)
    aa, bb, cc = (np.einsum("ij,ij->i", x, x) for x in (a, b, c))
    ab, bc, ca = (np.einsum("ij,ij->i", x, y) for x, y in ((a, b), (b, c), (c, a)))
    corners_t = np.stack([a.T, b.T, c.T])  # (3 corners, 3, k)
    winding = np.empty(len(q_all))
    chunk = max(1, WINDING_CHUNK_ELEMENTS // len(triangles))
    for start in range(0, len(q_all), chunk):
        q = q_all[start:start + chunk]
        qq = np.einsum("ij,ij->i", q, q)[:, None]
        qa, qb, qc = q @ corners_t[0], q @ corners_t[1], q @ corners_t[2]
        la = np.sqrt(np.maximum(aa - 2.0 * qa + qq, 0.0))
        lb = np.sqrt(np.maximum(bb - 2.0 * qb + qq, 0.0))
        lc = np.sqrt(np.maximum(cc - 2.0 * qc + qq, 0.0))
        det = det0 - q @ normal.T
        den = la * lb * lc + (ab - qa - qb + qq) * lc + (bc - qb - qc + qq) * la + (ca - qc - qa + qq) * lb
        winding[start:start + chunk] = np.arctan2(det, den).sum(1) / (2 * np.pi)
    return winding


def _winding_number_volume(vertices, triangles, max_work=WINDING_SAMPLE_WORK):
    """Volume where the generalized winding number exceeds 1/2, sampled on a grid in the bbox of
    the triangles' vertices."""
    corners = vertices[triangles].reshape(-1, 3)
    lo, hi = corners.min(0), corners.max(0)
    per_axis = int(np.clip(round((max_work / len(triangles)) ** (1 / 3)), 6, 24))
    axes = [lo[d] + (np.arange(per_axis) + 0.5) / per_axis * (hi[d] - lo[d]) for d in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    winding = _winding_numbers(points, vertices, triangles)
    return float(np.count_nonzero(np.abs(winding) > 0.5) / len(points) * np.prod(hi - lo))


def enclosed_volume(vertices, triangles):
    """Volume (float) enclosed by a triangle surface (vertices (n, 3), triangles (k, 3) int), as
    fTetWild fills it.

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
    """Estimated number of tets (int) fTetWild makes from a surface at a target edge length.

    vertices (n, 3), triangles (k, 3) int; ``tet_size`` as for :func:`tetrahedralize`.

    A fit in the enclosed volume (:func:`enclosed_volume`) over the volume of a regular tet whose
    edge is ``tet_size`` times the bounding-box diagonal of the triangles' vertices, plus the
    surface area over an equilateral triangle's. It is only an estimate (docs/benchmarks.md gives
    its spread): fTetWild refines in steps, and more around thin features.
    """
    return _TetEstimate(vertices, triangles, tet_size).count()


def tet_count_above(vertices, triangles, *, tet_size, limit):
    """:func:`estimate_tet_count` (int) when it exceeds ``limit``, else None.

    An open surface's volume (winding numbers: 0.6 CPU s on Suzanne's 968 triangles) is at most
    the volume of its vertices' box, so it is computed only when that bound exceeds ``limit``.
    """
    return _TetEstimate(vertices, triangles, tet_size).above(limit)


class _TetEstimate:
    """The tet-count estimate of a surface at a target edge length (in the surface's units), its
    enclosed volume computed once and only when needed."""

    def __init__(self, vertices, triangles, tet_size, *, edge=None, closed=None):
        vertices = np.asarray(vertices, dtype=np.float64)
        self.vertices, self.triangles = vertices, np.asarray(triangles, dtype=np.int64)
        used = vertices[np.unique(self.triangles)]
        lo, hi = (used.min(0), used.max(0)) if len(used) else (np.zeros(3), np.zeros(3))
        self.edge = float(tet_size) * float(np.linalg.norm(hi - lo)) if edge is None else float(edge)
        self.box_volume = float(np.prod(hi - lo))
        self.closed = _is_closed(surface_topology(self.triangles, len(vertices))) if closed is None else closed
        self.area = _surface_area(vertices, self.triangles)

    @cached_property
    def volume(self):
        return _enclosed_volume(self.vertices, self.triangles, self.closed)

    def count(self):
        return 0 if self.edge == 0.0 else _tet_count(self.volume, self.area, self.edge)

    def above(self, limit):
        if self.edge == 0.0 or limit is None:
            return None
        if not self.closed and _tet_count(self.box_volume, self.area, self.edge) <= int(limit):
            return None
        n = self.count()
        return n if n > int(limit) else None


def _surface_area(vertices, triangles):
    p = vertices[triangles]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def _tet_count(volume, area, edge):
    regular_tet = edge ** 3 / (6.0 * np.sqrt(2.0))
    triangle = np.sqrt(3.0) / 4.0 * edge ** 2
    return int(np.ceil(TET_COUNT_PER_VOLUME * volume / regular_tet + TET_COUNT_PER_AREA * area / triangle))


def estimate_memory_bytes(n_tets):
    """Estimated peak resident memory of solving on ``n_tets`` tets (fTetWild's own peak is lower).

    A linear fit to the CLI's peak with the direct solver (docs/benchmarks.md, "Tet budget").
    """
    return int(MEMORY_BASE_BYTES + MEMORY_BYTES_PER_TET * int(n_tets))


def envelope_for(tet_size):
    """fTetWild's envelope (fraction of the bbox diagonal) for a target edge length fraction."""
    return float(np.clip(ENVELOPE_PER_EDGE * tet_size, MIN_ENVELOPE, MAX_ENVELOPE))


def tetrahedralize(vertices, triangles, *, tet_size=options.DEFAULT_TET_SIZE, max_tets=DEFAULT_MAX_TETS,
                   optimize=True, epsilon=None, weld=True, simplify=True, stop_energy=TETWILD_STOP_ENERGY,
                   max_opt_passes=TETWILD_MAX_OPT_PASSES, stats=None):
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
    stop_energy : float
        The optimization stops once every tet's conformal AMIPS energy is below this (above 3,
        a regular tet's); default :data:`TETWILD_STOP_ENERGY`.
    max_opt_passes : int
        At most this many optimization passes (at least 0); default :data:`TETWILD_MAX_OPT_PASSES`.
    epsilon : float or None
        fTetWild's envelope: the result's boundary stays within ``epsilon`` times the bbox
        diagonal of the input surface. Default :func:`envelope_for` ``(tet_size)``.
    weld : bool
        Merge coincident vertices first (with a :class:`MeshWarning`).
    simplify : bool
        Give fTetWild a simplified surface (:func:`.simplify.simplify_surface`): within
        :data:`SIMPLIFY_SHARE` of the envelope of the input, no edge longer than the target edge;
        fTetWild's own simplification is then skipped on closed surfaces. fTetWild's time follows
        its input, its tet mesh the target edge length.
    stats : dict or None
        Filled, when given, with ``input_triangles``, ``simplified_triangles``,
        ``tetwild_simplify`` (whether fTetWild's own simplification ran), ``simplify_seconds``
        (and ``simplify_cpu_seconds``) and ``tetwild_seconds``.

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
    stop_energy = float(stop_energy)
    if not 3.0 < stop_energy < np.inf:
        raise ValueError(f"stop_energy must be a finite number above 3 (a regular tet's energy), got {stop_energy}")
    if int(max_opt_passes) != max_opt_passes or max_opt_passes < 0:
        raise ValueError(f"max_opt_passes must be a whole number >= 0, got {max_opt_passes}")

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
    budget = _TetEstimate(unit, triangles, tet_size, edge=tet_size * diag, closed=closed)
    n_estimated = budget.above(max_tets)
    if n_estimated is not None:
        raise ValueError(
            f"tet size {tet_size:g} of the diagonal would make about {n_estimated:,} tets "
            f"(about {estimate_memory_bytes(n_estimated) / 2 ** 30:.1f} GiB), above the limit of "
            f"{int(max_tets):,}: choose a larger tet size, or raise the limit (--max-tets)")

    from . import tetwild_process

    # fTetWild's child process loads (its interpreter and pytetwild) while we simplify
    tetwild_process.prestart()
    try:
        tetwild_vertices, tetwild_triangles = unit, triangles
        t0, cpu0 = time.perf_counter(), time.process_time()
        if simplify:
            from .simplify import simplify_surface

            proper = np.all(triangles != np.roll(triangles, 1, axis=1), axis=1)  # weld=False may leave some
            simple = simplify_surface(unit, triangles[proper], tolerance=SIMPLIFY_SHARE * epsilon * diag,
                                      max_edge=tet_size * diag)
            tetwild_vertices, tetwild_triangles = simple.vertices, simple.triangles
        t1, cpu1 = time.perf_counter(), time.process_time()
        # fTetWild takes both lengths relative to its input's diagonal, which simplifying may shrink a little
        scale = diag / float(np.linalg.norm(tetwild_vertices.max(0) - tetwild_vertices.min(0))) if simplify else 1.0
        # After ours, fTetWild's own simplification of a closed surface only repeats it, serially
        # (fertility: 3 582 -> 1 914 triangles in 4-5 of its 11-14 CPU s). Ours keeps an open
        # surface's boundary vertices, leaving slivers fanned to them that fTetWild's collapses remove
        # and its insertion would pay for (docs/benchmarks/surfaces.md): there it stays on.
        tetwild_simplify = not (simplify and closed)
        out_vertices, out_tets = _run_tetwild(tetwild_vertices, tetwild_triangles, tet_size=tet_size * scale,
                                              epsilon=epsilon * scale, optimize=optimize,
                                              simplify=tetwild_simplify, stop_energy=stop_energy,
                                              max_opt_passes=int(max_opt_passes), estimate=budget.count)
    finally:
        tetwild_process.discard_prestarted()  # when run_tetwild did not take it (an error, a replacement)
    if stats is not None:
        stats.update(input_triangles=int(len(triangles)), simplified_triangles=int(len(tetwild_triangles)),
                     tetwild_simplify=tetwild_simplify,
                     simplify_seconds=t1 - t0, simplify_cpu_seconds=cpu1 - cpu0,
                     tetwild_seconds=time.perf_counter() - t1)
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
        # fTetWild thickens an open sheet into a slab a few percent of the bbox diagonal thick,
        # whatever the edge length; a closed shape with holes (winding number still ~1 inside)
        # gives a result far thicker. Mean thickness: 3 V / A (= 1.5 t for a slab of thickness t).
        area = float(np.linalg.norm(unit_mesh.boundary_area_normals, axis=1).sum())
        mean_thickness = 3.0 * unit_mesh.total_volume / area
        limit = max(tet_size, OPEN_SHEET_THICKNESS_FAC) * diag
        if mean_thickness < limit:
            raise ValueError(
                "surface is open and encloses no volume: its tetrahedralization is only a sheet "
                f"(mean thickness {mean_thickness * extent:.3g} < {limit * extent:.3g}); close the surface's holes")
    _check_against_surface(unit_mesh, unit[used], budget.volume if closed else None, closed, epsilon * diag, extent,
                           tet_size)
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


def _run_tetwild(unit_vertices, triangles, *, tet_size, epsilon, optimize, simplify, stop_energy, max_opt_passes,
                 estimate):
    """fTetWild on the unit-box surface; estimate: a callable giving the estimated tet count (for messages)."""
    from . import tetwild_process

    try:
        return tetwild_process.run_tetwild(unit_vertices, triangles, edge_length_fac=tet_size, epsilon=epsilon,
                                            optimize=optimize, simplify=simplify, stop_energy=stop_energy,
                                            num_opt_iter=max_opt_passes)
    except MemoryError:
        raise MemoryError(
            f"fTetWild ran out of memory tetrahedralizing {len(triangles):,} triangles at tet size "
            f"{tet_size:g} (about {estimate():,} tets): choose a larger tet size") from None
    except ValueError as exc:
        raise ValueError(f"{exc} on a surface of {len(triangles):,} triangles at tet size "
                         f"{tet_size:g}; try another tet size, or repair the surface") from None
