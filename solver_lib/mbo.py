"""MBO, modified MBO and hybrid MBO for frame fields (paper §6, Algorithm 1).

One iteration: implicit diffusion ``(M + tau_k L) q_k = M q_{k-1}`` with each constrained vertex kept
in its aligned affine span ``q_j = offset_j + basis_j s_j`` (see ``FieldProblem``), then projection
of every vertex (interior onto the variety, constrained ones onto the aligned variety).

The diffusion is the Galerkin (variational) version on the affine space: with ``q = A x + c``
(unknowns x = interior coefficients and boundary coordinates s), it solves
``A^T K A x = A^T (M q_{k-1} - K c)``, K = (M + tau L) acting on every channel. Interior channels
only couple through K, boundary rows couple channels through ``basis_j``.

Solvers: ``"direct"`` factorizes the whole coupled sparse system (exact reference, small meshes);
``"fast"`` (default) eliminates the interior exactly (one sparse LU of the scalar interior block K_II
shared by all channels) and runs preconditioned CG on the boundary Schur complement
``U^T (K_BB - K_BI K_II^-1 K_IB) U`` in the boundary coordinates s, warm-started from the previous
iterate and preconditioned by the sparse LU of ``U^T K_BB U`` (a surface-graph matrix).
Costs per step: the K_II LU, one K_II solve per channel per CG iteration (single-column solves:
SuperLU's multi-column path is ~10x slower), and the preconditioner LU, which ``run_mbo`` reuses
across time steps within a factor ``PRECONDITIONER_REUSE_RATIO`` of tau (it dominates the setup on
large surfaces, e.g. odeco with 5 x 5 blocks). M and L blocks are split once per problem.

Schedules: ``tau_0 = mult / lambda_1``; MBO keeps ``tau_0`` (mult 1); mMBO uses
``tau_1 = tau_0`` and ``tau_k = tau_0 / (k - 1)^3`` for k >= 2 (mult 50).
"""

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._validation import check_choice
from .field_problem import OptimizationResult

__all__ = ["run_mbo", "DiffusionStep", "tau_schedule", "VARIANTS", "DEFAULT_TAU_MULT"]

VARIANTS = ("mbo", "mmbo", "hybrid")
DEFAULT_TAU_MULT = {"mbo": 1.0, "mmbo": 50.0, "hybrid": 1.0}
DEFAULT_SCHEDULE = {"mbo": "constant", "mmbo": "decreasing", "hybrid": "constant"}
#: run_mbo keeps the boundary preconditioner of an earlier time step tau_ref while
#: tau_ref / tau <= this (its factorization dominates a step's setup on large surfaces)
PRECONDITIONER_REUSE_RATIO = 4.0


def tau_schedule(k, tau_0, schedule):
    """Time step of iteration k >= 1: constant ``tau_0``, or ``tau_0 / max(k - 1, 1)^3`` (decreasing)."""
    if schedule == "constant":
        return tau_0
    return tau_0 / float(max(k - 1, 1)) ** 3


class _SparseLU:
    """Sparse LU of a symmetric matrix (SuperLU, symmetric ordering, diagonal pivots).

    ``solve`` takes (n,) or (n, c) right-hand sides and solves column by column: SuperLU's
    multi-column path (BLAS-3 updates) measured ~10x slower than c single-column solves for c = 9
    on the prism's K_II (120 ms vs 12 ms).
    """

    def __init__(self, K):
        self._lu = spla.splu(sp.csc_matrix(K), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                             options={"SymmetricMode": True})
        self.shape = self._lu.shape
        self.nnz = self._lu.L.nnz + self._lu.U.nnz

    def solve(self, b):
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 1:
            return self._lu.solve(b)
        out = np.empty(b.shape)
        for c in range(b.shape[1]):
            out[:, c] = self._lu.solve(np.ascontiguousarray(b[:, c]))
        return out


def _factorize(K):
    return _SparseLU(K)


def _boundary_block_matrix(A_BB, basis):
    """``U^T (A_BB x I_d) U`` as a sparse (b k, b k) matrix of k x k blocks ``A_jl U_j^T U_l``."""
    A_BB = sp.coo_matrix(A_BB)
    b, _, k = basis.shape
    blocks = A_BB.data[:, None, None] * np.einsum("edk,edl->ekl", basis[A_BB.row], basis[A_BB.col])
    rows = (A_BB.row[:, None, None] * k + np.arange(k)[None, :, None]).repeat(k, axis=2)
    cols = (A_BB.col[:, None, None] * k + np.arange(k)[None, None, :]).repeat(k, axis=1)
    return sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(b * k,) * 2).tocsr()


