"""Shared per-field state for the frame-field optimizers (MBO, RTR, Ray baseline).

A :class:`FieldProblem` bundles the mesh, the FE operators, the boundary-alignment constraints and
the variety, plus conversions between the three representations the optimizers use:

* per-vertex coefficients ``q`` (n, d), d = 9 (octahedral) or 15 (odeco);
* eliminated linear unknowns ``(x_interior (n_I, d), s (b, k))`` with k = 2 (octahedral) or 5
  (odeco): a constrained vertex j is ``q_j = offset_j + basis_j @ s_j`` with
  ``offset_j = rho(r_n) Q_Z`` and ``basis_j = rho(r_n) B_hat``, ``B_hat`` the column-orthonormalized
  ``B_Z`` of the variety (so ``basis_j`` has orthonormal columns; the octahedral offset is orthogonal
  to it, the odeco one is not);
* frames (rotations (n, 3, 3), scales (n, 3)).

Conventions: ``interior`` are the indices of unconstrained vertices (including crease/corner vertices
excluded by the alignment mode), ``boundary`` the indices of constrained vertices (aligned to
``directions``). The energy is ``E(q) = 0.5 tr(q^T L q)``.
"""

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..mesh import fem
from ..projection import project, project_aligned
from ..varieties import octahedral, odeco
from ..core import spherical_harmonics as sh
from ..core.validation import as_float_array, check_choice
from ..core.linear_solvers import Pencil
from ..core.rotations import rotations_z_to

__all__ = ["FieldProblem", "VARIETIES", "COEFF_DIM", "REDUCED_DIM", "OptimizationResult"]

VARIETIES = ("octahedral", "odeco")
COEFF_DIM = {"octahedral": 9, "odeco": 15}
REDUCED_DIM = {"octahedral": 2, "odeco": 5}


class OptimizationResult:
    """Output of an optimizer: ``coeffs`` (n, d) and ``history`` (list of dicts).

    Every history entry has keys ``iteration``, ``energy``, ``grad_norm`` (None if n/a), ``tau``
    (None if n/a), ``seconds`` (cumulative since the optimizer started); some add more keys.
    """

    def __init__(self, coeffs, history, stage="", converged=False, info=None):
        self.coeffs = coeffs
        self.history = history
        self.stage = stage
        self.converged = bool(converged)
        self.info = dict(info or {})

    @property
    def energy(self):
        return self.history[-1]["energy"] if self.history else None

    def __repr__(self):
        return (f"OptimizationResult(stage={self.stage!r}, iterations={len(self.history)}, "
                f"energy={self.energy}, converged={self.converged})")


def _variety_module(variety):
    return octahedral if variety == "octahedral" else odeco


