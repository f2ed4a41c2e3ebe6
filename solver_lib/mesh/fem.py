"""Linear (P1) finite-element operators on a TetMesh, assembled vectorized over tets.

All matrices are (n, n) ``scipy.sparse.csr_matrix`` indexed by mesh vertex. Sign convention: the
stiffness matrix ``L`` is positive semidefinite, so ``0.5 * q^T L q`` is the Dirichlet energy
``0.5 * integral |grad q|^2`` of the piecewise-linear interpolant of ``q``.
"""

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from ..core.validation import check_choice
from .topology import LOCAL_FACES

__all__ = [
    "barycentric_gradients", "stiffness_matrix", "mass_matrix", "graph_laplacian",
    "dirichlet_energy", "energy_density", "smallest_nonzero_eigenvalue",
]


def barycentric_gradients(mesh):
    """(m, 4, 3) gradients of the four barycentric (hat) functions on each tet.

    ``grad lambda_i = -N_i / (3 V)`` with ``N_i`` the outward area-weighted normal of the face
    opposite vertex ``i`` (|N_i| = face area).
    """
    p = mesh.vertices[mesh.tets[:, LOCAL_FACES]]  # (m, 4, 3 corners, 3)
    area_normals = 0.5 * np.cross(p[:, :, 1] - p[:, :, 0], p[:, :, 2] - p[:, :, 0])
    return -area_normals / (3.0 * mesh.volumes[:, None, None])


def _assemble(mesh, local):
    """Sum per-tet (m, 4, 4) blocks into an (n, n) csr matrix."""
    rows = np.repeat(mesh.tets, 4, axis=1).reshape(-1)
    cols = np.tile(mesh.tets, (1, 4)).reshape(-1)
    n = mesh.n_vertices
    return sp.coo_matrix((local.reshape(-1), (rows, cols)), shape=(n, n)).tocsr()


def stiffness_matrix(mesh):
    """P1 (cotangent) Laplacian L (n, n): ``L_ij = sum_tets V grad lambda_i . grad lambda_j``.

    Symmetric positive semidefinite; each row sums to zero (the diagonal is set to minus the
    off-diagonal sum per tet, so constants are in the kernel up to rounding of that sum).
    """
    g = barycentric_gradients(mesh)
    local = mesh.volumes[:, None, None] * np.einsum("tid,tjd->tij", g, g)
    idx = np.arange(4)
    local[:, idx, idx] = 0.0
    local[:, idx, idx] = -local.sum(axis=2)
    L = _assemble(mesh, local)
    return ((L + L.T) * 0.5).tocsr()  # exact symmetry regardless of duplicate-summation order


def mass_matrix(mesh, *, lumped=False):
    """P1 mass matrix M (n, n): ``M_ij = integral lambda_i lambda_j``.

    Consistent: per tet ``V/10`` on the diagonal and ``V/20`` off it. ``lumped=True`` gives the
    diagonal of its row sums (``V/4`` from each incident tet). ``ones^T M ones`` = total volume.
    """
    n = mesh.n_vertices
    if lumped:
        diag = np.bincount(mesh.tets.reshape(-1), weights=np.repeat(mesh.volumes / 4.0, 4), minlength=n)
        return sp.diags(diag, format="csr")
    local = np.broadcast_to((np.ones((4, 4)) + np.eye(4)) / 20.0, (mesh.n_tets, 4, 4)) * mesh.volumes[:, None, None]
    M = _assemble(mesh, local)
    return ((M + M.T) * 0.5).tocsr()


