"""Point attributes of a field object, computed from the solver's arrays (numpy only, no bpy)."""

import numpy as np

DENSITY_SEED = 12345
DEFAULT_GLYPH_COUNT = 1500
#: the object's bounding-box diagonal in pixels assumed for the display defaults (a viewport or
#: a 1280 x 960 preview showing the whole object)
DEFAULT_PIXELS = 900
#: shortest bar drawn, in pixels: shorter bars are lengthened and thinned out (Density)
MIN_BAR_PIXELS = 9.0
#: tube radius of the singular curves in pixels (thin against the body), and its cap in tet edges
CURVE_RADIUS_PIXELS = 1.2
MAX_CURVE_RADIUS = 0.2
#: the Z slab (seen from above) is kept unless another extent is below this fraction of Z's
Z_PREFERENCE = 0.8


def density_ranks(n, seed=DENSITY_SEED):
    """(n,) floats (k + 0.5)/n in a fixed random order: Density d shows the points with rank < d."""
    order = np.random.default_rng(seed).permutation(n)
    ranks = np.empty(n, dtype=np.float64)
    ranks[order] = (np.arange(n) + 0.5) / max(n, 1)
    return ranks


def local_spacing(vertices, edges):
    """(n,) mean length of the tet edges at each vertex."""
    lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    total = np.bincount(edges.ravel(), weights=np.repeat(lengths, 2), minlength=len(vertices))
    count = np.bincount(edges.ravel(), minlength=len(vertices))
    return np.where(count > 0, total / np.maximum(count, 1), lengths.mean() if len(lengths) else 1.0)


def ramp(values):
    """(n,) values in [0, 1] -> (n, 4) colours of a dark-blue / teal / yellow ramp."""
    stops = np.array([[0.08, 0.05, 0.35], [0.1, 0.35, 0.6], [0.15, 0.6, 0.5], [0.55, 0.8, 0.25],
                      [0.98, 0.9, 0.15]])
    t = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(t.astype(int), len(stops) - 2)
    w = (t - i)[:, None]
    rgb = (1 - w) * stops[i] + w * stops[i + 1]
    return np.hstack([rgb, np.ones((len(rgb), 1))])


def log_ramp(values):
    """Colours for non-negative values on a log scale spanning 4 decades below the maximum."""
    values = np.asarray(values, dtype=np.float64)
    top = float(values.max()) if len(values) and values.max() > 0 else 1.0
    logs = np.log10(np.maximum(values, top * 1e-4) / top)
    return ramp(1.0 + logs / 4.0)


def direction_colors(rotations):
    """(n,3,4) RGBA per frame axis: |world direction| as RGB; (n,3) index of the closest world axis."""
    absolute = np.abs(np.asarray(rotations, dtype=np.float64))  # [:, world component, axis]
    colors = np.concatenate([np.transpose(absolute, (0, 2, 1)), np.ones(absolute.shape[:1] + (3, 1))], axis=2)
    return colors, absolute.argmax(axis=1)


def default_density(vertices, slab_width, axis=2, target=DEFAULT_GLYPH_COUNT):
    """Density showing about ``target`` glyphs in the centred slab of slab_width (1 if fewer)."""
    along = vertices[:, axis]
    plane = 0.5 * (along.min() + along.max())
    in_slab = np.count_nonzero(np.abs(along - plane) <= 0.5 * slab_width)
    return float(min(1.0, target / max(in_slab, 1)))


def slice_axis(vertices):
    """Index of the world axis whose centred slab has the largest cross-section.

    The axis of the smallest extent, except that Z (a horizontal slab) is kept unless another
    extent is less than ``Z_PREFERENCE`` times the Z extent.
    """
    extents = np.ptp(np.asarray(vertices, dtype=np.float64), axis=0)
    smallest = int(np.argmin(extents))
    return 2 if extents[smallest] >= Z_PREFERENCE * extents[2] else smallest


def display_defaults(vertices, spacing, tet_edge, *, glyph_size=0.8, slab=1.0, pixels=DEFAULT_PIXELS,
                     target=DEFAULT_GLYPH_COUNT):
    """Display inputs that read at the object's projected size (numpy only).

    vertices (n, 3), spacing (n,) local tet spacing, tet_edge the mean tet edge; ``pixels``: the
    bounding-box diagonal on screen. Bars shorter than MIN_BAR_PIXELS are lengthened to it and
    thinned out by the square of the factor (the same ink per area); at most ``target`` glyphs
    are drawn; the curve tubes are CURVE_RADIUS_PIXELS thick (at most MAX_CURVE_RADIUS tet
    edges). Returns {"Slice Axis": index, "Glyph Size", "Density", "Curve Radius"}.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0))) if len(vertices) else 1.0
    pixel = max(diagonal, 1e-12) / pixels
    bar_pixels = glyph_size * float(np.median(spacing)) / pixel if len(spacing) else MIN_BAR_PIXELS
    grow = max(1.0, MIN_BAR_PIXELS / max(bar_pixels, 1e-12))
    axis = slice_axis(vertices)
    density = min(1.0 / grow ** 2, default_density(vertices, slab * tet_edge, axis=axis, target=target))
    radius = min(MAX_CURVE_RADIUS, CURVE_RADIUS_PIXELS * pixel / max(tet_edge, 1e-12))
    return {"Slice Axis": axis, "Glyph Size": glyph_size * grow, "Density": density, "Curve Radius": radius}
