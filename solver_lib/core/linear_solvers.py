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

For equality-constrained least squares (the seamless map of the hex mesher):

* :func:`eliminate_constraints` turns ``M x = d`` into ``x = Z z + x0`` by sparse Gaussian
  elimination (each row solved for one variable, substituted everywhere), so the energy restricted
  to the constraints is an unconstrained SPD system in z; redundant rows drop out, inconsistent
  rows are reported; :func:`least_squares_residual` is the exact residual of inconsistent ones.
  :func:`sparse_product` forms the constraints restricted to an elimination's solutions without
  the entries that cancelled to rounding noise, which the elimination would otherwise solve for.
* :func:`amg_solve` solves an SPD system by CG with an aggregation AMG preconditioner (pyamg),
  warm-started, calling a cancellation hook between iterations.

When tau is small against h^2 the matrix is mass-dominated (condition number bounded independently
of the mesh size) and plain Jacobi beats a V-cycle; :meth:`Pencil.stiffness_ratio` measures that
(``tau`` times the typical ``L_ii / M_ii``).
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["Pencil", "VCycle", "pcg", "Elimination", "eliminate_constraints", "least_squares_residual",
           "sparse_product", "amg_solve"]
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


def pcg(apply, precondition, b, x0, *, rtol, max_iterations, atol=0.0, callback=None):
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
    atol : also stop once ``|r| <= atol``.
    callback : optional callable(iteration), called after every iteration (may raise to cancel).

    Returns
    -------
    x : (N,) array.
    iterations : int.
    converged : bool, whether the tolerance (or the rounding floor) was met.
    """
    x = np.array(x0, dtype=np.float64)
    r = b - apply(x)
    stop = max(rtol * np.linalg.norm(r), RESIDUAL_FLOOR * np.linalg.norm(b), atol)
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
        if callback is not None:
            callback(iteration)
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, int(max_iterations), False


@dataclass
class Elimination:
    """The solutions of ``M x = d`` (the consistent rows) as ``x = Z z + x0``.

    Z (n, k) csr with ``Z[free] = I``; x0 (n,) with ``x0[free] = 0``; free (k,) the variables left
    free, in increasing order; inconsistent (r,) indices of the rows that reduced to ``0 = c`` with
    ``|c|`` above the tolerance (the other rows hold for every z); redundant: rows that reduced
    to ``0 = 0``.
    """

    Z: sp.csr_matrix
    x0: np.ndarray
    free: np.ndarray
    inconsistent: np.ndarray
    redundant: int


def eliminate_constraints(M, d, *, tol=1e-12, check=None, check_every=2000):
    """Sparse Gaussian elimination of the linear constraints ``M x = d``.

    The rows are taken in order. Each is reduced by the expressions of the variables eliminated
    so far; a row left empty is redundant (or inconsistent, if its right side is not zero), else
    it is solved for its entry of largest magnitude (ties: the variable in the fewest rows of M,
    which keeps the fill low), and that expression is substituted into every earlier one.
    "Empty" is measured against the terms the row was formed from, not against what is left of
    it: the seamless map's rows are small integers, but pivots of 2 or 3 make thirds, and a
    redundant row then cancels to rounding noise (1e-17). Solving for such noise would add a
    constraint the system does not have (it folded the paper's genus3 map).

    Parameters
    ----------
    M : (r, n) sparse
    d : (r,)
    tol : entries of a reduced row below ``tol`` times the largest term that went into it (its
        own entries and the substituted products) are cancellation and dropped; a right side
        below ``tol`` times ``max(1, |d|_inf)`` counts as zero
    check : optional callable(), called every ``check_every`` rows (may raise to cancel)

    Returns
    -------
    Elimination
    """
    M = sp.csr_matrix(M, dtype=np.float64)
    n = M.shape[1]
    d = np.asarray(d, dtype=np.float64)
    if d.shape != (M.shape[0],):
        raise ValueError(f"d must have shape ({M.shape[0]},), got {d.shape}")
    rhs_tol = tol * max(1.0, float(np.abs(d).max()) if len(d) else 1.0)
    count = np.bincount(M.indices, minlength=n)
    expr, const, users = {}, {}, {}
    inconsistent, redundant = [], 0
    indptr, indices, data = M.indptr, M.indices.tolist(), M.data.tolist()
    for i in range(M.shape[0]):
        if check is not None and i % check_every == 0:
            check()
        row, c, scale = {}, float(d[i]), 0.0
        for k in range(indptr[i], indptr[i + 1]):
            v, a = indices[k], data[k]
            e = expr.get(v)
            if e is None:
                row[v] = row.get(v, 0.0) + a
                scale = max(scale, abs(a))
            else:
                c -= a * const[v]
                for w, b in e.items():
                    row[w] = row.get(w, 0.0) + a * b
                    scale = max(scale, abs(a * b))
        row = {w: a for w, a in row.items() if abs(a) > tol * scale}
        if not row:
            if abs(c) > rhs_tol:
                inconsistent.append(i)
            else:
                redundant += 1
            continue
        big = max(abs(a) for a in row.values())
        p = min((w for w, a in row.items() if abs(a) >= (1 - 1e-12) * big), key=lambda w: (count[w], w))
        ap = row.pop(p)
        e_p = {w: -a / ap for w, a in row.items()}
        c_p = c / ap
        for u in users.pop(p, ()):  # substitute p into the expressions that hold it
            e = expr[u]
            b = e.pop(p)
            const[u] += b * c_p
            for w, a in e_p.items():
                val = e.get(w, 0.0) + b * a
                if abs(val) > tol:
                    e[w] = val
                    users.setdefault(w, set()).add(u)
                elif w in e:
                    del e[w]
                    users[w].discard(u)
        expr[p], const[p] = e_p, c_p
        for w in e_p:
            users.setdefault(w, set()).add(p)
    eliminated = np.fromiter(expr.keys(), dtype=np.int64, count=len(expr))
    is_free = np.ones(n, dtype=bool)
    is_free[eliminated] = False
    free = np.flatnonzero(is_free)
    column = np.full(n, -1, dtype=np.int64)
    column[free] = np.arange(len(free))
    lengths = np.fromiter((len(expr[v]) for v in eliminated), dtype=np.int64, count=len(eliminated))
    e_rows = np.repeat(eliminated, lengths)
    e_cols = np.fromiter((w for v in eliminated for w in expr[v]), dtype=np.int64, count=int(lengths.sum()))
    e_vals = np.fromiter((a for v in eliminated for a in expr[v].values()), dtype=np.float64, count=int(lengths.sum()))
    Z = sp.csr_matrix((np.concatenate([np.ones(len(free)), e_vals]),
                       (np.concatenate([free, e_rows]), np.concatenate([np.arange(len(free)), column[e_cols]]))),
                      shape=(n, len(free)))
    x0 = np.zeros(n)
    x0[eliminated] = np.fromiter((const[v] for v in eliminated), dtype=np.float64, count=len(eliminated))
    return Elimination(Z=Z, x0=x0, free=free, inconsistent=np.asarray(inconsistent, dtype=np.int64),
                       redundant=redundant)


def sparse_product(A, B, *, tol=1e-12):
    """``A @ B`` (csr) without its entries that are rounding noise: those with
    ``|(A B)_ij| <= tol (|A| |B|)_ij``, the sum they cancelled from.

    A row of integer constraints restricted to an elimination's solutions (``A = forms``,
    ``B = Z``, whose entries hold thirds and halves) can vanish exactly, yet come out as 1e-17s.
    Eliminated on its own, such a row looks like a constraint (its entries are small only
    against the terms that formed them, which :func:`eliminate_constraints` cannot see), and
    solving for it adds a constraint the system does not have.

    A : (m, k) sparse; B : (k, n) sparse. Returns (m, n) csr.
    """
    A, B = sp.csr_matrix(A), sp.csr_matrix(B)
    P = (A @ B).tocsr()
    P.sum_duplicates()
    if P.nnz:
        terms = (abs(A) @ abs(B)).tocsr()
        rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
        scale = np.asarray(terms[rows, P.indices]).ravel()
        P.data[np.abs(P.data) <= tol * scale] = 0.0
        P.eliminate_zeros()
    return P


def least_squares_residual(M, d):
    """``M y - d`` (r,) at a least-squares solution of the (inconsistent) system ``M y = d``.

    That residual is ``-N (N^T N)^-1 N^T d`` for a basis N of the left null space of M, which
    the elimination of ``M^T w = 0`` gives sparse and exact (its rows are the columns of M that
    hold an entry)."""
    M = sp.csr_matrix(M)
    d = np.asarray(d, dtype=float)
    Mt = M.T.tocsr()
    Mt = Mt[np.diff(Mt.indptr) > 0]
    N = eliminate_constraints(Mt, np.zeros(Mt.shape[0])).Z
    if N.shape[1] == 0:
        return np.zeros(len(d))
    G = (N.T @ N).toarray() if N.shape[1] <= 2000 else (N.T @ N).tocsc()
    w = np.linalg.solve(G, N.T @ d) if isinstance(G, np.ndarray) else spla.spsolve(G, N.T @ d)
    return -(N @ w)


def amg_solve(K, b, x0=None, *, near_null=None, rtol=1e-12, max_iterations=2000, callback=None, hierarchy=None):
    """Solve the SPD system ``K x = b`` by CG with an aggregation AMG V-cycle (pyamg).

    Parameters
    ----------
    K : (n, n) sparse symmetric positive (semi)definite; on a semidefinite K, b must be
        orthogonal to the kernel
    b : (n,); x0 : optional (n,) warm start
    near_null : optional (n, c) vectors K nearly annihilates (the AMG's candidates, e.g. the
        constants of each component of a vector Laplacian)
    rtol : stop once ``|K x - b| <= rtol |b|`` (relative to b, not to the warm start's residual)
    callback : optional callable(iteration), between iterations (may raise to cancel)
    hierarchy : optional pyamg multilevel solver of K to reuse

    Returns
    -------
    x (n,), iterations, converged, hierarchy (the pyamg solver, to pass back for the same K)
    """
    import pyamg

    K = sp.csr_matrix(K)
    b = np.asarray(b, dtype=np.float64)
    if hierarchy is None:
        state = np.random.get_state()
        np.random.seed(0)  # pyamg's spectral-radius estimates draw from numpy's global generator
        try:
            # plain (unsmoothed) aggregation: the map's systems have a few dense rows (a boundary
            # patch's plane, a cut patch's translation) that a smoothed prolongator spreads into
            # dense coarse levels (operator complexity 1.8 against 1.04, 3x the time on the 15k
            # ball); a forward Gauss-Seidel sweep before the coarse correction and a backward one
            # after keep the V-cycle symmetric at half the cost of symmetric sweeps on both sides
            hierarchy = pyamg.smoothed_aggregation_solver(
                K, B=near_null, symmetry="symmetric", max_coarse=MAX_COARSE, keep=False, improve_candidates=None,
                smooth=None,
                presmoother=("gauss_seidel", {"sweep": "forward"}), postsmoother=("gauss_seidel", {"sweep": "backward"}),
                coarse_solver="splu")
        finally:
            np.random.set_state(state)
    precondition = hierarchy.aspreconditioner(cycle="V")
    x, iterations, converged = pcg(lambda v: K @ v, precondition, b, np.zeros_like(b) if x0 is None else x0,
                                   rtol=0.0, atol=rtol * float(np.linalg.norm(b)), max_iterations=max_iterations,
                                   callback=callback)
    return x, iterations, converged, hierarchy
