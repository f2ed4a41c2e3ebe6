"""The octahedral variety: band-4 SH vectors rho(R) q0 of rotated cubes (paper §3.1, §4.1, §5.1).

Conventions
-----------
* Coefficients are (N, 9) band-4 vectors (see ``spherical_harmonics``), ``|q0| = 1``.
* A frame with rotation R (columns = frame axes) has coefficients ``rho(R) q0``; the cube group
  (24 rotations) gives the same coefficients, so rotations are recovered up to that symmetry.
* Angular velocities w (N, 3) act by ``q -> expm(sum_k w_k L_k) q``; with R -> rho(R) q0 this is
  left multiplication R -> exp(w) R.
"""

import functools

import numpy as np

from ..core import spherical_harmonics as sh
from ..core.quartic_tensor import decompose_odeco
from ..core.validation import as_float_array
from ..core.rotations import check_rotations, random_rotations, rotations_z_to
from .quadrics import cached_family, null_space_quadrics
from .base import Variety

__all__ = [
    "Q0", "ALPHA", "canonical_frame", "coeffs_from_rotations", "rotations_from_coeffs",
    "exp_map", "expm_generator_action", "tangent_vectors", "Q_Z", "B_Z", "aligned_coeffs",
    "aligned_angles", "alignment_residuals", "is_aligned", "OCTAHEDRAL",
]


@functools.lru_cache(maxsize=None)
def _canonical():
    c = sh.quartic_coefficients(lambda p: (p**4).sum(axis=1))
    c[np.abs(c) < 1e-12] = 0.0  # quadrature round-off on coefficients that vanish by symmetry
    band4 = c[sh.ODECO_SLICES[4]]
    scale = np.linalg.norm(band4)
    q0 = band4 / scale
    # speed of t -> rho(exp(t K)) q0 for unit K; isotropic by cube symmetry (checked in tests)
    speed = np.linalg.norm(sh.generators(4)[0] @ q0)
    return q0, 1.0 / speed, scale, c[0]


def canonical_frame():
    """q0: the normalized band-4 part of x^4 + y^4 + z^4, shape (9,)."""
    return _canonical()[0].copy()


Q0 = canonical_frame()
#: alpha such that R -> alpha * rho(R) q0 is a local isometry from SO(3) (Prop. 3.6); sqrt(3/20).
ALPHA = float(_canonical()[1])
#: |band-4 part| and band-0 coefficient of x^4+y^4+z^4, linking unit q to the actual polynomial.
BAND4_SCALE = float(_canonical()[2])
BAND0_COEFF = float(_canonical()[3])


def _check_coeffs(q, name="q"):
    q = as_float_array(q, name, (9,))
    return q


def coeffs_from_rotations(R):
    """Rotations (N, 3, 3) (columns = axes) -> octahedral coefficients (N, 9)."""
    R = check_rotations(R, "R")
    return sh.wigner(R, 4) @ Q0


def rotations_from_coeffs(q):
    """Octahedral coefficients (N, 9) -> one representative rotation (N, 3, 3), det +1.

    Reads the axes off the fourth-order tensor of sum_k (r_k . x)^4, so it is exact for any point on
    the variety, however far from the identity. Points off the variety should be projected first;
    the input is normalized to unit length (q = 0 is an error).
    """
    q = _check_coeffs(q)
    single = q.ndim == 1
    q = np.atleast_2d(q).reshape(-1, 9)
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms < 1e-12):
        raise ValueError("cannot recover a rotation from a zero coefficient vector")
    c = np.zeros((len(q), 15))
    c[:, 0] = BAND0_COEFF
    c[:, 6:] = q / norms[:, None] * BAND4_SCALE
    R, _ = decompose_odeco(c)
    return R[0] if single else R


# Closed-form exponential (eqs. 8-9). For A = theta * Ahat with Ahat skew and spectrum {i m},
# |m| <= 4, expm(A) = sum_m cos(m theta) P_m + sin(m theta)/m Ahat P_m with spectral projectors
# P_m = prod_{j != m} (Ahat^2 + j^2) / (j^2 - m^2), polynomials in Ahat^2.
@functools.lru_cache(maxsize=None)
def _projector_polynomials():
    ms = np.arange(5)
    coeffs = np.zeros((5, 5))  # coeffs[m, k]: coefficient of (Ahat^2)^k in P_m
    for m in ms:
        poly = np.array([1.0])
        for j in ms:
            if j != m:
                poly = np.convolve(poly, np.array([j * j, 1.0])) / (j * j - m * m)  # ascending
        coeffs[m, : len(poly)] = poly
    return coeffs


def expm_generator_action(w, q, generators):
    """expm(sum_k w_k G_k) q for generators G with integer spectrum |m| <= 4 (bands <= 4).

    w (N, 3), q (N, d), generators (3, d, d) -> (N, d). Closed form; no matrix exponential.
    """
    w = np.asarray(w, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)
    A = np.einsum("nk,kij->nij", w, generators)
    out = np.empty_like(q)
    small = theta < 1e-3
    if np.any(small):  # Taylor series: theta^k 4^k / k! is negligible for k > 12
        v = q[small]
        Asm = A[small]
        acc = v.copy()
        term = v
        for k in range(1, 13):
            term = np.einsum("nij,nj->ni", Asm, term) / k
            acc = acc + term
        out[small] = acc
    big = ~small
    if np.any(big):
        th = theta[big]
        Ah = A[big] / th[:, None, None]
        powers = [q[big]]
        for _ in range(9):
            powers.append(np.einsum("nij,nj->ni", Ah, powers[-1]))
        P = _projector_polynomials()
        acc = np.zeros_like(powers[0])
        for m in range(5):
            even = sum(P[m, k] * powers[2 * k] for k in range(5))
            odd = sum(P[m, k] * powers[2 * k + 1] for k in range(5))
            c = np.cos(m * th)[:, None]
            acc += c * even
            if m > 0:
                acc += (np.sin(m * th) / m)[:, None] * odd
        out[big] = acc
    return out


