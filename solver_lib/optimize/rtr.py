"""Riemannian trust-region (RTR, Absil, Baker & Gallivan 2007) with truncated CG (Steihaug-Toint).

Minimizes ``E(q) = 0.5 tr(q^T L q)`` over the product of per-vertex varieties with boundary alignment.

Tangent coordinates (one row per vertex, padded to a fixed width p; an orthogonal projector P per
vertex removes the padding so everything stays vectorized):

* octahedral, p = 3: an angular velocity w_i, q_i -> rho(exp(w_i)) q_i = ``octahedral.exp_map``;
  constrained vertices only rotate about their direction n_i (P_i = n_i n_i^T).
* odeco, p = 6: (w_i, delta_i) with the frame q_i = rho(R_i) C lam_i (C = ``odeco.AXIS_COEFFS``)
  retracted as R_i -> exp(w_i) R_i, lam_i -> lam_i + delta_i (the paper's retraction: rotational part
  by the exponential, scaling part added). Constrained vertices keep R_i e_z = n_i and lam_i[2] = 1:
  w_i along n_i, delta_i[2] = 0.

The metric is the Euclidean one of these coordinates. With the tangent map A (v -> dq) and the
Euclidean gradient G = L q, the Riemannian gradient is ``g = P A^T G`` and the Hessian of the pullback
at 0 is ``H = P (A^T L A + S) P`` with the per-vertex second-order blocks
``S_kl = 0.5 <G_i, (L_k L_l + L_l L_k) q_i>`` and, for odeco, ``S_{w_k, delta_j} = <G_i, L_k D_ij>``
(D_ij = rho(R_i) C e_j). H is applied matrix-free. Near a nondegenerate minimum the iteration
converges superlinearly (tCG stopping rule |r| <= |r_0| min(|r_0|^theta, kappa), theta = 1).
"""

import time

import numpy as np

from ..varieties import OCTAHEDRAL, ODECO, octahedral, odeco
from ..core import spherical_harmonics as sh
from ..core.rotations import exp_so3, rotation_about_z
from .result import (GRADIENT_TOLERANCE, ITERATION_CAP, REJECTED_STEPS, TRUST_REGION_MINIMUM,
                     OptimizationResult)

__all__ = ["run_rtr", "OctahedralManifold", "OdecoManifold", "MANIFOLDS", "make_manifold"]


class OctahedralManifold:
    """State = q (n, 9); tangent coordinates (n, 3) angular velocities."""

    width = 3

    def __init__(self, problem):
        self.problem = problem
        self.generators = sh.generators(4)
        n = problem.n_vertices
        self.axis = np.zeros((n, 3))
        self.axis[problem.constrained_indices] = problem.normals

    def initial_state(self, q):
        return {"q": np.array(q, dtype=np.float64)}

    def coeffs(self, state):
        return state["q"]

    def project(self, v):
        """Orthogonal projection of padded coordinates (n, 3) onto the admissible ones."""
        out = v.copy()
        b = self.problem.constrained_indices
        out[b] = np.einsum("bk,bk->b", v[b], self.axis[b])[:, None] * self.axis[b]
        return out

    def dimension(self):
        return 3 * self.problem.n_free + self.problem.n_constrained

    def tangent_data(self, state):
        """Tangent columns T (n, 9, 3) with T[:, :, k] = L_k q."""
        return _generator_action(self.generators, state["q"])

    def second_order(self, state, T, G):
        """Per-vertex S (n, 3, 3); L_k skew gives <G, L_k L_l q> = -<L_k G, L_l q>."""
        S = -np.swapaxes(_generator_action(self.generators, G), 1, 2) @ T
        return 0.5 * (S + np.swapaxes(S, 1, 2))

    def retract(self, state, v):
        return {"q": octahedral.exp_map(state["q"], v)}


