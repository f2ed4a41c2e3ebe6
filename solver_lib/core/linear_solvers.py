"""Iterative solvers for the pencil ``M + tau L`` of a tet mesh (mass M, stiffness L, both (n, n)).

The implicit diffusion steps of MBO solve ``(M + tau L) q = rhs`` for many time steps tau and d
channels at once. A sparse factorization of that matrix fills in like a 3D separator tree (its
cost grows much faster than n on compact meshes), and it has to be redone whenever tau changes.
Here instead:

* :class:`Pencil` holds M and L and builds, once and only when first needed, a smoothed-aggregation
  AMG hierarchy (pyamg) from L. The prolongators P_l do not depend on tau; the coarse operators of
  ``M + tau L`` are the Galerkin products ``P^T M_l P + tau P^T L_l P``, kept as two matrices per
  level, so a new tau costs sparse sums and a small dense Cholesky of the coarsest level.
* :class:`VCycle` is the symmetric V-cycle (damped Jacobi pre- and post-smoothing) of one tau,
  applied to a whole (n, c) block of right-hand sides at once: a symmetric positive definite
  preconditioner for CG.
* :func:`pcg` is preconditioned conjugate gradients on packed vectors, stopping relative to the
  residual of its (warm) start.

When tau is small against h^2 the matrix is mass-dominated (condition number bounded independently
of the mesh size) and plain Jacobi beats a V-cycle; :meth:`Pencil.stiffness_ratio` measures that
(``tau`` times the typical ``L_ii / M_ii``).
"""

from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.sparse as sp

__all__ = ["Pencil", "VCycle", "pcg"]
#: coarsest AMG level solved by a dense Cholesky factorization
MAX_COARSE = 400
#: Jacobi sweeps before and after each coarse correction
SMOOTHING_SWEEPS = 2
#: residuals below this fraction of the right-hand side are rounding: CG stops there
RESIDUAL_FLOOR = 1e-13
#: power iterations that estimate rho(D^-1 A) on each level
POWER_ITERATIONS = 15


class Pencil:
    """The matrices ``M + tau L`` for one mesh, with a tau-independent multigrid hierarchy.

    Parameters
    ----------
    M, L : (n, n) sparse, symmetric; M positive definite, L positive semidefinite.
    """

    def __init__(self, M, L):
        self.M = sp.csr_matrix(M)
        self.L = sp.csr_matrix(L)
        if self.M.shape != self.L.shape or self.M.shape[0] != self.M.shape[1]:
            raise ValueError(f"M and L must be square of the same shape, got {self.M.shape} and {self.L.shape}")
        self.n = self.M.shape[0]
        self.diag_M = self.M.diagonal()
        self.diag_L = self.L.diagonal()
        if np.any(self.diag_M <= 0):
            raise ValueError("M must have a positive diagonal")

    def matrix(self, tau):
        """``M + tau L`` (n, n) csr."""
        return (self.M + float(tau) * self.L).tocsr()

    def stiffness_ratio(self, tau):
        """``tau * median(L_ii / M_ii)``: ~tau / h^2, how far ``M + tau L`` is from mass-dominated."""
        return float(tau) * float(np.median(self.diag_L / self.diag_M))

    @cached_property
    def hierarchy(self):
        """Per level ``(P, M_l, L_l)``: prolongator to that level's fine space and the level's
        Galerkin mass and stiffness matrices (the finest level has ``P = None``)."""
        import pyamg

        # The hierarchy only needs L's near-kernel (constants) and strength of connection.
        # pyamg's spectral-radius estimates (the prolongator smoothing weight) start from numpy's
        # global generator: seed it for the call, so the hierarchy and every field are reproducible.
        state = np.random.get_state()
        np.random.seed(0)
        try:
            ml = pyamg.smoothed_aggregation_solver(self.L, symmetry="symmetric", max_coarse=MAX_COARSE,
                                                   keep=False)
        finally:
            np.random.set_state(state)
        levels = [(None, self.M, self.L)]
        for level in ml.levels[:-1]:
            P = sp.csr_matrix(level.P)
            R = P.T.tocsr()
            _, M_f, L_f = levels[-1]
            levels.append((P, (R @ M_f @ P).tocsr(), (R @ L_f @ P).tocsr()))
        return levels

    def vcycle(self, tau):
        """The :class:`VCycle` of ``M + tau L``."""
        return VCycle(self, tau)


