"""The fast projection: seed search plus Newton polish, adaptive per frame (the default projector).

We score a fixed, well-spread set of seed rotations covering SO(3)/O (:mod:`.seeds`) with one
matrix product and Newton-polish the best seed (:mod:`.newton`). A local maximum exceeds the best
seed of its basin by at most ~ curvature x covering radius^2 / 2, so further basins are polished,
one seed at a time, only on the frames where an unexplored seed scores within a calibrated margin
of the best value found (a few percent of frames); frames still open after a few rounds, or whose
polish wandered or did not converge, get the exhaustive search (6 diverse seeds per frame).
Everything is vectorized over frames; chunks of frames bound memory and can run on two threads
(:mod:`.chunks`). scripts/check_projection_exactness.py and scripts/bench_projection.py measure
its agreement with the certified SDP and its throughput.
"""

import numpy as np

from .chunks import DEFAULT_WORKERS, chunk_size, for_each_chunk
from .newton import GRAD_TOL, RADIUS, newton_ascent, polish
from .objective import (combine_weighted, evaluate_single, frame_coeffs, frames_from_axis_values,
                        monomial_operators, normalize, target_operators)
from .seeds import (NEIGHBOUR_RADIUS, diverse_top, seed_features, seed_neighbour_lists, seed_neighbours,
                    seed_scores)

__all__ = ["project_fast", "polish_rotations"]

_POOL = 16
_EXTRA_ITERATIONS = 12
_SINGLE_ITERATIONS = 10
_TRAVEL_LIMIT = 0.25
_ROUNDS = 3
_FOUND_RADIUS = NEIGHBOUR_RADIUS  # 1.0 already lets an odeco frame miss its optimum


def _exhaustive_chunk(variety, y, scores, seeds, candidates, keep, iterations, prune_after):
    """Polish the ``candidates`` best diverse seeds of every frame -> (R (3, 3, n), F (n,), b | None)."""
    R_seed, C_seed, Q_seed = seed_features(seeds)
    n = len(y)
    k = min(candidates, seeds)
    top = diverse_top(scores, k, seeds, NEIGHBOUR_RADIUS, _POOL).reshape(-1)  # frame-major candidates
    # value, gradient and Hessian at the seeds from their precomputed coefficients
    Z = target_operators(variety, y)
    if not variety.has_weights:
        out = np.matmul(Q_seed[top].reshape(n, k, 9), Z).reshape(n * k, 10).T
        start = (out[0], out[1:4], out[4:], None)
    else:
        out = np.matmul(C_seed[top].reshape(n, 3 * k, 15), Z).reshape(n, k, 3, 10)
        out = out.transpose(3, 2, 0, 1).reshape(10, 3, n * k)
        start = combine_weighted(variety, out[0], out[1:4], out[4:])
    R0 = np.ascontiguousarray(np.moveaxis(R_seed[top], 0, -1))
    Zm = monomial_operators(variety, y)
    R, F, b, k, grad = polish(variety, Zm, R0, k, start=start, iterations=iterations, keep=keep,
                              prune_after=prune_after)
    best = np.argmax(F.reshape(n, k), axis=1) + k * np.arange(n)
    R, F, grad = R[:, :, best], F[best], grad[:, best]
    b = None if b is None else b[:, best]
    # near-degenerate maxima (a nearly flat Hessian direction) make Newton converge slowly: give the
    # few frames whose best candidate is not yet stationary extra steps
    slow = np.flatnonzero(np.sqrt((grad * grad).sum(axis=0)) > GRAD_TOL)
    if len(slow):
        R_s, F_s, b_s, _, _ = polish(variety, Zm[slow], R[:, :, slow], 1, iterations=_EXTRA_ITERATIONS, radius=0.05)
        better = F_s >= F[slow]
        R[:, :, slow[better]] = R_s[:, :, better]
        F[slow[better]] = F_s[better]
        if b is not None:
            b[:, slow[better]] = b_s[:, better]
    return R, F, b


def _merge(R, F, b, idx, R_new, F_new, b_new):
    """Replace frames idx of (R, F, b) by the new results where those are better (in place)."""
    better = F_new > F[idx]
    sel = idx[better]
    R[:, :, sel] = R_new[:, :, better]
    F[sel] = F_new[better]
    if b is not None:
        b[:, sel] = b_new[:, better]
    return better


def _ascend_one(variety, Zm, R):
    """Newton ascent of one start rotation per frame, R (n, 3, 3) -> newton_ascent's result."""
    R = np.ascontiguousarray(np.moveaxis(R, 0, -1))
    return newton_ascent(variety, Zm, R, evaluate_single(variety, Zm, R), _SINGLE_ITERATIONS, RADIUS)


