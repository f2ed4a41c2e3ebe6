"""Riemannian trust-region (RTR, Absil, Baker & Gallivan 2007) with truncated CG (Steihaug-Toint).

Minimizes ``E(q) = 0.5 tr(q^T L q)`` over the product of per-vertex varieties with boundary alignment.
The geometry is the variety's (:meth:`Variety.manifold`, a ``varieties.manifold.FrameManifold``):
tangent coordinates (one row per vertex, padded to a fixed width p, a constrained vertex's rows in an
orthonormal basis of its admissible directions with zero padding), the state, its coefficients, the
retraction and the second-order blocks. For example octahedral frames (p = 3) move by an angular
velocity w_i, q_i -> rho(exp(w_i)) q_i; odeco frames (p = 6) by (w_i, delta_i) on (R_i, lam_i).

The metric is the Euclidean one of these coordinates. With the tangent map A (v -> dq, columns T)
and the Euclidean gradient G = L q, the Riemannian gradient is ``g = A^T G`` and the Hessian of the
pullback at 0 is ``H = A^T L A + S`` with the manifold's per-vertex second-order blocks S. The
padding columns of T and S are zero, so g and H v stay admissible without a projection. H is
applied matrix-free. Near a nondegenerate minimum the iteration converges superlinearly (tCG
stopping rule |r| <= |r_0| min(|r_0|^theta, kappa), theta = 1; tCG also stops once |r| is a
tenth of the outer gradient tolerance, which the step then meets without solving the model
further).

Three things spare Hessian-vector products without changing where RTR goes: a rejected step's tCG
reruns on the same model with a smaller radius, so it replays the stored products of the last
run; candidate models build their derivatives only when accepted; and once a tCG step was interior
and accepted (the Newton phase), the next step is first computed by CG preconditioned with the
inverse diagonal blocks of H (same stopping rule; kept only if it ends inside the radius on
positive curvature, else plain tCG runs), which needs about 20 % fewer products on the balls.
"""

import time
from functools import cached_property

import numpy as np

from ..core.row_blocks import RowBlocks
from .result import (GRADIENT_TOLERANCE, ITERATION_CAP, REJECTED_STEPS, TRUST_REGION_MINIMUM,
                     OptimizationResult)

__all__ = ["run_rtr", "make_manifold"]

#: tCG stops when its residual is below this fraction of the outer gradient tolerance
_TARGET_FRACTION = 0.1
#: default relative gradient tolerance: past it RTR converges quadratically, so the energy is
#: already exact to rounding (31k ball: 1e-7 against 1e-9 changes the energy by 2e-16 relative
#: and the field by 2e-8; the last Newton step's CG stops 100x earlier, RTR 8.2 -> 7.1 s CPU)
GRAD_TOL = 1e-7
#: the gradient's rounding floor, in units of eps |L| |q|: a field at its minimum to rounding (a
#: box's constant field, of zero energy) has a gradient of pure noise that no fraction of its
#: initial value can reach, and stops on this floor instead of at max_iterations
GRAD_ROUNDING_FACTOR = 1e3
#: Hessian-vector products a model keeps for the next tCG after a rejected step (float64 values)
_REPLAY_BUDGET = 8_000_000


def make_manifold(problem):
    """The manifold of ``problem.variety`` over ``problem``'s vertices (``Variety.manifold``)."""
    return problem.variety.manifold(problem)


