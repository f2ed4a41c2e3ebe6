"""Which stage made a hex mesh fail the judge (:func:`quality.judge_validity`), where and why.

The stages run in order, each on what the one before made, so the stage to blame is the first
whose output is already broken in a way that explains the failure:

1. ``parametrization``: the seamless map is not a map (tets flipped, or collapsed to rank 2, where
   the smallest singular value of grad u is below ``COLLAPSE_SV`` / h while the target is 1 / h).
   A collapse along one map axis with the boundary planes of that axis meeting across acute
   creases (dihedral < 90 degrees) is named: that axis is then one constant on the whole boundary.
2. ``rounding``: the integer map has flipped tets the continuous one did not have, still after the
   foldover stage, and the hexes there are inverted or the cells there were skipped (most skipped
   cells walked through a flipped tet); or boundary quads are off the surface, no cell was skipped, and the rounding left
   transverse coordinates of singular curves off the integers (the cells along such a curve are
   not found: a crack).
3. ``extraction``: cells skipped (by reason: a corner outside the domain means the map's boundary
   is off its integer planes there) or quads shared by more than two hexes.
4. ``untangle``: inverted hexes left in a complete mesh.
Otherwise the extraction lost cells without counting them (``extraction``).
"""

import numpy as np

from .parametrization import FORM_KINDS

__all__ = ["COLLAPSE_SV", "FLIPPED_SHARE", "failure_cause", "collapsed_map", "unrounded_singular_forms"]

#: a tet's map is collapsed when its smallest singular value of grad u is below this, in 1 / h
COLLAPSE_SV = 0.1
#: share of flipped or collapsed tets above which the map itself is blamed
FLIPPED_SHARE = 0.01
#: a singular form of the rounded map this far from an integer was left unrounded
UNROUNDED_TOL = 1e-6
#: the kind of integer form that holds a singular curve's transverse coordinate
FORM_KIND_SINGULAR = FORM_KINDS.index("singular")


def collapsed_map(mesh, problem, x, hex_size):
    """Tets where the map ``x`` collapses: ``(collapsed (m,) bool, map axis (m,) int, world
    direction (m, 3))``, the axis and direction being the left and right singular vectors of the
    smallest singular value of grad u."""
    jac = problem.jacobians(x)  # (m, 3, 3): d u / d p
    u, s, vt = np.linalg.svd(jac)
    collapsed = s[:, 2] * hex_size < COLLAPSE_SV
    return collapsed, np.argmax(np.abs(u[:, :, 2]), axis=1), vt[:, 2, :]


