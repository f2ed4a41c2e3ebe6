"""Batched numpy projection onto the octahedral and odeco varieties (the default projector).

Idea
----
By Funk-Hecke, the frame with axes r_1, r_2, r_3 (columns of R) has coefficients
``c(R) = sum_k W * Y(r_k)`` where Y is the SH basis and W the per-band weights of t^4
(``AXIS_WEIGHTS``). Hence, for any y, ``b_k(R) = <W * Y(r_k), y> = p_y(r_k)`` with the quartic
``p_y = (W * y) . Y``: a frame's inner products with y are the quartic p_y evaluated at its axes.

* octahedral: |rho(R) q0| = 1, so the nearest frame maximizes ``F(R) = sum_k b_k``;
* odeco: q = sum_k lam_k c(r_k) is linear in lam with a Gram matrix G = AXIS_COEFFS^T AXIS_COEFFS
  that does not depend on R, so the optimal weights are lam = G^-1 b and the nearest frame
  maximizes ``F(R) = b^T G^-1 b`` (|q - y|^2 = |y|^2 - F).

Both F are invariant under the cube group acting on the right. We score a fixed, well-spread set of
seed rotations covering SO(3)/O with one matrix product and Newton-polish the best seed
(safeguarded Newton in angular-velocity coordinates, Cayley retraction R -> cay(hat w) R). Value,
gradient and Hessian are exact and cheap: c(r) is linear in the 15 quartic monomials of the axis
r, and the pullbacks of <c, y> are c . (O_j y) with fixed operators O_j built from the generators
L_k (g_k = <L_k c, y>, H_kl = <(L_k L_l + L_l L_k) c, y> / 2), so per candidate the work is a
monomial evaluation and one (15 x 10) product with a per-frame matrix (no 9 x 9 algebra). A local
maximum exceeds the best seed of its basin by at most ~ curvature x covering radius^2 / 2, so
further basins are polished, one seed at a time, only on the frames where an unexplored seed
scores within a calibrated margin of the best value found (a few percent of frames); frames still
open after a few rounds, or whose polish wandered or did not converge, get the exhaustive search
(6 diverse seeds per frame). Everything is vectorized over frames (component-major arrays);
chunks of frames bound memory and can run on two threads.

Measured (scripts/check_projection_exactness.py, scripts/bench_projection.py): never more than
1e-9 farther than the certified SDP projection on 10^4 Gaussian / positive-quartic targets, and
never farther than a dense exhaustive search on 2 x 10^5 (octahedral) / 10^5 (odeco) Gaussian
targets.
"""

import functools
import os

import numpy as np

from ..core import spherical_harmonics as sh
from ..varieties.octahedral import BAND4_SCALE
from ..varieties.odeco import AXIS_COEFFS
from ..core.rotations import rotations_from_quaternions

__all__ = [
    "AXIS_WEIGHTS", "ODECO_GRAM", "seed_rotations", "project_octahedral", "project_odeco",
    "frame_coeffs", "objective", "polish", "polish_rotations", "project_aligned_octahedral",
    "project_aligned_odeco", "project_reduced_odeco", "polish_reduced_odeco", "hessian_matrix",
]

#: Funk-Hecke weights: band-l coefficients of (r . x)^4 are LAMBDA_l * Y_l(r); divided by the
#: odeco scale so that c(r) = AXIS_WEIGHTS * Y(r) are the odeco coefficients of the axis r.
_LAMBDA = {0: 4 * np.pi / 5, 2: 16 * np.pi / 35, 4: 32 * np.pi / 315}
AXIS_WEIGHTS = np.concatenate([np.full(2 * l + 1, _LAMBDA[l]) for l in (0, 2, 4)]) / BAND4_SCALE
AXIS_WEIGHTS.setflags(write=False)
#: Gram matrix <c(r_k), c(r_l)> of the three axes of any frame (rotation invariant), (3, 3)
ODECO_GRAM = AXIS_COEFFS.T @ AXIS_COEFFS
_ODECO_GRAM_INV = np.linalg.inv(ODECO_GRAM)
_GRAM_INV_R = float(_ODECO_GRAM_INV[0, 1])  # G^-1 = p I + r 1 1^T (the three axes are interchangeable)
_GRAM_INV_P = float(_ODECO_GRAM_INV[0, 0] - _GRAM_INV_R)
_BAND4 = slice(6, 15)
# Frames per chunk: at least _CHUNK_MIN, at most _CHUNK_MAX, else about two chunks per worker
# (large chunks amortize numpy's per-call overhead; measured 93k -> 130k frames/s at 10^5 frames).
_CHUNK_MIN = 4096
_CHUNK_MAX = 25000
_SHIFT = 1e-6
_MU_FACTOR = 2.5
_RADIUS = 0.2
_GRAD_TOL = 1e-9
_STOP_TOL = 1e-12
_NEIGHBOUR_RADIUS = 0.7
_POOL = 16
_EXTRA_ITERATIONS = 12
_SINGLE_ITERATIONS = 10
#: (margin, seed count it was calibrated for): the largest margin needed on 2 x 10^5 octahedral /
#: 10^5 odeco Gaussian targets was 0.044 / 0.016; fewer seeds scale it by (covering radius)^2
_MARGIN = {"octahedral": (0.08, 240), "odeco": (0.025, 480)}
_TRAVEL_LIMIT = 0.25
_ROUNDS = 3
_FOUND_RADIUS = _NEIGHBOUR_RADIUS  # 1.0 already lets an odeco frame miss its optimum


