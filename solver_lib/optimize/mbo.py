"""MBO, modified MBO and hybrid MBO for frame fields (paper §6, Algorithm 1).

One iteration: implicit diffusion ``(M + tau_k L) q_k = M q_{k-1}`` with each constrained vertex kept
in its aligned affine span ``q_j = offset_j + basis_j s_j`` (see ``FieldProblem``), then projection
of every vertex (free ones onto the variety, constrained ones onto the aligned variety).

The diffusion is the Galerkin (variational) version on the affine space: with ``q = A x + c``
(unknowns x = free vertices' coefficients and constrained vertices' coordinates s), it solves
``A^T K A x = A^T (M q_{k-1} - K c)``, K = (M + tau L) acting on every channel. Free channels
only couple through K, constrained rows couple channels through ``basis_j``.

Solvers:

* ``"iterative"`` (default): Jacobi-preconditioned CG on the whole system (free and constrained
  unknowns together), warm-started from the previous field. ``A`` has orthonormal columns, so
  ``diag(A^T K A)`` is K's diagonal on every free channel and on each constrained coordinate.
  The tolerance is relative to the warm start's residual, i.e. to the size of the update. The
  iteration runs on the lifted vectors A x (n, d) rather than the packed x (``solve_packed`` is
  the packed reference, same iterates to rounding), its sparse products on two threads when the
  load leaves a core spare (``row_blocks.RowBlocks``). (A
  multigrid V-cycle of ``M + tau L`` lifted through the constraints was measured too and lost to
  Jacobi at every tau and mesh: each iteration costs ~2.5 Jacobi ones, and the lift mismatches
  the constrained rows.)
* ``"direct"``: the exact reference: the free block (I) eliminated by a sparse LU of the
  scalar block K_II, CG on the constrained (B) Schur complement to rounding (``_SchurSolver``).
  The LU's fill grows much faster than n on compact meshes and must be redone for every tau.

Schedules: ``tau_0 = mult / lambda_1``; MBO keeps ``tau_0`` (mult 1); mMBO uses
``tau_1 = tau_0`` and ``tau_k = tau_0 / (k - 1)^3`` for k >= 2 (mult 50).
"""

import time
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import options
from ..core.validation import check_choice
from ..core.linear_solvers import RESIDUAL_FLOOR, pcg
from ..core.row_blocks import RowBlocks
from .result import CHANGE_TOLERANCE, ENERGY_ROSE, ITERATION_CAP, OptimizationResult

__all__ = ["run_mbo", "DiffusionStep", "tau_schedule", "VARIANTS", "DEFAULT_TAU_MULT"]

VARIANTS = ("mbo", "mmbo", "hybrid")
DEFAULT_TAU_MULT = {"mbo": 1.0, "mmbo": 50.0, "hybrid": 1.0}
DEFAULT_SCHEDULE = {"mbo": "constant", "mmbo": "decreasing", "hybrid": "constant"}
SCHEDULES = ("constant", "decreasing")
#: relative CG tolerance (on the update) of the iterative diffusion solve: one step needs far less,
#: but which local minimum mMBO reaches depends on the errors of all its steps
DEFAULT_CG_RTOL = 1e-7
MAX_CG_ITERATIONS = 2000
#: ``stop_at_energy_rise``: a rise counts when it exceeds this fraction of the starting energy
RISE_FLOOR = 1e-12
#: CG tolerance of the direct solver's constrained-block Schur complement (exact to rounding)
SCHUR_RTOL = 1e-12


def tau_schedule(k, tau_0, schedule):
    """Time step of iteration k >= 1: constant ``tau_0``, or ``tau_0 / max(k - 1, 1)^3`` (decreasing)."""
    if schedule == "constant":
        return tau_0
    return tau_0 / float(max(k - 1, 1)) ** 3


