"""Shared per-field state for the frame-field optimizers (MBO, RTR, Ray baseline).

A :class:`FieldProblem` bundles the mesh, the FE operators, the boundary-alignment constraints and
the :class:`varieties.Variety`, plus conversions between the three representations the
optimizers use:

* per-vertex coefficients ``q`` (n, d), d = ``variety.dim`` (9 octahedral, 15 odeco);
* eliminated linear unknowns ``(x_free (n_F, d), s (c, k))`` with k = ``variety.reduced_dim``
  (2 octahedral, 5 odeco): a constrained vertex j is ``q_j = offset_j + basis_j @ s_j`` with
  ``offset_j = rho(r_n) Q_Z`` and ``basis_j = rho(r_n) B_hat``, ``B_hat`` the column-orthonormalized
  ``B_Z`` of the variety (so ``basis_j`` has orthonormal columns; the octahedral offset is orthogonal
  to it, the odeco one is not);
* frames (rotations (n, 3, 3), scales (n, 3)).

Conventions: ``free_indices`` are the indices of unconstrained vertices (the interior and the
crease/corner vertices excluded by the alignment mode), ``constrained_indices`` those of the
vertices held aligned to ``directions``. The energy is ``E(q) = 0.5 tr(q^T L q)``.
"""

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .. import options
from ..mesh import fem
from ..projection import project, project_aligned
from ..varieties import as_variety
from ..core.validation import as_float_array
from ..core.linear_solvers import Pencil
from ..core.rotations import rotations_z_to

__all__ = ["FieldProblem"]


