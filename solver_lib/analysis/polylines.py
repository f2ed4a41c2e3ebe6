"""Polylines for display: uniform resampling, smoothing with fixed ends, length."""

import numpy as np

__all__ = ["resample_polyline", "smooth_polyline", "polyline_length"]


def resample_polyline(points, spacing):
    """A polyline resampled at uniform arc length; endpoints kept.

    Parameters
    ----------
    points : (p, 3) float
    spacing : float
        Target distance between samples (the curve is cut into equal parts no longer than this).

    Returns
    -------
    (q, 3) float64
        A closed loop (first point repeated at the end) stays closed.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 2:
        return pts.copy()
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if arc[-1] <= 0.0 or not spacing > 0.0:
        return pts.copy()
    count = max(2, int(np.ceil(arc[-1] / spacing)) + 1)
    t = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(t, arc, pts[:, k]) for k in range(3)], axis=1)


def smooth_polyline(points, *, iterations=None, weight=0.5, spacing=None, width=None):
    """Smoothed copy of a singular polyline (p, 3) for display, (q, 3); endpoints stay fixed.

    The raw polyline alternates face and tet centroids, so it zigzags and wanders at the scale of
    one tet. It is resampled at ``spacing`` (default: twice the mean segment length, about the
    distance between neighbouring tet centroids) and then ``iterations`` Laplacian steps of
    ``weight`` are applied. Each step widens the smoothing kernel's variance by
    ``weight * spacing**2``; by default ``iterations`` is chosen so that its standard deviation is
    ``width`` (default ``3 * spacing``). A closed loop (first point repeated at the end) is
    smoothed cyclically.
    """
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 3:
        return pts
    if spacing is None:
        spacing = 2.0 * float(np.linalg.norm(np.diff(pts, axis=0), axis=1).mean())
    pts = resample_polyline(pts, spacing)
    if iterations is None:
        width = 3.0 * spacing if width is None else float(width)
        iterations = int(np.ceil((width / spacing) ** 2 / weight)) if spacing > 0 else 0
    if len(pts) < 3:
        return pts
    closed = np.allclose(pts[0], pts[-1])
    core = pts[:-1] if closed else pts
    for _ in range(int(iterations)):
        if closed:
            mean = 0.5 * (np.roll(core, 1, axis=0) + np.roll(core, -1, axis=0))
            core = core + weight * (mean - core)
        else:
            mean = 0.5 * (core[:-2] + core[2:])
            core[1:-1] += weight * (mean - core[1:-1])
    return np.vstack([core, core[:1]]) if closed else core


def polyline_length(points):
    """Total length (float) of a polyline (p, 3)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
