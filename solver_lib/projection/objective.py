"""The search objective of the fast projection: value, gradient and Hessian over rotations.

By Funk-Hecke, the frame with axes r_1, r_2, r_3 (columns of R) has coefficients
``c(R) = sum_k W * Y(r_k)`` where Y is the SH basis and W the per-band weights of t^4
(``AXIS_WEIGHTS``). Hence, for any y, ``b_k(R) = <W * Y(r_k), y> = p_y(r_k)`` with the quartic
``p_y = (W * y) . Y``: a frame's inner products with y are the quartic p_y evaluated at its axes.

* varieties without weights (octahedral): |rho(R) q0| = 1, so the nearest frame maximizes
  ``F(R) = sum_k b_k``;
* varieties with weights (odeco): q = sum_k lam_k c(r_k) is linear in lam with a Gram matrix
  G = C^T C (C = ``variety.axis_coeffs``, :func:`axis_gram`) that does not depend on R, so the optimal weights are lam = G^-1 b
  and the nearest frame maximizes ``F(R) = b^T G^-1 b`` (|q - y|^2 = |y|^2 - F).

Both F are invariant under the cube group acting on the right. Value, gradient and Hessian in
angular-velocity coordinates (R -> exp(hat w) R) are exact and cheap: c(r) is linear in the 15
quartic monomials of the axis r, and the pullbacks of <c, y> are c . (O_j y) with fixed operators
O_j built from the generators L_k (g_k = <L_k c, y>, H_kl = <(L_k L_l + L_l L_k) c, y> / 2), so
per candidate the work is a monomial evaluation and one (15 x 10) product with a per-frame matrix.

Candidate arrays are component-major: (..., M) over M = n * k candidates, frame-major (candidate m
belongs to frame m // k); rotations are (3, 3, M) with R[i, a] component i of axis a.
"""

import functools

import numpy as np

from ..core import spherical_harmonics as sh
from ..varieties.octahedral import BAND4_SCALE

__all__ = [
    "AXIS_WEIGHTS", "axis_gram", "axis_gram_inverse", "HESSIAN_PAIRS", "frame_coeffs", "monomials",
    "target_operators", "monomial_operators", "evaluate", "evaluate_single", "combine_weighted",
    "objective", "hessian_matrix", "normalize", "frames_from_axis_values",
]

#: Funk-Hecke weights: band-l coefficients of (r . x)^4 are LAMBDA_l * Y_l(r); divided by the
#: odeco scale so that c(r) = AXIS_WEIGHTS * Y(r) are the odeco coefficients of the axis r.
_LAMBDA = {0: 4 * np.pi / 5, 2: 16 * np.pi / 35, 4: 32 * np.pi / 315}
AXIS_WEIGHTS = np.concatenate([np.full(2 * l + 1, _LAMBDA[l]) for l in (0, 2, 4)]) / BAND4_SCALE
AXIS_WEIGHTS.setflags(write=False)


@functools.lru_cache(maxsize=None)
def axis_gram(variety):
    """Gram matrix (3, 3) <c(r_k), c(r_l)> of the three axes of any frame of ``variety`` (rotation
    invariant), from its ``axis_coeffs``."""
    C = np.asarray(variety.axis_coeffs, dtype=np.float64)
    G = C.T @ C
    G.setflags(write=False)
    return G


@functools.lru_cache(maxsize=None)
def axis_gram_inverse(variety):
    """Inverse (3, 3) of :func:`axis_gram`: the optimal weights of a frame are ``G^-1 b``."""
    G_inv = np.linalg.inv(axis_gram(variety))
    G_inv.setflags(write=False)
    return G_inv


@functools.lru_cache(maxsize=None)
def _gram_inverse_parts(variety):
    """(p, r) with G^-1 = p I + r 1 1^T (the three axes are interchangeable)."""
    G_inv = axis_gram_inverse(variety)
    r = float(G_inv[0, 1])
    return float(G_inv[0, 0]) - r, r

_BAND4 = sh.ODECO_SLICES[4]
#: order of the six Hessian entries: 11, 22, 33, 12, 13, 23
HESSIAN_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def frame_coeffs(R, weights=None):
    """Coefficients of frames R (M, 3, 3): octahedral (M, 9) if weights is None, else odeco (M, 15)
    with axis weights (M, 3)."""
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