class DiffusionStep:
    """The constrained implicit diffusion solve for one time step ``tau``.

    ``solve(q_prev, method="iterative"|"direct")`` returns ``(q (n, d), info dict)``.

    Parameters
    ----------
    problem : FieldProblem (its ``pencil`` carries the operators).
    tau : positive time step.
    """

    def __init__(self, problem, tau):
        if not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"tau must be a positive number, got {tau}")
        self.problem = problem
        self.tau = float(tau)
        self.pencil = problem.pencil
        self.K = self.pencil.matrix(self.tau)
        self._K_blocks = RowBlocks(self.K)  # the CG's products, on two threads if a core is spare

    # -- packed vectors [x_free.ravel(), s.ravel()]; (n, d) blocks in problem.vertex_order
    def _lift(self, v):
        """Linear part A v of the parametrization: packed vector -> (n, d) in vertex order."""
        p = self.problem
        n_f = p.n_free * p.dim
        s = v[n_f:].reshape(p.n_constrained, p.reduced_dim, 1)
        return np.concatenate([v[:n_f].reshape(p.n_free, p.dim), (p.constrained_basis @ s)[:, :, 0]])

    def _restrict(self, r):
        """A^T r: (n, d) in vertex order -> packed vector."""
        p = self.problem
        return np.concatenate([r[:p.n_free].ravel(), (r[p.n_free:, None, :] @ p.constrained_basis).ravel()])

    def _pack(self, q):
        xi, s = self.problem.unknowns_from_coeffs(q)
        return np.concatenate([xi.ravel(), s.ravel()])

    def _unpermute(self, q_ordered):
        q = np.empty_like(q_ordered)
        q[self.problem.vertex_order] = q_ordered
        return q

    def _rhs(self, q_prev):
        """A^T (M q_prev - K c) and the offset c (both in vertex order)."""
        p = self.problem
        c = np.zeros((p.n_vertices, p.dim))
        c[p.n_free:] = p.constrained_offset
        return self._restrict(self.pencil.M @ q_prev[p.vertex_order] - self.K @ c), c

    def apply(self, v):
        """The eliminated operator A^T K A on a packed vector."""
        return self._restrict(self.K @ self._lift(v))

    @cached_property
    def _jacobi(self):
        """diag(A^T K A): K_ii on every free channel, K_jj on each (orthonormal) constrained coordinate."""
        p = self.problem
        diag = self.K.diagonal()
        return 1.0 / np.concatenate([np.repeat(diag[:p.n_free], p.dim),
                                     np.repeat(diag[p.n_free:], p.reduced_dim)])

    def precondition(self, r):
        """The Jacobi preconditioner of this step applied to a packed residual."""
        return self._jacobi * r

    @cached_property
    def _direct(self):
        return _SchurSolver(self.K, self.problem)

    def solve(self, q_prev, *, method=options.DEFAULT_LINEAR_SOLVER, rtol=DEFAULT_CG_RTOL, max_iterations=MAX_CG_ITERATIONS,
              x0=None):
        """Diffuse ``q_prev`` (n, d) by one step; returns ``(q (n, d), info)``.

        ``x0`` (n, d) is the iterative solver's start (default ``q_prev``, its aligned part);
        ``rtol`` and ``max_iterations`` are CG's (see ``linear_solvers.pcg``). ``info`` has
        ``cg_iterations`` and ``cg_converged``.
        """
        check_choice(method, "linear solver", options.LINEAR_SOLVERS)
        p = self.problem
        b, c = self._rhs(q_prev)
        if method == "direct":
            x, iterations = self._direct.solve(b)
            return self._unpermute(self._lift(x) + c), {"cg_iterations": iterations, "cg_converged": True}
        x, iterations, converged = self._vertex_space_cg(q_prev if x0 is None else x0, b, rtol=rtol,
                                                         max_iterations=max_iterations)
        x[p.n_free:] += p.constrained_offset
        return self._unpermute(x), {"cg_iterations": iterations, "cg_converged": converged}

    def solve_packed(self, q_prev, *, rtol=DEFAULT_CG_RTOL, max_iterations=MAX_CG_ITERATIONS, x0=None):
        """The iterative solve by ``linear_solvers.pcg`` on the packed unknowns (:meth:`apply`,
        :meth:`precondition`): the reference of :meth:`solve`'s vertex-space CG, which runs the
        same iteration without packing; same return values."""
        b, c = self._rhs(q_prev)
        start = self._pack(q_prev if x0 is None else x0)
        x, iterations, converged = pcg(self.apply, self.precondition, b, start, rtol=rtol,
                                       max_iterations=max_iterations)
        return self._unpermute(self._lift(x) + c), {"cg_iterations": iterations, "cg_converged": converged}

    def _admissible(self, v, start=0, stop=None):
        """A A^T v in place on rows start..stop (default all) of v (n, d) (vertex order): the
        constrained rows onto span(basis_j)."""
        p = self.problem
        stop = p.n_vertices if stop is None else stop
        lo, hi = max(start - p.n_free, 0), stop - p.n_free
        if hi > lo:
            U = self._basis_columns[:, lo:hi]
            vc = v[p.n_free + lo:p.n_free + hi]
            # two einsums without temporaries of vc's size (the same sums, bit for bit, as
            # column-by-column products; 40 % faster)
            np.einsum("kbd,kb->bd", U, np.einsum("kbd,bd->kb", U, vc), out=vc)
        return v

    @cached_property
    def _basis_columns(self):
        """The constrained bases column by column, (k, c, d) contiguous."""
        return np.ascontiguousarray(np.moveaxis(self.problem.constrained_basis, 2, 0))

    def _vertex_space_cg(self, start, b_packed, *, rtol, max_iterations):
        """Jacobi-preconditioned CG on A^T K A, run on the lifted vectors A x (n, d) in vertex
        order instead of the packed x: A has orthonormal columns, so every inner product, norm and
        iterate is the packed iteration's (``linear_solvers.pcg`` with :meth:`apply` and
        :meth:`precondition`), to rounding, without packing and unpacking twice per iteration.
        The operator is A A^T K on the lifted space; Jacobi is K_ii per vertex (on a constrained
        vertex it is K_jj on its orthonormal coordinates, which lifts to K_jj on its span).
        In-place updates (no temporaries of the (n, d) size) and einsum inner products (numpy's
        own loop, so no OpenBLAS threads that stall on a loaded machine).

        Returns (x (n, d) lifted solution without the offset, iterations, converged)."""
        p = self.problem
        K = self._K_blocks
        x = np.array(np.asarray(start, dtype=np.float64)[p.vertex_order])
        x[p.n_free:] -= p.constrained_offset
        self._admissible(x)
        b = self._lift(b_packed)
        # Jacobi as a full (n, d) array: the same products as broadcasting a column, 4x faster
        d_inv = np.repeat((1.0 / self.K.diagonal())[:, None], x.shape[1], axis=1)

        def dot(u, v):
            return float(np.einsum("ij,ij->", u, v))

        r = b - self._admissible(K @ x)
        r_norm = np.sqrt(dot(r, r))
        stop = max(rtol * r_norm, RESIDUAL_FLOOR * np.sqrt(dot(b, b)))
        if r_norm <= stop:
            return x, 0, True
        z = d_inv * r
        direction = z.copy()
        rz = dot(r, z)
        Ap = np.empty_like(x)  # K's products land here (no new array per iteration)
        # the per-row work of an iteration on K's row blocks (each row's update reads only that
        # row, so the same bits); the inner products stay whole, as their sums' order would change.
        # All of it is split exactly when K's product is (its multiply-adds, the iteration's most)
        size = K.matrix.nnz * x.shape[1]

        def product(i, j):
            K.matmul_rows(direction, Ap, i, j)
            self._admissible(Ap, i, j)

        def update(i, j):
            np.multiply(direction[i:j], alpha, out=z[i:j])
            x[i:j] += z[i:j]
            np.multiply(Ap[i:j], alpha, out=Ap[i:j])
            r[i:j] -= Ap[i:j]
            np.multiply(r[i:j], d_inv[i:j], out=z[i:j])  # the next preconditioned residual

        def new_direction(i, j):
            direction[i:j] *= beta
            direction[i:j] += z[i:j]

        for iteration in range(1, int(max_iterations) + 1):
            K.run_blocks(product, size=size)
            alpha = rz / dot(direction, Ap)
            K.run_blocks(update, size=size)
            if np.sqrt(dot(r, r)) <= stop:
                return x, iteration, True
            rz_new = dot(r, z)
            beta = rz_new / rz
            K.run_blocks(new_direction, size=size)
            rz = rz_new
        return x, int(max_iterations), False


