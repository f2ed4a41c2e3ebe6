"""The Newton kernel of the fast projection: safeguarded Newton ascent of the search objective.

Every step solves (mu I - H) w = grad with mu >= 0 just past the largest Hessian eigenvalue (so
the local model is concave), limits |w| by a per-candidate trust radius, and is accepted only if
F does not decrease (otherwise the radius shrinks by 4; accepted steps let it grow). The same step
drives two ascents:

* :func:`polish`: k candidates per frame, pruned to the best ``keep`` after a few steps
  (exponential update, batched evaluation);
* :func:`newton_ascent`: one candidate per frame, stopping frames that are stationary (Cayley
  update, per-frame evaluation; the cheap path of the adaptive search).

Arrays are component-major as in :mod:`.objective`.
"""

import numpy as np

from .objective import evaluate, evaluate_single
from .retractions import cayley, rotate

__all__ = ["RADIUS", "GRAD_TOL", "STOP_TOL", "max_eigenvalue", "newton_direction", "hess_times",
           "polish", "newton_ascent"]

_SHIFT = 1e-6
_MU_FACTOR = 2.5
#: default trust radius (radians) of the first step
RADIUS = 0.2
#: a frame whose gradient norm is above this after its ascent is treated as not converged
GRAD_TOL = 1e-9
#: one-candidate ascents stop a frame below this gradient norm (well below GRAD_TOL: one more step at
#: quadratic convergence pins flat directions of near-degenerate maxima)
STOP_TOL = 1e-12


def max_eigenvalue(h):
    """Largest eigenvalue of symmetric 3x3 matrices given by entries h (6, ...), closed form."""
    a, b, c, d, e, f = h
    m = (a + b + c) / 3.0
    a, b, c = a - m, b - m, c - m
    p = np.sqrt(np.maximum((a * a + b * b + c * c + 2.0 * (d * d + e * e + f * f)) / 6.0, 1e-200))
    det = a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e)
    r = np.clip(det / (2.0 * p**3), -1.0, 1.0)
    return m + 2.0 * p * np.cos(np.arccos(r) / 3.0)


def _solve_shifted(h, g, mu):
    """Solve (mu I - H) w = g with H from entries h (6, ...), g (3, ...); mu I - H positive definite."""
    a, b, c = mu - h[0], mu - h[1], mu - h[2]
    d, e, f = -h[3], -h[4], -h[5]
    i00, i11, i22 = b * c - f * f, a * c - e * e, a * b - d * d
    i01, i02, i12 = e * f - d * c, d * f - e * b, d * e - a * f
    det = a * i00 + d * i01 + e * i02
    g0, g1, g2 = g
    return np.stack([i00 * g0 + i01 * g1 + i02 * g2, i01 * g0 + i11 * g1 + i12 * g2,
                     i02 * g0 + i12 * g1 + i22 * g2]) / det


def newton_direction(hess, grad):
    """Regularized Newton step w (3, M) = (mu I - H)^-1 grad from Hessian entries (6, M) and
    gradients (3, M), mu just past the largest eigenvalue of H (and >= 0)."""
    mu = np.maximum(0.0, _MU_FACTOR * max_eigenvalue(hess)) + _SHIFT * (np.abs(hess).max(axis=0) + 1e-300)
    return _solve_shifted(hess, grad, mu)


def hess_times(h, w):
    """H w for H given by entries h (6, ...) and w (3, ...)."""
    return np.stack([h[0] * w[0] + h[3] * w[1] + h[4] * w[2], h[3] * w[0] + h[1] * w[1] + h[5] * w[2],
                     h[4] * w[0] + h[5] * w[1] + h[2] * w[2]])


def _safeguarded_step(R, state, radius, evaluate_at, retract):
    """One trust-region Newton step of every candidate. ``state`` = (F, grad, hess, b) at R (3, 3, M),
    ``radius`` (M,), ``evaluate_at(R)`` gives the state at new rotations.

    Returns (R, state, radius, step) after the step; rejected candidates keep their rotation and
    state and report step 0.
    """
    F, grad, hess, b = state
    w = newton_direction(hess, grad)
    norm = np.sqrt((w * w).sum(axis=0))
    step = np.minimum(norm, radius)
    w *= step / np.maximum(norm, 1e-300)
    R_new = retract(w, R)
    F_new, grad_new, hess_new, b_new = evaluate_at(R_new)
    ok = F_new >= F - 1e-15 * np.abs(F)
    bad = np.flatnonzero(~ok)  # usually few: restore those instead of selecting everything
    if len(bad):
        R_new[..., bad] = R[..., bad]
        F_new[bad] = F[bad]
        grad_new[..., bad] = grad[..., bad]
        hess_new[..., bad] = hess[..., bad]
        if b is not None:
            b_new[..., bad] = b[..., bad]
        step[bad] = 0.0
    radius = np.where(ok, np.maximum(radius, 2.0 * step), 0.25 * radius)
    return R_new, (F_new, grad_new, hess_new, b_new), radius, step


