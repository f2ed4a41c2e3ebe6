"""Moving tet-mesh vertices so that singular edges follow their rotation axes.

A seamless map sends every singular edge along the axis of its holonomy. An edge at an angle to
that axis (a staircase that re-matching could not straighten, see :mod:`straighten`) is then
squeezed sideways and the tets around it flip. Moving the interior vertices of the singular
edges onto lines along the axes removes the squeeze: each such vertex goes, in damped Jacobi
steps, towards the mean of its projections onto the axis lines through its singular neighbours.
A step is undone for vertices whose incident tets would keep less than a fifth of their volume (or
invert), so the tet mesh stays valid; boundary vertices never move, so the domain is unchanged.
"""

import numpy as np

from ..core.vectors import cross

__all__ = ["align_singular_vertices"]


def align_singular_vertices(vertices, tets, edges, axes, movable, *, iterations=20, step=0.5,
                            min_volume_ratio=0.2):
    """Positions (n, 3) with singular-edge vertices moved towards their edges' axis lines.

    Parameters
    ----------
    vertices : (n, 3); tets : (m, 4) positively oriented
    edges : (s, 2) singular edges; axes : (s, 3) unit world direction of each edge's rotation axis
    movable : (n,) bool, vertices that may move (interior ones)
    iterations, step : Jacobi sweeps and damping
    min_volume_ratio : a vertex's move is undone if an incident tet's volume falls below this
        fraction of its input volume

    Returns
    -------
    vertices (n, 3) new array
    """
    v = np.array(vertices, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(edges) == 0:
        return v

    n = len(v)
    # the edges' movable ends move, towards the mean over their edges
    count = np.bincount(edges.ravel(), minlength=n).astype(np.float64)
    moving = (count > 0) & movable
    if not moving.any():
        return v
    # only their tets can change volume: those are measured again (per tet the same sums as over
    # all tets), the others' test is decided once
    near = np.flatnonzero(moving[tets].any(axis=1))

    def volumes(p, rows):
        q = p[tets[rows]]
        return np.einsum("ij,ij->i", cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), q[:, 3] - q[:, 0]) / 6.0

    vol0 = volumes(v, slice(None))
    far_bad = np.ones(len(tets), dtype=bool)
    far_bad[near] = False
    far_bad = np.flatnonzero(far_bad & (vol0 < min_volume_ratio * vol0))
    limit_near = min_volume_ratio * vol0[near]
    a = np.asarray(axes, dtype=np.float64)
    for _ in range(iterations):
        target = np.zeros((n, 3))
        for me, other in ((0, 1), (1, 0)):
            i, j = edges[:, me], edges[:, other]
            d = v[i] - v[j]
            np.add.at(target, i, v[j] + np.einsum("e,ei->ei", np.einsum("ei,ei->e", d, a), a))
        new = v.copy()
        new[moving] += step * (target[moving] / count[moving, None] - v[moving])
        # undo the moves of vertices of tets that would shrink too much, until none does
        for _ in range(10):
            bad_tets = np.concatenate([near[volumes(new, near) < limit_near], far_bad])
            if len(bad_tets) == 0:
                break
            bad = np.zeros(n, dtype=bool)
            bad[tets[bad_tets].ravel()] = True
            new[bad & moving] = v[bad & moving]
        else:
            new = v
        if np.allclose(new, v):
            break
        v = new
    return v