class _Model:
    """Energy at the current state; gradient and Hessian of the pullback, built on first use (a
    rejected candidate only needs its energy)."""

    def __init__(self, problem, manifold, state, stiffness=None):
        self.problem = problem
        self.manifold = manifold
        self.state = state
        # L, or its RowBlocks (the same products, on two threads when a core is spare)
        self.L = RowBlocks(problem.L, workers=1) if stiffness is None else stiffness
        self.q = manifold.coeffs(state)
        self.G = self.L @ self.q
        self.energy = 0.5 * float(np.einsum("ij,ij->", self.q, self.G))
        # H delta_j of the last tCG: after a rejected step tCG restarts on this same model with a
        # smaller radius, and its iterates repeat the last run's bit for bit up to the new
        # boundary, so its products are read back instead of recomputed
        self.replay = []

    @cached_property
    def _derivatives(self):
        """T (n, d, p), S (n, p, p) and their component-major copies T_k (p, n, d) and
        S_kl (p, p, n) for the Hessian products (contiguous rows, no small batched products)."""
        T, S = self.manifold.derivatives(self.state, self.G)
        return T, np.ascontiguousarray(np.moveaxis(T, 2, 0)), S, np.ascontiguousarray(np.moveaxis(S, 0, -1))

    @property
    def T(self):
        return self._derivatives[0]

    @property
    def S(self):
        return self._derivatives[2]

    @cached_property
    def grad(self):
        return self.adjoint(self.G)

    def tangent_map(self, v):
        return (self._derivatives[0] @ v[:, :, None])[:, :, 0]

    def adjoint(self, r):
        T_k = self._derivatives[1]
        return np.einsum("knd,nd->nk", T_k, r, out=np.empty((len(r), len(T_k))))

    def hessian(self, v):
        """H v for any coordinates v (n, p) (projected first)."""
        return self.hessian_admissible(self.manifold.project(v))

    def hessian_admissible(self, v):
        """H v for admissible coordinates v (zero padding), as tCG's iterates are."""
        _, T_k, _, S_kl = self._derivatives
        v_l = v.T
        Av, LAv = self._products
        # C-ordered (n, p) like every tCG vector: an operation that mixes C- and F-ordered
        # (n, p) arrays is 10x slower than one on two C-ordered ones
        out = np.empty(v.shape)

        # einsums over the component-major copies (contiguous rows; 3x faster than (n, d, p)
        # batched products), each row's from that row alone: on L's row blocks, the same bits
        def tangent(a, b):
            np.einsum("knd,kn->nd", T_k[:, a:b], v_l[:, a:b], out=Av[a:b])  # A v

        def pull_back(a, b):
            np.einsum("knd,nd->nk", T_k[:, a:b], LAv[a:b], out=out[a:b])  # (T^T L A v)_k
            out[a:b] += np.einsum("kln,ln->nk", S_kl[:, :, a:b], v_l[:, a:b])  # (S v)_k

        self.L.run_blocks(tangent, size=T_k.size)
        self.L.matmul(Av, out=LAv)
        self.L.run_blocks(pull_back, size=T_k.size)
        return out

    @cached_property
    def _products(self):
        """A v and L A v of the Hessian products, (n, d) each, reused."""
        return np.empty(self.q.shape), np.empty(self.q.shape)


def _dot(a, b):
    return float(np.einsum("ij,ij->", a, b))