def frame_coeffs(R, weights=None):
    """Coefficients of frames R (M, 3, 3): octahedral (M, 9) if weights is None, else odeco (M, 15)."""
    axes = np.swapaxes(R, -1, -2)  # (M, 3 axes, 3)
    if weights is None:
        return sh.basis(axes, (4,)).sum(axis=-2) * AXIS_WEIGHTS[_BAND4]
    Y = sh.basis(axes, (0, 2, 4), homogeneous=True)  # (M, 3, 15)
    return np.einsum("mkc,mk->mc", Y, weights) * AXIS_WEIGHTS


_EXPONENTS = [(a, b, 4 - a - b) for a in range(4, -1, -1) for b in range(4 - a, -1, -1)]  # 15 quartic monomials
_QUAD = {(2, 0, 0): 0, (0, 2, 0): 1, (0, 0, 2): 2, (1, 1, 0): 3, (1, 0, 1): 4, (0, 1, 1): 5}


def _quartic_as_quadratic_pair(e):
    for q1, i1 in _QUAD.items():
        rest = tuple(a - b for a, b in zip(e, q1))
        if rest in _QUAD:
            return i1, _QUAD[rest]
    raise AssertionError(e)


_PAIRS = [_quartic_as_quadratic_pair(e) for e in _EXPONENTS]


def _monomials(x, y, z):
    """The 15 quartic monomials x^a y^b z^c (order of _EXPONENTS) of equal-shape arrays -> (15, ...)."""
    quad = (x * x, y * y, z * z, x * y, x * z, y * z)
    out = np.empty((15,) + np.shape(x))
    for j, (i1, i2) in enumerate(_PAIRS):
        np.multiply(quad[i1], quad[i2], out=out[j])
    return out


@functools.lru_cache(maxsize=None)
def _monomial_to_axis_coeffs():
    """(15 monomials, 15) matrix M with c(r) = W * Y(r) = mono(r) @ M for unit r."""
    pts = np.random.default_rng(3).standard_normal((60, 3))
    mono = _monomials(pts[:, 0], pts[:, 1], pts[:, 2]).T
    Y = sh.basis(pts, (0, 2, 4), homogeneous=True)
    M = np.linalg.lstsq(mono, Y, rcond=None)[0] * AXIS_WEIGHTS
    M.setflags(write=False)
    return M


_HESS_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


@functools.lru_cache(maxsize=None)
def _derivative_operators(variety):
    """(D, D, 10) operators: [I, -L_k (3), (L_k L_l + L_l L_k)/2 for kl in 11,22,33,12,13,23].

    For a frame point c and target y, c . (op_j y) are the value, gradient and Hessian entries of
    w -> <expm(sum w_k L_k) c, y> at w = 0 (L skew, so <L_k c, y> = -<c, L_k y>); this is the
    rotation R -> exp(hat w) R.
    """
    L = sh.generators(4) if variety == "octahedral" else sh.generators_odeco()
    ops = [np.eye(L.shape[1])] + [-L[k] for k in range(3)]
    ops += [0.5 * (L[k] @ L[l] + L[l] @ L[k]) for k, l in _HESS_PAIRS]
    return np.stack(ops, axis=-1)


@functools.lru_cache(maxsize=None)
def _operator_matrices(variety):
    """Flattened operators: y @ A -> Z (n, D * 10) and y @ B -> Zm (n, 15 * 10)."""
    ops = _derivative_operators(variety)  # (D, D, 10): Z[n, d, j] = sum_e ops[d, e, j] y[n, e]
    D = ops.shape[0]
    A = np.ascontiguousarray(ops.transpose(1, 0, 2).reshape(D, D * 10))
    M = _monomial_to_axis_coeffs()
    M = M[:, _BAND4] if variety == "octahedral" else M
    B = np.ascontiguousarray(np.einsum("md,dej->emj", M, ops).reshape(D, 150))
    for a in (A, B):
        a.setflags(write=False)
    return A, B


def _target_operators(variety, y):
    """Targets y (n, D) -> (n, D, 10): c . Z[n] = value, gradient, Hessian entries for the point c."""
    A, _ = _operator_matrices(variety)
    return (y @ A).reshape(len(y), -1, 10)


def _monomial_operators(variety, y):
    """Targets y (n, D) -> (n, 15, 10): mono(r) @ result does the same for the axis point c(r)."""
    _, B = _operator_matrices(variety)
    return (y @ B).reshape(len(y), 15, 10)


# ---- candidate evaluation, component-major: arrays (..., M) over M = n * k candidates, frame-major
# (candidate m belongs to frame m // k). Rotations are (3, 3, M): R[i, a] is component i of axis a.

def _evaluate(variety, Zm, R, k):
    """Value F (M,), gradient (3, M), Hessian entries (6, M) and axis values b (3, M) | None.

    Zm (n, 15, 10) per-frame monomial operators (unit targets), R (3, 3, M) candidates, k per frame.
    """
    M = R.shape[-1]
    n = M // k
    mono = _monomials(R[0], R[1], R[2])  # (15, 3 axes, M)
    if variety == "octahedral":
        msum = (mono[:, 0] + mono[:, 1] + mono[:, 2]).T.reshape(n, k, 15)
        out = np.matmul(msum, Zm).reshape(M, 10).T  # (10, M)
        return out[0], out[1:4], out[4:], None
    out = np.matmul(mono.reshape(15, 3, n, k).transpose(2, 1, 3, 0).reshape(n, 3 * k, 15), Zm)
    out = out.reshape(n, 3, k, 10).transpose(3, 1, 0, 2).reshape(10, 3, M)  # [entry, axis, m]
    return _combine_odeco(out[0], out[1:4], out[4:])


