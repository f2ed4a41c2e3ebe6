"""Defining quadratic equations of the varieties, derived from samples and cached (paper §3.2).

Each variety V is cut out by quadrics. We find them as the null space of the quadratic monomials
evaluated on many sampled points of V (an exact linear-algebra computation), and return them as
symmetric matrices P_i with  x^T P_i x = 0  on V:

* octahedral: 15 matrices (10, 10) on x = [1; q], q in R^9 (inhomogeneous);
* odeco: 27 matrices (15, 15) on x = q in R^15 (homogeneous);
* aligned odeco (eq. 13): matrices (5, 5) on the reduced coordinates s in R^5 of frames with
  axis e_z of weight 1 (homogeneous; a binary odeco quartic).

The matrices of each family are orthonormal in the Frobenius inner product. ``derive_all()``
recomputes them; ``data/quadrics.npz`` caches the result (regenerate with
``python -m solver_lib.varieties.quadrics``).
"""

import functools
import os

import numpy as np

_CACHE = os.path.join(os.path.dirname(__file__), "data", "quadrics.npz")

__all__ = ["octahedral_quadrics", "odeco_quadrics", "odeco_aligned_quadrics", "derive_all",
           "null_space_quadrics", "evaluate_quadrics"]


def null_space_quadrics(points, tol=1e-9):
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


def _octahedral_samples(count, rng):
    from .octahedral import coeffs_from_rotations
    from ..core.rotations import random_rotations

    q = coeffs_from_rotations(random_rotations(count, rng))
    return np.column_stack([np.ones(count), q])


def _odeco_samples(count, rng):
    from .odeco import coeffs_from_frames
    from ..core.rotations import random_rotations

    return coeffs_from_frames(random_rotations(count, rng), rng.standard_normal((count, 3)))


def _odeco_aligned_samples(count, rng):
    from .odeco import B_Z, Q_Z, coeffs_from_frames
    from ..core.rotations import rotation_about_z

    lam = np.column_stack([rng.standard_normal((count, 2)), np.ones(count)])
    q = coeffs_from_frames(rotation_about_z(rng.uniform(0, 2 * np.pi, count)), lam)
    return (q - Q_Z) @ B_Z


def derive_all(seed=0):
    """Recompute all three families from samples: dict name -> (k, d, d)."""
    rng = np.random.default_rng(seed)
    return {
        "octahedral": null_space_quadrics(_octahedral_samples(400, rng)),
        "odeco": null_space_quadrics(_odeco_samples(600, rng)),
        "odeco_aligned": null_space_quadrics(_odeco_aligned_samples(200, rng)),
    }


@functools.lru_cache(maxsize=None)
def _cached():
    if os.path.exists(_CACHE):
        with np.load(_CACHE) as data:
            out = {k: data[k] for k in data.files}
    else:  # a source checkout without the cache still works, just slower at first use
        out = derive_all()
    for v in out.values():
        v.setflags(write=False)
    return out


def octahedral_quadrics():
    """(15, 10, 10) matrices P_i with [1; q]^T P_i [1; q] = 0 on the octahedral variety."""
    return _cached()["octahedral"]


def odeco_quadrics():
    """(27, 15, 15) matrices P_i with q^T P_i q = 0 on the odeco variety."""
    return _cached()["odeco"]


def odeco_aligned_quadrics():
    """(k, 5, 5) matrices with s^T P_i s = 0 for reduced coordinates of aligned odeco frames."""
    return _cached()["odeco_aligned"]


def evaluate_quadrics(mats, x):
    """Residuals x^T P_i x: mats (k, d, d), x (N, d) -> (N, k)."""
    return np.einsum("ni,kij,nj->nk", x, mats, x)


if __name__ == "__main__":
    families = derive_all()
    np.savez(_CACHE, **families)
    print({k: v.shape for k, v in families.items()})
