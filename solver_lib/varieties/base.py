"""The :class:`Variety` interface: what the optimizers, projections and analysis need to know
about a frame variety, so that none of them branches on its name. A new variety is one module
with a subclass and its :class:`~.manifold.FrameManifold`, registered in ``varieties/__init__``
(docs/recipes_variety.md).

A variety is a set of frames embedded in a coefficient space R^d (d = 9 for octahedral frames,
band-4 spherical-harmonic coefficients; d = 15 for odeco frames, bands 0, 2 and 4). A frame is a
rotation (3, 3) (columns = axes) plus, for odeco, three axis weights (3,). A boundary vertex with
unit normal n is constrained to the aligned sub-variety ``rho(R_n) (q_z + b_z s)``, where ``R_n``
maps +z to n, ``rho`` is the variety's representation of SO(3) and ``s`` has ``reduced_dim`` free
coordinates.

Concrete varieties are the two instances ``OCTAHEDRAL`` and ``ODECO`` (see ``varieties``).
"""

import abc

import numpy as np

from .quadrics import lift_homogeneous


class Variety(abc.ABC):
    """A frame variety: its dimensions, canonical frame, aligned basis, SO(3) action and frame
    conversions. Instances are singletons compared by identity; ``str(v)`` is ``v.name``."""

    #: name used by the CLI, npz files and the add-on ("octahedral" / "odeco")
    name: str
    #: coefficient dimension d
    dim: int
    #: free coordinates of the aligned sub-variety at a boundary vertex
    reduced_dim: int
    #: whether frames carry axis weights (odeco) or are pure rotations (octahedral)
    has_weights: bool
    #: whether the Ray et al. baseline (an octahedral method) applies
    supports_ray_baseline: bool
    #: whether the variety is a cone (cut out by homogeneous quadrics: scaled frames and 0 lie on it)
    is_cone: bool
    #: where the coefficients sit in the [band 0, band 2, band 4] vector (15,) of a quartic
    coefficient_slice: slice
    #: default number of seed rotations of the fast projection, and the seed-score margin
    #: calibrated for that many seeds (see ``projection.search``)
    seed_count: int
    seed_margin: float
    #: projection methods of ``projection.project_aligned`` for this variety
    aligned_projection_methods: tuple

    # -- canonical frame and aligned basis (shared arrays: never modify them) ---------------
    #: coefficients (d,) of the axis-aligned frame (unit weights for odeco)
    canonical: np.ndarray
    #: ``q_z`` (d,): the part of every +z-aligned frame that does not depend on ``s``
    aligned_offset: np.ndarray
    #: ``b_z`` (d, reduced_dim): +z-aligned frames are ``q_z + b_z @ s``
    aligned_basis: np.ndarray
    #: (d, 3): column k holds the coefficients of the axis quartic x_k^4 (odeco scaling, see
    #: ``odeco``); a frame is ``rho(R) axis_coeffs @ weights``. The fast projection derives its
    #: weight Gram matrix ``axis_coeffs^T axis_coeffs`` from it
    axis_coeffs: np.ndarray

    # -- geometry for the Riemannian optimizers ------------------------------------------------
    @abc.abstractmethod
    def manifold(self, problem):
        """The :class:`~.manifold.FrameManifold` of this variety over the vertices of ``problem``
        (an ``optimize.problem.FieldProblem``): the state, tangent coordinates, derivatives and
        retraction that ``optimize.rtr`` works with."""

    @abc.abstractmethod
    def wigner(self, rotations):
        """``rho(R)`` (n, d, d) of rotations (n, 3, 3): how coefficients rotate with the frame."""

    # -- frames <-> coefficients --------------------------------------------------------------
    @abc.abstractmethod
    def frames(self, q):
        """(rotations (n, 3, 3), weights (n, 3)) of coefficients q (n, d); weights are ones for
        varieties without weights."""

    @abc.abstractmethod
    def coeffs_from_frames(self, rotations, weights=None):
        """Coefficients (n, d) of frames: rotations (n, 3, 3), weights (n, 3) or None (ones)."""

    @abc.abstractmethod
    def aligned_coeffs(self, normals, angles):
        """Frames (n, d) with an axis along ``normals`` (n, 3), turned by ``angles`` (n,) about it
        (unit weights for odeco)."""

    @abc.abstractmethod
    def alignment_residuals(self, q, normals, *, normal_wigner=None):
        """Distance (n,) of each q (n, d) to the sub-variety aligned with ``normals`` (n, 3);
        ``normal_wigner`` (n, d, d) may pass ``wigner(R_n)`` when the caller has it."""

    @abc.abstractmethod
    def exp_map(self, q, w):
        """Rotate frames q (n, d) by the angular velocities w (n, 3): ``rho(exp(w)) q``."""

    @property
    @abc.abstractmethod
    def generators(self):
        """(3, d, d) skew matrices ``L_k``: ``d/dt rho(exp(t e_k)) q = L_k q`` at t = 0."""

    # -- defining quadrics (paper §3.2) -------------------------------------------------------
    @abc.abstractmethod
    def sample(self, count, rng):
        """``count`` random points (count, d) of the variety (random frames, random weights)."""

    @abc.abstractmethod
    def derive_quadrics(self, rng):
        """Fresh null-space derivation of this variety's quadric families: dict key -> (k, m, m)."""

    @property
    @abc.abstractmethod
    def quadrics(self):
        """Defining quadrics (k, m, m): on [1; q] (m = d + 1), or on q (m = d) for a cone."""

    @property
    def aligned_quadrics(self):
        """Homogeneous quadrics (k, r, r) on the reduced coordinates s (r = reduced_dim) of the
        +z-aligned frames ``aligned_offset + aligned_basis @ s``, or None when the aligned set is
        not described that way (then there is no aligned SDP)."""
        return None

    @property
    def moment_quadrics(self):
        """The quadrics (k, d + 1, d + 1) on x = [1; q]: the constraints of the SDP relaxation."""
        return lift_homogeneous(self.quadrics) if self.is_cone else self.quadrics

    @property
    def aligned_moment_quadrics(self):
        """:attr:`aligned_quadrics` on [1; s] (k, r + 1, r + 1), or None."""
        P = self.aligned_quadrics
        return None if P is None else lift_homogeneous(P)

    def __init__(self):
        if self.name in _INSTANCES:
            raise TypeError(f"the {self.name} variety is a singleton: use varieties.{self.name.upper()}")
        _INSTANCES[self.name] = self

    def __repr__(self):
        return f"<{self.name} variety: d={self.dim}>"

    def __str__(self):
        return self.name

    def __reduce__(self):
        # pickles (e.g. across worker processes) resolve to the same singleton
        return (_variety_by_name, (self.name,))


_INSTANCES = {}


def _variety_by_name(name):
    return _INSTANCES[name]