def _combine_odeco(b, g, h_axes):
    """F = b^T G^-1 b and its derivatives from axis values b (3, M), axis gradients g (3 comp, 3 axes,
    M) and axis Hessian entries h_axes (6, 3 axes, M).

    The axes are interchangeable, so G^-1 = p I + r 1 1^T and the weights are u = p b + r (sum b).
    """
    p, r = _GRAM_INV_P, _GRAM_INV_R
    s = b[0] + b[1] + b[2]
    u = p * b + r * s
    F = p * (b * b).sum(axis=0) + r * s * s
    grad = 2.0 * (g[:, 0] * u[0] + g[:, 1] * u[1] + g[:, 2] * u[2])
    gs = g[:, 0] + g[:, 1] + g[:, 2]  # (3, M)
    hess = np.empty((6,) + b.shape[1:])
    for e, (i, j) in enumerate(_HESS_PAIRS):
        hess[e] = 2.0 * (p * (g[i, 0] * g[j, 0] + g[i, 1] * g[j, 1] + g[i, 2] * g[j, 2]) + r * gs[i] * gs[j]
                         + h_axes[e, 0] * u[0] + h_axes[e, 1] * u[1] + h_axes[e, 2] * u[2])
    return F, grad, hess, b


def objective(variety, y, R):
    """F, gradient and Hessian of the search objective at rotations R (N, 3, 3) for targets y (N, D).

    Angular-velocity coordinates (R -> exp(hat w) R). octahedral: F = <rho(R) q0, y>; odeco:
    F = max_lam (2 <q, y> - |q|^2) = b^T G^-1 b with b the axis values (returned too).
    Returns F (N,), grad (N, 3), Hessian (N, 3, 3), b (N, 3) or None.
    """
    Zm = _monomial_operators(variety, y)
    F, g, h, b = _evaluate(variety, Zm, np.moveaxis(R, 0, -1), 1)
    return F, g.T, hessian_matrix(h.T), None if b is None else b.T


def hessian_matrix(h):
    """Entries (..., 6) in order 11,22,33,12,13,23 -> symmetric (..., 3, 3)."""
    H = np.empty(h.shape[:-1] + (3, 3))
    for e, (i, j) in enumerate(_HESS_PAIRS):
        H[..., i, j] = H[..., j, i] = h[..., e]
    return H


def _max_eigenvalue(h):
    """Largest eigenvalue of symmetric 3x3 matrices given by entries h (6, ...), closed form."""
    a, b, c, d, e, f = h
    m = (a + b + c) / 3.0
    a, b, c = a - m, b - m, c - m
    p = np.sqrt(np.maximum((a * a + b * b + c * c + 2.0 * (d * d + e * e + f * f)) / 6.0, 1e-200))
    det = a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e)
    r = np.clip(det / (2.0 * p**3), -1.0, 1.0)
    return m + 2.0 * p * np.cos(np.arccos(r) / 3.0)


def _newton_step(h, g, mu):
    """Solve (mu I - H) w = g with H from entries h (6, ...), g (3, ...); mu I - H positive definite."""
    a, b, c = mu - h[0], mu - h[1], mu - h[2]
    d, e, f = -h[3], -h[4], -h[5]
    i00, i11, i22 = b * c - f * f, a * c - e * e, a * b - d * d
    i01, i02, i12 = e * f - d * c, d * f - e * b, d * e - a * f
    det = a * i00 + d * i01 + e * i02
    g0, g1, g2 = g
    return np.stack([i00 * g0 + i01 * g1 + i02 * g2, i01 * g0 + i11 * g1 + i12 * g2,
                     i02 * g0 + i12 * g1 + i22 * g2]) / det


def _hess_times(h, w):
    """H w for H given by entries h (6, ...) and w (3, ...)."""
    return np.stack([h[0] * w[0] + h[3] * w[1] + h[4] * w[2], h[3] * w[0] + h[1] * w[1] + h[5] * w[2],
                     h[4] * w[0] + h[5] * w[1] + h[2] * w[2]])


def _rotate(w, R):
    """exp(hat w) @ R for w (3, M), R (3, 3, M) (Rodrigues, with sinc so theta = 0 is exact)."""
    x, y, z = w
    t = np.sqrt(x * x + y * y + z * z) / np.pi
    A = np.sinc(t)  # sin(theta) / theta
    B = 0.5 * np.sinc(0.5 * t) ** 2  # (1 - cos(theta)) / theta^2
    Bxy, Bxz, Byz = B * x * y, B * x * z, B * y * z
    Ax, Ay, Az = A * x, A * y, A * z
    E = ((1.0 - B * (y * y + z * z), Bxy - Az, Bxz + Ay),
         (Bxy + Az, 1.0 - B * (x * x + z * z), Byz - Ax),
         (Bxz - Ay, Byz + Ax, 1.0 - B * (x * x + y * y)))
    out = np.empty_like(R)
    for i in range(3):
        out[i] = E[i][0] * R[0] + E[i][1] * R[1] + E[i][2] * R[2]
    return out


def _take(arrays, idx):
    return [None if a is None else np.take(a, idx, axis=-1) for a in arrays]