def graph_laplacian(mesh):
    """Combinatorial Laplacian ``D - A`` (n, n) of the mesh edge graph (unit weights), PSD."""
    e = mesh.edges
    n = mesh.n_vertices
    A = sp.coo_matrix((np.ones(2 * len(e)), (e.reshape(-1), e[:, ::-1].reshape(-1))), shape=(n, n)).tocsr()
    return (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr()


def _as_columns(L, q):
    q = np.asarray(q, dtype=np.float64)
    if q.ndim not in (1, 2) or q.shape[0] != L.shape[0]:
        raise ValueError(f"q must have shape ({L.shape[0]},) or ({L.shape[0]}, k), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q contains {int(np.count_nonzero(~np.isfinite(q)))} NaN or infinite value(s)")
    return q.reshape(q.shape[0], -1)


def dirichlet_energy(L, q):
    """``0.5 * trace(q^T L q)`` for per-vertex values q (n,) or (n, k)."""
    q = _as_columns(L, q)
    return 0.5 * float(np.einsum("ik,ik->", q, L @ q))


def energy_density(mesh, q, *, per_volume=True):
    """Dirichlet energy density at the vertices, (n,), never negative.

    Each tet's energy ``e_t = 0.5 V_t sum_channels |grad q|^2`` (P1: constant gradient on the tet)
    is shared equally by its 4 vertices, ``E_i = sum_{t ni i} e_t / 4``, so ``sum(E) ==
    dirichlet_energy(stiffness_matrix(mesh), q)``. With ``per_volume`` (default) returns the
    density ``E_i / m_i`` per unit volume, ``m_i = sum_{t ni i} V_t / 4`` (the lumped mass, the row
    sums of ``mass_matrix``): the volume-weighted mean of the densities of the tets around i, which
    a renderer can colour by; ``sum(m * density)`` is the energy. Else returns ``E``.

    q : (n,) or (n, k) per-vertex values.
    """
    n = mesh.n_vertices
    q = np.asarray(q, dtype=np.float64)
    if q.ndim not in (1, 2) or q.shape[0] != n:
        raise ValueError(f"q must have shape ({n},) or ({n}, k), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q contains {int(np.count_nonzero(~np.isfinite(q)))} NaN or infinite value(s)")
    q = q.reshape(n, -1)
    # (m, k, 4) @ (m, 4, 3): a batched product, 3-4x faster than the same sums as an einsum
    grads = np.matmul(np.swapaxes(q[mesh.tets], 1, 2), barycentric_gradients(mesh))  # (m, k, 3)
    tet_energy = 0.5 * mesh.volumes * np.einsum("tcd,tcd->t", grads, grads)
    vertex_energy = np.bincount(mesh.tets.ravel(), weights=np.repeat(tet_energy / 4.0, 4), minlength=n)
    if not per_volume:
        return vertex_energy
    vertex_volume = np.bincount(mesh.tets.ravel(), weights=np.repeat(mesh.volumes / 4.0, 4), minlength=n)
    return vertex_energy / vertex_volume


def smallest_nonzero_eigenvalue(L, M=None, *, method="auto", pencil=None, rtol=1e-9):
    """Smallest nonzero generalized eigenvalue lambda_1 of ``L v = lambda M v`` (M = identity if None).

    The kernel of L has one constant vector per connected component of its sparsity graph; those
    zero eigenvalues are skipped.

    Parameters
    ----------
    L, M : (n, n) sparse, symmetric; L positive semidefinite, M positive definite.
    method : "dense" (``eigh``), "shift-invert" (``eigsh`` slightly below zero: a sparse
        factorization of L, whose fill grows much faster than n on compact 3D meshes), "lobpcg"
        (LOBPCG preconditioned by the multigrid V-cycle of ``L + sigma M``, the constants
        deflated: near-linear cost), or "auto": dense for n <= 400, shift-invert up to
        ``SHIFT_INVERT_MAX_N`` vertices, LOBPCG beyond.
    pencil : a ``linear_solvers.Pencil`` of (M, L) whose multigrid hierarchy LOBPCG reuses.
    rtol : LOBPCG's relative accuracy on lambda_1 (it stops at a residual ~sqrt(rtol)).

    Raises ValueError if every component is a single vertex.
    """
    check_choice(method, "eigenvalue method", ("auto", "dense", "shift-invert", "lobpcg"))
    n = L.shape[0]
    M = sp.identity(n, format="csr") if M is None else sp.csr_matrix(M)
    n_components, labels = csgraph.connected_components(abs(sp.csr_matrix(L)) > 0, directed=False)
    if n_components >= n:
        raise ValueError("L has no nonzero eigenvalue (every component is a single vertex)")
    if method == "auto":
        method = "dense" if n <= 400 else "shift-invert" if n <= SHIFT_INVERT_MAX_N else "lobpcg"
    if method == "dense":
        values = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)
        return float(np.sort(values)[n_components])
    if method == "lobpcg":
        return _lobpcg_lambda_1(L, M, labels, n_components, pencil, rtol)
    # Any sigma < 0 keeps L - sigma M positive definite; the nearest eigenvalues are then the smallest.
    sigma = -1e-6 * float(L.diagonal().sum() / M.diagonal().sum())
    k = n_components + 1
    # a seeded start vector: ARPACK's own comes from a generator whose state carries over between
    # calls, so lambda_1 (and every field after it) would depend on what the process solved before
    v0 = np.random.default_rng(0).standard_normal(n)
    values = spla.eigsh(sp.csc_matrix(L), k=k, M=sp.csc_matrix(M), sigma=sigma, which="LM", v0=v0,
                        return_eigenvectors=False)
    return float(np.sort(values)[n_components])


#: largest mesh on which ``smallest_nonzero_eigenvalue`` uses the shift-invert (factorization) path
SHIFT_INVERT_MAX_N = 5000
#: LOBPCG block size (a few extra vectors speed up convergence to the smallest one)
LOBPCG_BLOCK = 4


def _lobpcg_lambda_1(L, M, labels, n_components, pencil, rtol):
    from ..core.linear_solvers import Pencil

    n = L.shape[0]
    L = sp.csr_matrix(L)
    if pencil is None:
        pencil = Pencil(M, L)
    # Preconditioner ~ (L + sigma M)^-1 = tau (M + tau L)^-1 with sigma = 1 / tau small against the
    # mesh's own L_ii / M_ii scale (any sigma below a few lambda_1 serves).
    tau = 1e4 / max(pencil.stiffness_ratio(1.0), 1e-300)
    vcycle = pencil.vcycle(tau)
    Y = np.zeros((n, n_components))
    Y[np.arange(n), labels] = 1.0
    rng = np.random.default_rng(0)
    X = rng.standard_normal((n, LOBPCG_BLOCK))
    precondition = spla.LinearOperator((n, n), matvec=vcycle, matmat=vcycle, dtype=np.float64)
    values, _ = spla.lobpcg(L, X, B=M, M=precondition, Y=Y, tol=np.sqrt(rtol), maxiter=500, largest=False)
    return float(np.min(values))