def monomials(x, y, z):
    """The 15 quartic monomials x^a y^b z^c of equal-shape arrays -> (15, ...)."""
    quad = (x * x, y * y, z * z, x * y, x * z, y * z)
    out = np.empty((15,) + np.shape(x))
    for j, (i1, i2) in enumerate(_PAIRS):
        np.multiply(quad[i1], quad[i2], out=out[j])
    return out


@functools.lru_cache(maxsize=None)
def _monomial_to_axis_coeffs():
    """(15 monomials, 15) matrix M with c(r) = W * Y(r) = mono(r) @ M for unit r."""
    pts = np.random.default_rng(3).standard_normal((60, 3))
    mono = monomials(pts[:, 0], pts[:, 1], pts[:, 2]).T
    Y = sh.basis(pts, (0, 2, 4), homogeneous=True)
    M = np.linalg.lstsq(mono, Y, rcond=None)[0] * AXIS_WEIGHTS
    M.setflags(write=False)
    return M


@functools.lru_cache(maxsize=None)
def _derivative_operators(variety):
    """(D, D, 10) operators: [I, -L_k (3), (L_k L_l + L_l L_k)/2 for kl in 11,22,33,12,13,23].

    For a frame point c and target y, c . (op_j y) are the value, gradient and Hessian entries of
    w -> <expm(sum w_k L_k) c, y> at w = 0 (L skew, so <L_k c, y> = -<c, L_k y>); this is the
    rotation R -> exp(hat w) R.
    """
    L = variety.generators
    ops = [np.eye(L.shape[1])] + [-L[k] for k in range(3)]
    ops += [0.5 * (L[k] @ L[l] + L[l] @ L[k]) for k, l in HESSIAN_PAIRS]
    return np.stack(ops, axis=-1)


@functools.lru_cache(maxsize=None)
def _operator_matrices(variety):
    """Flattened operators: y @ A -> Z (n, D * 10) and y @ B -> Zm (n, 15 * 10)."""
    ops = _derivative_operators(variety)  # (D, D, 10): Z[n, d, j] = sum_e ops[d, e, j] y[n, e]
    D = ops.shape[0]
    A = np.ascontiguousarray(ops.transpose(1, 0, 2).reshape(D, D * 10))
    M = _monomial_to_axis_coeffs()[:, variety.coefficient_slice]
    B = np.ascontiguousarray(np.einsum("md,dej->emj", M, ops).reshape(D, 150))
    for a in (A, B):
        a.setflags(write=False)
    return A, B


def target_operators(variety, y):
    """Targets y (n, D) -> (n, D, 10): c . Z[n] = value, gradient, Hessian entries for the point c."""
    A, _ = _operator_matrices(variety)
    return (y @ A).reshape(len(y), -1, 10)


def monomial_operators(variety, y):
    """Targets y (n, D) -> (n, 15, 10): mono(r) @ result does the same for the axis point c(r)."""
    _, B = _operator_matrices(variety)
    return (y @ B).reshape(len(y), 15, 10)


def evaluate(variety, Zm, R, k):
    """Value F (M,), gradient (3, M), Hessian entries (6, M) and axis values b (3, M) | None.

    Zm (n, 15, 10) per-frame monomial operators (unit targets), R (3, 3, M) candidates, k per frame.
    """
    M = R.shape[-1]
    n = M // k
    mono = monomials(R[0], R[1], R[2])  # (15, 3 axes, M)
    if not variety.has_weights:
        msum = (mono[:, 0] + mono[:, 1] + mono[:, 2]).T.reshape(n, k, 15)
        out = np.matmul(msum, Zm).reshape(M, 10).T  # (10, M)
        return out[0], out[1:4], out[4:], None
    out = np.matmul(mono.reshape(15, 3, n, k).transpose(2, 1, 3, 0).reshape(n, 3 * k, 15), Zm)
    out = out.reshape(n, 3, k, 10).transpose(3, 1, 0, 2).reshape(10, 3, M)  # [entry, axis, m]
    return combine_weighted(variety, out[0], out[1:4], out[4:])