class _SchurSolver:
    """Exact solve of ``A^T K A x = b``: the free block is eliminated by one sparse LU of the scalar
    block K_II (shared by the d channels), the constrained-block Schur complement
    ``U^T (K_BB - K_BI K_II^-1 K_IB) U`` is solved by CG to ``SCHUR_RTOL``, preconditioned by the
    sparse LU of ``U^T K_BB U``. The LU fill grows much faster than n on compact meshes: a
    reference, not the default."""

    def __init__(self, K, problem):
        self.problem = problem
        n_i = problem.n_free
        self.K_II = K[:n_i, :n_i].tocsc()
        self.K_IB = K[:n_i, n_i:].tocsr()
        self.K_BI = self.K_IB.T.tocsr()
        self.K_BB = K[n_i:, n_i:].tocsr()
        self.lu_II = _splu(self.K_II) if n_i else None
        self.lu_B = _splu(_boundary_block_matrix(self.K_BB, problem.constrained_basis)) if problem.n_constrained else None

    def _solve_II(self, r):
        if self.lu_II is None:
            return r
        r = r.reshape(len(r), -1)
        return np.column_stack([self.lu_II.solve(np.ascontiguousarray(r[:, c])) for c in range(r.shape[1])])

    def _schur_apply(self, s_flat):
        p = self.problem
        U = p.constrained_basis
        qb = (U @ s_flat.reshape(p.n_constrained, p.reduced_dim, 1))[:, :, 0]
        r = self.K_BB @ qb
        if p.n_free:
            r = r - self.K_BI @ self._solve_II(self.K_IB @ qb)
        return (r[:, None, :] @ U).ravel()

    def solve(self, b):
        """Packed right-hand side -> (packed solution, CG iterations)."""
        p = self.problem
        n_i = p.n_free * p.dim
        g_i = b[:n_i].reshape(p.n_free, p.dim)
        if p.n_constrained == 0:
            return self._solve_II(g_i).ravel(), 0
        rhs = b[n_i:]
        if p.n_free:
            rhs = rhs - ((self.K_BI @ self._solve_II(g_i))[:, None, :] @ p.constrained_basis).ravel()
        s, iterations, _ = pcg(self._schur_apply, self.lu_B.solve, rhs, np.zeros_like(rhs), rtol=SCHUR_RTOL,
                               max_iterations=MAX_CG_ITERATIONS)
        qb = (p.constrained_basis @ s.reshape(p.n_constrained, p.reduced_dim, 1))[:, :, 0]
        x_i = self._solve_II(g_i - self.K_IB @ qb) if p.n_free else np.zeros((0, p.dim))
        return np.concatenate([x_i.ravel(), s]), iterations