def polish(variety, Zm, R, k, start=None, iterations=5, radius=None, keep=None, prune_after=1):
    """Safeguarded Newton ascent of F from candidate rotations R (3, 3, M), k candidates per frame.

    Each step solves (mu I - H) w = grad with mu >= 0 just past the largest Hessian eigenvalue
    (so the local model is concave), limits |w| by a per-candidate trust radius, and is accepted
    only if F does not decrease (otherwise the radius shrinks by 4). ``start`` optionally gives
    (F, grad, hess, b) at R. After ``prune_after`` steps only the best ``keep`` candidates per
    frame are refined. Returns (R, F, b, k) for the remaining candidates.
    """
    F, grad, hess, b = _evaluate(variety, Zm, R, k) if start is None else start
    radius = np.full(F.shape, _RADIUS if radius is None else float(radius))
    for it in range(iterations):
        if keep is not None and it == prune_after and keep < k:
            # rank by the value the Newton model predicts at its maximum, not by the current value:
            # candidates converging to different local maxima that differ by ~1e-5 are not yet
            # ordered correctly after a few steps, their predictions are
            n = F.shape[0] // k
            mu = np.maximum(0.0, _MU_FACTOR * _max_eigenvalue(hess)) + _SHIFT * (np.abs(hess).max(axis=0) + 1e-300)
            w = _newton_step(hess, grad, mu)
            predicted = F + (grad * w).sum(axis=0) + 0.5 * (w * _hess_times(hess, w)).sum(axis=0)
            order = np.argsort(-predicted.reshape(n, k), axis=1)[:, :keep]
            idx = (order + k * np.arange(n)[:, None]).reshape(-1)
            R, F, grad, hess, b, radius = _take((R, F, grad, hess, b, radius), idx)
            k = keep
        scale = np.abs(hess).max(axis=0) + 1e-300
        mu = np.maximum(0.0, _MU_FACTOR * _max_eigenvalue(hess)) + _SHIFT * scale
        w = _newton_step(hess, grad, mu)
        norm = np.sqrt((w * w).sum(axis=0))
        w *= np.minimum(1.0, radius / np.maximum(norm, 1e-300))
        R_new = _rotate(w, R)
        F_new, grad_new, hess_new, b_new = _evaluate(variety, Zm, R_new, k)
        ok = F_new >= F - 1e-15 * np.abs(F)
        rejected = np.flatnonzero(~ok)  # usually few: restore those instead of selecting everything
        if len(rejected):
            R_new[..., rejected] = R[..., rejected]
            F_new[rejected] = F[rejected]
            grad_new[..., rejected] = grad[..., rejected]
            hess_new[..., rejected] = hess[..., rejected]
            if b is not None:
                b_new[..., rejected] = b[..., rejected]
        R, F, grad, hess, b = R_new, F_new, grad_new, hess_new, b_new
        radius = np.where(ok, np.maximum(radius, 2.0 * np.minimum(norm, radius)), 0.25 * radius)
    return R, F, b, k, grad


def _cayley(w, R):
    """cay(hat w) @ R for w (3, M), R (3, 3, M): (I - W/2)^-1 (I + W/2), exactly orthogonal and
    equal to exp(hat w) up to O(|w|^3), so Newton keeps its quadratic convergence; no sin/cos."""
    x, y, z = 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]
    s = 2.0 / (1.0 + x * x + y * y + z * z)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    E = ((1.0 - s * (yy + zz), s * (xy - z), s * (xz + y)),
         (s * (xy + z), 1.0 - s * (xx + zz), s * (yz - x)),
         (s * (xz - y), s * (yz + x), 1.0 - s * (xx + yy)))
    out = np.empty_like(R)
    for i in range(3):
        out[i] = E[i][0] * R[0] + E[i][1] * R[1] + E[i][2] * R[2]
    return out


def _evaluate_single(variety, Zm, R):
    """:func:`_evaluate` for one candidate per frame (M = n): one small GEMV per frame, which numpy
    runs several times faster than the (k x 15) @ (15 x 10) products of the batched version."""
    mono = _monomials(R[0], R[1], R[2])  # (15, 3 axes, n)
    if variety == "octahedral":
        msum = mono[:, 0] + mono[:, 1] + mono[:, 2]  # (15, n)
        out = np.matmul(msum.T[:, None, :], Zm)[:, 0].T  # (10, n)
        return out[0], out[1:4], out[4:], None
    out = np.stack([np.matmul(mono[:, a].T[:, None, :], Zm)[:, 0].T for a in range(3)], axis=1)  # (10, 3, n)
    return _combine_odeco(out[0], out[1:4], out[4:])