def evaluate_single(variety, Zm, R):
    """:func:`evaluate` for one candidate per frame (M = n): one small GEMV per frame, which numpy
    runs several times faster than the (k x 15) @ (15 x 10) products of the batched version."""
    mono = monomials(R[0], R[1], R[2])  # (15, 3 axes, n)
    if not variety.has_weights:
        msum = mono[:, 0] + mono[:, 1] + mono[:, 2]  # (15, n)
        out = np.matmul(msum.T[:, None, :], Zm)[:, 0].T  # (10, n)
        return out[0], out[1:4], out[4:], None
    out = np.stack([np.matmul(mono[:, a].T[:, None, :], Zm)[:, 0].T for a in range(3)], axis=1)  # (10, 3, n)
    return combine_weighted(variety, out[0], out[1:4], out[4:])


def combine_weighted(variety, b, g, h_axes):
    """F = b^T G^-1 b (G = :func:`axis_gram` of ``variety``) and its derivatives from axis values b (3, M), axis gradients g (3 comp, 3 axes,
    M) and axis Hessian entries h_axes (6, 3 axes, M); returns (F, grad, hess, b).

    The axes are interchangeable, so G^-1 = p I + r 1 1^T and the weights are u = p b + r (sum b).
    """
    p, r = _gram_inverse_parts(variety)
    s = b[0] + b[1] + b[2]
    u = p * b + r * s
    F = p * (b * b).sum(axis=0) + r * s * s
    grad = 2.0 * (g[:, 0] * u[0] + g[:, 1] * u[1] + g[:, 2] * u[2])
    gs = g[:, 0] + g[:, 1] + g[:, 2]  # (3, M)
    hess = np.empty((6,) + b.shape[1:])
    for e, (i, j) in enumerate(HESSIAN_PAIRS):
        hess[e] = 2.0 * (p * (g[i, 0] * g[j, 0] + g[i, 1] * g[j, 1] + g[i, 2] * g[j, 2]) + r * gs[i] * gs[j]
                         + h_axes[e, 0] * u[0] + h_axes[e, 1] * u[1] + h_axes[e, 2] * u[2])
    return F, grad, hess, b


def objective(variety, y, R):
    """F, gradient and Hessian of the search objective at rotations R (N, 3, 3) for targets y (N, D).

    Angular-velocity coordinates (R -> exp(hat w) R). Without weights: F = <rho(R) q0, y>; with
    weights: F = max_lam (2 <q, y> - |q|^2) = b^T G^-1 b with b the axis values (returned too).
    Returns F (N,), grad (N, 3), Hessian (N, 3, 3), b (N, 3) or None.
    """
    Zm = monomial_operators(variety, y)
    F, g, h, b = evaluate(variety, Zm, np.moveaxis(R, 0, -1), 1)
    return F, g.T, hessian_matrix(h.T), None if b is None else b.T


def hessian_matrix(h):
    """Entries (..., 6) in order 11,22,33,12,13,23 -> symmetric (..., 3, 3)."""
    H = np.empty(h.shape[:-1] + (3, 3))
    for e, (i, j) in enumerate(HESSIAN_PAIRS):
        H[..., i, j] = H[..., j, i] = h[..., e]
    return H


def normalize(y):
    """Rows of y (N, D) scaled to unit length: (unit (N, D), norms (N,), zero (N,) bool); the
    objective is scale invariant, so every search runs on unit targets."""
    norms = np.linalg.norm(y, axis=1)
    zero = norms == 0
    return y / np.where(zero, 1.0, norms)[:, None], norms, zero


def frames_from_axis_values(variety, R, b, norms, zero):
    """Frames found for targets with ``norms`` (N,): rotations R (N, 3, 3) (modified in place),
    axis values b (N, 3) of the unit targets (ignored without weights) -> (q (N, D), weights (N, 3)
    or None).

    y = 0 gives the identity rotation; with weights, weights lam = G^-1 b scaled back to |y| (zero
    for y = 0, so q = 0, which lies on the cone).
    """
    R[zero] = np.eye(3)
    if not variety.has_weights:
        return frame_coeffs(R), None
    lam = (b @ axis_gram_inverse(variety)) * norms[:, None]
    lam[zero] = 0.0
    return frame_coeffs(R, lam), lam