def _splu(K):
    return spla.splu(sp.csc_matrix(K), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def _boundary_block_matrix(A_BB, basis):
    """``U^T (A_BB x I_d) U`` as a sparse (b k, b k) matrix of k x k blocks ``A_jl U_j^T U_l``."""
    A_BB = sp.coo_matrix(A_BB)
    b, _, k = basis.shape
    blocks = A_BB.data[:, None, None] * np.einsum("edk,edl->ekl", basis[A_BB.row], basis[A_BB.col])
    rows = (A_BB.row[:, None, None] * k + np.arange(k)[None, :, None]).repeat(k, axis=2)
    cols = (A_BB.col[:, None, None] * k + np.arange(k)[None, None, :]).repeat(k, axis=1)
    return sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(b * k,) * 2).tocsr()


def run_mbo(problem, q_init, *, variant="mmbo", tau_mult=None, max_iterations=options.DEFAULT_MAX_ITERATIONS,
            tol=1e-5, schedule=None, min_iterations=None, linear_solver=options.DEFAULT_LINEAR_SOLVER,
            cg_rtol=DEFAULT_CG_RTOL, projection=None, stop_at_energy_rise=False,
            progress=None, callback=None):
    """Run MBO / mMBO / hybrid MBO from ``q_init``.

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    q_init : (n, d) array, the starting field.
    variant : "mbo" (constant tau, mult 1), "mmbo" (tau_0/(k-1)^3, mult 50) or "hybrid" (MBO with
        Ray et al.'s approximate projection, constant tau).
    tau_mult : multiple of 1/lambda_1 for tau_0 (default per variant).
    max_iterations : cap on the iterations (>= 0).
    tol : stop when the relative energy change or the relative M-norm change of q drops below it.
    schedule : "constant" | "decreasing" to override the variant's schedule.
    min_iterations : the stopping test starts at this iteration (default 10 for the decreasing
        schedule, whose first steps with huge tau repeat nearly the same field, else 1).
    linear_solver : "iterative" (PCG, warm-started) or "direct" (the exact reference: sparse LU of
        the free block, CG on the Schur complement of the constrained vertices).
    cg_rtol : CG stops when its residual is this fraction of the warm start's (the update's).
    projection : the free vertices' projection method (default "ray" for hybrid, else "fast").
    stop_at_energy_rise : also stop at the first iteration k >= ``min_iterations`` whose energy is
        above iteration k - 1's (by more than :data:`RISE_FLOOR` times the starting energy), and
        return iterate k - 1 (for a start of RTR: once tau is small,
        mMBO's projection noise raises the energy it had reached).
    progress : ``progress(stage, iteration, energy, tau)`` once per iteration (stage = variant).
    callback : ``callback(iteration, q)`` with the projected field (n, d) after each iteration.

    Returns
    -------
    OptimizationResult
        ``coeffs`` (n, d); ``history[0]`` is the initial field (iteration 0); entries also hold
        ``alignment_residual`` (max distance of constrained vertices from the aligned variety) and
        ``cg_iterations``. ``stop_reason`` is ``CHANGE_TOLERANCE`` (converged), ``ENERGY_ROSE``
        (converged; the history ends with the rejected iterate) or ``ITERATION_CAP``.
    """
    check_choice(variant, "MBO variant", VARIANTS)
    schedule = DEFAULT_SCHEDULE[variant] if schedule is None else check_choice(schedule, "schedule", SCHEDULES)
    projection = ("ray" if variant == "hybrid" else "fast") if projection is None else projection
    check_choice(linear_solver, "linear solver", options.LINEAR_SOLVERS)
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
    converged, stop_reason = False, ITERATION_CAP
    for k in range(1, int(max_iterations) + 1):
        tau = tau_schedule(k, tau_0, schedule)
        if step is None or step.tau != tau:
            step = DiffusionStep(problem, tau)
        y, info = step.solve(q, method=linear_solver, rtol=cg_rtol)
        q_new = problem.project(y, method=projection)
        energy_new = problem.energy(q_new)
        change = problem.m_norm(q_new - q) / max(problem.m_norm(q_new), 1e-300)
        rel_energy = abs(energy_new - energy) / max(abs(energy), 1e-300)
        # a rise at rounding level (a field of zero energy) is not one
        rose = stop_at_energy_rise and k >= min_iterations and energy_new - energy > RISE_FLOOR * history[0]["energy"]
        q_lower = q
        q, energy = q_new, energy_new
        history.append({"iteration": k, "energy": energy, "grad_norm": None, "tau": tau,
                        "seconds": time.perf_counter() - start,
                        "alignment_residual": problem.alignment_residual(q),
                        "cg_iterations": info["cg_iterations"], "relative_change": change})
        if progress is not None:
            progress(variant, k, energy, tau)
        if callback is not None:
            callback(k, q)
        if rose:
            q, converged, stop_reason = q_lower, True, ENERGY_ROSE
            break
        if k >= min_iterations and (rel_energy < tol or change < tol):
            converged, stop_reason = True, CHANGE_TOLERANCE
            break
    return OptimizationResult(q, history, stage=variant, converged=converged, stop_reason=stop_reason,
                              info={"tau_0": tau_0, "projection": projection, "schedule": schedule})
