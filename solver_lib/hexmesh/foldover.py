"""Foldover-free integer-grid map: untangle the rounded map with its linear constraints held.

After rounding, some tets may have ``det(grad u) <= 0``; cells there are lost or inverted. This
stage follows Garanzha, Kaporin, Kudryavtseva, Protais, Ray and Sokolov, "Foldover-free maps in
50 lines of code" (SIGGRAPH 2021): minimize over the map

    E_eps(x) = sum_t vol_t [ (1 - theta) tr(J^T J) / (3 chi(D)^(2/3)) + theta (D^2 + 1) / (2 chi(D)) ],
    chi(D) = (D + sqrt(eps^2 + D^2)) / 2,

with ``J = h grad u_t`` (h the hex size, so a map that follows the frames has J near a rotation)
and ``D = det J``. ``chi`` is a smooth positive stand-in for D, so E is finite for flipped tets;
as ``eps`` shrinks (the paper's continuation) the minimizers have every ``D > 0``.

Every constraint of the map is kept: the seamless transition rows ``C x = d`` and the integer
forms fixed by rounding ``L x = k``. The unknowns are the problem's merged unknowns ``y``
(``x = B y``), and every step lies in the null space of the constraints: L-BFGS whose initial
inverse Hessian is the constrained solve with ``H0 = 2 h^2 B^T A^T A B`` (A the parametrization's
gradient operator, the Hessian of the shape term at J = I), computed by the method of multipliers
on one sparse factorization. A last projection puts the constraints back to round-off.

Only the unknowns of the tets within ``rings`` vertex rings of a flipped tet move (the energy
covers every tet they touch), so a map with a few flips costs little. Flat or flipped tets whose
map the constraints determine (e.g. four corners on one boundary plane: det is 0 on every
feasible map; told by random feasible directions) are left out of the energy and counted apart:
no untangling can open them (flat ones lie in the boundary, where no cell needs them).
A result with more flipped tets than the rounded map is rejected: the rounded map is returned.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..core.vectors import cross
from .report import UntangleMapReport

__all__ = ["FoldoverResult", "untangle_map", "map_energy", "THETA"]

#: weight of the volume term against the shape term
THETA = 0.5


@dataclass
class FoldoverResult:
    """x (N, 3) the untangled map; report: its :class:`.report.UntangleMapReport` (flipped tets
    before and after, those the constraints determine, the lowest ``det(h grad u)`` before and
    after, the constraint residual ``max |M x - g|``, L-BFGS iterations, continuation rounds)."""

    x: np.ndarray
    report: UntangleMapReport


def _chi(D, eps):
    # (D + root) / 2 without the cancellation that makes it 0 for D << -eps: eps^2 / (2 (root - D))
    D = np.asarray(D, dtype=np.float64)
    root = np.sqrt(eps * eps + D * D)
    return np.where(D >= 0, 0.5 * (D + root), eps * eps / (2.0 * (root - np.minimum(D, 0.0))))


def _cofactor(J):
    """(m, 3, 3) cofactor matrices, ``d det J / d J``."""
    c0, c1, c2 = J[:, :, 0], J[:, :, 1], J[:, :, 2]
    cof = np.empty(J.shape, dtype=J.dtype)
    cross(c1, c2, out=cof[:, :, 0])
    cross(c2, c0, out=cof[:, :, 1])
    cross(c0, c1, out=cof[:, :, 2])
    return cof


def map_energy(J, weights, eps, *, theta=THETA, gradient=True):
    """Regularized elliptic energy of per-tet Jacobians.

    J : (m, 3, 3); weights : (m,) (tet volumes); eps : float > 0.
    Returns (energy float, dE/dJ (m, 3, 3) or None).
    """
    cof = _cofactor(J)
    D = np.einsum("mi,mi->m", J[:, :, 0], cof[:, :, 0])
    root = np.sqrt(eps * eps + D * D)
    chi = _chi(D, eps)
    T = np.einsum("mij,mij->m", J, J)
    c23 = chi ** (2.0 / 3.0)
    f = (1 - theta) * T / (3 * c23) + theta * (D * D + 1) / (2 * chi)
    E = float(weights @ f)
    if not gradient:
        return E, None
    dchi = chi / root  # d chi / d D
    dfdD = ((1 - theta) * (-2.0 / 3.0) * T / (3 * c23 * chi) * dchi
            + theta * (D / chi - (D * D + 1) / (2 * chi * chi) * dchi))
    G = (weights * (1 - theta) * 2 / (3 * c23))[:, None, None] * J + (weights * dfdD)[:, None, None] * cof
    return E, G


class _ConstrainedSolve:
    """``z = argmin z^T K z / 2 - r^T z`` subject to ``M z = c``, by the method of multipliers on
    one factorization of ``K + rho M^T M`` (redundant rows are fine). The iteration stops once
    ``|M z - c|_inf <= tol * scale`` (``scale``: the given one, else ``|z|_inf``)."""

    def __init__(self, K, M, *, rho=1e4, tol=1e-13, max_iterations=100):
        scale = float(K.diagonal().mean())
        self.M, self.rho, self.tol, self.max_iterations = M, rho * scale, tol, max_iterations
        Kp = (K + 1e-9 * scale * sp.identity(K.shape[0]) + self.rho * (M.T @ M)).tocsc()
        self.lu = spla.splu(Kp, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options={"SymmetricMode": True})

    def __call__(self, r, c=None, scale=None):
        M = self.M
        c = np.zeros(M.shape[0]) if c is None else c
        lam = np.zeros(M.shape[0])
        z = np.zeros_like(r)
        for _ in range(self.max_iterations):
            z = self.lu.solve(r + M.T @ (self.rho * c - lam))
            res = M @ z - c
            ref = max(np.abs(z).max(), 1e-300) if scale is None else scale
            if not len(res) or np.abs(res).max() <= self.tol * ref:
                break
            lam += self.rho * res
        return z


def _rings(tets, seed, rings):
    """(m,) bool: the tets within ``rings`` vertex rings of the tets ``seed`` (m,) bool."""
    n = int(tets.max()) + 1
    region = seed.copy()
    for _ in range(rings):
        touched = np.zeros(n, dtype=bool)
        touched[tets[region].ravel()] = True
        region = touched[tets].any(axis=1)
    return region


def untangle_map(problem, rounded, *, mesh, hex_size, theta=THETA, rings=4, max_iterations=400, max_rounds=30,
                 memory=8, degenerate_tol=1e-10):
    """Untangle the rounded map with its seamless and integer constraints held.

    Parameters
    ----------
    problem : parametrization.SeamlessProblem
    rounded : rounding.RoundingResult (x (N, 3), fixed (q,), targets (q,))
    mesh : tetmesh.TetMesh of the problem (tet volumes weight the energy, its vertex rings
        give the region)
    hex_size : float, the h of the map (``J = h grad u``)
    theta : weight of the volume term
    rings : the unknowns of the tets within this many vertex rings of a flipped tet move (all
        tets their values touch enter the energy); None: every unknown
    max_iterations : L-BFGS iterations in all; max_rounds : epsilon continuation rounds
    memory : L-BFGS pairs kept
    degenerate_tol : flipped tets (``det(h grad u)`` below this) whose det changes by less than
        this along random directions the constraints allow are determined by the constraints
        (flat: e.g. four corners on one boundary plane; or flipped): no map meeting them can open
        them, so they are left out of the energy and counted apart

    Returns
    -------
    FoldoverResult
    """
    B = sp.csr_matrix(problem.basis)
    groups, grads = problem.groups, problem.grads
    vol = np.asarray(mesh.volumes, dtype=np.float64)
    M = sp.vstack([problem.C, problem.forms[np.flatnonzero(rounded.fixed)]]).tocsr()
    g = np.concatenate([problem.d, rounded.targets[rounded.fixed]])
    counts = np.asarray(B.sum(axis=0)).ravel()
    y0 = (B.T @ rounded.x.reshape(-1)) / np.maximum(counts, 1)
    gi = groups[:, :, None] * 3 + np.arange(3)  # (m, 4, 3) entries of x per tet corner

    def jac(yv, tets=slice(None)):
        x = (B @ yv).reshape(-1, 3)
        return hex_size * np.matmul(np.swapaxes(x[groups[tets]], 1, 2), grads[tets])

    D0 = np.linalg.det(jac(y0))
    min_before = float(D0.min()) if len(D0) else 0.0
    bad = D0 <= degenerate_tol
    if not bad.any():  # nothing to untangle: the map is kept as it is
        return FoldoverResult(x=rounded.x.copy(), report=UntangleMapReport(
            flipped_before=0, flipped_after=0, fixed_by_constraints=0, min_det_before=min_before,
            min_det_after=min_before, constraint_residual=_residual(M, rounded.x, g), iterations=0, rounds=0))
    # the free unknowns: those of the region's tets; the energy: every tet they touch
    region = np.ones(len(groups), dtype=bool) if rings is None else _rings(mesh.tets, bad, rings)
    entries = np.zeros(B.shape[0], dtype=bool)
    entries[gi[region].ravel()] = True
    free = np.flatnonzero(np.asarray(B[entries].sum(axis=0)).ravel() > 0)
    Bf = B[:, free].tocsr()
    touched = np.asarray(Bf.sum(axis=1)).ravel() > 0
    et = np.flatnonzero(touched[gi].reshape(len(groups), -1).any(axis=1))
    Mf = (M @ Bf).tocsr()
    AB = (problem.A @ Bf).tocsr()
    K = (2.0 * hex_size ** 2 / (3.0 * vol[et].sum())) * (AB.T @ AB).tocsc()
    solve = _ConstrainedSolve(K, Mf)
    # tets the constraints determine (flat ones, e.g. four corners on one boundary plane, or
    # flipped ones): det does not change along random feasible directions
    probe = [solve(np.random.default_rng(k).standard_normal(len(free))) for k in range(2)]
    stays = np.ones(len(groups), dtype=bool)
    for z in probe:
        yp = y0.copy()
        yp[free] += 0.3 * z / max(np.abs(z).max(), 1e-300)
        stays &= np.abs(np.linalg.det(jac(yp)) - D0) <= degenerate_tol
    determined = bad & stays
    et = et[~determined[et]]
    weights = vol[et] / vol[et].sum()
    gi_e, grads_e = gi[et], grads[et]

    def energy(z, eps):
        yv = y0.copy()
        yv[free] += z
        E, G = map_energy(jac(yv, et), weights, eps, theta=theta)
        # dE/dx[g(t,k), i] = h sum_j G[t, i, j] grads[t, k, j]
        gx = np.bincount(gi_e.ravel(), weights=hex_size * np.matmul(grads_e, np.swapaxes(G, 1, 2)).ravel(),
                         minlength=B.shape[0])
        return E, Bf.T @ gx

    def dets(z):
        yv = y0.copy()
        yv[free] += z
        return np.linalg.det(jac(yv, et))

    z = np.zeros(len(free))
    flipped_before = int(np.count_nonzero(bad & ~determined))
    eps = float(np.sqrt(1e-12 + 0.04 * min(float(dets(z).min()), 0.0) ** 2))
    iterations = rounds = 0
    E, grad = energy(z, eps)
    for rounds in range(1, max_rounds + 1):
        E_start = E
        z, E, grad, used = _lbfgs(lambda v: energy(v, eps), z, E, grad, solve, memory=memory,
                                  max_iterations=min(200, max_iterations - iterations))
        iterations += used
        D = dets(z)
        dmin = float(D.min())
        sigma = max(1.0 - E / E_start, 0.1) if E_start > 0 else 0.1
        mu = (1.0 - sigma) * float(_chi(dmin, eps))
        if dmin > 0 and (abs(E_start - E) <= 1e-5 * abs(E) or rounds > 1):
            break
        if iterations >= max_iterations:
            break
        eps = float(2.0 * np.sqrt(mu * (mu - dmin))) if dmin < mu else 1e-10
        E, grad = energy(z, eps)
    # back onto the constraints to round-off (the steps stay in their null space up to tol)
    y = y0.copy()
    y[free] += z
    y[free] += solve(np.zeros(len(free)), g - M @ (B @ y), scale=max(np.abs(y).max(), 1.0))
    x = (B @ y).reshape(-1, 3)
    D = np.linalg.det(jac(y))
    flipped_after = int(np.count_nonzero((D <= degenerate_tol) & ~determined))
    if flipped_after > flipped_before:
        # the continuation can end in a worse fold where no flip-free map is near (HexMe n08u: 19
        # flipped tets became 125): then the rounded map is kept, so the stage never adds flips
        x, D, flipped_after = rounded.x.copy(), D0, flipped_before
    report = UntangleMapReport(flipped_before=flipped_before,
                               flipped_after=flipped_after,
                               fixed_by_constraints=int(determined.sum()), min_det_before=min_before,
                               min_det_after=float(D[~determined].min()) if (~determined).any() else 0.0,
                               constraint_residual=_residual(M, x, g), iterations=iterations, rounds=rounds)
    return FoldoverResult(x=x, report=report)


def _lbfgs(f, z, E, grad, solve, *, memory, max_iterations, armijo=1e-4):
    """L-BFGS with backtracking from z (value E, gradient grad), H0 the constrained solve.
    Returns (z, E, grad, iterations)."""
    S, Y = [], []
    it = 0
    first = 1.0  # the line search starts from twice the last accepted step (at most 1)
    for it in range(1, max_iterations + 1):
        d = -_two_loop(grad, S, Y, solve)
        slope = float(grad @ d)
        if slope >= 0:  # round-off: restart from the preconditioned gradient
            S, Y = [], []
            d = -solve(grad)
            slope = float(grad @ d)
            if slope >= 0:
                break
        step = first
        for _ in range(30):
            z_new = z + step * d
            E_new, grad_new = f(z_new)
            if np.isfinite(E_new) and E_new <= E + armijo * step * slope:
                break
            step *= 0.5
        else:
            break
        first = min(1.0, 2.0 * step)
        s, yy = z_new - z, grad_new - grad
        if float(s @ yy) > 0:
            S.append(s)
            Y.append(yy)
            if len(S) > memory:
                S.pop(0)
                Y.pop(0)
        converged = abs(E - E_new) <= 1e-9 * abs(E)
        z, E, grad = z_new, E_new, grad_new
        if converged:
            break
    return z, E, grad, it


def _residual(M, x, g):
    return float(np.abs(M @ x.reshape(-1) - g).max()) if M.shape[0] else 0.0


def _two_loop(grad, S, Y, solve):
    """L-BFGS direction ``H grad`` with H0 the constrained solve."""
    q = grad.copy()
    alphas = []
    for s, yy in zip(reversed(S), reversed(Y)):
        a = float(s @ q) / float(yy @ s)
        alphas.append(a)
        q -= a * yy
    r = solve(q)
    for (s, yy), a in zip(zip(S, Y), reversed(alphas)):
        b = float(yy @ r) / float(yy @ s)
        r += (a - b) * s
    return r
