"""Initial frame fields: seeded random frames (paper §6) and the Laplace initialization of Ray et al.

Both return per-vertex coefficients (n, d) for a :class:`~.field_problem.FieldProblem`.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..varieties import octahedral, odeco
from ..core.validation import check_choice
from ..core.rotations import rotation_about_z, rotations_z_to

__all__ = ["random_initialization", "laplace_initialization"]


def random_initialization(problem, seed=0):
    """Random boundary-aligned field, as in the paper's experiments.

    Each vertex gets the canonical frame turned by a uniform random angle about z, then z sent to a
    uniform random direction; constrained vertices get a frame with an axis along their direction,
    turned by a random angle about it (``aligned_coeffs``). Odeco: the same frames with unit weights.
    Deterministic for a given ``seed`` (``numpy.random.default_rng(seed)``). Returns (n, d).
    """
    rng = np.random.default_rng(seed)
    n = problem.n_vertices
    angles = rng.uniform(0.0, 2.0 * np.pi, n)
    dirs = rng.standard_normal((n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    R = rotations_z_to(dirs) @ rotation_about_z(angles)
    b = problem.boundary
    if problem.variety == "octahedral":
        q = octahedral.coeffs_from_rotations(R)
        if len(b):
            q[b] = octahedral.aligned_coeffs(problem.normals, angles[b])
    else:
        q = odeco.coeffs_from_frames(R, np.ones((n, 3)))
        if len(b):
            q[b] = odeco.aligned_coeffs(problem.normals, angles[b], np.ones((len(b), 2)))
    return q


def laplace_initialization(problem, L=None, penalty=100.0, method="cg"):
    """Ray et al. 2016 initialization: a harmonic field softly tied to the aligned boundary span.

    Minimizes ``0.5 tr(q^T L q) + w sum_j |q_j - (offset_j + basis_j s_j)|^2`` over q (n, d) and the
    boundary coordinates s (b, k) (see ``FieldProblem``), a sparse least-squares problem, with
    ``w = penalty * mean(diag L)``. Eliminating s gives per constrained vertex the penalty
    ``w |(I - Pi_j)(q_j - offset_j)|^2``, Pi_j the projector onto span(basis_j); solved by a direct
    sparse solve. Returns the unprojected (n, d) field. Needs at least one constrained vertex.

    method: "cg" (default) solves with conjugate gradients preconditioned by one scalar LU of
    L + 2w D_boundary shared by the d channels; "direct" factors the coupled (n d) system (the
    reference; much slower on real meshes because the boundary blocks couple the channels).
    """
    check_choice(method, "Laplace initialization method", ("cg", "direct"))
    L = problem.L if L is None else sp.csr_matrix(L)
    if problem.n_boundary == 0:
        raise ValueError("Laplace initialization needs constrained (boundary) vertices")
    if penalty <= 0:
        raise ValueError(f"penalty must be positive, got {penalty}")
    n, d = problem.n_vertices, problem.dim
    w = float(penalty) * float(np.mean(L.diagonal()))
    U = problem.boundary_basis
    blocks = 2.0 * w * (np.eye(d) - np.einsum("bik,bjk->bij", U, U))  # (b, d, d)
    rows = (problem.boundary[:, None, None] * d + np.arange(d)[None, :, None]).repeat(d, axis=2)
    cols = (problem.boundary[:, None, None] * d + np.arange(d)[None, None, :]).repeat(d, axis=1)
    P = sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n * d, n * d))
    A = (sp.kron(L, sp.identity(d), format="csr") + P).tocsc()
    rhs = np.zeros((n, d))
    rhs[problem.boundary] = np.einsum("bij,bj->bi", blocks, problem.boundary_offset)
    if method == "direct":
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return lu.solve(rhs.ravel()).reshape(n, d)
    boundary_weight = np.zeros(n)
    boundary_weight[problem.boundary] = 2.0 * w
    scalar = spla.splu((L + sp.diags(boundary_weight)).tocsc(), permc_spec="MMD_AT_PLUS_A",
                       diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    precondition = spla.LinearOperator(A.shape, matvec=lambda r: scalar.solve(r.reshape(n, d)).ravel())
    x, info = spla.cg(A, rhs.ravel(), M=precondition, rtol=1e-12, atol=0.0, maxiter=5000)
    if info != 0:
        raise RuntimeError(f"Laplace initialization: CG did not converge ({info} iterations)")
    return x.reshape(n, d)