def _operator_blocks(problem):
    """Interior/boundary blocks of M and L and the tau-independent preconditioner parts.

    Cached on the problem: every tau then assembles ``K_XY = M_XY + tau L_XY`` by a sparse sum.
    """
    blocks = problem.__dict__.get("_diffusion_blocks")
    if blocks is None:
        i, b = problem.interior, problem.boundary
        blocks = {}
        for name, A in (("M", problem.M), ("L", problem.L)):
            A_I, A_B = A[i], A[b]
            blocks[name + "_II"] = A_I[:, i].tocsr()
            blocks[name + "_IB"] = A_I[:, b].tocsr()
            blocks[name + "_BB"] = A_B[:, b].tocsr()
            blocks["P_" + name] = _boundary_block_matrix(blocks[name + "_BB"], problem.boundary_basis)
        problem.__dict__["_diffusion_blocks"] = blocks
    return blocks


class DiffusionStep:
    """The constrained implicit diffusion solve for one time step ``tau``.

    ``solve(q_prev, method="fast"|"direct")`` returns ``(q (n, d), info dict)``.

    ``preconditioner``: another step's :attr:`boundary_preconditioner` ``(tau_ref, factorization)``
    to use instead of factorizing ``U^T (K_BB x I) U`` for this tau. It only preconditions the CG,
    so the solution is unchanged; the preconditioned condition number grows by at most
    ``max(tau_ref / tau, tau / tau_ref)`` (``M + tau L`` vs ``M + tau_ref L``).
    """

    def __init__(self, problem, tau, preconditioner=None):
        if not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"tau must be a positive number, got {tau}")
        self.problem = problem
        self.tau = float(tau)
        if preconditioner is not None:
            size = problem.n_boundary * problem.reduced_dim
            if (len(preconditioner) != 2 or not preconditioner[0] > 0
                    or getattr(preconditioner[1], "shape", None) != (size, size)):
                raise ValueError(f"preconditioner must be a (tau, factorization of size {size}) pair "
                                 "from DiffusionStep.boundary_preconditioner on this problem")
        self._reuse = preconditioner
        self.K = (problem.M + self.tau * problem.L).tocsr()
        self._direct = None

    # -- eliminated operator on packed vectors [x_interior.ravel(), s.ravel()]
    def _unpack(self, v):
        p = self.problem
        n_i = p.n_interior * p.dim
        return v[:n_i].reshape(p.n_interior, p.dim), v[n_i:].reshape(p.n_boundary, p.reduced_dim)

    def _lift(self, v):
        """Linear part A v of the parametrization: packed vector -> (n, d)."""
        p = self.problem
        xi, s = self._unpack(v)
        q = np.empty((p.n_vertices, p.dim))
        q[p.interior] = xi
        q[p.boundary] = np.einsum("bdk,bk->bd", p.boundary_basis, s)
        return q

    def _restrict(self, r):
        """A^T r: (n, d) -> packed vector."""
        p = self.problem
        return np.concatenate([r[p.interior].ravel(),
                               np.einsum("bdk,bd->bk", p.boundary_basis, r[p.boundary]).ravel()])

    def _pack(self, q):
        xi, s = self.problem.unknowns_from_coeffs(q)
        return np.concatenate([xi.ravel(), s.ravel()])

    def _rhs(self, q_prev):
        p = self.problem
        c = np.zeros((p.n_vertices, p.dim))
        c[p.boundary] = p.boundary_offset
        return self._restrict(p.M @ q_prev - self.K @ c), c

    def apply(self, v):
        """The eliminated operator A^T K A on a packed vector."""
        return self._restrict(self.K @ self._lift(v))

    # -- Schur complement on the boundary coordinates s (interior channels share one scalar LU)
    @property
    def boundary_preconditioner(self):
        """``(tau, factorization)`` of this step's ``U^T (K_BB x I) U``, for reuse by a nearby tau."""
        if not hasattr(self, "_lu_II"):
            self._schur_setup()
        return (self._preconditioner_tau, self._lu_B) if self._lu_B is not None else None

    def _schur_setup(self):
        p = self.problem
        blocks = _operator_blocks(p)
        tau = self.tau
        self._K_II = (blocks["M_II"] + tau * blocks["L_II"]).tocsc()
        self._K_IB = (blocks["M_IB"] + tau * blocks["L_IB"]).tocsr()
        self._K_BI = self._K_IB.T.tocsr()
        self._K_BB = (blocks["M_BB"] + tau * blocks["L_BB"]).tocsr()
        self._lu_II = _factorize(self._K_II) if p.n_interior else None
        self._lu_B = None
        self._preconditioner_tau = None
        if p.n_boundary == 0:
            return
        if self._reuse is not None:
            self._preconditioner_tau, self._lu_B = self._reuse
            return
        # preconditioner U^T (K_BB x I) U = P_M + tau P_L (k x k blocks on the boundary graph)
        self._lu_B = _factorize((blocks["P_M"] + tau * blocks["P_L"]).tocsc())
        self._preconditioner_tau = tau

    def _solve_II(self, r):
        return self._lu_II.solve(r) if self._lu_II is not None else r

    def _schur_apply(self, s_flat):
        p = self.problem
        U = p.boundary_basis
        qb = (U @ s_flat.reshape(p.n_boundary, p.reduced_dim, 1))[:, :, 0]
        r = self._K_BB @ qb
        if p.n_interior:
            r = r - self._K_BI @ self._solve_II(self._K_IB @ qb)
        return (r[:, None, :] @ U).ravel()

    def _solve_schur(self, q_prev, rtol, max_iterations):
        p = self.problem
        if not hasattr(self, "_lu_II"):
            self._schur_setup()
        g = p.M @ q_prev
        g[p.boundary] -= self._K_BB @ p.boundary_offset
        g[p.interior] -= self._K_IB @ p.boundary_offset
        U = p.boundary_basis
        rhs_b = g[p.boundary]
        if p.n_interior:
            rhs_b = rhs_b - self._K_BI @ self._solve_II(g[p.interior])
        rhs = np.einsum("bdk,bd->bk", U, rhs_b).ravel()
        s0, _ = p.reduced_coordinates(q_prev)
        s, iterations = _pcg(self._schur_apply, self._lu_B.solve, rhs, s0.ravel(), rtol, max_iterations)
        s = s.reshape(p.n_boundary, p.reduced_dim)
        q = np.empty((p.n_vertices, p.dim))
        qb = p.boundary_offset + np.einsum("bdk,bk->bd", U, s)
        q[p.boundary] = qb
        if p.n_interior:
            q[p.interior] = self._solve_II((p.M @ q_prev)[p.interior] - self._K_IB @ qb)
        return q, iterations

    def _assemble_direct(self):
        p = self.problem
        n, d, k = p.n_vertices, p.dim, p.reduced_dim
        n_i, n_b = p.n_interior, p.n_boundary
        rows_i = (p.interior[:, None] * d + np.arange(d)).ravel()
        cols_i = np.arange(n_i * d)
        rows_b = np.repeat((p.boundary[:, None] * d + np.arange(d))[:, :, None], k, axis=2).ravel()
        cols_b = n_i * d + np.repeat((np.arange(n_b)[:, None] * k + np.arange(k))[:, None, :], d, axis=1).ravel()
        A = sp.coo_matrix((np.concatenate([np.ones(n_i * d), p.boundary_basis.ravel()]),
                           (np.concatenate([rows_i, rows_b]), np.concatenate([cols_i, cols_b]))),
                          shape=(n * d, n_i * d + n_b * k)).tocsr()
        K_full = sp.kron(self.K, sp.identity(d), format="csr")
        return _factorize((A.T @ K_full @ A).tocsc())

    def solve(self, q_prev, method="fast", rtol=1e-10, max_cg_iterations=500):
        check_choice(method, "linear solver", ("fast", "direct"))
        if method == "direct":
            b, c = self._rhs(q_prev)
            if self._direct is None:
                self._direct = self._assemble_direct()
            x = self._direct.solve(b)
            return self._lift(x) + c, {"cg_iterations": 0}
        if self.problem.n_boundary == 0:
            if not hasattr(self, "_lu_II"):
                self._schur_setup()
            return self._solve_II(self.problem.M @ q_prev), {"cg_iterations": 0}
        q, iterations = self._solve_schur(q_prev, rtol, max_cg_iterations)
        return q, {"cg_iterations": iterations, "preconditioner_tau": self._preconditioner_tau}