class FieldProblem:
    """Everything an optimizer needs about one frame-field problem.

    Parameters
    ----------
    mesh : TetMesh with n vertices.
    variety : Variety or its name ("octahedral" | "odeco"); stored as the Variety.
    L, M : (n, n) sparse stiffness and mass matrices; default ``fem.stiffness_matrix(mesh)`` and the
        consistent ``fem.mass_matrix(mesh)``.
    constrained, directions : (n,) bool and (n, 3) alignment constraints; default
        ``mesh.alignment(crease_mode, crease_angle_deg)``.
    crease_mode, crease_angle_deg : passed to ``mesh.alignment`` when the constraints are not given.
    """

    def __init__(self, mesh, variety=options.DEFAULT_VARIETY, *, L=None, M=None, constrained=None,
                 directions=None, crease_mode=options.DEFAULT_CREASE_MODE, crease_angle_deg=None):
        self.mesh = mesh
        self.variety = as_variety(variety)
        n = mesh.n_vertices
        self.n_vertices = n
        self.dim = self.variety.dim
        self.reduced_dim = self.variety.reduced_dim
        self.L = sp.csr_matrix(fem.stiffness_matrix(mesh) if L is None else L)
        self.M = sp.csr_matrix(fem.mass_matrix(mesh) if M is None else M)
        for name, A in (("L", self.L), ("M", self.M)):
            if A.shape != (n, n):
                raise ValueError(f"{name} must have shape ({n}, {n}), got {A.shape}")
        if (constrained is None) != (directions is None):
            raise ValueError("give both constrained and directions, or neither")
        if constrained is None:
            kwargs = {"crease_mode": crease_mode}
            if crease_angle_deg is not None:
                kwargs["crease_angle_deg"] = crease_angle_deg
            constrained, directions = mesh.alignment(**kwargs)
        constrained = np.asarray(constrained)
        if constrained.shape != (n,) or constrained.dtype != bool:
            raise ValueError(f"constrained must be a boolean array of shape ({n},), got {constrained.dtype} {constrained.shape}")
        directions = as_float_array(directions, "directions", (3,))
        if directions.shape != (n, 3):
            raise ValueError(f"directions must have shape ({n}, 3), got {directions.shape}")
        norms = np.linalg.norm(directions[constrained], axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            raise ValueError(f"directions of constrained vertices must be unit vectors; "
                             f"{int(np.count_nonzero(np.abs(norms - 1) > 1e-6))} are not")
        self.constrained = constrained.copy()
        self.directions = directions.copy()
        self.constrained_indices = np.flatnonzero(constrained)
        self.free_indices = np.flatnonzero(~constrained)
        self.normals = self.directions[self.constrained_indices]
        c, d = len(self.constrained_indices), self.dim
        self.normal_rotations = rotations_z_to(self.normals) if c else np.zeros((0, 3, 3))
        rho = self.variety.wigner(self.normal_rotations) if c else np.zeros((0, d, d))
        q_z, b_z = self.variety.aligned_offset, self.variety.aligned_basis
        self.normal_wigner = rho
        # orthonormal reduced basis (B_Z columns are orthogonal; odeco's already orthonormal)
        self.reduced_scale = np.linalg.norm(b_z, axis=0)
        b_hat = b_z / self.reduced_scale
        self.constrained_offset = rho @ q_z  # (c, d)
        self.constrained_basis = rho @ b_hat  # (c, d, k), orthonormal columns

    # ------------------------------------------------------------------ basic quantities
    @property
    def n_free(self):
        """Number of unconstrained vertices."""
        return len(self.free_indices)

    @property
    def n_constrained(self):
        """Number of vertices held aligned."""
        return len(self.constrained_indices)

    @cached_property
    def vertex_order(self):
        """(n,) the free vertices, then the constrained ones: the order of :attr:`pencil`."""
        return np.concatenate([self.free_indices, self.constrained_indices])

    @cached_property
    def pencil(self):
        """:class:`~.linear_solvers.Pencil` of ``M + tau L`` with rows and columns in
        :attr:`vertex_order` (the free block first, so the diffusion solves slice instead of
        gathering). Its multigrid hierarchy is built on first use and shared by every diffusion
        step and eigenvalue solve of this problem."""
        order = self.vertex_order
        return Pencil(self.M[order][:, order], self.L[order][:, order])

    @cached_property
    def lambda_1(self):
        """Smallest nonzero generalized eigenvalue of ``L v = lambda M v``."""
        pencil = self.pencil
        return fem.smallest_nonzero_eigenvalue(pencil.L, pencil.M, pencil=pencil)

    def check_coeffs(self, q, name="q"):
        """Validate per-vertex coefficients: returns float64 (n, d)."""
        q = as_float_array(q, name, (self.dim,))
        if q.shape != (self.n_vertices, self.dim):
            raise ValueError(f"{name} must have shape ({self.n_vertices}, {self.dim}) for the {self.variety} "
                             f"variety on this mesh, got {q.shape}")
        return q

    def energy(self, q, L=None):
        """Dirichlet energy ``0.5 tr(q^T L q)`` (L defaults to the problem's stiffness matrix)."""
        L = self.L if L is None else L
        return 0.5 * float(np.einsum("ij,ij->", q, L @ q))

    def m_norm(self, q):
        """``sqrt(tr(q^T M q))``."""
        return float(np.sqrt(max(np.einsum("ij,ij->", q, self.M @ q), 0.0)))

    # ------------------------------------------------------------------ eliminated unknowns
    def coeffs_from_unknowns(self, x_free, s):
        """(x_free (n_F, d), s (c, k)) -> q (n, d) with q_j = offset_j + basis_j s_j on the
        constrained vertices."""
        q = np.empty((self.n_vertices, self.dim))
        q[self.free_indices] = x_free
        q[self.constrained_indices] = self.constrained_offset + np.einsum("bdk,bk->bd", self.constrained_basis, s)
        return q

    def reduced_coordinates(self, q):
        """Constrained-vertex coordinates of q (n, d): (s (c, k), residual (c,)).

        ``residual`` is the distance of q_j from the aligned affine span offset_j + span(basis_j).
        """
        qc = np.asarray(q, dtype=np.float64)[self.constrained_indices]
        s = np.einsum("bdk,bd->bk", self.constrained_basis, qc - self.constrained_offset)
        residual = np.linalg.norm(qc - self.constrained_offset - np.einsum("bdk,bk->bd", self.constrained_basis, s),
                                  axis=1)
        return s, residual

    def unknowns_from_coeffs(self, q):
        """Inverse of :meth:`coeffs_from_unknowns` (least squares on the constrained vertices)."""
        s, _ = self.reduced_coordinates(q)
        return np.array(np.asarray(q)[self.free_indices]), s

    def alignment_residual(self, q):
        """Max over constrained vertices of the distance to the aligned *variety* (0 if none)."""
        if self.n_constrained == 0:
            return 0.0
        qc = np.asarray(q)[self.constrained_indices]
        return float(self.variety.alignment_residuals(qc, self.normals, normal_wigner=self.normal_wigner).max())

    # ------------------------------------------------------------------ projections and frames
    def project(self, y, *, method="fast", **options):
        """Project every vertex: free ones onto the variety, constrained ones onto the aligned variety.

        ``method`` applies to the free vertices' projection ("fast", "sdp" or "ray"); the aligned
        projection is always the closed form / default one.
        """
        y = self.check_coeffs(y, "y")
        q = np.empty_like(y)
        if self.n_free:
            q[self.free_indices] = project(self.variety, y[self.free_indices], method=method, **options)
        if self.n_constrained:
            # the cached rho(r_n) skip recomputing the constrained Wigner matrices every iteration
            q[self.constrained_indices] = project_aligned(self.variety, y[self.constrained_indices], self.normals,
                                                          frames=self.normal_wigner)
        return q

    def frames(self, q):
        """(rotations (n, 3, 3), scales (n, 3)) of coefficients q (n, d); scales are ones for
        varieties without weights."""
        return self.variety.frames(self.check_coeffs(q))

    def coeffs_from_frames(self, rotations, scales=None):
        """Inverse of :meth:`frames`: rotations (n, 3, 3) and scales (n, 3) or None (ones) -> (n, d)."""
        return self.variety.coeffs_from_frames(rotations, scales)

    def __repr__(self):
        return (f"FieldProblem({self.variety}, {self.n_vertices} vertices, {self.n_constrained} constrained, "
                f"{self.n_free} free)")
