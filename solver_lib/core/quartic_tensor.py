"""Fourth-order symmetric tensors of quartic polynomials given by SH coefficients.

A 15-vector c = [band0, band2, band4] is the quartic p(x) = c . Y_hom(x) (see
``spherical_harmonics.basis(homogeneous=True)``); its tensor T satisfies
T(x, x, x, x) = p(x). For an odeco polynomial sum_k lam_k (r_k . x)^4 the contraction
T(W)_{kl} = T_{ijkl} W_{ij} = sum_k lam_k (r_k^T W r_k) r_k r_k^T, whose eigenvectors are the axes.
"""

import functools
import itertools
import math

import numpy as np

from .spherical_harmonics import basis


@functools.lru_cache(maxsize=None)
def tensor_map():
    """(3, 3, 3, 3, 15) array mapping a 15-vector to its symmetric quartic tensor."""
    exps = [e for e in itertools.product(range(5), repeat=3) if sum(e) == 4]  # 15 monomials
    rng = np.random.default_rng(1234)
    pts = rng.standard_normal((60, 3))
    mono = np.stack([np.prod(pts ** np.array(e), axis=1) for e in exps], axis=1)  # (60, 15)
    Y = basis(pts, (0, 2, 4), homogeneous=True)  # (60, 15)
    # monomial coefficients of each basis polynomial: mono @ A = Y
    A = np.linalg.lstsq(mono, Y, rcond=None)[0]  # (15 monomials, 15 basis)
    T = np.zeros((3, 3, 3, 3, 15))
    for idx in itertools.product(range(3), repeat=4):
        e = tuple(np.bincount(idx, minlength=3))
        a = exps.index(e)
        multinomial = 24 / np.prod([math.factorial(k) for k in e])
        T[idx] = A[a] / multinomial
    T.setflags(write=False)
    return T


@functools.lru_cache(maxsize=None)
def _contraction_matrices():
    rng = np.random.default_rng(7)
    W = rng.standard_normal((3, 3, 3))
    return (W + np.swapaxes(W, 1, 2)) / 2


@functools.lru_cache(maxsize=None)
def _contracted_tensor_map():
    """(15, 27): coefficients -> the three contractions of :func:`decompose_odeco`, flattened
    (w, k, l); one matrix product instead of a three-operand einsum per call (100x faster)."""
    M = np.einsum("ijklc,wij->cwkl", tensor_map(), _contraction_matrices()).reshape(15, 27)
    M.setflags(write=False)
    return M


def decompose_odeco(c):
    """Axes and weights of odeco quartics: c (N, 15) -> rotations (N, 3, 3), weights (N, 3).

    Exact for every input on the odeco variety (whatever the rotation): three fixed contractions
    are tried and, per frame, the one with the widest relative eigenvalue gap is used.
    """
    TW = (np.asarray(c, dtype=np.float64) @ _contracted_tensor_map()).reshape(len(c), 3, 3, 3)  # (N, 3, 3, 3)
    evals, evecs = np.linalg.eigh(TW)
    gaps = np.minimum(evals[..., 1] - evals[..., 0], evals[..., 2] - evals[..., 1])
    scale = np.abs(evals).max(axis=-1) + 1e-300
    best = np.argmax(gaps / scale, axis=1)
    R = evecs[np.arange(len(c)), best]
    R = R * np.where(np.linalg.det(R) < 0, -1.0, 1.0)[:, None, None]
    return R, polynomial_at_axes(c, R)


def polynomial_at_axes(c, R):
    """p(r_k) for the three columns r_k of R: c (N, 15), R (N, 3, 3) -> (N, 3)."""
    axes = np.swapaxes(R, 1, 2)  # (N, 3 axes, 3)
    Y = basis(axes, (0, 2, 4), homogeneous=True)  # (N, 3, 15)
    return np.einsum("nkc,nc->nk", Y, c)