def exp_map(q, w):
    """Geodesic step on the octahedral variety: q (N, 9), angular velocity w (N, 3) -> (N, 9).

    Equals rho(exp(w)) q, i.e. the frame rotated by exp_so3(w).
    """
    q = _check_coeffs(q)
    w = as_float_array(w, "w", (3,))
    return expm_generator_action(np.atleast_2d(w), np.atleast_2d(q), sh.generators(4)).reshape(q.shape)


def tangent_vectors(q):
    """Derivatives L_k q of the action at q: (N, 9) -> (N, 9, 3); columns span the tangent space."""
    q = np.asarray(q, dtype=np.float64)
    return np.einsum("kij,nj->nik", sh.generators(4), q)


def _aligned_basis():
    q0 = Q0
    i0 = 4  # m = 0
    q_z = np.zeros(9)
    q_z[i0] = q0[i0]
    b1 = q0 - q_z
    b2 = sh.generators(4)[2] @ q0 / 4.0
    return q_z, np.stack([b1, b2], axis=1)


#: frames with an axis along z are Q_Z + B_Z @ (cos 4t, sin 4t) (eq. 10-11)
Q_Z, B_Z = _aligned_basis()


def aligned_coeffs(normals, angles):
    """Frames with one axis along ``normals`` (N, 3), turned by ``angles`` (N,) about it (eq. 12).

    Returns rho(r_n) (Q_Z + B_Z (cos 4 a, sin 4 a)), where r_n takes e_z to n.
    """
    normals = as_float_array(normals, "normals", (3,))
    angles = np.asarray(angles, dtype=np.float64)
    s = np.stack([np.cos(4 * angles), np.sin(4 * angles)], axis=-1)
    local = Q_Z + s @ B_Z.T
    return np.einsum("nij,nj->ni", sh.wigner(rotations_z_to(normals), 4), local)


def _aligned_local(q, normals, frames=None):
    """rho(r_n)^T q and its in-plane coordinates s with local ~ Q_Z + B_Z s (frames = rho(r_n))."""
    if frames is None:
        frames = sh.wigner(rotations_z_to(normals), 4)
    local = np.einsum("nji,nj->ni", frames, q)
    return local, local @ B_Z / np.sum(B_Z**2, axis=0)


def aligned_angles(q, normals):
    """Inverse of :func:`aligned_coeffs` for aligned q: the angle in [0, pi/2)."""
    _, s = _aligned_local(q, normals)
    return np.mod(np.arctan2(s[:, 1], s[:, 0]) / 4.0, np.pi / 2)


def alignment_residuals(q, normals, frames=None):
    """Distance of each frame q (N, 9) from the frames with an axis along ``normals`` (N, 3).

    ``frames`` optionally gives the precomputed rho(r_n) (N, 9, 9), r_n = rotations_z_to(normals).
    """
    local, s = _aligned_local(q, normals, frames)
    s_norm = np.linalg.norm(s, axis=1, keepdims=True)
    s_unit = s / np.where(s_norm > 0, s_norm, 1.0)
    return np.linalg.norm(local - (Q_Z + s_unit @ B_Z.T), axis=1)


def is_aligned(q, normals, *, tol=1e-8):
    """Whether each frame q (N, 9) has an axis equal to the unit normal (N, 3) (residual <= tol)."""
    return alignment_residuals(q, normals) <= tol


class OctahedralVariety(Variety):
    """Octahedral frames: rho(R) Q0 for rotations R, in band-4 coefficients (d = 9)."""

    name = "octahedral"
    dim = 9
    reduced_dim = 2
    has_weights = False
    supports_ray_baseline = True
    is_cone = False
    coefficient_slice = sh.ODECO_SLICES[4]
    seed_count = 240
    #: calibrated against an exhaustive seed search on Gaussian targets, with room to spare
    seed_margin = 0.08
    aligned_projection_methods = ("fast",)

    canonical = Q0
    aligned_offset = Q_Z
    aligned_basis = B_Z

    def wigner(self, rotations):
        return sh.wigner(rotations, 4)

    def frames(self, q):
        rotations = rotations_from_coeffs(q)
        return rotations, np.ones(rotations.shape[:-1])

    def coeffs_from_frames(self, rotations, weights=None):
        return coeffs_from_rotations(rotations)

    def aligned_coeffs(self, normals, angles):
        return aligned_coeffs(normals, angles)

    def alignment_residuals(self, q, normals, *, normal_wigner=None):
        return alignment_residuals(q, normals, frames=normal_wigner)

    def exp_map(self, q, w):
        return exp_map(q, w)

    @property
    def generators(self):
        return sh.generators(4)

    def sample(self, count, rng):
        return coeffs_from_rotations(random_rotations(count, rng))

    def derive_quadrics(self, rng):
        points = self.sample(400, rng)
        return {"octahedral": null_space_quadrics(np.column_stack([np.ones(len(points)), points]))}

    @property
    def quadrics(self):
        return cached_family("octahedral", self.derive_quadrics)


OCTAHEDRAL = OctahedralVariety()
