"""Baseline of Ray, Sokolov, Lévy 2016 ("Practical 3D frame field generation"), octahedral only.

1. Laplace initialization with a boundary penalty (``initialization.laplace_initialization``).
2. Projection of every vertex with Ray's approximate projection (constrained vertices: closed-form
   aligned projection).
3. L-BFGS (``scipy.optimize.minimize``, L-BFGS-B) on the Dirichlet energy over per-vertex ZYZ Euler
   angles ``R = Rz(a) Ry(b) Rz(c)`` (constrained vertices: one angle about their direction), with
   analytic gradients from the band-4 generators.

The energy uses either the geometric (cotangent) Laplacian of the problem or the graph Laplacian.
The odeco variety is not supported (the original method is octahedral): ValueError.
"""

import time

import numpy as np
import scipy.optimize

from ..mesh import fem
from ..varieties import octahedral
from ..core import spherical_harmonics as sh
from ..core.validation import check_choice
from ..core.rotations import exp_so3
from .initialization import laplace_initialization
from .result import (CHANGE_TOLERANCE, EVALUATION_CAP, GRADIENT_TOLERANCE, ITERATION_CAP, LINE_SEARCH_FAILED,
                     NOTHING_TO_OPTIMIZE, OptimizationResult)

__all__ = ["run_ray", "EulerParametrization", "euler_zyz_from_rotations"]