def _truncated_cg(model, radius, max_inner, theta=1.0, kappa=0.1, target=0.0):
    """Steihaug-Toint tCG for min <g,eta> + 0.5 <eta, H eta>, |eta| <= radius; also stops when
    |r| <= ``target``. Products H delta_j already in ``model.replay`` (the same model's previous
    run, whose iterates these repeat exactly) are reused; new ones are kept there within
    ``_REPLAY_BUDGET``.

    Returns (eta, H eta, inner iterations, stop reason).
    """
    g = model.grad
    eta = np.zeros_like(g)
    Heta = np.zeros_like(g)
    r = g.copy()
    r_r = _dot(r, r)
    r0 = np.sqrt(r_r)
    delta = -r
    e_Pe, e_Pd, d_Pd = 0.0, 0.0, r_r
    reason = "max_inner"
    j = 0
    for j in range(1, max_inner + 1):
        if j <= len(model.replay):
            Hd = model.replay[j - 1]
        else:
            Hd = model.hessian_admissible(delta)
            if len(model.replay) == j - 1 and j * Hd.size <= _REPLAY_BUDGET:
                model.replay.append(Hd)
        d_Hd = _dot(delta, Hd)
        alpha = r_r / d_Hd if d_Hd != 0 else np.inf
        e_Pe_new = e_Pe + 2.0 * alpha * e_Pd + alpha * alpha * d_Pd
        if d_Hd <= 0 or e_Pe_new >= radius * radius:
            t = (-e_Pd + np.sqrt(max(e_Pd * e_Pd + d_Pd * (radius * radius - e_Pe), 0.0))) / d_Pd
            eta = eta + t * delta
            Heta = Heta + t * Hd
            reason = "negative_curvature" if d_Hd <= 0 else "boundary"
            break
        e_Pe = e_Pe_new
        eta = eta + alpha * delta
        Heta = Heta + alpha * Hd
        r = r + alpha * Hd
        r_r_new = _dot(r, r)
        if np.sqrt(r_r_new) <= max(r0 * min(r0 ** theta, kappa), target):
            reason = "converged"
            break
        beta = r_r_new / r_r
        r_r = r_r_new
        delta = -r + beta * delta
        e_Pd = beta * (e_Pd + alpha * d_Pd)
        d_Pd = r_r + beta * beta * d_Pd
    return eta, Heta, j, reason


class _BlockJacobi:
    """``z_i = B_i^+ r_i`` with B_i the diagonal (p, p) blocks of H (``T_i^T L_ii T_i + S_i``, padded
    coordinates, pseudo-inverted on their admissible part, eigenvalues taken in absolute value):
    symmetric positive definite on the admissible coordinates. 3 x 3 blocks that are positive
    definite and well conditioned (most free vertices) are inverted in closed form (the same
    inverse to rounding, 15x faster than ``eigh``), the others by :func:`_pseudo_inverse_abs`."""

    def __init__(self, model):
        T, _, S, _ = model._derivatives
        blocks = model.problem.L.diagonal()[:, None, None] * (np.swapaxes(T, 1, 2) @ T) + S
        mask = model.manifold.mask
        if blocks.shape[1] == 3:
            inverse, ok = _inverse_3x3_positive(blocks)
            rest = np.flatnonzero(~ok)
            if len(rest):
                inverse[rest] = _pseudo_inverse_abs(blocks[rest])
        else:
            inverse = _pseudo_inverse_abs(blocks)
        self.inverse = inverse * mask[:, :, None] * mask[:, None, :]

    def __call__(self, r):
        return np.einsum("nkl,nl->nk", self.inverse, r, out=np.empty(r.shape))


#: closed-form 3 x 3 inverses only where det >= this times trace^3 (condition number <~ 1e6)
_CLOSED_FORM_CONDITION = 1e-6


def _inverse_3x3_positive(B):
    """Inverses (n, 3, 3) of symmetric B (n, 3, 3) by their adjugates, and a mask (n,) of the rows
    where B is positive definite (leading minors) and well conditioned (det against trace^3), the
    only rows where the inverse is used."""
    a, b, c = B[:, 0, 0], B[:, 1, 1], B[:, 2, 2]
    d, e, f = B[:, 0, 1], B[:, 0, 2], B[:, 1, 2]
    c00, c01, c02 = b * c - f * f, e * f - d * c, d * f - b * e
    c11, c12, c22 = a * c - e * e, d * e - a * f, a * b - d * d
    det = a * c00 + d * c01 + e * c02
    trace = a + b + c
    ok = (a > 0) & (c22 > 0) & (det > _CLOSED_FORM_CONDITION * trace ** 3)
    scale = 1.0 / np.where(ok, det, 1.0)
    inverse = np.empty_like(B)
    inverse[:, 0, 0], inverse[:, 1, 1], inverse[:, 2, 2] = c00 * scale, c11 * scale, c22 * scale
    inverse[:, 0, 1] = inverse[:, 1, 0] = c01 * scale
    inverse[:, 0, 2] = inverse[:, 2, 0] = c02 * scale
    inverse[:, 1, 2] = inverse[:, 2, 1] = c12 * scale
    return inverse, ok


