"""Hex quality: scaled Jacobian at the eight corners, VTK / Medit vertex order.

VTK order: 0-3 the bottom face counterclockwise seen from the top, 4-7 the top face above them,
i.e. parameter offsets (0,0,0) (1,0,0) (1,1,0) (0,1,0) (0,0,1) (1,0,1) (1,1,1) (0,1,1).
"""

import numpy as np

__all__ = ["HEX_CORNER_OFFSETS", "HEX_FACES", "HEX_EDGES", "scaled_jacobians", "quality_stats", "hex_edge_valences"]

HEX_CORNER_OFFSETS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                               [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)
#: the three neighbours of each corner in right-handed order
_CORNER_NEIGHBOURS = np.array([[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7],
                               [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]])
#: quad faces with outward right-hand normals
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
HEX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                      [0, 4], [1, 5], [2, 6], [3, 7]])


def scaled_jacobians(vertices, hexes):
    """Scaled Jacobian at each corner, (m, 8): ``det(e1, e2, e3) / (|e1| |e2| |e3|)`` of the three
    edges leaving the corner. 1 for a cube, <= 0 for an inverted corner; 0 for a zero-length edge.

    vertices : (n, 3); hexes : (m, 8) int in VTK order.
    """
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(hexes, dtype=np.int64)]  # (m, 8, 3)
    e = p[:, _CORNER_NEIGHBOURS] - p[:, :, None, :]  # (m, 8, 3, 3)
    det = np.einsum("mci,mci->mc", e[:, :, 0], np.cross(e[:, :, 1], e[:, :, 2]))
    norms = np.linalg.norm(e, axis=-1).prod(axis=-1)
    return np.divide(det, norms, out=np.zeros_like(det), where=norms > 0)


def quality_stats(sj):
    """Summary of per-corner scaled Jacobians (m, 8): per-hex min, and over hexes min / mean of
    the per-hex minimum, mean over all corners, fractions of hexes with min SJ > 0.5 and > 0."""
    sj = np.asarray(sj, dtype=np.float64).reshape(-1, 8)
    if len(sj) == 0:
        return {"hexes": 0, "min": float("nan"), "mean_min": float("nan"), "mean": float("nan"),
                "frac_above_0.5": float("nan"), "frac_above_0": float("nan")}
    hmin = sj.min(axis=1)
    return {"hexes": int(len(sj)), "min": float(hmin.min()), "mean_min": float(hmin.mean()),
            "mean": float(sj.mean()), "frac_above_0.5": float(np.mean(hmin > 0.5)),
            "frac_above_0": float(np.mean(hmin > 0))}


def hex_edge_valences(hexes):
    """Unique edges of a hex mesh with the number of hexes around each.

    Returns ``edges`` (E, 2) sorted vertex pairs, ``valence`` (E,) and ``interior`` (E,) bool: no
    boundary quad (a quad of one hex only) contains the edge. Interior edges of valence != 4 are
    the irregular edges of the hex mesh.
    """
    hexes = np.asarray(hexes, dtype=np.int64)
    n = int(hexes.max()) + 1 if len(hexes) else 0
    e = np.sort(hexes[:, HEX_EDGES].reshape(-1, 2), axis=1)
    keys = e[:, 0] * n + e[:, 1]
    uniq, inverse, valence = np.unique(keys, return_inverse=True, return_counts=True)
    edges = np.stack([uniq // max(n, 1), uniq % max(n, 1)], axis=1)
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, qinv, qcount = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary_quads = quads[qcount[qinv.reshape(-1)] == 1]
    interior = np.ones(len(uniq), dtype=bool)
    if len(boundary_quads):
        be = np.sort(boundary_quads[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), axis=1)
        interior[np.searchsorted(uniq, be[:, 0] * n + be[:, 1])] = False
    return edges, valence, interior
