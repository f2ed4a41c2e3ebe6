"""The :class:`Variety` interface: what the optimizers, projections and analysis need to know
about a frame variety, so that none of them branches on its name.

A variety is a set of frames embedded in a coefficient space R^d (d = 9 for octahedral frames,
band-4 spherical-harmonic coefficients; d = 15 for odeco frames, bands 2 and 4). A frame is a
rotation (3, 3) (columns = axes) plus, for odeco, three axis weights (3,). A boundary vertex with
unit normal n is constrained to the aligned sub-variety ``rho(R_n) (q_z + b_z s)``, where ``R_n``
maps +z to n, ``rho`` is the variety's representation of SO(3) and ``s`` has ``reduced_dim`` free
coordinates.

Concrete varieties are the two instances ``OCTAHEDRAL`` and ``ODECO`` (see ``varieties``).
"""

import abc

import numpy as np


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

    # -- canonical frame and aligned basis -------------------------------------------------
    @property
    @abc.abstractmethod
    def canonical(self):
        """Coefficients (d,) of the axis-aligned frame (unit weights for odeco)."""

    @property
    @abc.abstractmethod
    def aligned_offset(self):
        """``q_z`` (d,): the part of every +z-aligned frame that does not depend on ``s``."""

    @property
    @abc.abstractmethod
    def aligned_basis(self):
        """``b_z`` (d, reduced_dim): +z-aligned frames are ``q_z + b_z @ s``."""

    # -- SO(3) action -----------------------------------------------------------------------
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

    def __repr__(self):
        return f"<{self.name} variety: d={self.dim}>"

    def __str__(self):
        return self.name

    def __reduce__(self):
        # pickles (e.g. across worker processes) resolve to the same singleton
        return (_variety_by_name, (self.name,))


def _variety_by_name(name):
    from . import variety_named

    return variety_named(name)


def check_coefficient_shape(variety, q, name="q"):
    """``q`` as a float array (..., d) of ``variety``, or ValueError naming the expected shape."""
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != variety.dim:
        raise ValueError(f"{name} must have shape (..., {variety.dim}) for the {variety.name} variety, "
                         f"got {q.shape}")
    return q