class VCycle:
    """Symmetric multigrid V-cycle for ``M + tau L`` on (n,) or (n, c) right-hand sides.

    Damped Jacobi smoothing with weight ``4 / (3 * 1.05 rho)``, rho the power-iteration estimate
    of the spectral radius of ``D^-1 A`` on each level (padded by 5 %, as the estimate is low); ``SMOOTHING_SWEEPS`` sweeps before and after the coarse correction
    (the same on both sides, so the cycle is a symmetric positive definite operator).
    """

    def __init__(self, pencil, tau):
        self.tau = float(tau)
        self.levels = []
        rng = np.random.default_rng(0)
        for P, M_l, L_l in pencil.hierarchy:
            A = (M_l + self.tau * L_l).tocsr()
            d_inv = 1.0 / A.diagonal()
            # rho(D^-1 A) by power iteration on the symmetric D^-1/2 A D^-1/2
            v = rng.standard_normal(A.shape[0])
            s = np.sqrt(d_inv)
            rho = 1.0
            for _ in range(POWER_ITERATIONS):
                w = s * (A @ (s * v))
                rho = np.linalg.norm(w) / np.linalg.norm(v)
                v = w
            self.levels.append((P, A, (4.0 / (3.0 * 1.05 * rho)) * d_inv))
        coarse = self.levels[-1][1].toarray()
        self._coarse = scipy.linalg.cho_factor(coarse)

    def __call__(self, b):
        b = np.asarray(b, dtype=np.float64)
        return self._cycle(0, b if b.ndim == 2 else b[:, None]).reshape(b.shape)

    def _cycle(self, index, b):
        if index == len(self.levels) - 1:
            return scipy.linalg.cho_solve(self._coarse, b)
        _, A, w = self.levels[index]
        w = w[:, None]
        x = w * b
        for _ in range(SMOOTHING_SWEEPS - 1):
            x += w * (b - A @ x)
        P = self.levels[index + 1][0]
        x += P @ self._cycle(index + 1, P.T @ (b - A @ x))
        for _ in range(SMOOTHING_SWEEPS):
            x += w * (b - A @ x)
        return x


def pcg(apply, precondition, b, x0, *, rtol, max_iterations):
    """Preconditioned conjugate gradients for ``apply(x) = b`` (symmetric positive definite).

    Stops when ``|r| <= rtol |r_0|``, r_0 the residual of the start ``x0`` (a warm start from the
    previous time step's field: the tolerance then applies to the update, which is what the next
    step needs however small that update is), or when ``|r| <= RESIDUAL_FLOOR |b|`` (rounding).

    Parameters
    ----------
    apply : callable, ``apply(x)`` (N,) -> (N,), the operator.
    precondition : callable, (N,) -> (N,), a symmetric positive definite preconditioner.
    b, x0 : (N,) right-hand side and start.
    rtol : stopping tolerance relative to the start's residual.
    max_iterations : cap on the iterations.

    Returns
    -------
    x : (N,) array.
    iterations : int.
    converged : bool, whether the tolerance (or the rounding floor) was met.
    """
    x = np.array(x0, dtype=np.float64)
    r = b - apply(x)
    stop = max(rtol * np.linalg.norm(r), RESIDUAL_FLOOR * np.linalg.norm(b))
    if np.linalg.norm(r) <= stop:
        return x, 0, True
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    for iteration in range(1, int(max_iterations) + 1):
        Ap = apply(p)
        alpha = rz / float(p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        if np.linalg.norm(r) <= stop:
            return x, iteration, True
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, int(max_iterations), False
