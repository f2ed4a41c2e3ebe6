"""Singular curves: singular faces joined into polylines through the tets that hold them.

A curve joins singular-face centroids through the centroids of the tets that contain them. It ends
where it leaves through a singular boundary face ("boundary"), at a tet with 3 or more singular
faces ("junction"), or at a tet with a single singular face ("interior": a dangling end, which
indicates a defect), or it closes into a loop (end kinds ``("loop", "loop")``, first point
repeated at the end). :class:`SingularStructure` is the result of
:func:`singularities.extract_singularities`.
"""

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FACE_TYPE_NAMES", "CURVE_TYPES", "END_KINDS", "SingularStructure", "assemble_curves"]

#: Face type codes: index into this tuple.
FACE_TYPE_NAMES = ("regular", "valence3", "valence5", "irregular")
CURVE_TYPES = ("valence3", "valence5", "irregular")
END_KINDS = ("boundary", "junction", "interior", "loop")


@dataclass
class SingularStructure:
    """Singular structure of a frame field.

    Attributes
    ----------
    faces : (k, 3) int64
        Singular interior faces (sorted vertex indices).
    face_types : (k,) str
        One of "valence3", "valence5", "irregular".
    curves : list of (p, 3) float
        Polylines (face and tet centroids alternating).
    curve_types : list of str
        One of :data:`CURVE_TYPES` (majority of the curve's face types).
    curve_lengths : (C,) float
    curve_end_kinds : list of (str, str)
        Each in {"boundary", "junction", "interior"}, or ("loop", "loop").
    junctions : (j, 3) float
        Centroids of tets with 3 or more singular faces.
    boundary_faces : (b, 3) int64
        Singular boundary faces (where curves leave the domain).
    face_holonomy : (k,) int64
        Cube-group index of each singular interior face's holonomy.
    """

    faces: np.ndarray
    face_types: np.ndarray
    curves: list
    curve_types: list
    curve_lengths: np.ndarray
    curve_end_kinds: list
    junctions: np.ndarray
    boundary_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    face_holonomy: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def summary(self):
        """JSON-ready dict: counts and total lengths per curve type, junctions, dangling ends."""
        out = {
            "singular_faces": int(len(self.faces)),
            "singular_boundary_faces": int(len(self.boundary_faces)),
            "curves": int(len(self.curves)),
            "junctions": int(len(self.junctions)),
            "closed_loops": int(sum(1 for e in self.curve_end_kinds if e[0] == "loop")),
            "dangling_ends": int(sum(e.count("interior") for e in self.curve_end_kinds)),
            "total_length": float(np.sum(self.curve_lengths)) if len(self.curves) else 0.0,
        }
        lengths = np.asarray(self.curve_lengths, dtype=np.float64)
        types = np.asarray(self.curve_types, dtype=object)
        for t in CURVE_TYPES:
            sel = types == t if len(types) else np.zeros(0, dtype=bool)
            out[f"{t}_curves"] = int(np.count_nonzero(sel))
            out[f"{t}_length"] = float(lengths[sel].sum()) if np.any(sel) else 0.0
        return out


def assemble_curves(face_tets, singular_faces, face_type_codes, face_centroids, tet_centroids):
    """Join singular faces into polylines through the tets that contain them.

    Parameters
    ----------
    face_tets : (F, 2) int
        Tets on either side of every face, -1 in column 1 for boundary faces.
    singular_faces : (s,) int
        Indices of the singular faces (interior and boundary).
    face_type_codes : (s,) int
        Codes (:data:`FACE_TYPE_NAMES`) of those faces.
    face_centroids : (s, 3) float
        Centroids of those faces.
    tet_centroids : (m, 3) float

    Returns
    -------
    curves : list of (p, 3) float64
    curve_types : list of str
    curve_lengths : (C,) float64
    curve_end_kinds : list of (str, str)
    junction_tets : (j,) int64

    The Python loop runs over the singular faces only: the work is proportional to the singular set.
    """
    singular_faces = np.asarray(singular_faces, dtype=np.int64)
    ft = np.asarray(face_tets, dtype=np.int64)[singular_faces]  # (s, 2)
    s = singular_faces.size
    tets_flat = ft.ravel()
    inner = tets_flat >= 0
    degree = Counter(tets_flat[inner].tolist())
    tet_to_local = {}
    for local, (t0, t1) in enumerate(ft.tolist()):
        tet_to_local.setdefault(t0, []).append(local)
        if t1 >= 0:
            tet_to_local.setdefault(t1, []).append(local)
    used = np.zeros(s, dtype=bool)
    curves, types, lengths, ends = [], [], [], []

    def end_kind_of_tet(t):
        return "junction" if degree[t] >= 3 else "interior"

    def walk(first, prev_tet, points, start_kind):
        f = first
        used[f] = True
        members = [f]
        while True:
            points.append(face_centroids[f])
            t0, t1 = ft[f]
            other = t1 if t0 == prev_tet else t0
            if other < 0:
                end = "boundary"
                break
            points.append(tet_centroids[other])
            if degree[other] != 2:
                end = end_kind_of_tet(other)
                break
            a, b = tet_to_local[other]
            nxt = b if a == f else a
            if used[nxt]:  # back at the start of a closed loop
                points.append(face_centroids[nxt])
                end = "loop"
                break
            used[nxt] = True
            members.append(nxt)
            f, prev_tet = nxt, other
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        curves.append(pts)
        lengths.append(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))
        ends.append((start_kind, end))
        counts = Counter(int(face_type_codes[i]) for i in members)
        best = max(counts.values())
        winners = [c for c, k in counts.items() if k == best]
        types.append(FACE_TYPE_NAMES[winners[0]] if len(winners) == 1 else "irregular")

    # Open curves: start from every endpoint (boundary faces, junction and dangling tets).
    for local in np.flatnonzero(ft[:, 1] < 0).tolist():
        if not used[local]:
            walk(local, -1, [], "boundary")
    for t in sorted(tet_to_local):
        if degree[t] == 2:
            continue
        for local in tet_to_local[t]:
            if not used[local]:
                walk(local, t, [tet_centroids[t]], end_kind_of_tet(t))
    # What is left consists of closed loops through degree-2 tets.
    for local in range(s):
        if not used[local]:
            curves_before = len(curves)
            walk(local, ft[local, 1], [], "loop")
            assert len(curves) == curves_before + 1
    junction_tets = np.array(sorted(t for t, d in degree.items() if d >= 3), dtype=np.int64)
    return curves, types, np.asarray(lengths, dtype=np.float64), ends, junction_tets