def euler_zyz_from_rotations(R):
    """(n, 3, 3) rotations -> (n, 3) angles (a, b, c) with R = Rz(a) Ry(b) Rz(c), b in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)
    b = np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0))
    a = np.arctan2(R[:, 1, 2], R[:, 0, 2])
    c = np.arctan2(R[:, 2, 1], -R[:, 2, 0])
    degenerate = np.sin(b) < 1e-9  # gimbal lock: only a + c (or a - c) is determined
    if np.any(degenerate):
        Rd = R[degenerate]
        # b = 0: R = Rz(a); b = pi: R = Rz(a) Ry(pi), read a off the second column; c = 0
        flipped = Rd[:, 2, 2] < 0
        a[degenerate] = np.where(flipped, np.arctan2(-Rd[:, 0, 1], Rd[:, 1, 1]), np.arctan2(Rd[:, 1, 0], Rd[:, 0, 0]))
        c[degenerate] = 0.0
    return np.stack([a, b, c], axis=1)


class EulerParametrization:
    """Coefficients of a field as a function of angles: free vertices (n_F, 3) ZYZ, constrained
    vertices (c,) about their direction.

    ``x`` packs ``[angles_free.ravel(), angles_constrained]``.
    """

    def __init__(self, problem):
        self.problem = problem
        self.generators = sh.generators(4)
        self.Lz = self.generators[2]
        self.Ly = self.generators[1]
        # About z the band-4 action is a rotation by m*angle in each (m, -m) pair:
        # rho(Rz(t)) v = cos(|m| t) v + sin(|m| t) / |m| L_z v, since L_z^2 = -m^2 on each pair.
        self._m = np.abs(np.arange(-4, 5)).astype(np.float64)
        # Ry(t) = X Rz(t) X^T with X = Rx(-pi/2) taking e_z to e_y, so rho(Ry(t)) = W Z(t) W^T.
        self._W = sh.wigner(exp_so3(np.array([-np.pi / 2, 0.0, 0.0])), 4)

    def _rotate_z(self, angle, v):
        t = np.asarray(angle)[:, None] * self._m
        sinc = np.where(self._m > 0, np.sin(t) / np.where(self._m > 0, self._m, 1.0), 0.0)
        return np.cos(t) * v + sinc * (v @ self.Lz.T)

    def _exp(self, axis, angle, v):
        if axis == 2:
            return self._rotate_z(angle, v)
        if axis == 1:
            return self._rotate_z(angle, v @ self._W) @ self._W.T
        w = np.zeros((len(angle), 3))
        w[:, axis] = angle
        return octahedral.expm_generator_action(w, v, self.generators)

    def split(self, x):
        n_f = self.problem.n_free
        return x[: 3 * n_f].reshape(n_f, 3), x[3 * n_f:]

    def angles_from_coeffs(self, q):
        """Angles of a field on the variety (constrained vertices aligned)."""
        p = self.problem
        parts = []
        if p.n_free:
            parts.append(euler_zyz_from_rotations(octahedral.rotations_from_coeffs(q[p.free_indices])).ravel())
        if p.n_constrained:
            parts.append(octahedral.aligned_angles(q[p.constrained_indices], p.normals))
        return np.concatenate(parts) if parts else np.zeros(0)

    def coeffs(self, x, with_derivatives=False):
        """q (n, 9); with derivatives also returns the intermediate data used by :meth:`pullback`."""
        p = self.problem
        ang_i, ang_b = self.split(x)
        q = np.empty((p.n_vertices, 9))
        cache = {}
        if p.n_free:
            a, b, c = ang_i.T
            v0 = self._exp(2, c, np.broadcast_to(octahedral.Q0, (len(c), 9)))
            v1 = self._exp(1, b, v0)
            q[p.free_indices] = self._exp(2, a, v1)
            cache.update(v0=v0, v1=v1, a=a, b=b)
        if p.n_constrained:
            cs = np.stack([np.cos(4 * ang_b), np.sin(4 * ang_b)], axis=1)
            q[p.constrained_indices] = np.einsum("bij,bj->bi", p.normal_wigner, octahedral.Q_Z + cs @ octahedral.B_Z.T)
            d_local = 4.0 * np.stack([-cs[:, 1], cs[:, 0]], axis=1) @ octahedral.B_Z.T
            cache["dq_constrained"] = np.einsum("bij,bj->bi", p.normal_wigner, d_local)
        return (q, cache) if with_derivatives else q

    def pullback(self, G, q, cache):
        """Gradient with respect to x of <G, q(x)> for a fixed G (n, 9) (chain rule)."""
        p = self.problem
        parts = []
        if p.n_free:
            Gi = G[p.free_indices]
            a, b = cache["a"], cache["b"]
            da = np.einsum("ni,ij,nj->n", Gi, self.Lz, q[p.free_indices])
            Ga = self._exp(2, -a, Gi)  # Ez(-a) G: adjoint of Ez(a)
            db = np.einsum("ni,ij,nj->n", Ga, self.Ly, cache["v1"])
            Gb = self._exp(1, -b, Ga)
            dc = np.einsum("ni,ij,nj->n", Gb, self.Lz, cache["v0"])
            parts.append(np.stack([da, db, dc], axis=1).ravel())
        if p.n_constrained:
            parts.append(np.einsum("bi,bi->b", G[p.constrained_indices], cache["dq_constrained"]))
        return np.concatenate(parts) if parts else np.zeros(0)


def run_ray(problem, *, seed=0, laplacian="geometric", max_iterations=500, penalty=100.0, ftol=1e-12,
            gtol=1e-10, progress=None):
    """Ray et al. 2016 baseline: Laplace init + Ray projection + L-BFGS over Euler angles.

    Parameters
    ----------
    problem : FieldProblem with n vertices of a variety that supports the baseline (octahedral,
        d = 9); other varieties raise ValueError.
    seed : accepted for a uniform optimizer interface; the method is deterministic.
    laplacian : "geometric" (the problem's L) or "graph" (``fem.graph_laplacian``) for the optimized
        energy (and the Laplace initialization). The history always reports the problem's energy
        (``energy``) and the optimized objective (``objective``).
    max_iterations : L-BFGS iteration cap.
    penalty : the Laplace initialization's alignment penalty (``laplace_initialization``).
    ftol, gtol : L-BFGS-B's relative-reduction and projected-gradient tolerances.
    progress : ``progress("ray", iteration, energy, None)`` once per L-BFGS iteration.

    Returns
    -------
    OptimizationResult
        ``coeffs`` (n, 9); history[0] is the projected initialization. ``stop_reason`` is
        ``GRADIENT_TOLERANCE`` or ``CHANGE_TOLERANCE`` (converged), ``ITERATION_CAP``,
        ``EVALUATION_CAP``, ``LINE_SEARCH_FAILED`` or ``NOTHING_TO_OPTIMIZE``; ``info["message"]``
        is L-BFGS-B's own.
    """
    if not problem.variety.supports_ray_baseline:
        raise ValueError(f"the ray baseline supports only octahedral frames, not {problem.variety.name}")
    check_choice(laplacian, "laplacian", ("geometric", "graph"))
    if int(max_iterations) < 0:
        raise ValueError(f"max_iterations must be >= 0, got {max_iterations}")
    start = time.perf_counter()
    L = problem.L if laplacian == "geometric" else fem.graph_laplacian(problem.mesh)
    y = laplace_initialization(problem, L=L, penalty=penalty)
    q = problem.project(y, method="ray")
    param = EulerParametrization(problem)
    x0 = param.angles_from_coeffs(q)
    q_x0 = param.coeffs(x0)

    def objective(x):
        qx, cache = param.coeffs(x, with_derivatives=True)
        G = L @ qx
        return 0.5 * float(np.einsum("ij,ij->", qx, G)), param.pullback(G, qx, cache)

    history = [{"iteration": 0, "energy": problem.energy(q_x0), "objective": problem.energy(q_x0, L),
                "grad_norm": float(np.linalg.norm(objective(x0)[1])), "tau": None,
                "seconds": time.perf_counter() - start}]

    def callback(xk):
        qk = param.coeffs(xk)
        energy = problem.energy(qk)
        history.append({"iteration": len(history), "energy": energy, "objective": problem.energy(qk, L),
                        "grad_norm": None, "tau": None, "seconds": time.perf_counter() - start})
        if progress is not None:
            progress("ray", len(history) - 1, energy, None)

    if int(max_iterations) > 0 and len(x0):
        res = scipy.optimize.minimize(objective, x0, jac=True, method="L-BFGS-B", callback=callback,
                                      options={"maxiter": int(max_iterations), "ftol": ftol, "gtol": gtol,
                                               "maxcor": 10})
        x, converged, message = res.x, bool(res.success), str(res.message)
        stop_reason = _lbfgs_stop_reason(res.status, message)
    else:
        x, converged, message = x0, False, "no iterations"
        stop_reason = NOTHING_TO_OPTIMIZE if not len(x0) else ITERATION_CAP
    q_final = param.coeffs(x)
    return OptimizationResult(q_final, history, stage="ray", converged=converged, stop_reason=stop_reason,
                              info={"message": message, "laplacian": laplacian, "seed": seed,
                                    "initial_projected": q})


def _lbfgs_stop_reason(status, message):
    """The stop reason of an L-BFGS-B run from scipy's status code and message."""
    text = message.upper()
    if status == 0:
        return GRADIENT_TOLERANCE if "GRADIENT" in text else CHANGE_TOLERANCE
    if status == 1:
        return ITERATION_CAP if "ITERATIONS" in text else EVALUATION_CAP
    if "ABNORMAL" in text or "LNSRCH" in text:
        return LINE_SEARCH_FAILED
    return message
