"""Seed rotations of the fast projection: a fixed, well-spread set covering SO(3)/O, their
precomputed coefficients and neighbourhoods, and the seed scores of a batch of targets."""

import functools

import numpy as np

from ..core import spherical_harmonics as sh
from ..core.rotations import rotations_from_quaternions
from .objective import AXIS_WEIGHTS, axis_gram_inverse, frame_coeffs

__all__ = ["NEIGHBOUR_RADIUS", "seed_rotations", "seed_features", "seed_neighbours", "seed_neighbour_lists",
           "diverse_top", "seed_scores"]

#: seeds closer than this (in octahedral coefficients) usually polish to the same local maximum
NEIGHBOUR_RADIUS = 0.7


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
    # squared distances as |a|^2 - 2 a.b + |b|^2: one matrix-vector product per pick (5x cheaper
    # than differencing the pool, once per process); only their argmax matters, and the picks are
    # those of the plain differences (tests)
    norms = np.einsum("ij,ij->i", Q, Q)
    q_identity = frame_coeffs(np.eye(3)[None])[0]
    chosen = [np.eye(3)]
    d2 = norms - 2.0 * (Q @ q_identity) + q_identity @ q_identity
    for _ in range(count - 1):
        i = int(np.argmax(d2))
        chosen.append(P[i])
        np.minimum(d2, norms - 2.0 * (Q @ Q[i]) + norms[i], out=d2)
    R = np.array(chosen)
    R.setflags(write=False)
    return R


@functools.lru_cache(maxsize=None)
def seed_features(count):
    """(rotations (S, 3, 3), axis coefficients c(r_k) (S, 3, 15), octahedral rho(R_s) q0 (S, 9))."""
    R = seed_rotations(count)
    C = sh.basis(np.swapaxes(R, 1, 2), (0, 2, 4)) * AXIS_WEIGHTS  # (S, 3 axes, 15): c(r_k)
    Q = C[:, :, sh.ODECO_SLICES[4]].sum(axis=1)  # octahedral rho(R_s) q0, (S, 9)
    for a in (C, Q):
        a.setflags(write=False)
    return R, C, Q


@functools.lru_cache(maxsize=None)
def seed_neighbours(count, radius):
    """(S, S) bool: seeds closer than ``radius`` in coefficient space."""
    Q = seed_features(count)[2]
    near = np.sum((Q[:, None] - Q[None]) ** 2, axis=2) < radius**2
    near.setflags(write=False)
    return near


@functools.lru_cache(maxsize=None)
def seed_neighbour_lists(count, radius):
    """(S, K) indices of the seeds within ``radius`` of each seed (itself included; rows padded
    by repeating the seed itself)."""
    near = seed_neighbours(count, radius)
    K = int(near.sum(axis=1).max())
    out = np.tile(np.arange(count)[:, None], (1, K))
    for s in range(count):  # once per seed set, cached
        idx = np.flatnonzero(near[s])
        out[s, :len(idx)] = idx
    out.setflags(write=False)
    return out


def diverse_top(scores, k, seeds, radius, pool=16):
    """Per frame, k seed indices (n, k) among the best ``pool`` scores (n, S), best first, greedily
    skipping seeds within ``radius`` of an already chosen one (neighbouring seeds usually polish
    to the same local maximum); falls back to the next best when fewer than k are far apart."""
    n = len(scores)
    pool = min(max(pool, k), seeds)
    top = np.argpartition(scores, seeds - pool, axis=1)[:, seeds - pool:] if pool < seeds else np.tile(np.arange(seeds), (n, 1))
    order = np.argsort(-np.take_along_axis(scores, top, axis=1), axis=1)
    top = np.take_along_axis(top, order, axis=1)
    if k >= pool or radius <= 0:
        return top[:, :k]
    near = seed_neighbours(seeds, radius)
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


@functools.lru_cache(maxsize=None)
def _weighted_score_matrix(variety, count):
    """(D, 3 S) matrix P with F_s = |y @ P[:, a S + s]|^2 summed over a = 0, 1, 2: b^T G^-1 b with
    G^-1 = L L^T, so the weighted seed scores are one GEMM, squares and two adds."""
    C = seed_features(count)[1][..., variety.coefficient_slice]  # (S, 3 axes, D)
    L = np.linalg.cholesky(axis_gram_inverse(variety))
    P = np.ascontiguousarray(np.einsum("ba,sbc->cas", L, C).reshape(C.shape[-1], 3 * count))
    P.setflags(write=False)
    return P


def seed_scores(variety, y, seeds):
    """Search objective at every seed rotation, unit targets y (n, D) -> (n, S): one BLAS product."""
    if not variety.has_weights:
        return y @ seed_features(seeds)[2].T  # <rho(R_s) q0, y>
    v = y @ _weighted_score_matrix(variety, seeds)
    v *= v
    return v[:, :seeds] + v[:, seeds:2 * seeds] + v[:, 2 * seeds:]