def _newton_ascent(variety, Zm, R, state, iterations, radius):
    """Safeguarded Newton ascent of one candidate per frame (R (3, 3, n), ``state`` = (F, grad,
    hess, b) at R), as in :func:`polish` with k = 1.

    Frames whose gradient is below ``_STOP_TOL`` stop (well below ``_GRAD_TOL``: one more step at
    quadratic convergence pins flat directions of near-degenerate maxima); the working arrays are compacted to the still
    moving frames whenever those are fewer than half (so gathers are rare). Returns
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
        R_w, F_w, g_w, h_w, b_w, rad, trav, Z_w = work
        moving = (g_w * g_w).sum(axis=0) > _STOP_TOL**2
        count = int(np.count_nonzero(moving))
        if count == 0:
            break
        if count < len(ids) // 2:
            write_back()
            ids = ids[moving]
            work = [None if a is None else a[..., moving] for a in work[:7]] + [Z_w[moving]]
            R_w, F_w, g_w, h_w, b_w, rad, trav, Z_w = work
        mu = np.maximum(0.0, _MU_FACTOR * _max_eigenvalue(h_w)) + _SHIFT * (np.abs(h_w).max(axis=0) + 1e-300)
        w = _newton_step(h_w, g_w, mu)
        norm = np.sqrt((w * w).sum(axis=0))
        step = np.minimum(norm, rad)
        w *= step / np.maximum(norm, 1e-300)
        R_new = _cayley(w, R_w)
        F_new, g_new, h_new, b_new = _evaluate_single(variety, Z_w, R_new)
        ok = F_new >= F_w - 1e-15 * np.abs(F_w)
        bad = np.flatnonzero(~ok)  # usually few: restore those
        if len(bad):
            R_new[:, :, bad], F_new[bad], g_new[:, bad], h_new[:, bad] = R_w[:, :, bad], F_w[bad], g_w[:, bad], h_w[:, bad]
            if b_new is not None:
                b_new[:, bad] = b_w[:, bad]
            step[bad] = 0.0
        rad = np.where(ok, np.maximum(rad, 2.0 * step), 0.25 * rad)
        work = [R_new, F_new, g_new, h_new, b_new, rad, trav + step, Z_w]
    write_back()
    return tuple(out)


@functools.lru_cache(maxsize=None)
def seed_rotations(count=240, pool=20000, seed=12345):
    """``count`` rotations spread over SO(3)/O by greedy farthest-point sampling, identity first.

    Distances are measured between the octahedral coefficient vectors rho(R) q0, which are
    invariant under the cube group (and locally proportional to the rotation angle).
    Returns (count, 3, 3); deterministic and cached.
    """
    rng = np.random.default_rng(seed)
    P = rotations_from_quaternions(rng.standard_normal((pool, 4)))
    Q = frame_coeffs(P)
    chosen = [np.eye(3)]
    d2 = np.sum((Q - frame_coeffs(np.eye(3)[None])) ** 2, axis=1)
    for _ in range(count - 1):
        i = int(np.argmax(d2))
        chosen.append(P[i])
        d2 = np.minimum(d2, np.sum((Q - Q[i]) ** 2, axis=1))
    R = np.array(chosen)
    R.setflags(write=False)
    return R


@functools.lru_cache(maxsize=None)
def _seed_features(count):
    R = seed_rotations(count)
    C = sh.basis(np.swapaxes(R, 1, 2), (0, 2, 4)) * AXIS_WEIGHTS  # (S, 3 axes, 15): c(r_k)
    Q = C[:, :, _BAND4].sum(axis=1)  # octahedral rho(R_s) q0, (S, 9)
    for a in (C, Q):
        a.setflags(write=False)
    return R, C, Q


@functools.lru_cache(maxsize=None)
def _seed_neighbours(count, radius):
    """(S, S) bool: seeds closer than ``radius`` in coefficient space."""
    Q = _seed_features(count)[2]
    near = np.sum((Q[:, None] - Q[None]) ** 2, axis=2) < radius**2
    near.setflags(write=False)
    return near


def _diverse_top(scores, k, seeds, radius, pool=16):
    """Per frame, k seed indices (n, k) among the best ``pool`` scores, best first, greedily
    skipping seeds within ``radius`` of an already chosen one (neighbouring seeds usually polish
    to the same local maximum); falls back to the next best when fewer than k are far apart."""
    n = len(scores)
    pool = min(max(pool, k), seeds)
    top = np.argpartition(scores, seeds - pool, axis=1)[:, seeds - pool:] if pool < seeds else np.tile(np.arange(seeds), (n, 1))
    order = np.argsort(-np.take_along_axis(scores, top, axis=1), axis=1)
    top = np.take_along_axis(top, order, axis=1)
    if k >= pool or radius <= 0:
        return top[:, :k]
    near = _seed_neighbours(seeds, radius)
    rows = np.arange(n)
    available = np.ones((n, pool), dtype=bool)
    unused = np.ones((n, pool), dtype=bool)
    chosen = np.empty((n, k), dtype=np.intp)
    for j in range(k):
        pick = np.where(available.any(axis=1), np.argmax(available, axis=1), np.argmax(unused, axis=1))
        chosen[:, j] = top[rows, pick]
        unused[rows, pick] = False
        available &= unused & ~near[chosen[:, j][:, None], top]
    return chosen


def _normalize(y):
    norms = np.linalg.norm(y, axis=1)
    zero = norms == 0
    return y / np.where(zero, 1.0, norms)[:, None], norms, zero


@functools.lru_cache(maxsize=None)
def _odeco_score_matrix(count):
    """(15, 3 S) matrix P with F_s = |y @ P[:, a S + s]|^2 summed over a = 0, 1, 2: b^T G^-1 b with
    G^-1 = L L^T, so the odeco seed scores are one GEMM, squares and two adds."""
    C = _seed_features(count)[1]  # (S, 3 axes, 15)
    L = np.linalg.cholesky(_ODECO_GRAM_INV)
    P = np.ascontiguousarray(np.einsum("ba,sbc->cas", L, C).reshape(15, 3 * count))
    P.setflags(write=False)
    return P


def _seed_scores(variety, y, seeds):
    """Search objective at every seed rotation, unit targets y (n, D) -> (n, S): one BLAS product."""
    if variety == "octahedral":
        return y @ _seed_features(seeds)[2].T  # <rho(R_s) q0, y>
    v = y @ _odeco_score_matrix(seeds)
    v *= v
    return v[:, :seeds] + v[:, seeds:2 * seeds] + v[:, 2 * seeds:]


def _exhaustive_chunk(variety, y, scores, seeds, candidates, keep, iterations, prune_after):
    """Polish the ``candidates`` best diverse seeds of every frame -> (R (3, 3, n), F (n,), b | None)."""
    R_seed, C_seed, Q_seed = _seed_features(seeds)
    n = len(y)
    k = min(candidates, seeds)
    top = _diverse_top(scores, k, seeds, _NEIGHBOUR_RADIUS, _POOL).reshape(-1)  # frame-major candidates
    # value, gradient and Hessian at the seeds from their precomputed coefficients
    Z = _target_operators(variety, y)
    if variety == "octahedral":
        out = np.matmul(Q_seed[top].reshape(n, k, 9), Z).reshape(n * k, 10).T
        start = (out[0], out[1:4], out[4:], None)
    else:
        out = np.matmul(C_seed[top].reshape(n, 3 * k, 15), Z).reshape(n, k, 3, 10)
        out = out.transpose(3, 2, 0, 1).reshape(10, 3, n * k)
        start = _combine_odeco(out[0], out[1:4], out[4:])
    R0 = np.ascontiguousarray(np.moveaxis(R_seed[top], 0, -1))
    Zm = _monomial_operators(variety, y)
    R, F, b, k, grad = polish(variety, Zm, R0, k, start=start, iterations=iterations, keep=keep,
                              prune_after=prune_after)
    best = np.argmax(F.reshape(n, k), axis=1) + k * np.arange(n)
    R, F, grad = R[:, :, best], F[best], grad[:, best]
    b = None if b is None else b[:, best]
    # near-degenerate maxima (a nearly flat Hessian direction) make Newton converge slowly: give the
    # few frames whose best candidate is not yet stationary extra steps
    slow = np.flatnonzero(np.sqrt((grad * grad).sum(axis=0)) > _GRAD_TOL)
    if len(slow):
        R_s, F_s, b_s, _, _ = polish(variety, Zm[slow], R[:, :, slow], 1, iterations=_EXTRA_ITERATIONS, radius=0.05)
        better = F_s >= F[slow]
        R[:, :, slow[better]] = R_s[:, :, better]
        F[slow[better]] = F_s[better]
        if b is not None:
            b[:, slow[better]] = b_s[:, better]
    return R, F, b


@functools.lru_cache(maxsize=None)
def _seed_neighbour_lists(count, radius):
    """(S, K) indices of the seeds within ``radius`` of each seed (itself included; rows padded
    by repeating the seed itself)."""
    near = _seed_neighbours(count, radius)
    K = int(near.sum(axis=1).max())
    out = np.tile(np.arange(count)[:, None], (1, K))
    for s in range(count):  # once per seed set, cached
        idx = np.flatnonzero(near[s])
        out[s, :len(idx)] = idx
    out.setflags(write=False)
    return out


def _merge(R, F, b, idx, R_new, F_new, b_new):
    """Replace frames idx of (R, F, b) by the new results where those are better (in place)."""
    better = F_new > F[idx]
    sel = idx[better]
    R[:, :, sel] = R_new[:, :, better]
    F[sel] = F_new[better]
    if b is not None:
        b[:, sel] = b_new[:, better]
    return better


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
    scores = _seed_scores(variety, y, seeds)
    margin = _MARGIN[variety][0] * max(1.0, (_MARGIN[variety][1] / seeds) ** (2.0 / 3.0))
    if not adaptive:
        R, F, b = _exhaustive_chunk(variety, y, scores, seeds, candidates, keep, iterations, prune_after)
    else:
        R_seed = _seed_features(seeds)[0]
        rows = np.arange(n)
        top = np.argmax(scores, axis=1)
        Zm = _monomial_operators(variety, y)
        R0 = np.ascontiguousarray(np.moveaxis(R_seed[top], 0, -1))
        R, F, grad, b, travelled = _newton_ascent(variety, Zm, R0, _evaluate_single(variety, Zm, R0),
                                                  _SINGLE_ITERATIONS, _RADIUS)
        unconverged = np.sqrt((grad * grad).sum(axis=0)) > _GRAD_TOL
        if initial is not None:
            R_w = np.ascontiguousarray(np.moveaxis(initial, 0, -1))
            R_w, F_w, g_w, b_w, _ = _newton_ascent(variety, Zm, R_w, _evaluate_single(variety, Zm, R_w),
                                                   _SINGLE_ITERATIONS, _RADIUS)
            better = _merge(R, F, b, rows, R_w, F_w, b_w)
            unconverged[better] = np.sqrt((g_w[:, better] ** 2).sum(axis=0)) > _GRAD_TOL
        nb = _seed_neighbour_lists(seeds, _NEIGHBOUR_RADIUS)
        # further basins, one seed at a time, on the frames where one might still be higher. A seed
        # counts as explored once it is within the neighbour radius of a polished local maximum, or
        # of a start seed whose polish stayed in its neighbourhood.
        Q_seed = _seed_features(seeds)[2]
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
            Z_i = Zm[idx]
            R_s = np.ascontiguousarray(np.moveaxis(R_seed[seed], 0, -1))
            R_found, F_s, g_s, b_s, t_s = _newton_ascent(variety, Z_i, R_s, _evaluate_single(variety, Z_i, R_s),
                                                         _SINGLE_ITERATIONS, _RADIUS)
            _merge(R, F, b, idx, R_found, F_s, b_s)
            exhaustive[idx] |= np.sqrt((g_s * g_s).sum(axis=0)) > _GRAD_TOL
            stayed = t_s <= _TRAVEL_LIMIT
            masked[sub_rows[stayed, None], nb[seed[stayed]]] = -np.inf
            masked[sub_rows, seed] = -np.inf
        flagged = np.flatnonzero(exhaustive)
        if len(flagged):
            sub = y[flagged]
            R_x, F_x, b_x = _exhaustive_chunk(variety, sub, _seed_scores(variety, sub, seeds), seeds,
                                              candidates, keep, iterations, prune_after)
            _merge(R, F, b, flagged, R_x, F_x, b_x)
    return np.moveaxis(R, -1, 0), None if b is None else b.T


def _search(variety, y, seeds, candidates, keep, iterations, workers, prune_after, adaptive=True, initial=None):
    N = len(y)
    R_out = np.empty((N, 3, 3))
    b_out = np.empty((N, 3))
    _seed_features(seeds)  # build the caches before threads start
    _seed_neighbours(seeds, _NEIGHBOUR_RADIUS)
    _seed_neighbour_lists(seeds, _NEIGHBOUR_RADIUS)

    chunk = int(min(_CHUNK_MAX, max(_CHUNK_MIN, -(-N // (2 * max(workers, 1))))))

    def run(start):
        stop = min(start + chunk, N)
        R, b = _search_chunk(variety, y[start:stop], seeds, candidates, keep, iterations, prune_after,
                             adaptive, None if initial is None else initial[start:stop])
        R_out[start:stop] = R
        if b is not None:
            b_out[start:stop] = b

    starts = range(0, N, chunk)
    if workers > 1 and N > chunk:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers) as pool:  # numpy releases the GIL in its array loops
            list(pool.map(run, starts))
    else:
        for s in starts:
            run(s)
    return R_out, b_out


_DEFAULT_WORKERS = min(2, os.cpu_count() or 1)


def project_octahedral(y, seeds=240, candidates=6, keep=6, iterations=5, prune_after=4,
                       workers=_DEFAULT_WORKERS, return_rotations=False, adaptive=True, initial=None):
    """Nearest octahedral frames to y (N, 9) -> q (N, 9) (and rotations (N, 3, 3) if asked).

    Scores ``seeds`` seed rotations with one matrix product and Newton-polishes the best seed.
    Frames where another basin might be higher (see :func:`_search_chunk`), and every frame if
    ``adaptive`` is False, get the exhaustive search: the ``candidates`` best diverse seeds polished
    for ``prune_after`` steps, the best ``keep`` of those for the remaining ``iterations``, extra
    steps where still not stationary. ``initial`` (N, 3, 3) rotations (e.g. the previous iterate's
    frames) are polished as additional candidates; they never replace the seed search, so the
    result is never worse than without them. y = 0 gives the identity frame q0.
    """
    u, _, zero = _normalize(y)
    R, _ = _search("octahedral", u, seeds, candidates, keep, iterations, workers, prune_after, adaptive, initial)
    R[zero] = np.eye(3)
    q = frame_coeffs(R)
    return (q, R) if return_rotations else q


def project_odeco(y, seeds=480, candidates=6, keep=6, iterations=5, prune_after=4,
                  workers=_DEFAULT_WORKERS, return_frames=False, adaptive=True, initial=None):
    """Nearest odeco frames to y (N, 15) -> q (N, 15) (and (R, weights) if asked).

    Same search as :func:`project_octahedral` on F(R) = b^T G^-1 b (``initial``: rotations
    (N, 3, 3) of warm-start frames, weights are recomputed). The variety is a cone, so y
    is normalized for the search and the weights scaled back; y = 0 gives q = 0 (weights zero),
    which lies on the variety.
    """
    u, norms, zero = _normalize(y)
    R, b = _search("odeco", u, seeds, candidates, keep, iterations, workers, prune_after, adaptive, initial)
    lam = (b @ _ODECO_GRAM_INV) * norms[:, None]
    R[zero] = np.eye(3)
    lam[zero] = 0.0
    q = frame_coeffs(R, lam)
    return (q, (R, lam)) if return_frames else q


def polish_rotations(variety, R, y, iterations=8, radius=0.05):
    """Newton-polish rotations R (N, 3, 3) to the nearby local optimum for targets y (N, D).

    Returns (q (N, D), R (N, 3, 3), weights (N, 3) or None).
    """
    u, norms, zero = _normalize(y)
    Zm = _monomial_operators(variety, u)
    R, _, b, _, _ = polish(variety, Zm, np.ascontiguousarray(np.moveaxis(R, 0, -1)), 1,
                           iterations=iterations, radius=radius)
    R = np.moveaxis(R, -1, 0).copy()
    R[zero] = np.eye(3)
    if variety == "octahedral":
        return frame_coeffs(R), R, None
    lam = (b.T @ _ODECO_GRAM_INV) * norms[:, None]
    lam[zero] = 0.0
    return frame_coeffs(R, lam), R, lam


# ---------------------------------------------------------------- boundary-aligned projections


def project_aligned_octahedral(y, normals, frames=None):
    """Closed form (eq. 12): nearest frame with an axis along the unit normal, y (N, 9).

    frames: optional precomputed rho(r_n) = ``sh.wigner(rotations_z_to(normals), 4)`` (N, 9, 9)
    (normals are then not used), for callers projecting the same vertices repeatedly.
    """
    from ..varieties.octahedral import B_Z, Q_Z
    from ..core.rotations import rotations_z_to

    rho = sh.wigner(rotations_z_to(normals), 4) if frames is None else frames
    local = np.einsum("nji,nj->ni", rho, y)  # rho(r_n)^T y
    s = local @ B_Z
    norm = np.linalg.norm(s, axis=1)
    small = norm <= 1e-300  # no in-plane part: every aligned frame is equally near
    s = np.where(small[:, None], np.array([1.0, 0.0]), s / np.where(small, 1.0, norm)[:, None])
    return np.einsum("nij,nj->ni", rho, Q_Z + s @ B_Z.T)


@functools.lru_cache(maxsize=None)
def _binary_fourier():
    """In-plane axis (cos a, sin a, 0) -> reduced coordinates d(a) = B_Z^T c(r(a)) (odeco).

    d(a) is a trigonometric polynomial of degree 4 in a: returns its Fourier vectors
    (5 modes [1, cos 2a, sin 2a, cos 4a, sin 4a], 5) and the in-plane Gram matrix (2, 2).
    """
    from ..varieties.odeco import B_Z

    a = np.arange(16) * (2 * np.pi / 16)
    r = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    d = (sh.basis(r, (0, 2, 4), homogeneous=True) * AXIS_WEIGHTS) @ B_Z  # (16, 5)
    modes = np.stack([np.ones_like(a), np.cos(2 * a), np.sin(2 * a), np.cos(4 * a), np.sin(4 * a)], 1)
    fourier = np.linalg.lstsq(modes, d, rcond=None)[0]
    d0, d1 = d[0], d[4]  # axes at 0 and pi/2
    gram = np.array([[d0 @ d0, d0 @ d1], [d1 @ d0, d1 @ d1]])
    return fourier, gram


def _binary_terms(angles):
    """Fourier modes of d(a), d'(a), d''(a) at angles (..., ) -> three arrays (..., 5)."""
    c2, s2, c4, s4 = np.cos(2 * angles), np.sin(2 * angles), np.cos(4 * angles), np.sin(4 * angles)
    one, zero = np.ones_like(angles), np.zeros_like(angles)
    m0 = np.stack([one, c2, s2, c4, s4], -1)
    m1 = np.stack([zero, -2 * s2, 2 * c2, -4 * s4, 4 * c4], -1)
    m2 = np.stack([zero, -4 * c2, -4 * s2, -16 * c4, -16 * s4], -1)
    return m0, m1, m2


