"""Ray et al. 2016 approximate projection (the baseline used by hybrid MBO).

Nonconvex local search as in Ray, Sokolov, Levy, "Practical 3D frame field generation" (2016):
start from 5 fixed rotations, take fixed-step gradient steps (step 1/8) on the rotation, and keep
the best result. We parametrize the updates by angular velocities (R -> exp(step * grad) R,
equivalent to small Euler-angle updates) and ascend the same objective as the exact projector
(``projection_fast``): for octahedral the gradient of <rho(R) q0, y>, for odeco the gradient of
-|q - y|^2 / 2 with the weights in closed form. y is normalized first (the projection is scale
invariant), so the step size means the same for every input. Batched over frames and seeds.
It has no certificate: it can stop at a local optimum or before convergence.
"""

import numpy as np

from . import fast as pf

__all__ = ["SEED_COUNT", "STEP", "ITERATIONS", "seed_rotations", "project"]

SEED_COUNT = 5
STEP = 1.0 / 8.0
ITERATIONS = 100
_CHUNK = 8192


def seed_rotations(count=SEED_COUNT):
    """The first ``count`` farthest-point seeds over SO(3)/O (identity first), (count, 3, 3)."""
    return np.array(pf.seed_rotations(240)[:count])


def _gradient_only(variety, Zm, R, k):
    F, grad, _, _ = pf._evaluate(variety, Zm, R, k)
    return F, (grad if variety == "octahedral" else 0.5 * grad)


def project(variety, y, iterations=ITERATIONS, step=STEP, seeds=SEED_COUNT, return_rotations=False):
    """Approximate projection of y (N, 9 | 15) by fixed-step gradient ascent from ``seeds`` rotations.

    Returns q (N, d) (and (R, weights|None) if ``return_rotations``). y = 0 gives the identity
    frame (octahedral) or 0 (odeco).
    """
    u, norms, zero = pf._normalize(y)
    S = seed_rotations(seeds)
    k = len(S)
    N = len(y)
    R_out = np.empty((N, 3, 3))
    for start in range(0, N, _CHUNK):
        uc = u[start:start + _CHUNK]
        n = len(uc)
        Zm = pf._monomial_operators(variety, uc)
        R = np.ascontiguousarray(np.moveaxis(np.tile(S, (n, 1, 1)), 0, -1))  # (3, 3, n k)
        for _ in range(iterations):
            _, g = _gradient_only(variety, Zm, R, k)
            R = pf._rotate(step * g, R)
        F, _ = _gradient_only(variety, Zm, R, k)
        best = np.argmax(F.reshape(n, k), axis=1) + k * np.arange(n)
        R_out[start:start + n] = np.moveaxis(R[:, :, best], -1, 0)
    R_out[zero] = np.eye(3)
    if variety == "octahedral":
        q = pf.frame_coeffs(R_out)
        return (q, (R_out, None)) if return_rotations else q
    _, _, _, b = pf.objective("odeco", u, R_out)
    lam = (b @ pf._ODECO_GRAM_INV) * norms[:, None]
    lam[zero] = 0.0
    q = pf.frame_coeffs(R_out, lam)
    return (q, (R_out, lam)) if return_rotations else q