def _pcg(apply, precondition, b, x, rtol, max_iterations):
    """Preconditioned CG; stops when |r| <= rtol |b|. Returns (x, iterations)."""
    b_norm = np.linalg.norm(b)
    if b_norm == 0:
        return np.zeros_like(b), 0
    r = b - apply(x)
    if np.linalg.norm(r) <= rtol * b_norm:
        return x, 0
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    for it in range(1, max_iterations + 1):
        Ap = apply(p)
        alpha = rz / float(p @ Ap)
        x = x + alpha * p
        r = r - alpha * Ap
        if np.linalg.norm(r) <= rtol * b_norm:
            return x, it
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, max_iterations


def run_mbo(problem, q_init, variant="mmbo", tau_mult=None, max_iterations=200, tol=1e-5,
            schedule=None, linear_solver="fast", projection=None, progress=None, callback=None,
            min_iterations=None, cg_rtol=1e-7):
    """Run MBO / mMBO / hybrid MBO from ``q_init`` (n, d).

    Parameters
    ----------
    variant : "mbo" (constant tau, mult 1), "mmbo" (tau_0/(k-1)^3, mult 50) or "hybrid" (MBO with
        Ray et al.'s approximate projection, constant tau).
    tau_mult : multiple of 1/lambda_1 for tau_0 (default per variant).
    schedule : "constant" | "decreasing" to override the variant's schedule.
    tol : stop when the relative energy change or the relative M-norm change of q drops below it.
    min_iterations : the stopping test starts at this iteration (default 10 for the decreasing
        schedule, whose first steps with huge tau repeat nearly the same field, else 1).
    linear_solver : "fast" (PCG) or "direct" (coupled sparse LU, exact reference).
    cg_rtol : relative residual at which the fast solver's CG stops. The default 1e-7 is far below
        what the projection that follows can resolve, and takes ~2/3 of the CG iterations of 1e-10.
    projection : interior projection method (default "ray" for hybrid, else "fast").
    progress : ``progress(stage, iteration, energy, tau)`` once per iteration (stage = variant).
    callback : ``callback(iteration, q)`` with the projected field after each iteration.

    Returns an :class:`OptimizationResult`; ``history[0]`` is the initial field (iteration 0); entries
    also hold ``alignment_residual`` (max distance of constrained vertices from the aligned variety)
    and ``cg_iterations``.
    """
    check_choice(variant, "MBO variant", VARIANTS)
    schedule = DEFAULT_SCHEDULE[variant] if schedule is None else check_choice(schedule, "schedule", ("constant", "decreasing"))
    projection = ("ray" if variant == "hybrid" else "fast") if projection is None else projection
    check_choice(linear_solver, "linear solver", ("fast", "direct"))
    mult = DEFAULT_TAU_MULT[variant] if tau_mult is None else float(tau_mult)
    if not (np.isfinite(mult) and mult > 0):
        raise ValueError(f"tau_mult must be positive, got {tau_mult}")
    if int(max_iterations) < 0:
        raise ValueError(f"max_iterations must be >= 0, got {max_iterations}")
    if not tol >= 0:
        raise ValueError(f"tol must be >= 0, got {tol}")
    if not (0 < cg_rtol < 1):
        raise ValueError(f"cg_rtol must be in (0, 1), got {cg_rtol}")
    q = problem.check_coeffs(q_init, "q_init").copy()
    if min_iterations is None:
        min_iterations = 10 if schedule == "decreasing" else 1

    start = time.perf_counter()
    tau_0 = mult / problem.lambda_1
    energy = problem.energy(q)
    history = [{"iteration": 0, "energy": energy, "grad_norm": None, "tau": None,
                "seconds": time.perf_counter() - start,
                "alignment_residual": problem.alignment_residual(q), "cg_iterations": 0}]
    step = None
    converged = False
    for k in range(1, int(max_iterations) + 1):
        tau = tau_schedule(k, tau_0, schedule)
        if step is None or step.tau != tau:
            reuse = None
            if step is not None and linear_solver == "fast":
                previous = step.boundary_preconditioner
                ratio = max(previous[0] / tau, tau / previous[0]) if previous is not None else np.inf
                if ratio <= PRECONDITIONER_REUSE_RATIO:
                    reuse = previous
            step = DiffusionStep(problem, tau, preconditioner=reuse)
        y, info = step.solve(q, method=linear_solver, rtol=cg_rtol)
        q_new = problem.project(y, method=projection)
        energy_new = problem.energy(q_new)
        change = problem.m_norm(q_new - q) / max(problem.m_norm(q_new), 1e-300)
        rel_energy = abs(energy_new - energy) / max(abs(energy), 1e-300)
        q, energy = q_new, energy_new
        history.append({"iteration": k, "energy": energy, "grad_norm": None, "tau": tau,
                        "seconds": time.perf_counter() - start,
                        "alignment_residual": problem.alignment_residual(q),
                        "cg_iterations": info["cg_iterations"], "relative_change": change})
        if progress is not None:
            progress(variant, k, energy, tau)
        if callback is not None:
            callback(k, q)
        if k >= min_iterations and (rel_energy < tol or change < tol):
            converged = True
            break
    return OptimizationResult(q, history, stage=variant, converged=converged,
                              info={"tau_0": tau_0, "projection": projection, "schedule": schedule})