def _binary_objective(t_modes, angles):
    """F(a) = b^T G^-1 b with b = (d(a).t, d(a + pi/2).t); t_modes (N, 5) = fourier @ t.

    angles (N, K) -> F, F', F'' each (N, K).
    """
    _, gram = _binary_fourier()
    Ginv = np.linalg.inv(gram)
    out = []
    for shift in (0.0, np.pi / 2):
        m0, m1, m2 = _binary_terms(angles + shift)
        out.append([np.einsum("nkf,nf->nk", m, t_modes) for m in (m0, m1, m2)])
    b = np.stack([out[0][0], out[1][0]], -1)
    db = np.stack([out[0][1], out[1][1]], -1)
    ddb = np.stack([out[0][2], out[1][2]], -1)
    u = b @ Ginv
    F = np.einsum("nki,nki->nk", u, b)
    dF = 2 * np.einsum("nki,nki->nk", u, db)
    ddF = 2 * np.einsum("nki,ij,nkj->nk", db, Ginv, db) + 2 * np.einsum("nki,nki->nk", u, ddb)
    return F, dF, ddF, u


def _reduced_newton(t_modes, a, step_max, iterations):
    """Safeguarded 1-D Newton ascent of the binary objective from angles a (N, K)."""
    F, dF, ddF, u = _binary_objective(t_modes, a)
    step_max = np.broadcast_to(step_max, a.shape).copy()
    for _ in range(iterations):
        curvature = np.minimum(ddF, -1e-9 * (np.abs(ddF) + np.abs(F)) - 1e-300)
        step = np.clip(-dF / curvature, -step_max, step_max)
        Fn, dFn, ddFn, un = _binary_objective(t_modes, a + step)
        ok = Fn >= F - 1e-15 * np.abs(F)
        a = np.where(ok, a + step, a)
        F, dF, ddF = np.where(ok, Fn, F), np.where(ok, dFn, dF), np.where(ok, ddFn, ddF)
        u = np.where(ok[..., None], un, u)
        step_max = np.where(ok, 2.0 * step_max, 0.25 * step_max)
    return a, F, u