class OdecoManifold:
    """State = (D (n, 15, 3) rotated axis quartics, lam (n, 3)); coordinates (n, 6) = (w, delta)."""

    width = 6

    def __init__(self, problem):
        self.problem = problem
        self.generators = sh.generators_odeco()
        n = problem.n_vertices
        self.axis = np.zeros((n, 3))
        self.axis[problem.constrained_indices] = problem.normals

    def initial_state(self, q):
        p = self.problem
        q = np.asarray(q, dtype=np.float64)
        R = np.empty((p.n_vertices, 3, 3))
        lam = np.empty((p.n_vertices, 3))
        if p.n_free:
            R[p.free_indices], lam[p.free_indices] = odeco.frames_from_coeffs(q[p.free_indices])
        if p.n_constrained:
            # frame in the normal's local coordinates; put the axis nearest e_z last, weight 1
            local = np.einsum("bji,bj->bi", p.normal_wigner, q[p.constrained_indices])
            Rl, laml = odeco.frames_from_coeffs(local)
            kz = np.argmax(np.abs(Rl[:, 2, :]), axis=1)
            others = np.sort(np.where(np.arange(3)[None, :] == kz[:, None], 3, np.arange(3)[None, :]), axis=1)[:, :2]
            u = np.take_along_axis(Rl, others[:, None, :1].repeat(3, axis=1), axis=2)[:, :, 0]
            angle = np.arctan2(u[:, 1], u[:, 0])
            R[p.constrained_indices] = p.normal_rotations @ rotation_about_z(angle)
            lam[p.constrained_indices] = np.column_stack([np.take_along_axis(laml, others, axis=1),
                                                          np.ones(p.n_constrained)])
        D = np.einsum("nij,jk->nik", sh.wigner_odeco(R), odeco.AXIS_COEFFS)
        return {"D": D, "lam": lam}

    def coeffs(self, state):
        return np.einsum("nik,nk->ni", state["D"], state["lam"])

    def project(self, v):
        out = v.copy()
        b = self.problem.constrained_indices
        out[b, :3] = np.einsum("bk,bk->b", v[b, :3], self.axis[b])[:, None] * self.axis[b]
        out[b, 5] = 0.0
        return out

    def dimension(self):
        return 6 * self.problem.n_free + 3 * self.problem.n_constrained

    def tangent_data(self, state):
        rot = _generator_action(self.generators, self.coeffs(state))
        return np.concatenate([rot, state["D"]], axis=2)  # (n, 15, 6)

    def second_order(self, state, T, G):
        n = T.shape[0]
        S = np.zeros((n, 6, 6))
        LG_t = -np.swapaxes(_generator_action(self.generators, G), 1, 2)  # rows -(L_k G)^T
        Sww = LG_t @ T[:, :, :3]
        S[:, :3, :3] = 0.5 * (Sww + np.swapaxes(Sww, 1, 2))
        Swd = LG_t @ state["D"]
        S[:, :3, 3:] = Swd
        S[:, 3:, :3] = np.swapaxes(Swd, 1, 2)
        return S

    def retract(self, state, v):
        # expm(sum_k w_k G_k) = rho(exp(w)) (checked in the tests); one (15, 15) Wigner matrix per
        # vertex moves its three axis columns at once, cheaper than the closed-form action on each.
        D_new = np.matmul(sh.wigner_odeco(exp_so3(v[:, :3])), state["D"])
        return {"D": D_new, "lam": state["lam"] + v[:, 3:]}


def _generator_action(generators, q):
    """Columns L_k q: (n, d) -> (n, d, 3), as one matrix product."""
    d = q.shape[1]
    W = np.ascontiguousarray(np.transpose(generators, (2, 1, 0)).reshape(d, d * 3))
    return (q @ W).reshape(len(q), d, 3)


#: the manifold class of each variety
MANIFOLDS = {OCTAHEDRAL: OctahedralManifold, ODECO: OdecoManifold}


def make_manifold(problem):
    """The manifold of ``problem.variety`` (:data:`MANIFOLDS`) over ``problem``'s vertices."""
    return MANIFOLDS[problem.variety](problem)


