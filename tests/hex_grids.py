"""The structured hex grid of the unit cube that the hex mesher's tests build their cases on."""

import numpy as np

from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS


def grid_cells(k):
    """(k^3, 3) integer coordinates of the grid's cells, in the order of :func:`unit_grid`'s hexes."""
    return np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)


def unit_grid(k=4):
    """(k+1)^3 vertices (x-major) of the unit cube's k^3 grid and its hexes (k^3, 8) in VTK order."""
    axis = np.linspace(0.0, 1.0, k + 1)
    vertices = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    corners = grid_cells(k)[:, None, :] + HEX_CORNER_OFFSETS[None]
    return vertices, (corners[..., 0] * (k + 1) + corners[..., 1]) * (k + 1) + corners[..., 2]


def vertex_at(vertices, point):
    """The index of the vertex at ``point`` ((3,), or one number for all three; to rounding) of
    vertices (n, 3)."""
    return int(np.flatnonzero(np.all(np.isclose(vertices, point), axis=1))[0])
