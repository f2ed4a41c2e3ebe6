"""Defining quadratic equations of the varieties, derived from samples and cached (paper §3.2).

Each variety V is cut out by quadrics. We find them as the null space of the quadratic monomials
evaluated on many sampled points of V (an exact linear-algebra computation), and return them as
symmetric matrices P_i with  x^T P_i x = 0  on V:

* octahedral: 15 matrices (10, 10) on x = [1; q], q in R^9 (inhomogeneous);
* odeco: 27 matrices (15, 15) on x = q in R^15 (homogeneous);
* aligned odeco (eq. 13): matrices (5, 5) on the reduced coordinates s in R^5 of frames with
  axis e_z of weight 1 (homogeneous; a binary odeco quartic).

The matrices of each family are orthonormal in the Frobenius inner product. Each variety derives
its own families (``Variety.derive_quadrics``) and reads them through :func:`cached_family`;
``data/quadrics.npz`` caches the result (regenerate with ``python -m solver_lib.varieties``).
"""

import functools
import os

import numpy as np

from ..core.atomic_files import atomic_path

CACHE = os.path.join(os.path.dirname(__file__), "data", "quadrics.npz")

__all__ = ["null_space_quadrics", "evaluate_quadrics", "lift_homogeneous", "cached_family", "save_cache",
           "CACHE"]


def null_space_quadrics(points, *, tol=1e-9):
    """Quadrics vanishing on ``points`` (P, d): symmetric matrices (k, d, d), Frobenius-orthonormal."""
    P, d = points.shape
    iu = np.triu_indices(d)
    feats = points[:, iu[0]] * points[:, iu[1]]  # (P, d(d+1)/2)
    # Off-diagonal monomials appear twice in x^T P x; scale so the map is an isometry.
    weight = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))
    feats = feats * weight
    _, S, Vt = np.linalg.svd(feats, full_matrices=True)
    rank = int(np.sum(S > tol * S[0]))
    null = Vt[rank:]
    mats = np.zeros((len(null), d, d))
    vals = null / weight
    mats[:, iu[0], iu[1]] = vals
    mats[:, iu[1], iu[0]] = vals
    return mats


def evaluate_quadrics(mats, x):
    """Residuals x^T P_i x: mats (k, d, d), x (N, d) -> (N, k)."""
    return np.einsum("ni,kij,nj->nk", x, mats, x)


def lift_homogeneous(mats):
    """Homogeneous quadrics (k, d, d) on q as quadrics (k, d + 1, d + 1) on [1; q]."""
    k, d, _ = mats.shape
    out = np.zeros((k, d + 1, d + 1))
    out[:, 1:, 1:] = mats
    return out


@functools.lru_cache(maxsize=None)
def _cache():
    if not os.path.exists(CACHE):
        return {}
    with np.load(CACHE) as data:
        return {k: data[k] for k in data.files}


@functools.lru_cache(maxsize=None)
def _derived(derive):
    # a source checkout without the cache still works, just slower at first use
    return derive(np.random.default_rng(0))


def cached_family(key, derive):
    """Family ``key`` (k, d, d) from the cache, else ``derive(rng)[key]`` (read-only either way).

    ``derive`` is a callable rng -> dict key -> matrices (a variety's ``derive_quadrics``).
    """
    mats = _cache().get(key)
    if mats is None:
        mats = _derived(derive)[key]
    mats.setflags(write=False)
    return mats


def save_cache(families):
    """Write ``families`` (dict key -> (k, d, d)) as the cache file, atomically."""
    with atomic_path(CACHE) as tmp:
        np.savez(tmp, **families)
    _cache.cache_clear()