def _pseudo_inverse_abs(blocks):
    """``V |Lambda|^+ V^T`` of symmetric blocks (n, p, p) (eigenvalues below 1e-12 of the block's
    largest dropped)."""
    values, vectors = np.linalg.eigh(blocks)
    values = np.abs(values)
    keep = values > 1e-12 * values.max(axis=1, keepdims=True)
    inverse = np.where(keep, 1.0 / np.where(keep, values, 1.0), 0.0)
    return (vectors * inverse[:, None, :]) @ np.swapaxes(vectors, 1, 2)


def _newton_pcg(model, radius, max_inner, precondition, theta=1.0, kappa=0.1, target=0.0):
    """Preconditioned CG on ``H eta = -g`` with tCG's stopping rule, for the Newton phase where the
    trust region is inactive: (eta, H eta, iterations, "converged") if it converges inside the radius
    on positive curvature, else (None, None, iterations, reason) and tCG takes over."""
    g = model.grad
    eta = np.zeros_like(g)
    Heta = np.zeros_like(g)
    r = g.copy()
    r0 = np.sqrt(_dot(r, r))
    z = precondition(r)
    r_z = _dot(r, z)
    delta = -z
    for j in range(1, max_inner + 1):
        Hd = model.hessian_admissible(delta)
        d_Hd = _dot(delta, Hd)
        if not d_Hd > 0:
            return None, None, j, "negative_curvature"
        alpha = r_z / d_Hd
        eta += alpha * delta
        Heta += alpha * Hd
        r += alpha * Hd
        if np.sqrt(_dot(r, r)) <= max(r0 * min(r0 ** theta, kappa), target):
            if _dot(eta, eta) > radius * radius:
                return None, None, j, "boundary"
            return eta, Heta, j, "converged"
        z = precondition(r)
        r_z_new = _dot(r, z)
        delta = -z + (r_z_new / r_z) * delta
        r_z = r_z_new
    return None, None, max_inner, "max_inner"


