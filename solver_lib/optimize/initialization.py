"""Initial frame fields: seeded random frames (paper §6) and the Laplace initialization of Ray et al.

Both return per-vertex coefficients (n, d) for a :class:`~.problem.FieldProblem`.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..core.validation import check_choice
from ..core.rotations import rotation_about_z, rotations_z_to

__all__ = ["random_initialization", "laplace_initialization"]


def random_initialization(problem, *, seed=0):
    """Random boundary-aligned field, as in the paper's experiments.

    Each vertex gets the canonical frame turned by a uniform random angle about z, then z sent to a
    uniform random direction; constrained vertices get a frame with an axis along their direction,
    turned by a random angle about it (``Variety.aligned_coeffs``). Varieties with weights: the same
    frames with unit weights.

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    seed : int, for ``numpy.random.default_rng``; the field is deterministic for a given seed.

    Returns
    -------
    q : (n, d) array.
    """
    rng = np.random.default_rng(seed)
    n = problem.n_vertices
    angles = rng.uniform(0.0, 2.0 * np.pi, n)
    dirs = rng.standard_normal((n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    R = rotations_z_to(dirs) @ rotation_about_z(angles)
    c = problem.constrained_indices
    q = problem.variety.coeffs_from_frames(R)
    if len(c):
        q[c] = problem.variety.aligned_coeffs(problem.normals, angles[c])
    return q


def laplace_initialization(problem, *, L=None, penalty=100.0, method="cg"):
    """Ray et al. 2016 initialization: a harmonic field softly tied to the aligned boundary span.

    Minimizes ``0.5 tr(q^T L q) + w sum_j |q_j - (offset_j + basis_j s_j)|^2`` over q (n, d) and the
    constrained vertices' coordinates s (c, k) (see ``FieldProblem``), a sparse least-squares
    problem, with ``w = penalty * mean(diag L)``. Eliminating s gives per constrained vertex the
    penalty ``w |(I - Pi_j)(q_j - offset_j)|^2``, Pi_j the projector onto span(basis_j). Needs at
    least one constrained vertex.

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    L : (n, n) sparse Laplacian of the energy; default ``problem.L``.
    penalty : positive weight of the alignment penalty, in units of ``mean(diag L)``.
    method : "cg" (default): conjugate gradients preconditioned by one scalar LU of
        ``L + 2 w D_constrained`` shared by the d channels; "direct": a sparse LU of the coupled
        (n d) system (the reference; much slower on real meshes because the constrained blocks
        couple the channels).

    Returns
    -------
    y : (n, d) array, the unprojected field.
    """
    check_choice(method, "Laplace initialization method", ("cg", "direct"))
    L = problem.L if L is None else sp.csr_matrix(L)
    if problem.n_constrained == 0:
        raise ValueError("Laplace initialization needs constrained (boundary) vertices")
    if penalty <= 0:
        raise ValueError(f"penalty must be positive, got {penalty}")
    n, d = problem.n_vertices, problem.dim
    w = float(penalty) * float(np.mean(L.diagonal()))
    U = problem.constrained_basis
    blocks = 2.0 * w * (np.eye(d) - np.einsum("bik,bjk->bij", U, U))  # (c, d, d)
    rows = (problem.constrained_indices[:, None, None] * d + np.arange(d)[None, :, None]).repeat(d, axis=2)
    cols = (problem.constrained_indices[:, None, None] * d + np.arange(d)[None, None, :]).repeat(d, axis=1)
    P = sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n * d, n * d))
    A = (sp.kron(L, sp.identity(d), format="csr") + P).tocsc()
    rhs = np.zeros((n, d))
    rhs[problem.constrained_indices] = np.einsum("bij,bj->bi", blocks, problem.constrained_offset)
    if method == "direct":
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return lu.solve(rhs.ravel()).reshape(n, d)
    constrained_weight = np.zeros(n)
    constrained_weight[problem.constrained_indices] = 2.0 * w
    scalar = spla.splu((L + sp.diags(constrained_weight)).tocsc(), permc_spec="MMD_AT_PLUS_A",
                       diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    precondition = spla.LinearOperator(A.shape, matvec=lambda r: scalar.solve(r.reshape(n, d)).ravel())
    x, info = spla.cg(A, rhs.ravel(), M=precondition, rtol=1e-12, atol=0.0, maxiter=5000)
    if info != 0:
        raise RuntimeError(f"Laplace initialization: CG did not converge ({info} iterations)")
    return x.reshape(n, d)
