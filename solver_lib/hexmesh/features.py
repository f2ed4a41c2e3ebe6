"""Whether a hex mesh meets the domain's sharp features: each crease curve along hex edges, each
corner at a hex vertex.

The judge (:func:`quality.judge_validity`) asks every boundary quad to lie within 0.1 h of the
surface, so a valid mesh may still cut a crease with a chamfer whose hex edges lie up to about
0.4 h from it (on HexMe's valid meshes). HexMe counts a mesh's features as meshed only when its
curves run along hex edges and its corners sit on hex vertices; :func:`match_features` measures
that, beside the verdict and not part of it.

The features are the tet mesh's own: its crease edges (normals more than ``angle_deg`` apart; by
default those a hex mesh meets with one hex edge, :data:`crease_axes.SHARP_DEVIATION_DEG`), split
into curves at corners (vertices on three or more crease edges). A curve is met when every crease
vertex and edge midpoint on it lies within ``tolerance`` h of a boundary edge of the hex mesh; a
corner is met when a boundary vertex of the hex mesh lies within ``tolerance`` h of it.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.spatial import cKDTree

from ..mesh.topology import unique_integer_rows
from .closest import closest_on_segments
from .crease_axes import SHARP_DEVIATION_DEG
from .quality import BOUNDARY_TOLERANCE, boundary_quads

__all__ = ["FeatureMatch", "FeatureDistances", "feature_curves", "feature_distances", "match_features",
           "nearest_on_segments"]


@dataclass(frozen=True)
class FeatureMatch:
    """How a hex mesh meets the domain's crease curves and corners (:func:`match_features`).

    curves, curves_met : crease curves, and those whose every sample lies within ``tolerance`` h
    of a hex boundary edge; corners, corners_met : the same for corners and hex vertices;
    length_met : the share of crease length on met crease edges (both ends and the midpoint
    within tolerance; 1 when there is no crease); max_curve_distance, max_corner_distance : the
    largest distance found, in h (0 when there is no feature, nan when there is no hex; beyond
    half the longest hex edge an upper bound, :func:`feature_distances`); where : (3,) the
    farthest curve sample or corner, or None when all are met; tolerance (in h), angle_deg : the
    settings used.
    """

    curves: int
    curves_met: int
    corners: int
    corners_met: int
    length_met: float
    max_curve_distance: float
    max_corner_distance: float
    tolerance: float
    angle_deg: float
    where: object = None

    @property
    def all_met(self):
        return self.curves_met == self.curves and self.corners_met == self.corners

    @property
    def summary(self):
        """One line: ``"crease curves 10 of 12 on hex edges (93 % of their length), corners 8 of 8
        on hex vertices"``."""
        return (f"crease curves {self.curves_met} of {self.curves} on hex edges "
                f"({100 * self.length_met:.0f} % of their length), "
                f"corners {self.corners_met} of {self.corners} on hex vertices")


def feature_curves(mesh, *, angle_deg=SHARP_DEVIATION_DEG):
    """The crease edges of a tet mesh's surface, their curves and the corners.

    Returns
    -------
    edges : (c, 2) crease edges (:meth:`TetMesh.crease_edges`)
    curve : (c,) int, the curve of each edge: edges are joined at vertices on exactly two crease
        edges, so curves end at corners and at free ends, and a closed crease is one curve
    corners : (k,) vertex indices on three or more crease edges
    """
    edges = mesh.crease_edges(angle_deg=angle_deg)
    degree = np.bincount(edges.ravel(), minlength=mesh.n_vertices)
    corners = np.flatnonzero(degree >= 3)
    if len(edges) == 0:
        return edges, np.zeros(0, dtype=np.int64), corners
    ends = edges.ravel()
    order = np.argsort(ends, kind="stable")
    at = ends[order]
    edge_of = order // 2
    # a vertex on exactly two crease edges appears twice, side by side in the sorted ends
    joint = np.flatnonzero((at[:-1] == at[1:]) & (degree[at[:-1]] == 2))
    c = len(edges)
    graph = sp.coo_matrix((np.ones(len(joint)), (edge_of[joint], edge_of[joint + 1])), shape=(c, c))
    return edges, csgraph.connected_components(graph, directed=False)[1], corners


def nearest_on_segments(points, a, b, radius):
    """The nearest point (k, 3) and its distance (k,) on the segments a[i]-b[i] ((s, 3) each)
    whose midpoints lie within ``radius`` of each point (k, 3); inf (and the point itself) where
    none does. Exact for every point within ``radius`` minus half the longest segment of one."""
    dist, foot = np.full(len(points), np.inf), np.array(points, dtype=np.float64)
    if len(points) == 0 or len(a) == 0:
        return foot, dist
    near = cKDTree(points).sparse_distance_matrix(cKDTree(0.5 * (a + b)), radius, output_type="ndarray")
    i, j = near["i"].astype(np.int64), near["j"].astype(np.int64)
    closest = closest_on_segments(points[i], a[j], b[j])
    d = np.linalg.norm(closest - points[i], axis=1)
    np.minimum.at(dist, i, d)
    best = np.flatnonzero(d == dist[i])  # one pair per point reaches its minimum; ties pick the last
    foot[i[best]] = closest[best]
    return foot, dist