def run_rtr(problem, q_init, *, max_iterations=100, grad_tol=GRAD_TOL, min_iterations=0, max_inner=None,
            radius_max=None, newton=True, progress=None):
    """Minimize the Dirichlet energy from ``q_init`` by Riemannian trust regions.

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    q_init : (n, d) array on the variety, constrained vertices aligned.
    max_iterations : cap on outer trust-region iterations.
    grad_tol : stop when the Riemannian gradient norm is <= grad_tol * (initial gradient norm)
        (default :data:`GRAD_TOL`), or at its rounding floor (:data:`GRAD_ROUNDING_FACTOR`).
    min_iterations : the gradient test starts at this iteration.
    max_inner : cap on tCG iterations per outer iteration (default: the manifold dimension, max 2000).
    radius_max : largest trust radius (default (pi/4) sqrt(n)); the initial radius is radius_max / 8.
    newton : after an interior (converged) tCG step, first try the Newton step by CG preconditioned
        with the inverse diagonal blocks of H (kept if it converges inside the radius on positive
        curvature; otherwise tCG runs as usual). False runs plain tCG throughout.
    progress : ``progress("rtr", iteration, energy, None)`` once per outer iteration.

    Returns
    -------
    OptimizationResult
        ``coeffs`` (n, d); history[0] is the initial point, later entries add ``radius``,
        ``inner_iterations`` (tCG), ``newton_iterations`` (preconditioned CG), ``accepted``, ``rho``,
        ``tcg_stop``, ``step_norm``. ``stop_reason``
        is ``GRADIENT_TOLERANCE`` (converged), ``ITERATION_CAP``, ``TRUST_REGION_MINIMUM`` or
        ``REJECTED_STEPS`` (no further progress at working precision).
    """
    if int(max_iterations) < 0:
        raise ValueError(f"max_iterations must be >= 0, got {max_iterations}")
    if not grad_tol >= 0:
        raise ValueError(f"grad_tol must be >= 0, got {grad_tol}")
    q_init = problem.check_coeffs(q_init, "q_init")
    start = time.perf_counter()
    manifold = make_manifold(problem)
    state = manifold.initial_state(q_init)
    stiffness = RowBlocks(problem.L)
    model = _Model(problem, manifold, state, stiffness)
    dim = manifold.dimension()
    max_inner = min(dim, 2000) if max_inner is None else int(max_inner)
    radius_max = (np.pi / 4) * np.sqrt(problem.n_vertices) if radius_max is None else float(radius_max)
    radius = radius_max / 8.0
    g_norm = np.sqrt(_dot(model.grad, model.grad))
    g0 = g_norm
    rounding = GRAD_ROUNDING_FACTOR * np.finfo(float).eps * np.linalg.norm(abs(problem.L) @ abs(model.q))
    g_stop = max(grad_tol * g0, rounding)
    history = [{"iteration": 0, "energy": model.energy, "grad_norm": g_norm, "tau": None,
                "seconds": time.perf_counter() - start, "radius": radius}]
    converged = g_norm == 0.0
    stop_reason = GRADIENT_TOLERANCE if converged else ITERATION_CAP
    rejections = 0
    k = 0
    reason = None
    newton_preconditioner = newton_model = None
    while not converged and k < int(max_iterations):
        k += 1
        target = _TARGET_FRACTION * g_stop
        newton_inner = 0
        eta = None
        if newton and reason == "converged" and rejections == 0:  # the last step was interior and taken
            if newton_model is not model:
                newton_preconditioner, newton_model = _BlockJacobi(model), model
            eta, Heta, newton_inner, _ = _newton_pcg(model, radius, max_inner, newton_preconditioner,
                                                     target=target)
        if eta is None:
            eta, Heta, inner, reason = _truncated_cg(model, radius, max_inner, target=target)
        else:
            inner, reason = 0, "converged"
        model_decrease = -(_dot(model.grad, eta) + 0.5 * _dot(eta, Heta))
        candidate_state = manifold.retract(model.state, eta)
        candidate = _Model(problem, manifold, candidate_state, stiffness)
        reg = max(1.0, abs(model.energy)) * np.finfo(float).eps * 1e3
        rho = (model.energy - candidate.energy + reg) / (model_decrease + reg)
        eta_norm = np.sqrt(_dot(eta, eta))
        if rho < 0.25 or not np.isfinite(rho):
            radius *= 0.25
        elif rho > 0.75 and reason in ("boundary", "negative_curvature"):
            radius = min(2.0 * radius, radius_max)
        accepted = bool(rho > 0.1 and np.isfinite(candidate.energy))
        if accepted:
            model = candidate
            rejections = 0
        else:
            rejections += 1
        g_norm = np.sqrt(_dot(model.grad, model.grad))
        history.append({"iteration": k, "energy": model.energy, "grad_norm": g_norm, "tau": None,
                        "seconds": time.perf_counter() - start, "radius": radius,
                        "inner_iterations": inner, "newton_iterations": newton_inner, "accepted": accepted,
                        "rho": float(rho), "tcg_stop": reason, "step_norm": eta_norm})
        if progress is not None:
            progress("rtr", k, model.energy, None)
        if k >= min_iterations and g_norm <= g_stop:
            converged, stop_reason = True, GRADIENT_TOLERANCE
        elif radius < 1e-14 * radius_max:  # no further progress possible at working precision
            stop_reason = TRUST_REGION_MINIMUM
            break
        elif rejections >= 30:
            stop_reason = REJECTED_STEPS
            break
    return OptimizationResult(manifold.coeffs(model.state), history, stage="rtr", converged=converged,
                              stop_reason=stop_reason, info={"dimension": dim, "initial_grad_norm": g0})
