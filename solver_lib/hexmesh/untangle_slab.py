"""Untangling of inverted boundary hexes by moving the vertices around them together.

The hexes :func:`untangle.untangle_hexes` leaves inverted after the boundary fit (hexes folded
flat over a smooth surface, squeezed at creases) need several vertices to move at once, some a
little off the surface: :func:`untangle_hexes_slab` minimizes the foldover-free energy of the
hexes around them with the surface vertices kept within a slab of the surface thinner than the
judge's tolerance, and a penalty keeps the boundary quads near the surface there
(:class:`_KeepPenalty`).
"""

import numpy as np

from scipy.spatial import cKDTree

from .fins import split_pinched_vertices
from .quality import (_CORNER_NEIGHBOURS, boundary_quads, hex_volumes, quad_normals, quad_samples, quad_surface_distances,
                      scaled_jacobians)

__all__ = ["untangle_hexes_slab", "split_pinches", "grow_rings", "hex_components", "SolveBudget"]

#: the slab's quads (:func:`_slab_solve`'s ``keep``): the fraction of the judge's tolerance from
#: which a sample's distance from the surface costs, and the cost at the tolerance (in corners'
#: ideal energies)
_KEEP_FROM, _KEEP_WEIGHT, _KEEP_CANDIDATES = 0.7, 10.0, 8
#: the quads (in h) the penalty keeps: those up to this far from the surface before the move (the
#: quads already beyond the tolerance, e.g. across a crease, may come back)
_KEEP_REACH = 0.5
#: (9, 4) bilinear weights, in a quad's corners, of the judge's samples (:func:`quality.quad_samples`),
#: and which of them are the corners
_SAMPLE_WEIGHTS = quad_samples(np.eye(4)[None])[0]
_CORNER_SAMPLES = np.array([0, 2, 8, 6])  # of corners 0, 1, 2, 3
#: scipy's L-BFGS-B default for ``maxfun``, kept while a :class:`SolveBudget` has more left
_MAXFUN = 15000