def _search_chunk(variety, y, seeds, candidates, keep, iterations, prune_after, adaptive=True, initial=None):
    """Unit targets y (n, D) (and optional warm-start rotations (n, 3, 3)) -> best rotations
    (n, 3, 3) and axis values b (n, 3) or None.

    adaptive: Newton from the single best seed, then the exhaustive search only on the frames where
    another basin might still be higher, i.e. where a seed outside the top seed's neighbourhood
    scores within ``margin`` of the polished value (a local maximum exceeds the best seed
    of its basin by at most ~ curvature x covering radius^2 / 2), where the polish wandered off the
    top seed's neighbourhood, or where it has not converged.
    """
    n = len(y)
    scores = seed_scores(variety, y, seeds)
    margin = variety.seed_margin * max(1.0, (variety.seed_count / seeds) ** (2.0 / 3.0))
    if not adaptive:
        R, F, b = _exhaustive_chunk(variety, y, scores, seeds, candidates, keep, iterations, prune_after)
        return np.moveaxis(R, -1, 0), None if b is None else b.T
    R_seed = seed_features(seeds)[0]
    rows = np.arange(n)
    top = np.argmax(scores, axis=1)
    Zm = monomial_operators(variety, y)
    R, F, grad, b, travelled = _ascend_one(variety, Zm, R_seed[top])
    unconverged = np.sqrt((grad * grad).sum(axis=0)) > GRAD_TOL
    if initial is not None:
        R_w, F_w, g_w, b_w, _ = _ascend_one(variety, Zm, initial)
        better = _merge(R, F, b, rows, R_w, F_w, b_w)
        unconverged[better] = np.sqrt((g_w[:, better] ** 2).sum(axis=0)) > GRAD_TOL
    nb = seed_neighbour_lists(seeds, NEIGHBOUR_RADIUS)
    # further basins, one seed at a time, on the frames where one might still be higher. A seed
    # counts as explored once it is within the neighbour radius of a polished local maximum, or
    # of a start seed whose polish stayed in its neighbourhood.
    Q_seed = seed_features(seeds)[2]
    cos_near = 1.0 - 0.5 * _FOUND_RADIUS**2  # |q - Q_s| < radius for unit q, Q_s
    exhaustive = (travelled > _TRAVEL_LIMIT) | unconverged
    scores[rows[:, None], nb[top]] = -np.inf
    open_ = ~exhaustive & (scores.max(axis=1) > F - margin)
    idx, masked, R_found = rows[open_], scores[open_], R[:, :, open_]
    for round_ in range(_ROUNDS + 1):
        if len(idx) == 0:
            break
        near_found = frame_coeffs(np.moveaxis(R_found, -1, 0)) @ Q_seed.T > cos_near
        masked[near_found] = -np.inf
        open_ = masked.max(axis=1) > F[idx] - margin
        idx, masked = idx[open_], masked[open_]
        if round_ == _ROUNDS or len(idx) == 0:
            exhaustive[idx] = True
            break
        sub_rows = np.arange(len(idx))
        seed = np.argmax(masked, axis=1)
        R_found, F_s, g_s, b_s, t_s = _ascend_one(variety, Zm[idx], R_seed[seed])
        _merge(R, F, b, idx, R_found, F_s, b_s)
        exhaustive[idx] |= np.sqrt((g_s * g_s).sum(axis=0)) > GRAD_TOL
        stayed = t_s <= _TRAVEL_LIMIT
        masked[sub_rows[stayed, None], nb[seed[stayed]]] = -np.inf
        masked[sub_rows, seed] = -np.inf
    flagged = np.flatnonzero(exhaustive)
    if len(flagged):
        sub = y[flagged]
        R_x, F_x, b_x = _exhaustive_chunk(variety, sub, seed_scores(variety, sub, seeds), seeds,
                                          candidates, keep, iterations, prune_after)
        _merge(R, F, b, flagged, R_x, F_x, b_x)
    return np.moveaxis(R, -1, 0), None if b is None else b.T


def project_fast(variety, y, *, seeds=None, candidates=6, keep=6, iterations=5, prune_after=4,
                 workers=DEFAULT_WORKERS, adaptive=True, initial=None, return_frames=False):
    """Nearest frames of ``variety`` to validated targets.

    Parameters
    ----------
    variety : Variety
    y : (N, d) array
    seeds : number of seed rotations (default ``variety.seed_count``).
    candidates, keep, iterations, prune_after : the exhaustive search polishes the ``candidates``
        best diverse seeds for ``prune_after`` steps, then the best ``keep`` of those for the
        remaining ``iterations``, with extra steps where still not stationary.
    workers : threads over chunks of frames.
    adaptive : Newton from the best seed, exhaustive search only where another basin might be
        higher; False runs the exhaustive search on every frame.
    initial : (N, 3, 3) rotations or None; warm starts (e.g. the previous iterate's frames)
        polished as additional candidates; they never replace the seed search, so the result is
        never worse than without them.
    return_frames : also return ``(rotations (N, 3, 3), weights (N, 3) or None)``.

    Returns
    -------
    q : (N, d) array, or ``(q, (rotations, weights))``. y = 0 gives the identity frame (q0 for
    varieties without weights, q = 0 on a cone).
    """
    seeds = variety.seed_count if seeds is None else seeds
    u, norms, zero = normalize(y)
    N = len(u)
    R = np.empty((N, 3, 3))
    b = np.empty((N, 3))
    seed_features(seeds)  # build the caches before threads start
    seed_neighbours(seeds, NEIGHBOUR_RADIUS)
    seed_neighbour_lists(seeds, NEIGHBOUR_RADIUS)

    def run(start, stop):
        R_c, b_c = _search_chunk(variety, u[start:stop], seeds, candidates, keep, iterations, prune_after,
                                 adaptive, None if initial is None else initial[start:stop])
        R[start:stop] = R_c
        if b_c is not None:
            b[start:stop] = b_c

    for_each_chunk(run, N, chunk_size(N, workers), workers)
    q, weights = frames_from_axis_values(variety, R, b, norms, zero)
    return (q, (R, weights)) if return_frames else q


def polish_rotations(variety, R, y, *, iterations=8, radius=0.05):
    """Newton-polish rotations R (N, 3, 3) to the nearby local optimum for targets y (N, d).

    Returns (q (N, d), R (N, 3, 3), weights (N, 3) or None).
    """
    u, norms, zero = normalize(y)
    Zm = monomial_operators(variety, u)
    R, _, b, _, _ = polish(variety, Zm, np.ascontiguousarray(np.moveaxis(R, 0, -1)), 1,
                           iterations=iterations, radius=radius)
    R = np.moveaxis(R, -1, 0).copy()
    q, weights = frames_from_axis_values(variety, R, None if b is None else b.T, norms, zero)
    return q, R, weights
