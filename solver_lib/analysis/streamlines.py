"""Integral curves of the axes of a vertex-based frame field (paper Fig. 11).

Inputs are plain arrays: ``vertices`` (n, 3), ``tets`` (m, 4) int, ``rotations`` (n, 3, 3)
(columns = frame axes). A frame field has no sign or ordering of its axes, so a linear
interpolation of the rotations inside a tet is meaningless. Instead, at a point x with previous
direction d, the direction is

* ``interpolation="nearest"``: the axis (+-column) of the frame at the tet vertex with the largest
  barycentric coordinate that is most aligned with d;
* ``interpolation="barycentric"``: at each of the 4 tet vertices the +-axis most aligned with d,
  averaged with the barycentric weights and normalised (the matching to the reference d makes
  the average meaningful).

Integration is Euler or RK2 (midpoint) with a fixed step ``step_fraction * h``, where ``h`` is the
mean length of the mesh's unique edges (:func:`mesh.topology.mean_edge_length`);
all streamlines advance in lockstep (vectorized over seeds). A line stops when it leaves the mesh
(the last point is the boundary crossing, found by bisection) or after ``max_steps`` steps.
Point location: :class:`TetLocator` (cKDTree over tet centroids + barycentric test of the
nearest candidates).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..core.validation import as_float_array, check_choice
from ..mesh.topology import mean_edge_length
from .singularities import check_frame_field

__all__ = [
    "TetLocator", "Streamlines", "field_direction", "trace_streamlines", "frame_streamlines",
    "seeds_near_curves", "seeds_in_region",
]


class TetLocator:
    """Point location in a tet mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int
    candidates : int
        Nearest tet centroids tested per point (four times as many on a miss).
    tol : float
        Barycentric coordinates down to ``-tol`` count as inside.

    ``locate(points)`` -> (tet (s,) int64, -1 outside the mesh; bary (s, 4) barycentric coords).
    """

    def __init__(self, vertices, tets, *, candidates=16, tol=1e-9):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.tets = np.asarray(tets, dtype=np.int64)
        p = self.vertices[self.tets]
        self.origin = p[:, 0]
        D = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
        det = np.linalg.det(D)
        scale = np.linalg.norm(D, axis=(1, 2)) ** 3
        bad = np.abs(det) <= 1e-14 * np.maximum(scale, 1e-300)
        if np.any(bad):
            raise ValueError(f"tets contain {int(np.count_nonzero(bad))} degenerate (zero-volume) tet(s)")
        self.inverse = np.linalg.inv(D)
        self.tree = cKDTree(p.mean(axis=1))
        self.candidates = candidates
        self.tol = tol

    def _try(self, points, k):
        k = min(k, self.tets.shape[0])
        _, cand = self.tree.query(points, k=k)
        cand = cand.reshape(points.shape[0], k)
        lam = np.einsum("skij,skj->ski", self.inverse[cand], points[:, None, :] - self.origin[cand])
        bary = np.concatenate([1.0 - lam.sum(axis=2, keepdims=True), lam], axis=2)
        score = bary.min(axis=2)
        best = np.argmax(score, axis=1)
        rows = np.arange(points.shape[0])
        tet = np.where(score[rows, best] >= -self.tol, cand[rows, best], -1)
        return tet, bary[rows, best]

    def locate(self, points):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if points.shape[0] == 0:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 4))
        tet, bary = self._try(points, self.candidates)
        miss = np.flatnonzero(tet < 0)
        if miss.size and self.tets.shape[0] > self.candidates:
            t2, b2 = self._try(points[miss], 4 * self.candidates)
            tet[miss], bary[miss] = t2, b2
        return tet, bary


def _aligned_axes(R, d):
    """For frames R (s, 3, 3) and directions d (s, 3): the +-column of R most aligned with d."""
    dots = np.einsum("sij,si->sj", R, d)
    j = np.argmax(np.abs(dots), axis=1)
    rows = np.arange(R.shape[0])
    return R[rows, :, j] * np.sign(dots[rows, j])[:, None]


def field_direction(rotations, tets, tet_ids, bary, previous, *, interpolation="nearest"):
    """Direction of the frame field at points inside tets.

    Parameters
    ----------
    rotations : (n, 3, 3) float
    tets : (m, 4) int
    tet_ids : (s,) int
        The tet holding each point.
    bary : (s, 4) float
        Barycentric coordinates of the points in those tets.
    previous : (s, 3) float
        The axis closest to this direction is chosen (a frame's axes have no sign or order).
    interpolation : {"nearest", "barycentric"}
        See the module docstring.

    Returns
    -------
    (s, 3) float64, unit vectors
    """
    corners = tets[tet_ids]  # (s, 4)
    if interpolation == "nearest":
        v = corners[np.arange(len(tet_ids)), np.argmax(bary, axis=1)]
        return _aligned_axes(rotations[v], previous)
    s = len(tet_ids)
    axes = _aligned_axes(rotations[corners.ravel()], np.repeat(previous, 4, axis=0)).reshape(s, 4, 3)
    w = np.clip(bary, 0.0, None)
    d = np.einsum("sk,ski->si", w, axes)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    weak = norm[:, 0] < 1e-12
    if np.any(weak):  # cancelling axes (only near singularities): fall back to the nearest vertex
        d[weak] = field_direction(rotations, tets, tet_ids[weak], bary[weak], previous[weak])
        norm[weak] = 1.0
    return d / norm


@dataclass
class Streamlines:
    """Streamlines of frame axes.

    Attributes
    ----------
    polylines : list of (p, 3) float64
    seed_index : (L,) int64
        The seed of each line.
    axis : (L,) int64
        The axis (0, 1, 2) of the seed's frame it started along.
    """

    polylines: list
    seed_index: np.ndarray
    axis: np.ndarray


def trace_streamlines(vertices, tets, rotations, seeds, directions, *, step=None, step_fraction=0.5,
                      max_steps=500, method="rk2", interpolation="nearest", locator=None):
    """Trace one streamline per seed, forward only.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int
    rotations : (n, 3, 3) float
    seeds : (s, 3) float
    directions : (s, 3) float
        Starting direction of each line (non-zero; normalised).
    step : float, optional
        Absolute step length; default ``step_fraction`` times the mean length of the unique
        edges (:func:`mesh.topology.mean_edge_length`).
    step_fraction : float
    max_steps : int
    method : {"rk2", "euler"}
    interpolation : {"nearest", "barycentric"}
    locator : TetLocator, optional
        Reused instead of building one.

    Returns
    -------
    list of s (p_i, 3) float64
        A seed outside the mesh gives a single-point line.
    """
    vertices, tets, rotations = check_frame_field(vertices, tets, rotations)
    check_choice(method, "method", ("euler", "rk2"))
    check_choice(interpolation, "interpolation", ("nearest", "barycentric"))
    seeds = as_float_array(seeds, "seeds", (3,)).reshape(-1, 3)
    directions = as_float_array(directions, "directions", (3,)).reshape(-1, 3)
    if directions.shape != seeds.shape:
        raise ValueError(f"directions must have the same shape as seeds {seeds.shape}, got {directions.shape}")
    norm = np.linalg.norm(directions, axis=1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError("directions contain zero vectors")
    max_steps = int(max_steps)
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    if step is None:
        if not step_fraction > 0:
            raise ValueError(f"step_fraction must be positive, got {step_fraction}")
        step = step_fraction * mean_edge_length(vertices, tets)
    step = float(step)
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive number, got {step}")
    loc = TetLocator(vertices, tets) if locator is None else locator

    s = seeds.shape[0]
    path = np.full((max_steps + 2, s, 3), np.nan)
    path[0] = seeds
    count = np.ones(s, dtype=np.int64)
    x = seeds.copy()
    d = directions / norm
    tet, bary = loc.locate(x)
    active = tet >= 0
    for _ in range(max_steps):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        xa = x[idx]
        d1 = field_direction(rotations, tets, tet[idx], bary[idx], d[idx], interpolation=interpolation)
        if method == "rk2":
            tm, bm = loc.locate(xa + 0.5 * step * d1)
            d2 = d1.copy()
            ok = tm >= 0
            if np.any(ok):
                d2[ok] = field_direction(rotations, tets, tm[ok], bm[ok], d1[ok], interpolation=interpolation)
        else:
            d2 = d1
        xn = xa + step * d2
        tn, bn = loc.locate(xn)
        out = tn < 0
        if np.any(out):  # boundary crossing by bisection between the inside point and the outside one
            lo, hi = xa[out].copy(), xn[out].copy()
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                tmid, _ = loc.locate(mid)
                inside = tmid >= 0
                lo[inside] = mid[inside]
                hi[~inside] = mid[~inside]
            xn[out] = lo
            active[idx[out]] = False
        path[count[idx], idx] = xn
        count[idx] += 1
        x[idx] = xn
        d[idx] = d2
        tet[idx], bary[idx] = tn, bn
    return [path[: count[i], i].copy() for i in range(s)]


def frame_streamlines(vertices, tets, rotations, seeds, *, axes=(0, 1, 2), both_directions=True, **kwargs):
    """Streamlines of the frame axes through each seed inside the mesh.

    Parameters
    ----------
    vertices, tets, rotations : (n, 3) float, (m, 4) int, (n, 3, 3) float
        The field, as for :func:`trace_streamlines`.
    seeds : (s, 3) float
        Seeds outside the mesh are skipped.
    axes : sequence of int in {0, 1, 2}
        For each seed and each of these axes, a line starts along that column of the frame at
        the seed's nearest tet vertex.
    both_directions : bool
        Trace each line both ways and join the halves.
    **kwargs
        Passed to :func:`trace_streamlines` (step, step_fraction, max_steps, method,
        interpolation, locator).

    Returns
    -------
    Streamlines
    """
    vertices, tets, rotations = check_frame_field(vertices, tets, rotations)
    seeds = as_float_array(seeds, "seeds", (3,)).reshape(-1, 3)
    axes = np.asarray(axes, dtype=np.int64).reshape(-1)
    if axes.size == 0 or axes.min() < 0 or axes.max() > 2:
        raise ValueError(f"axes must be a non-empty subset of (0, 1, 2), got {axes.tolist()}")
    loc = kwargs.pop("locator", None) or TetLocator(vertices, tets)
    tet, bary = loc.locate(seeds)
    inside = np.flatnonzero(tet >= 0)
    v = tets[tet[inside], np.argmax(bary[inside], axis=1)]
    seed_idx = np.repeat(inside, axes.size)
    axis_idx = np.tile(axes, inside.size)
    start_dir = rotations[np.repeat(v, axes.size), :, axis_idx]  # (L, 3)
    starts = seeds[seed_idx]
    if both_directions:
        lines = trace_streamlines(vertices, tets, rotations, np.concatenate([starts, starts]),
                                  np.concatenate([start_dir, -start_dir]), locator=loc, **kwargs)
        L = len(seed_idx)
        polylines = [np.concatenate([lines[L + i][::-1], lines[i][1:]]) for i in range(L)]
    else:
        polylines = trace_streamlines(vertices, tets, rotations, starts, start_dir, locator=loc, **kwargs)
    return Streamlines(polylines=polylines, seed_index=seed_idx, axis=axis_idx)


def seeds_near_curves(curves, *, spacing=None, offset=None, vertices=None, tets=None, rng=0):
    """Seeds along polylines, displaced off them (a streamline exactly on a singular curve is
    ill-defined).

    Parameters
    ----------
    curves : list of (p, 3) float
        E.g. ``SingularStructure.curves``.
    spacing : float, optional
        Arc length between seeds; default twice the mean edge length of (vertices, tets).
    offset : float, optional
        Distance of each seed from its curve, in a random direction perpendicular to it; default
        half the mean edge length.
    vertices : (n, 3) float, optional
    tets : (m, 4) int, optional
        Needed for the defaults.
    rng : int or numpy.random.Generator

    Returns
    -------
    (s, 3) float64
    """
    if spacing is None or offset is None:
        if vertices is None or tets is None:
            raise ValueError("give spacing and offset, or vertices and tets to derive them")
        h = mean_edge_length(np.asarray(vertices, dtype=np.float64), np.asarray(tets, dtype=np.int64))
        spacing = 2.0 * h if spacing is None else spacing
        offset = 0.5 * h if offset is None else offset
    if not spacing > 0 or not offset >= 0:
        raise ValueError(f"spacing must be > 0 and offset >= 0, got {spacing}, {offset}")
    rng = np.random.default_rng(rng)
    out = []
    for i, c in enumerate(curves):
        c = as_float_array(c, f"curves[{i}]", (3,)).reshape(-1, 3)
        if len(c) < 2:
            continue
        seg = np.diff(c, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg_len)])
        if arc[-1] <= 0:
            continue
        t = np.arange(0.5 * spacing, arc[-1], spacing) if arc[-1] > spacing else np.array([0.5 * arc[-1]])
        k = np.clip(np.searchsorted(arc, t, side="right") - 1, 0, len(seg) - 1)
        frac = (t - arc[k]) / np.maximum(seg_len[k], 1e-300)
        p = c[k] + frac[:, None] * seg[k]
        tangent = seg[k] / np.maximum(seg_len[k], 1e-300)[:, None]
        helper = np.where(np.abs(tangent[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        u = np.cross(tangent, helper)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        w = np.cross(tangent, u)
        ang = rng.uniform(0, 2 * np.pi, size=len(t))
        out.append(p + offset * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w))
    return np.concatenate(out) if out else np.zeros((0, 3))


def seeds_in_region(vertices, tets, center, radius, count, *, rng=0):
    """Uniformly random seeds in a ball that fall inside the mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    tets : (m, 4) int
    center : (3,) float
    radius : float
    count : int
        Points drawn in the ball; those outside the mesh are dropped.
    rng : int or numpy.random.Generator

    Returns
    -------
    (s, 3) float64, s <= count
    """
    center = as_float_array(center, "center", (3,)).reshape(3)
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    count = int(count)
    rng = np.random.default_rng(rng)
    dirs = rng.standard_normal((count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = center + dirs * (radius * rng.uniform(size=(count, 1)) ** (1.0 / 3.0))
    tet, _ = TetLocator(vertices, tets).locate(pts)
    return pts[tet >= 0]