class FieldProblem:
    """Everything an optimizer needs about one frame-field problem.

    Parameters
    ----------
    mesh : TetMesh
    variety : "octahedral" | "odeco"
    L, M : (n, n) sparse stiffness and mass matrices; default ``fem.stiffness_matrix(mesh)`` and the
        consistent ``fem.mass_matrix(mesh)``.
    constrained, directions : (n,) bool and (n, 3) alignment constraints; default
        ``mesh.alignment(crease_mode, crease_angle_deg)``.
    crease_mode, crease_angle_deg : passed to ``mesh.alignment`` when the constraints are not given.
    """

    def __init__(self, mesh, variety="octahedral", L=None, M=None, constrained=None, directions=None,
                 crease_mode="exclude", crease_angle_deg=None):
        check_choice(variety, "variety", VARIETIES)
        self.mesh = mesh
        self.variety = variety
        self.module = _variety_module(variety)
        n = mesh.n_vertices
        self.n_vertices = n
        self.dim = COEFF_DIM[variety]
        self.reduced_dim = REDUCED_DIM[variety]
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
        self.boundary = np.flatnonzero(constrained)
        self.interior = np.flatnonzero(~constrained)
        self.normals = self.directions[self.boundary]
        self.normal_rotations = rotations_z_to(self.normals) if len(self.boundary) else np.zeros((0, 3, 3))
        if variety == "octahedral":
            rho = sh.wigner(self.normal_rotations, 4) if len(self.boundary) else np.zeros((0, 9, 9))
            q_z, b_z = octahedral.Q_Z, octahedral.B_Z
        else:
            rho = sh.wigner_odeco(self.normal_rotations) if len(self.boundary) else np.zeros((0, 15, 15))
            q_z, b_z = odeco.Q_Z, odeco.B_Z
        self.normal_wigner = rho
        # orthonormal reduced basis (B_Z columns are orthogonal; odeco's already orthonormal)
        self.reduced_scale = np.linalg.norm(b_z, axis=0)
        b_hat = b_z / self.reduced_scale
        self.boundary_offset = rho @ q_z  # (b, d)
        self.boundary_basis = rho @ b_hat  # (b, d, k), orthonormal columns

    # ------------------------------------------------------------------ basic quantities
    @property
    def n_interior(self):
        return len(self.interior)

    @property
    def n_boundary(self):
        return len(self.boundary)

    @cached_property
    def vertex_order(self):
        """(n,) the interior vertices, then the constrained ones: the order of :attr:`pencil`."""
        return np.concatenate([self.interior, self.boundary])

    @cached_property
    def pencil(self):
        """:class:`~.linear_solvers.Pencil` of ``M + tau L`` with rows and columns in
        :attr:`vertex_order` (the interior block first, so the diffusion solves slice instead of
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
    def coeffs_from_unknowns(self, x_interior, s):
        """(x_interior (n_I, d), s (b, k)) -> q (n, d) with q_j = offset_j + basis_j s_j on boundary."""
        q = np.empty((self.n_vertices, self.dim))
        q[self.interior] = x_interior
        q[self.boundary] = self.boundary_offset + np.einsum("bdk,bk->bd", self.boundary_basis, s)
        return q

    def reduced_coordinates(self, q):
        """Constrained-vertex coordinates of q (n, d): (s (b, k), residual (b,)).

        ``residual`` is the distance of q_j from the aligned affine span offset_j + span(basis_j).
        """
        qb = np.asarray(q, dtype=np.float64)[self.boundary]
        s = np.einsum("bdk,bd->bk", self.boundary_basis, qb - self.boundary_offset)
        residual = np.linalg.norm(qb - self.boundary_offset - np.einsum("bdk,bk->bd", self.boundary_basis, s), axis=1)
        return s, residual

    def unknowns_from_coeffs(self, q):
        """Inverse of :meth:`coeffs_from_unknowns` (least squares on the boundary)."""
        s, _ = self.reduced_coordinates(q)
        return np.array(np.asarray(q)[self.interior]), s

    def alignment_residual(self, q):
        """Max over constrained vertices of the distance to the aligned *variety* (0 if none)."""
        if self.n_boundary == 0:
            return 0.0
        qb = np.asarray(q)[self.boundary]
        if self.variety == "octahedral":
            return float(octahedral.alignment_residuals(qb, self.normals, frames=self.normal_wigner).max())
        _, residual = self.reduced_coordinates(q)
        return float(residual.max())

    # ------------------------------------------------------------------ projections and frames
    def project(self, y, method="fast", **options):
        """Project every vertex: interior onto the variety, constrained ones onto the aligned variety.

        ``method`` applies to the interior projection ("fast", "sdp" or "ray"); the aligned
        projection is always the closed form / default one.
        """
        y = self.check_coeffs(y, "y")
        q = np.empty_like(y)
        if self.n_interior:
            q[self.interior] = project(self.variety, y[self.interior], method=method, **options)
        if self.n_boundary:
            # the cached rho(r_n) skip recomputing the boundary Wigner matrices every iteration
            q[self.boundary] = project_aligned(self.variety, y[self.boundary], self.normals,
                                               frames=self.normal_wigner)
        return q

    def frames(self, q):
        """(rotations (n, 3, 3), scales (n, 3)) of coefficients q (scales are ones for octahedral)."""
        q = self.check_coeffs(q)
        if self.variety == "octahedral":
            return octahedral.rotations_from_coeffs(q), np.ones((self.n_vertices, 3))
        return odeco.frames_from_coeffs(q)

    def coeffs_from_frames(self, rotations, scales=None):
        """Inverse of :meth:`frames`: (n, 3, 3) rotations (+ (n, 3) scales for odeco) -> (n, d)."""
        if self.variety == "octahedral":
            return octahedral.coeffs_from_rotations(rotations)
        return odeco.coeffs_from_frames(rotations, scales)

    def __repr__(self):
        return (f"FieldProblem({self.variety}, {self.n_vertices} vertices, {self.n_boundary} constrained, "
                f"{self.n_interior} free)")