def _reduced_result(a, F, u):
    fourier, _ = _binary_fourier()
    best = np.argmax(F, axis=1)
    idx = np.arange(len(a))
    a, u = a[idx, best], u[idx, best]
    m0a, _, _ = _binary_terms(a)
    m0b, _, _ = _binary_terms(a + np.pi / 2)
    s = u[:, :1] * (m0a @ fourier) + u[:, 1:] * (m0b @ fourier)
    return s, np.mod(a, np.pi / 2), u


def project_reduced_odeco(t, grid=48, iterations=6):
    """Nearest binary odeco quartic s (N, 5) to reduced targets t (N, 5) (aligned odeco, eq. 13).

    1-D search over the in-plane angle a in [0, pi/2) with the two in-plane weights in closed form
    (2x2 least squares with a constant Gram matrix), then safeguarded 1-D Newton from the two best
    grid points. Returns (s, angles (N,), weights (N, 2)).
    """
    fourier, _ = _binary_fourier()
    t_modes = t @ fourier.T  # d(a) . t = modes(a) . (fourier @ t)
    a_grid = np.broadcast_to(np.arange(grid) * (np.pi / 2 / grid), (len(t), grid))
    F, _, _, _ = _binary_objective(t_modes, a_grid)
    top = np.argsort(-F, axis=1)[:, :2]  # the objective can have two near-equal maxima
    a = np.take_along_axis(a_grid, top, axis=1)
    return _reduced_result(*_reduced_newton(t_modes, a, np.pi / 2 / grid, iterations))