class _Model:
    """Gradient and Hessian of the pullback at the current state."""

    def __init__(self, problem, manifold, state):
        self.problem = problem
        self.manifold = manifold
        self.state = state
        self.q = manifold.coeffs(state)
        self.G = problem.L @ self.q
        self.energy = 0.5 * float(np.einsum("ij,ij->", self.q, self.G))
        self.T = manifold.tangent_data(state)
        self.S = manifold.second_order(state, self.T, self.G)
        self.grad = manifold.project(self.adjoint(self.G))

    def tangent_map(self, v):
        return (self.T @ v[:, :, None])[:, :, 0]

    def adjoint(self, r):
        return (r[:, None, :] @ self.T)[:, 0, :]

    def hessian(self, v):
        v = self.manifold.project(v)
        LAv = self.problem.L @ self.tangent_map(v)
        return self.manifold.project(self.adjoint(LAv) + (self.S @ v[:, :, None])[:, :, 0])


def _dot(a, b):
    return float(np.einsum("ij,ij->", a, b))


def _truncated_cg(model, radius, max_inner, theta=1.0, kappa=0.1):
    """Steihaug-Toint tCG for min <g,eta> + 0.5 <eta, H eta>, |eta| <= radius.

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
        Hd = model.hessian(delta)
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
        if np.sqrt(r_r_new) <= r0 * min(r0 ** theta, kappa):
            reason = "converged"
            break
        beta = r_r_new / r_r
        r_r = r_r_new
        delta = -r + beta * delta
        e_Pd = beta * (e_Pd + alpha * d_Pd)
        d_Pd = r_r + beta * beta * d_Pd
    return eta, Heta, j, reason


def run_rtr(problem, q_init, *, max_iterations=100, grad_tol=1e-9, min_iterations=0, max_inner=None,
            radius_max=None, progress=None):
    """Minimize the Dirichlet energy from ``q_init`` by Riemannian trust regions.

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    q_init : (n, d) array on the variety, constrained vertices aligned.
    max_iterations : cap on outer trust-region iterations.
    grad_tol : stop when the Riemannian gradient norm is <= grad_tol * (initial gradient norm).
    min_iterations : the gradient test starts at this iteration.
    max_inner : cap on tCG iterations per outer iteration (default: the manifold dimension, max 2000).
    radius_max : largest trust radius (default (pi/4) sqrt(n)); the initial radius is radius_max / 8.
    progress : ``progress("rtr", iteration, energy, None)`` once per outer iteration.

    Returns
    -------
    OptimizationResult
        ``coeffs`` (n, d); history[0] is the initial point, later entries add ``radius``,
        ``inner_iterations``, ``accepted``, ``rho``, ``tcg_stop``, ``step_norm``. ``stop_reason``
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
    model = _Model(problem, manifold, state)
    dim = manifold.dimension()
    max_inner = min(dim, 2000) if max_inner is None else int(max_inner)
    radius_max = (np.pi / 4) * np.sqrt(problem.n_vertices) if radius_max is None else float(radius_max)
    radius = radius_max / 8.0
    g_norm = np.sqrt(_dot(model.grad, model.grad))
    g0 = g_norm
    history = [{"iteration": 0, "energy": model.energy, "grad_norm": g_norm, "tau": None,
                "seconds": time.perf_counter() - start, "radius": radius}]
    converged = g_norm == 0.0
    stop_reason = GRADIENT_TOLERANCE if converged else ITERATION_CAP
    rejections = 0
    k = 0
    while not converged and k < int(max_iterations):
        k += 1
        eta, Heta, inner, reason = _truncated_cg(model, radius, max_inner)
        model_decrease = -(_dot(model.grad, eta) + 0.5 * _dot(eta, Heta))
        candidate_state = manifold.retract(model.state, eta)
        candidate = _Model(problem, manifold, candidate_state)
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
                        "inner_iterations": inner, "accepted": accepted, "rho": float(rho),
                        "tcg_stop": reason, "step_norm": eta_norm})
        if progress is not None:
            progress("rtr", k, model.energy, None)
        if k >= min_iterations and g_norm <= grad_tol * g0:
            converged, stop_reason = True, GRADIENT_TOLERANCE
        elif radius < 1e-14 * radius_max:  # no further progress possible at working precision
            stop_reason = TRUST_REGION_MINIMUM
            break
        elif rejections >= 30:
            stop_reason = REJECTED_STEPS
            break
    return OptimizationResult(manifold.coeffs(model.state), history, stage="rtr", converged=converged,
                              stop_reason=stop_reason, info={"dimension": dim, "initial_grad_norm": g0})