def match_features(vertices, hexes, mesh, *, hex_size, tolerance=BOUNDARY_TOLERANCE, angle_deg=SHARP_DEVIATION_DEG):
    """How the hex mesh meets the crease curves and corners of the tet mesh's surface.

    Parameters
    ----------
    vertices : (n, 3) hex vertices; hexes : (m, 8) VTK order
    mesh : tetmesh.TetMesh, the domain whose creases are the features
    hex_size : h, the unit of ``tolerance`` and of the distances reported
    tolerance : the largest distance, in h, of a met curve sample from a hex edge and of a met
        corner from a hex vertex (the judge's boundary tolerance by default)
    angle_deg : crease edges are those whose normals are farther apart (:func:`feature_curves`)

    Returns
    -------
    FeatureMatch
    """
    h = float(hex_size)
    found = feature_distances(vertices, hexes, mesh, angle_deg=angle_deg)
    limit = float(tolerance) * h
    d, dc = found.edge_distance, found.corner_distance
    met_edge, met_curve, met_corner = found.met(limit)
    P, edges = mesh.vertices, found.edges
    length = np.linalg.norm(P[edges[:, 1]] - P[edges[:, 0]], axis=1)
    length_met = float(length[met_edge].sum() / length.sum()) if len(edges) else 1.0
    where = None
    worst_curve = float(d.max()) if len(d) else 0.0
    worst_corner = float(dc.max()) if len(dc) else 0.0
    if found.hexes and not (met_curve.all() and met_corner.all()):
        if worst_curve >= worst_corner:
            where = [float(x) for x in found.worst_sample]
        else:
            where = [float(x) for x in P[found.corners[int(np.argmax(dc))]]]
    return FeatureMatch(curves=len(met_curve), curves_met=int(met_curve.sum()), corners=int(len(dc)),
                        corners_met=int(met_corner.sum()), length_met=length_met,
                        max_curve_distance=worst_curve / h, max_corner_distance=worst_corner / h,
                        tolerance=float(tolerance), angle_deg=float(angle_deg), where=where)


@dataclass(frozen=True)
class FeatureDistances:
    """What :func:`match_features` counts, per feature: edges (c, 2), curve (c,) and corners (k,)
    of :func:`feature_curves`; edge_distance (c,): the largest distance of the edge's two ends and
    midpoint from the nearest hex boundary edge; corner_distance (k,): from the nearest boundary
    hex vertex (nan where there is no hex); worst_sample (3,): the farthest curve sample (or
    None); hexes: the hex count."""

    edges: np.ndarray
    curve: np.ndarray
    corners: np.ndarray
    edge_distance: np.ndarray
    corner_distance: np.ndarray
    worst_sample: object
    hexes: int

    def met(self, limit):
        """(c,) edges, (curves,) curves and (k,) corners within ``limit`` (mesh units)."""
        edge = self.edge_distance <= limit
        curve = np.ones(int(self.curve.max()) + 1 if len(self.curve) else 0, dtype=bool)
        np.logical_and.at(curve, self.curve, edge)
        return edge, curve, self.corner_distance <= limit


def feature_distances(vertices, hexes, mesh, *, angle_deg=SHARP_DEVIATION_DEG):
    """The distance of each crease edge and corner from the hex mesh's boundary edges and
    vertices (:class:`FeatureDistances`, in mesh units): exact up to half the longest boundary
    edge of the hex mesh; a sample farther from every hex edge gets its distance to the nearest
    boundary vertex, an upper bound."""
    vertices = np.asarray(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    edges, curve, corners = feature_curves(mesh, angle_deg=angle_deg)
    if len(edges) == 0 and len(corners) == 0:  # a smooth domain: nothing to measure
        return FeatureDistances(edges=edges, curve=curve, corners=corners, edge_distance=np.zeros(0),
                                corner_distance=np.zeros(0), worst_sample=None, hexes=len(hexes))
    quads = boundary_quads(hexes)[0]
    quad_edges = unique_integer_rows(np.sort(quads[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), axis=1))
    a, b = vertices[quad_edges[:, 0]], vertices[quad_edges[:, 1]]
    half = 0.5 * float(np.linalg.norm(b - a, axis=1).max()) if len(a) else 0.0
    boundary = np.unique(quads)

    P = mesh.vertices
    samples = np.concatenate([P[edges[:, 0]], 0.5 * (P[edges[:, 0]] + P[edges[:, 1]]), P[edges[:, 1]]])
    d = nearest_on_segments(samples, a, b, 2.0 * half)[1]  # exact up to half the longest edge
    far = ~np.isfinite(d)
    if far.any():  # no hex edge within reach: the nearest hex vertex bounds the distance
        d[far] = cKDTree(vertices[boundary]).query(samples[far])[0] if len(a) else np.nan
    worst = samples[int(np.argmax(np.where(np.isnan(d), -np.inf, d)))] if len(d) and len(a) else None
    if len(corners) and len(boundary):
        dc = cKDTree(vertices[boundary]).query(P[corners])[0]
    else:
        dc = np.full(len(corners), np.nan)
    return FeatureDistances(edges=edges, curve=curve, corners=corners, edge_distance=d.reshape(3, -1).max(axis=0),
                            corner_distance=dc, worst_sample=worst, hexes=len(hexes))
