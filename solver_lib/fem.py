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

from .tetmesh import LOCAL_FACES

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


def mass_matrix(mesh, lumped=False):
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


def energy_density(L, q, M=None):
    """Per-vertex share of the Dirichlet energy, (n,).

    With edge weights ``w_ij = -L_ij`` and ``L 1 = 0`` the energy splits over edges,
    ``0.5 q^T L q = 0.5 * sum_{i<j} w_ij |q_i - q_j|^2``; each vertex takes half of each incident
    edge term: ``e_i = 0.25 * sum_{j != i} w_ij |q_i - q_j|^2``, so ``sum(e) == dirichlet_energy``
    (for L with zero row sums). Invariant to adding a constant to q; may be slightly negative where
    a weight is negative (obtuse dihedral angles).

    With ``M`` given, returns a density per unit volume ``e_i / m_i`` with vertex volumes
    ``m = M @ 1`` (the lumped mass), so ``sum(m * density) == dirichlet_energy``.
    """
    q = _as_columns(L, q)
    C = sp.coo_matrix(L)
    off = C.row != C.col
    rows, cols, w = C.row[off], C.col[off], -C.data[off]
    diff = q[rows] - q[cols]
    e = 0.25 * np.bincount(rows, weights=w * np.einsum("ik,ik->i", diff, diff), minlength=L.shape[0])
    if M is None:
        return e
    vertex_volume = np.asarray(M.sum(axis=1)).ravel()
    if np.any(vertex_volume <= 0):
        raise ValueError(f"M has {int(np.count_nonzero(vertex_volume <= 0))} non-positive row sums")
    return e / vertex_volume


def smallest_nonzero_eigenvalue(L, M=None):
    """Smallest nonzero generalized eigenvalue lambda_1 of ``L v = lambda M v`` (M = identity if None).

    The kernel of L has one constant vector per connected component of its sparsity graph; those
    zero eigenvalues are skipped. Uses shift-invert ``eigsh`` slightly below zero (dense ``eigh``
    for small n). Raises ValueError if every component is a single vertex.
    """
    n = L.shape[0]
    M = sp.identity(n, format="csr") if M is None else sp.csr_matrix(M)
    n_components, _ = csgraph.connected_components(abs(sp.csr_matrix(L)) > 0, directed=False)
    if n_components >= n:
        raise ValueError("L has no nonzero eigenvalue (every component is a single vertex)")
    if n <= 400:
        values = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)
        return float(np.sort(values)[n_components])
    # Any sigma < 0 keeps L - sigma M positive definite; the nearest eigenvalues are then the smallest.
    sigma = -1e-6 * float(L.diagonal().sum() / M.diagonal().sum())
    k = n_components + 1
    # a seeded start vector: ARPACK's own comes from a generator whose state carries over between
    # calls, so lambda_1 (and every field after it) would depend on what the process solved before
    v0 = np.random.default_rng(0).standard_normal(n)
    values = spla.eigsh(sp.csc_matrix(L), k=k, M=sp.csc_matrix(M), sigma=sigma, which="LM", v0=v0,
                        return_eigenvectors=False)
    return float(np.sort(values)[n_components])
