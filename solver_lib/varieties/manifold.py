"""Product manifolds of frames for the Riemannian optimizers: what ``optimize.rtr`` needs to know
about a variety's geometry, kept apart from the optimizer the way pymanopt keeps ``manifolds/``
apart from ``optimizers/``.

A :class:`FrameManifold` is the product, over the n vertices of a field problem, of the variety's
frames, with the constrained (boundary) vertices held on their aligned sub-variety. Each variety
builds its own through :meth:`Variety.manifold`.

Tangent coordinates are rows (n, width). A free vertex uses all ``width`` of them (the variety's
own parametrization, e.g. an angular velocity w, q -> rho(exp(w)) q). A constrained vertex j uses
an orthonormal basis E_j (width, width) of its admissible directions, padded with zero columns:
its coordinates v_j stand for the variety's coordinates E_j v_j. The padding entries of the
tangent columns and of the second-order blocks are zero, so gradients and Hessian-vector products
never leave the admissible set and the optimizer needs no projection. The metric is the Euclidean
one of the coordinates, the same as that of the variety's coordinates on the admissible set.
"""

import abc

import numpy as np

__all__ = ["FrameManifold", "generator_action"]


def generator_action(generators, q):
    """Columns L_k q: generators (3, d, d), q (n, d) -> (n, d, 3), as one matrix product."""
    d = q.shape[1]
    W = np.ascontiguousarray(np.transpose(generators, (2, 1, 0)).reshape(d, d * 3))
    return (q @ W).reshape(len(q), d, 3)


class FrameManifold(abc.ABC):
    """Frames of one variety at every vertex of ``problem``, constrained vertices aligned.

    ``problem`` is any object with ``n_vertices``, ``free_indices``, ``constrained_indices``,
    ``normals`` (c, 3) and, where a variety needs them, ``normal_rotations`` (c, 3, 3) and
    ``normal_wigner`` (c, d, d) (an ``optimize.problem.FieldProblem``).

    Subclasses set :attr:`width`, implement :meth:`constrained_basis` and the methods below in
    the variety's own (full) coordinates: :meth:`initial_state`, :meth:`coeffs`,
    :meth:`full_tangent_data`, :meth:`full_second_order`, :meth:`full_retract`.
    """

    #: tangent coordinates per vertex
    width: int

    def __init__(self, problem):
        self.problem = problem
        b = problem.constrained_indices
        self.basis = self.constrained_basis(np.asarray(problem.normals, dtype=np.float64).reshape(-1, 3))
        mask = np.ones((problem.n_vertices, self.width))
        mask[b] = np.abs(self.basis).sum(axis=1) > 0  # zero columns are padding
        self.mask = mask

    # -- the variety's hooks ------------------------------------------------------------------
    @abc.abstractmethod
    def constrained_basis(self, normals):
        """(c, width, width) orthonormal bases of the admissible directions at vertices with unit
        ``normals`` (c, 3), padded with zero columns (the same columns for every vertex)."""

    @abc.abstractmethod
    def initial_state(self, q):
        """The optimizer's state of a field q (n, d) on the variety (constrained vertices aligned)."""

    @abc.abstractmethod
    def coeffs(self, state):
        """Coefficients (n, d) of a state."""

    @abc.abstractmethod
    def full_tangent_data(self, state):
        """Tangent columns T (n, d, width) of the variety's coordinates: dq = T v."""

    @abc.abstractmethod
    def full_second_order(self, state, T, G):
        """Per-vertex second-order blocks (n, width, width) of the pullback of <G, q> at 0, for
        the Euclidean gradient G (n, d) and T = :meth:`full_tangent_data`."""

    @abc.abstractmethod
    def full_retract(self, state, v):
        """The state reached from ``state`` along the variety's coordinates v (n, width)."""

    # -- in the padded coordinates the optimizer uses ------------------------------------------
    def dimension(self):
        """Dimension of the product manifold (number of non-padding coordinates)."""
        return int(self.mask.sum())

    def project(self, v):
        """Orthogonal projection of coordinates v (n, width) onto the admissible ones."""
        return v * self.mask

    def full_coordinates(self, v):
        """The variety's coordinates (n, width) of padded coordinates v (n, width)."""
        b = self.problem.constrained_indices
        out = np.array(v, dtype=np.float64)
        out[b] = (self.basis @ out[b][:, :, None])[:, :, 0]
        return out

    def derivatives(self, state, G):
        """Tangent columns T (n, d, width) and second-order blocks S (n, width, width) at
        ``state`` in padded coordinates (T E and E^T S E on the constrained rows), for the
        Euclidean gradient G (n, d)."""
        T = self.full_tangent_data(state)
        S = self.full_second_order(state, T, G)
        b = self.problem.constrained_indices
        if len(b):
            T[b] = T[b] @ self.basis
            S[b] = np.swapaxes(self.basis, 1, 2) @ S[b] @ self.basis
        return T, S

    def retract(self, state, v):
        """The state reached along padded coordinates v (n, width)."""
        return self.full_retract(state, self.full_coordinates(v))