class SolveBudget:
    """A bound on the work of :func:`untangle_hexes_slab`'s solves, shared by the calls it is
    passed to: energy evaluations times the vertices they move, at most ``limit`` (int) in all.
    It counts work, not seconds, so where it stops does not depend on the machine's speed. A solve
    gets at most the evaluations left (L-BFGS-B's ``maxfun``; it may pass them by a line search);
    once none are left, the solves move nothing."""

    def __init__(self, limit):
        self.limit, self.spent = int(limit), 0

    @property
    def exhausted(self):
        return self.spent >= self.limit

    def evaluations(self, vertices):
        """The energy evaluations left for a solve moving ``vertices`` (int)."""
        return max(0, (self.limit - self.spent) // max(int(vertices), 1))

    def spend(self, evaluations, vertices):
        self.spent += int(evaluations) * int(vertices)


def grow_rings(hexes, mask, rings):
    """(n,) bool: the vertices ``mask`` (n,) bool grown by ``rings`` vertex rings (vertices
    sharing a hex of (k, 8) ``hexes``); a new array."""
    mask = mask.copy()
    for _ in range(rings):
        mask[hexes[np.any(mask[hexes], axis=1)].ravel()] = True
    return mask


def hex_components(hexes, move, n):
    """(n,) int label per vertex: the vertices ``move`` (n,) bool joined through the hexes they
    share (-1 for the others)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    hv = hexes[np.any(move[hexes], axis=1)]
    first = np.argmax(move[hv], axis=1)  # a moving corner of each hex links its moving corners
    a = np.repeat(hv[np.arange(len(hv)), first], 8)
    b = hv.ravel()
    keep = move[a] & move[b]
    g = sp.coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    return np.where(move, label, -1)


def untangle_hexes_slab(vertices, hexes, *, hex_size, surface, slacks=(0.08, 0.05, 0.03, 0.015), tolerance=0.1,
                        shrink=0.002, rings=2, rounds=8, iterations=100, max_group=2000, only=None, budget=None):
    """Untangle inverted hexes by moving the vertices around them together, letting the surface
    vertices leave the surface by at most ``slack * hex_size``.

    Some inverted boundary hexes need several vertices to move at once, and some need a vertex off
    the surface: a hex with two boundary quads on one smooth piece of surface (a "doublet") has a
    dihedral angle of 180 degrees at their common edge whatever its vertices do on the surface,
    and opens (SJ about ``2 slack``) when that edge stands ``slack * h`` out of it. Every vertex
    within ``rings`` vertex rings of an inverted hex moves: L-BFGS-B on the foldover-free energy
    (:func:`foldover.map_energy`, Garanzha et al.'s eps continuation) of all eight corners of the
    hexes around them, each corner's three edges over h its Jacobian (a cube of edge h ideal).
    The vertices of boundary quads within ``tolerance * h`` of the surface (the judge's test,
    :func:`quad_surface_distances`) stay near it: from its closest surface point such a vertex
    moves freely in the directions its boundary quads leave free (tangent plane, crease line) and
    within ``slack * h`` in the others (bounds), and after each round it goes back to within
    ``slack * h`` of its closest surface point. The other vertices (interior ones, those of boundary
    quads off the surface only, rims of holes inside the domain) move freely.

    The moving vertices split into groups joined by shared hexes; a group's move is kept only if its
    hexes end better (fewer inverted ones; or as many and fewer boundary quads beyond the tolerance;
    or as many of both and a higher lowest SJ) and none of its boundary quads within the tolerance
    ends beyond it, and its hexes' volume shrinks by at most ``shrink`` of it (the judge's
    coverage). The groups whose move took boundary quads beyond the tolerance and that are still
    inverted are solved again (up to 3 times; per group the best try is kept), and so are those with
    quads up to 0.5 h beyond it: first with a penalty on the judge's samples of the quads up to 0.5
    h from the surface leaving it (the corners' bounds alone let a quad's edges leave it: on HexMe
    n11u the untangled quads across a concave crease cut it by 0.15 h; and it brings quads beyond
    the tolerance back: s15u), then also with the stray quads' vertices pinned where they were (on
    HexMe s08u one such quad cost its group of 11 inverted hexes the move to 2). The hexes still
    inverted are tried again with the next, smaller, slack of ``slacks`` (the first, 0.08 h, opens
    the doublets on curved parts that 0.05 h leaves: s10u 11 to none). Groups of more than
    ``max_group`` moving vertices (large tangled regions: 3k-5k vertices around 57-185 inverted
    hexes on HexMe n01u and s16u, where L-BFGS untangled none at 10-90 CPU s) are left as they are;
    the largest that gained on the HexMe fields had 839 vertices (s11u, 15 inverted hexes to none).

    vertices (n, 3); hexes (k, 8) VTK order; hex_size h; surface (vertices (s, 3), triangles (t, 3)),
    the domain's surface; only: optional (n,) bool, then only the inverted hexes with a vertex in
    it are untangled (and only the vertices around them move); budget: optional
    :class:`SolveBudget` the solves draw on (each gets at most the evaluations left). Returns
    (vertices (n, 3) new array, inverted hexes before, after: of the whole mesh).
    """
    V = np.array(vertices, dtype=np.float64)
    hexes = np.asarray(hexes, dtype=np.int64)
    h = float(hex_size)
    if any(not 0 <= s < tolerance for s in slacks):
        raise ValueError(f"slacks must lie in [0, tolerance={tolerance}), got {slacks}")
    sv, st = (np.asarray(a) for a in surface)
    before = int(np.count_nonzero(scaled_jacobians(V, hexes).min(axis=1) <= 0))
    if before == 0:
        return V, 0, 0
    bq = boundary_quads(hexes)[0]
    after = before
    for slack in slacks:
        V, after = _slab_pass(V, hexes, bq, h, sv, st, slack=slack, tolerance=tolerance, shrink=shrink,
                              rings=rings, rounds=rounds, iterations=iterations, max_group=max_group, only=only,
                              budget=budget)
        if after == 0:
            break
    return V, before, after


def _slab_pass(V0, hexes, bq, h, sv, st, *, slack, tolerance, shrink, rings, rounds, iterations, max_group,
               retries=3, only=None, budget=None):
    """One try of :func:`untangle_hexes_slab` with one slack: (vertices, inverted hexes after).

    The groups whose move takes boundary quads beyond the tolerance and that are still inverted
    are solved again (up to ``retries`` times), so one stray quad does not cost the whole group
    its gain: first with the quads up to ``_KEEP_REACH * h`` from the surface kept near it
    (:func:`_slab_solve`'s ``keep``), then each time also with the stray quads' vertices pinned
    where they were. The groups with quads that were beyond the tolerance (up to that reach) and
    still are get the first of these tries too."""
    n = len(V0)
    hmin0 = scaled_jacobians(V0, hexes).min(axis=1)
    bad = hmin0 <= 0
    move = np.zeros(n, dtype=bool)
    move[hexes[bad if only is None else bad & np.any(only[hexes], axis=1)].ravel()] = True
    if not move.any():
        return V0.copy(), int(np.count_nonzero(bad))
    move = grow_rings(hexes, move, rings)
    # the groups of moving vertices (joined by shared hexes); too large ones stay
    label = hex_components(hexes, move, n)
    size = np.bincount(label[move])
    move &= size[np.maximum(label, 0)] <= max_group
    if not move.any():
        return V0.copy(), int(np.count_nonzero(bad))
    label = np.where(move, label, -1)
    bq = bq[np.any(move[bq], axis=1)]  # the boundary quads a move can change
    # exact up to the penalty's reach only (quality.surface_distances's ``upper``)
    d0 = quad_surface_distances(V0, bq, sv, st, upper=_KEEP_REACH * h)
    near = np.zeros(n, dtype=bool)
    near[bq[d0 <= tolerance * h].ravel()] = True
    was_near, in_reach = d0 <= tolerance * h, d0 <= _KEEP_REACH * h

    def off(V):
        return quad_surface_distances(V, bq, sv, st, upper=tolerance * h) > tolerance * h
    m = int(label.max()) + 1
    hex_label = label[hexes].max(axis=1)  # a hex touches the moving vertices of one group at most
    g = hex_label >= 0
    quad_label = label[bq].max(axis=1)
    qg = quad_label >= 0

    def per_group(V, beyond):
        """Per group, given its quads ``beyond`` the tolerance: inverted hexes, quads beyond the
        tolerance (of those within the penalty's reach before), lowest SJ, and whether the move is
        allowed: none of its quads newly beyond the tolerance, its hexes' volume (the judge's
        coverage) shrunk by at most ``shrink`` of it."""
        hmin = scaled_jacobians(V, hexes[g]).min(axis=1)
        bad_ = np.bincount(hex_label[g], weights=hmin <= 0, minlength=m)
        low = np.full(m, np.inf)
        np.minimum.at(low, hex_label[g], hmin)
        strays = np.bincount(quad_label[qg], weights=(beyond & in_reach)[qg], minlength=m)
        spoilt = np.bincount(quad_label[qg], weights=(beyond & was_near)[qg], minlength=m) > 0
        vol = np.bincount(hex_label[g], weights=hex_volumes(V, hexes[g]), minlength=m)
        return bad_, strays, low, ~spoilt & (vol >= (1 - shrink) * vol0)

    vol0 = np.bincount(hex_label[g], weights=hex_volumes(V0, hexes[g]), minlength=m)
    best_bad, best_strays, best_low, _ = per_group(V0, ~was_near)
    out = V0.copy()
    pinned = np.zeros(n, dtype=bool)
    active, keep = move, None
    for _ in range(retries + 1):
        V = _slab_solve(V0, hexes, bq, h, sv, st, active & ~pinned, near, slack=slack, rounds=rounds,
                        iterations=iterations, keep=keep, tolerance=tolerance, budget=budget)
        beyond = off(V)
        newly_off = beyond & was_near
        spoilt = np.bincount(quad_label[qg], weights=newly_off[qg], minlength=m) > 0
        new_pins = bq[newly_off].ravel()
        for _ in range(4):  # this try's quads beyond the tolerance go back (undoing can chain)
            if not newly_off.any():
                break
            undo = bq[newly_off].ravel()
            V[undo] = V0[undo]
            beyond = off(V)
            newly_off = beyond & was_near
        # per group, the best try: fewer inverted hexes, or as many and fewer quads beyond the
        # tolerance, or as many of both and a higher lowest SJ
        bad_, strays, low, ok = per_group(V, beyond)
        better = ok & ((bad_ < best_bad) | ((bad_ == best_bad) & (
            (strays < best_strays) | ((strays == best_strays) & (low > best_low)))))
        take = (label >= 0) & better[np.maximum(label, 0)]
        out[take] = V[take]
        best_bad[better], best_strays[better], best_low[better] = bad_[better], strays[better], low[better]
        # again only the groups still inverted whose quads this try took beyond the tolerance,
        # first with the quads near the surface kept there (the penalty of :func:`_slab_solve`;
        # also the groups whose quads were beyond it before, if not too far: it may bring them
        # back), then also with the stray quads' vertices pinned where they were
        if keep is None:
            keep = bq[in_reach]
            again = (spoilt & (best_bad > 0)) | (best_strays > 0)
        else:
            pinned[new_pins] = True
            again = spoilt & (best_bad > 0)
        active = (label >= 0) & again[np.maximum(label, 0)]
        if not (active & ~pinned).any():
            break
    V = out
    return V, int(np.count_nonzero(scaled_jacobians(V, hexes).min(axis=1) <= 0))


def _slab_solve(V0, hexes, bq, h, sv, st, move, near, *, slack, rounds, iterations, keep=None, tolerance=0.1,
                budget=None):
    """The vertices ``move`` (n,) bool moved by L-BFGS-B on the foldover-free energy of their
    hexes, those in ``near`` (n,) bool kept within ``slack * h`` of the surface: (n, 3) new array.

    keep : optional (q, 4) int, boundary quads to keep within ``tolerance * h`` of the surface: the
        judge's samples of each (:func:`quality.quad_samples`) pay a quadratic penalty beyond
        ``_KEEP_FROM`` of the tolerance from it (``_KEEP_WEIGHT`` corners' ideal energy at the
        tolerance; :class:`_KeepPenalty`). The corners' bounds alone let a quad's edge midpoints
        and centre leave the surface: across a concave crease the untangled quads cut the corner
        (HexMe n11u: 0.15 h, every inverted hex untangled); and the corners of free vertices (of
        quads beyond the tolerance only) have no bounds."""
    from scipy.optimize import minimize

    from .closest import closest_points_on_triangles
    from .foldover import map_energy

    n = len(V0)
    if not move.any():
        return V0.copy()
    H = hexes[np.any(move[hexes], axis=1)]
    idx = np.flatnonzero(move)
    surf = near[idx]
    r = slack * h

    def frames(V):
        """Per moving vertex: base point, orthonormal directions (p, 3, 3) as columns, and which
        of them are bounded (p, 3)."""
        P = V[bq]
        qn = quad_normals(P)
        N = np.zeros((n, 3, 3))
        for k in range(4):
            np.add.at(N, bq[:, k], qn[:, :, None] * qn[:, None, :])
        ev, vec = np.linalg.eigh(N[idx])
        bounded = (ev > 0.25 * np.maximum(ev[:, 2:], 1e-300)) & surf[:, None]
        base = V[idx].copy()
        if surf.any():
            base[surf] = closest_points_on_triangles(V[idx[surf]], sv, st)[0]
        return base, vec, bounded

    corner_v = H[:, :, None]
    nbr_v = H[:, _CORNER_NEIGHBOURS]
    penalty = None
    if keep is not None and np.any(move[keep]):
        # the corners of the vertices near the surface are bounded; those of the others pay too
        penalty = _KeepPenalty(keep[np.any(move[keep], axis=1)], sv, st, n, start=_KEEP_FROM * tolerance * h,
                               tolerance=tolerance * h, free=move & ~near)
    # the vertices each edge-vector derivative goes to, + for the neighbour, - for the corner
    grad_to = np.concatenate([nbr_v.reshape(-1), np.repeat(H.reshape(-1), 3)])

    def energy(z, V, base, B, eps, pen, triangles):
        W = V.copy()
        W[idx] = base + np.einsum("pij,pj->pi", B, z.reshape(-1, 3))
        J = (W[nbr_v] - W[corner_v]).reshape(-1, 3, 3).transpose(0, 2, 1) / h  # columns: the edges
        E, G = map_energy(J, np.ones(len(J)), eps)
        G = G.transpose(0, 2, 1).reshape(len(H), 8, 3, 3) / h  # d E / d edge vector
        G = G.reshape(-1, 3)
        # the sums np.add.at forms, in the same order, 5x faster
        grad = np.stack([np.bincount(grad_to, weights=np.concatenate([G[:, c], -G[:, c]]), minlength=n)
                         for c in range(3)], axis=1)
        if penalty is not None:
            Ek, Gk = penalty(W, triangles)
            E, grad = E + Ek, grad + Gk
        # leaving the surface costs about one corner's ideal energy at the slab's edge: the
        # vertices leave it where a hex needs it, not to shrink the hexes
        return E + float(pen @ (z * z)), np.einsum("pij,pi->pj", B, grad[idx]).ravel() + 2 * pen * z

    V = V0.copy()
    eps = max(0.1, 2 * abs(min(float(scaled_jacobians(V, H).min()), 0.0)))
    for _ in range(rounds):
        base, B, bounded = frames(V)
        z0 = np.einsum("pij,pi->pj", B, V[idx] - base)  # the current offsets from the base points
        lim = np.broadcast_to(r / np.sqrt(np.maximum(bounded.sum(axis=1, keepdims=True), 1)), bounded.shape)
        z0 = np.where(bounded, np.clip(z0, -lim, lim), z0)
        bounds = [(-l, l) if b else (None, None) for l, b in zip(lim.ravel(), bounded.ravel())]
        pen = np.where(bounded, 1.0 / (r * r), 0.0).ravel() if r > 0 else np.zeros(bounded.size)
        # each sample's candidate closest triangles, for this round (the moves of one are short)
        triangles = None if penalty is None else penalty.candidates(V)
        options = {"maxiter": iterations}
        if budget is not None:
            options["maxfun"] = min(_MAXFUN, budget.evaluations(len(idx)))
            if options["maxfun"] == 0:
                break
        res = minimize(energy, z0.ravel(), args=(V, base, B, eps, pen, triangles), jac=True, method="L-BFGS-B",
                       bounds=bounds, options=options)
        if budget is not None:
            budget.spend(res.nfev, len(idx))
        V = V.copy()
        V[idx] = base + np.einsum("pij,pj->pi", B, res.x.reshape(-1, 3))
        if surf.any():  # the free directions leave a curved surface: back to within r of it
            s = idx[surf]
            c = closest_points_on_triangles(V[s], sv, st)[0]
            off = V[s] - c
            d = np.linalg.norm(off, axis=1)
            V[s] = c + off * np.minimum(1.0, r / np.maximum(d, 1e-300))[:, None]
        if scaled_jacobians(V, H).min() > 0:
            break
        eps *= 0.3
    return V


class _KeepPenalty:
    """The penalty of :func:`_slab_solve`'s ``keep``: each of the judge's samples of the quads
    ``quads`` (q, 4) int (:data:`_SAMPLE_WEIGHTS`: edge midpoints and centre, and the corners at
    the vertices ``free`` (n,) bool, if given) pays ``weight / (tolerance - start)^2 * (d - start)^2``
    where its distance d from the surface (vertices sv, triangles st) exceeds ``start`` (``weight``
    at the tolerance), over n vertices."""

    def __init__(self, quads, sv, st, n, *, start, tolerance, free=None, weight=_KEEP_WEIGHT,
                 candidates=_KEEP_CANDIDATES):
        if not 0 <= start < tolerance:
            raise ValueError(f"start must lie in [0, tolerance={tolerance}), got {start}")
        self.quads, self.n, self.start = np.asarray(quads, dtype=np.int64), n, float(start)
        self.scale = weight / (tolerance - start) ** 2
        self.T = np.asarray(sv, dtype=np.float64)[np.asarray(st, dtype=np.int64)]
        self.k = min(candidates, len(self.T))
        self.tree = cKDTree(self.T.mean(axis=1))
        # the samples: (quad, sample) pairs, sample weights (p, 4)
        use = np.ones((len(self.quads), len(_SAMPLE_WEIGHTS)), dtype=bool)
        use[:, _CORNER_SAMPLES] = False if free is None else np.asarray(free, dtype=bool)[self.quads]
        self.of, which = np.nonzero(use)
        self.sample_weights = _SAMPLE_WEIGHTS[which]
        # the corner (vertex) and the bilinear weight of each (sample, corner) pair, sample-major
        self.to = self.quads[self.of].ravel()
        self.weights = self.sample_weights.ravel()

    def samples(self, W):
        """(p, 3) the samples of the quads at vertices W (n, 3)."""
        return np.einsum("pk,pki->pi", self.sample_weights, W[self.quads[self.of]])

    def candidates(self, W):
        """The triangles whose centroids are nearest each sample, the ones :meth:`__call__`
        measures the distance to (fixed for one solve: its moves are short): their three corners,
        component-major (3, p, k) arrays each, gathered once per solve."""
        cand = self.tree.query(self.samples(W), k=self.k)[1].reshape(-1, self.k)
        T = self.T[cand]  # (p, k, 3, 3)
        return tuple(np.ascontiguousarray(np.moveaxis(T[:, :, i], -1, 0)) for i in range(3))

    def __call__(self, W, corners):
        """(penalty float, its gradient (n, 3)) at vertices W, the distances to the triangles of
        :meth:`candidates`' ``corners``."""
        from .closest import _closest_component_major

        S = self.samples(W)
        a, b, c = corners
        q = _closest_component_major(np.broadcast_to(S.T[:, :, None], a.shape), a, b, c)
        q = np.ascontiguousarray(np.moveaxis(q, 0, -1))  # (p, k, 3)
        dd = np.linalg.norm(q - S[:, None], axis=-1)
        rows = np.arange(len(S))
        best = np.argmin(dd, axis=1)
        c, d = q[rows, best], dd[rows, best]
        x = np.maximum(d - self.start, 0.0)
        # the distance's gradient: from the closest point to the sample, over d
        g = (2 * self.scale * x / np.maximum(d, 1e-300))[:, None] * (S - c)
        grad = np.stack([np.bincount(self.to, weights=self.weights * np.repeat(g[:, i], 4), minlength=self.n)
                         for i in range(3)], axis=1)
        return self.scale * float(x @ x), grad


def split_pinches(vertices, hexes, *, hex_size, surface, inverted):
    """The pinched vertices of the hexes still inverted split, one copy per fan
    (:func:`fins.split_pinched_vertices`), and the hexes around them untangled again
    (:func:`untangle_hexes_slab`), kept where fewer than ``inverted`` hexes are then inverted.

    Returns (vertices (n', 3), hexes (m, 8), source (n',) the old index of each vertex, the
    inverted hexes after); the inputs, ``arange(n)`` and ``inverted`` where it does not gain."""
    V = np.asarray(vertices, dtype=np.float64)
    at = np.zeros(len(V), dtype=bool)
    at[hexes[scaled_jacobians(V, hexes).min(axis=1) <= 0].ravel()] = True
    V2, H2, source, split = split_pinched_vertices(V, hexes, at)
    if len(V2) > len(V):
        V2, _, after = untangle_hexes_slab(V2, H2, hex_size=hex_size, surface=surface, only=split)
        if after < inverted:
            return V2, H2, source, after
    return V, hexes, np.arange(len(V)), inverted