def polish_reduced_odeco(t, s_start, iterations=8):
    """Newton-polish binary odeco quartics s_start (N, 5) (e.g. rounded SDP solutions) for targets t."""
    from ..varieties.odeco import B_Z, frames_from_coeffs

    fourier, _ = _binary_fourier()
    R, _ = frames_from_coeffs(s_start @ B_Z.T)
    # the in-plane axes are the two with the smallest z component; take the first of them
    k = np.argsort(np.abs(R[:, 2, :]), axis=1)[:, 0]
    axis = R[np.arange(len(R)), :, k]
    a0 = np.arctan2(axis[:, 1], axis[:, 0])[:, None]
    return _reduced_result(*_reduced_newton(t @ fourier.T, a0, 0.02, iterations))[0]


def project_aligned_odeco(y, normals, frames=None):
    """Nearest odeco frame with axis n of weight 1 to y (N, 15) (fast path of eq. 13).

    frames: optional precomputed rho(r_n) = ``sh.wigner_odeco(rotations_z_to(normals))`` (N, 15, 15).
    """
    from ..varieties.odeco import B_Z, Q_Z
    from ..core.rotations import rotations_z_to

    rho = sh.wigner_odeco(rotations_z_to(normals)) if frames is None else frames
    local = np.einsum("nji,nj->ni", rho, y)
    t = (local - Q_Z) @ B_Z  # B_Z orthonormal: |Q_Z + B_Z s - local|^2 = |s - t|^2 + const
    s = project_reduced_odeco(t)[0]
    return np.einsum("nij,nj->ni", rho, Q_Z + s @ B_Z.T)