def _take(arrays, idx):
    return [None if a is None else np.take(a, idx, axis=-1) for a in arrays]


def polish(variety, Zm, R, k, *, start=None, iterations=5, radius=None, keep=None, prune_after=1):
    """Safeguarded Newton ascent of F from candidate rotations R (3, 3, M), k candidates per frame.

    Zm (n, 15, 10) are the frames' monomial operators. ``start`` optionally gives (F, grad, hess, b)
    at R. After ``prune_after`` steps only the best ``keep`` candidates per frame are refined.
    Returns (R (3, 3, M'), F (M',), b (3, M') | None, k', grad (3, M')) for the remaining
    candidates, M' = n k'.
    """
    state = evaluate(variety, Zm, R, k) if start is None else start
    radius = np.full(state[0].shape, RADIUS if radius is None else float(radius))
    for it in range(iterations):
        if keep is not None and it == prune_after and keep < k:
            # rank by the value the Newton model predicts at its maximum, not by the current value:
            # candidates converging to different local maxima that differ by ~1e-5 are not yet
            # ordered correctly after a few steps, their predictions are
            F, grad, hess, b = state
            n = F.shape[0] // k
            w = newton_direction(hess, grad)
            predicted = F + (grad * w).sum(axis=0) + 0.5 * (w * hess_times(hess, w)).sum(axis=0)
            order = np.argsort(-predicted.reshape(n, k), axis=1)[:, :keep]
            idx = (order + k * np.arange(n)[:, None]).reshape(-1)
            R, F, grad, hess, b, radius = _take((R, F, grad, hess, b, radius), idx)
            state = (F, grad, hess, b)
            k = keep
        R, state, radius, _ = _safeguarded_step(R, state, radius, lambda R_, k=k: evaluate(variety, Zm, R_, k),
                                                rotate)
    F, grad, _, b = state
    return R, F, b, k, grad


def newton_ascent(variety, Zm, R, state, iterations, radius):
    """Safeguarded Newton ascent of one candidate per frame: R (3, 3, n), ``state`` = (F, grad,
    hess, b) at R, Zm (n, 15, 10).

    Frames whose gradient is below ``STOP_TOL`` stop; the working arrays are compacted to the
    still moving frames whenever those are fewer than half (so gathers are rare). Returns
    (R, F, grad, b, travelled) with ``travelled`` (n,) the summed accepted step lengths (an upper
    bound of the rotation angle between start and end).
    """
    F, grad, hess, b = state
    n = F.shape[0]
    out = [R.copy(), F.copy(), grad.copy(), None if b is None else b.copy(), np.zeros(n)]
    ids = np.arange(n)  # frames in the working arrays
    work = [R, F, grad, hess, b, np.full(n, float(radius)), np.zeros(n), Zm]

    def write_back():
        R_w, F_w, g_w, _, b_w, _, t_w, _ = work
        out[0][:, :, ids], out[1][ids], out[2][:, ids], out[4][ids] = R_w, F_w, g_w, t_w
        if b_w is not None:
            out[3][:, ids] = b_w

    for _ in range(iterations):
        g_w = work[2]
        moving = (g_w * g_w).sum(axis=0) > STOP_TOL**2
        count = int(np.count_nonzero(moving))
        if count == 0:
            break
        if count < len(ids) // 2:
            write_back()
            ids = ids[moving]
            work = [None if a is None else a[..., moving] for a in work[:7]] + [work[7][moving]]
        R_w, F_w, g_w, h_w, b_w, rad, trav, Z_w = work
        R_new, state, rad, step = _safeguarded_step(R_w, (F_w, g_w, h_w, b_w), rad,
                                                    lambda R_, Z=Z_w: evaluate_single(variety, Z, R_), cayley)
        work = [R_new, *state, rad, trav + step, Z_w]
    write_back()
    return tuple(out)
