"""Ray et al. 2016 approximate projection (the baseline used by hybrid MBO).

Nonconvex local search as in Ray, Sokolov, Levy, "Practical 3D frame field generation" (2016):
start from 5 fixed rotations, take fixed-step gradient steps (step 1/8) on the rotation, and keep
the best result. We parametrize the updates by angular velocities (R -> exp(step * grad) R,
equivalent to small Euler-angle updates) and ascend the same objective as the exact projector
(:mod:`.objective`): without weights the gradient of <rho(R) q0, y>, with weights the gradient of
-|q - y|^2 / 2 with the weights in closed form. y is normalized first (the projection is scale
invariant), so the step size means the same for every input. Batched over frames and seeds.
It has no certificate: it can stop at a local optimum or before convergence.
"""

import numpy as np

from .chunks import for_each_chunk
from .objective import evaluate, frames_from_axis_values, monomial_operators, normalize, objective
from .retractions import rotate
from .seeds import seed_rotations as _search_seeds

__all__ = ["SEED_COUNT", "STEP", "ITERATIONS", "seed_rotations", "project"]

SEED_COUNT = 5
STEP = 1.0 / 8.0
ITERATIONS = 100
_CHUNK = 8192


def seed_rotations(count=SEED_COUNT):
    """The first ``count`` farthest-point seeds over SO(3)/O (identity first), (count, 3, 3)."""
    return np.array(_search_seeds(240)[:count])


def _value_and_gradient(variety, Zm, R, k):
    F, grad, _, _ = evaluate(variety, Zm, R, k)
    # with weights F = 2 <q, y> - |q|^2: half its gradient ascends -|q - y|^2 / 2
    return F, (0.5 * grad if variety.has_weights else grad)


def project(variety, y, *, iterations=ITERATIONS, step=STEP, seeds=SEED_COUNT, return_frames=False):
    """Approximate projection of validated targets y (N, d) onto ``variety`` by fixed-step
    gradient ascent from ``seeds`` rotations.

    Returns q (N, d), or (q, (rotations (N, 3, 3), weights (N, 3) or None)) with
    ``return_frames``. y = 0 gives the identity frame (q0, or 0 on a cone).
    """
    u, norms, zero = normalize(y)
    S = seed_rotations(seeds)
    k = len(S)
    R_out = np.empty((len(y), 3, 3))

    def run(start, stop):
        uc = u[start:stop]
        n = len(uc)
        Zm = monomial_operators(variety, uc)
        R = np.ascontiguousarray(np.moveaxis(np.tile(S, (n, 1, 1)), 0, -1))  # (3, 3, n k)
        for _ in range(iterations):
            _, g = _value_and_gradient(variety, Zm, R, k)
            R = rotate(step * g, R)
        F, _ = _value_and_gradient(variety, Zm, R, k)
        best = np.argmax(F.reshape(n, k), axis=1) + k * np.arange(n)
        R_out[start:stop] = np.moveaxis(R[:, :, best], -1, 0)

    for_each_chunk(run, len(y), _CHUNK)
    R_out[zero] = np.eye(3)
    b = objective(variety, u, R_out)[3] if variety.has_weights else None
    q, weights = frames_from_axis_values(variety, R_out, b, norms, zero)
    return (q, (R_out, weights)) if return_frames else q