def _acute_creases_of_axis(mesh, problem, x, axis):
    """Boundary edges of dihedral angle < 90 degrees whose two faces both hold map coordinate
    ``axis`` constant: ``(count, mean location (3,), (min, max) dihedral in degrees)``."""
    tris = mesh.boundary_faces
    tb = mesh.face_tets[mesh.boundary_face_indices, 0]
    local = np.argmax(mesh.tets[tb][:, None, :] == tris[:, :, None], axis=2)  # (k, 3) corner of each vertex
    uv = x[problem.groups[tb[:, None], local]]  # (k, 3 corners, 3 coords)
    spread = np.ptp(uv[:, :, axis], axis=1)
    flat = spread <= 1e-6 * max(1.0, float(np.abs(uv).max()))
    # boundary edges with their two faces
    e = np.sort(tris[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    face = np.repeat(np.arange(len(tris)), 3)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, face = e[order], face[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    f0, f1 = face[:-1][same], face[1:][same]
    n = mesh.boundary_face_normals
    cos = np.einsum("ij,ij->i", n[f0], n[f1])
    acute = flat[f0] & flat[f1] & (cos < 0)  # normals more than 90 degrees apart: dihedral < 90
    if not acute.any():
        return 0, None, None
    mid = mesh.vertices[e[:-1][same][acute]].mean(axis=1)
    dihedral = 180 - np.degrees(np.arccos(np.clip(cos[acute], -1, 1)))
    return int(acute.sum()), mid.mean(axis=0), (float(dihedral.min()), float(dihedral.max()))


def unrounded_singular_forms(mesh, problem, x):
    """Transverse coordinates of singular curves the map ``x`` leaves off the integers:
    ``(count, mean location (3,) or None, largest distance from an integer)``. Around a curve of
    valence 3 or 5 on a half-integer line the cells along it would wrap around it and no hex
    mesh closes there (an odd number of cell faces around the curve)."""
    kinds = np.asarray(problem.form_kind)
    rows = np.flatnonzero(kinds == FORM_KIND_SINGULAR)
    if len(rows) == 0:
        return 0, None, 0.0
    forms = problem.forms[rows]
    value = forms @ np.asarray(x, dtype=np.float64).reshape(-1)
    frac = np.abs(value - np.rint(value))
    off = frac > UNROUNDED_TOL
    if not off.any():
        return 0, None, 0.0
    groups = np.unique(forms[off].indices // 3)
    corner = np.isin(problem.groups, groups)  # (m, 4) tet corners of those groups
    where = mesh.vertices[mesh.tets[corner]].mean(axis=0)
    return int(off.sum()), where, float(frac.max())


def _fmt(p):
    return "(" + ", ".join(f"{c:.3g}" for c in p) + ")"


def failure_cause(verdict, reports, *, mesh, problem, x_continuous, x_rounded, hex_size):
    """``(stage, cause)`` for a verdict that is not valid (``("", "")`` for a valid one).

    verdict : quality.Validity; reports : stage name -> stage report of the run (the mesher's
    ``HexMeshReport.stages``); mesh : the tet mesh the map lives on; problem :
    parametrization.SeamlessProblem; x_continuous, x_rounded : (N, 3) the maps before and after
    rounding; hex_size : h.
    """
    if verdict.valid:
        return "", ""
    m = mesh.n_tets
    det_c = np.linalg.det(problem.jacobians(x_continuous))
    collapsed, axis, direction = collapsed_map(mesh, problem, x_continuous, hex_size)
    flipped_c = int(np.count_nonzero(det_c <= 0))
    if collapsed.mean() > FLIPPED_SHARE or flipped_c > FLIPPED_SHARE * m:
        parts = [f"the seamless map is degenerate: {flipped_c} of {m} tets flipped"]
        if collapsed.any():
            a = int(np.bincount(axis[collapsed], minlength=3).argmax())
            d = direction[collapsed & (axis == a)]
            d = d * np.sign(d @ d[0])[:, None]
            dmean = d.mean(axis=0) / np.linalg.norm(d.mean(axis=0))
            where = mesh.vertices[mesh.tets[collapsed]].mean(axis=(0, 1))
            parts.append(f"{int(collapsed.sum())} collapse to rank 2 (smallest singular value < {COLLAPSE_SV:g}/h), "
                         f"most along map axis {'uvw'[a]}, world direction {_fmt(dmean)}, around {_fmt(where)}")
            count, mid, dihedral = _acute_creases_of_axis(mesh, problem, x_continuous, a)
            if count:
                parts.append(f"the boundary planes of axis {'uvw'[a]} meet across {count} edges of acute creases "
                             f"(dihedral {dihedral[0]:.0f}-{dihedral[1]:.0f} deg, around {_fmt(mid)}), so "
                             f"{'uvw'[a]} is held to one value on both sides of them and the map cannot open "
                             f"the wedge between them")
        return "parametrization", "; ".join(parts)
    flipped_r = reports["rounding"].flipped_tets if "rounding" in reports else 0
    extraction = reports.get("extraction")
    skipped = dict(extraction.skipped_cells) if extraction is not None else {}
    n_skipped = sum(skipped.values())
    listed = ", ".join(f"{k} {v}" for k, v in sorted(skipped.items(), key=lambda kv: -kv[1]))
    # the foldover stage (untangle_map) works on the rounded map: what it leaves is what extraction gets
    unfolded = reports["untangle_map"].flipped_after if "untangle_map" in reports else flipped_r
    folded = (f"{flipped_r} flipped tets in the integer map, {unfolded} after the foldover stage "
              f"({flipped_c} before rounding)")
    if verdict.criterion == "inverted":
        if unfolded > flipped_c:
            return "rounding", (f"{verdict.inverted_hexes} hexes inverted where rounding folded the map and the "
                                f"foldover stage left it folded: {folded}")
        stage = "untangle" if "untangle" in reports else "extraction"
        freed = reports["parametrization"].boundary_vertices_freed if "parametrization" in reports else 0
        where = (f"; the map is no more folded than the continuous one, so the cells invert at the boundary "
                 f"({freed} boundary vertices off their planes: the boundary ends of singular curves)" if freed else "")
        return stage, (f"{verdict.inverted_hexes} hexes are still inverted in a mesh of {verdict.hexes}; "
                       f"{folded}{where}")
    unrounded, where, frac = unrounded_singular_forms(mesh, problem, x_rounded)
    if verdict.criterion == "boundary" and unrounded and not n_skipped:
        return "rounding", (f"{unrounded} transverse coordinates of singular curves were left off the integers "
                            f"(up to {frac:.2g} away; around {_fmt(where)}): the cells along such a curve "
                            f"wrap around it and are not hexes, so the mesh has a crack there; {folded}")
    if n_skipped or (extraction is not None and extraction.non_manifold_faces):
        worst = max(skipped, key=skipped.get) if skipped else ""
        if worst == "walk through a flipped tet" and unfolded > flipped_c:
            return "rounding", f"extraction skipped {n_skipped} cells ({listed}) where rounding folded the map: {folded}"
        why = (" (the map's boundary is off its integer planes there: free or unaligned boundary faces)"
               if worst == "corner outside the domain" else "")
        return "extraction", (f"extraction skipped {n_skipped} cells ({listed or 'none'}){why}; "
                              f"{extraction.non_manifold_faces} quads of more than two hexes; {folded}")
    return "extraction", (f"the hex mesh fails '{verdict.criterion}' although no cell was counted as skipped; "
                          f"{folded}")
