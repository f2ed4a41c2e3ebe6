"""The odeco variety: quartics sum_k lam_k (r_k . x)^4 with orthonormal axes r_k (paper §3.2, §5.1).

Conventions
-----------
* Coefficients are (N, 15) vectors [band0, band2, band4] (see ``spherical_harmonics``), scaled so
  that weights lam = (1, 1, 1) give band-4 part exactly the octahedral ``rho(R) q0`` and
  band 2 zero. The variety is a cone (homogeneous in lam).
* A frame is (R, lam): R (N, 3, 3) with the axes as columns, lam (N, 3) the axis weights; the
  reported per-axis scales of a frame are lam.
* Boundary alignment (eq. 13): frames with the axis n of weight 1 are rho(r_n)(Q_Z + B_Z s),
  s in R^5 the coefficients of a binary odeco quartic in the plane normal to n.
"""

import functools

import numpy as np

from ..core import spherical_harmonics as sh
from ..core.quartic_tensor import decompose_odeco
from ..core.validation import as_float_array
from ..core.rotations import check_rotations, exp_so3, random_rotations, rotation_about_z, rotations_z_to
from .base import Variety
from .manifold import FrameManifold, generator_action
from .quadrics import cached_family, null_space_quadrics
from .octahedral import AXIS_QUARTICS, BAND4_SCALE, expm_generator_action

__all__ = [
    "AXIS_COEFFS", "coeffs_from_frames", "frames_from_coeffs", "exp_map", "tangent_vectors",
    "Q_Z", "B_Z", "aligned_coeffs", "is_aligned", "anisotropy", "OdecoManifold", "ODECO",
]


#: (15, 3): column k holds the coefficients of x_k^4 (odeco scaling)
AXIS_COEFFS = AXIS_QUARTICS


def coeffs_from_frames(R, weights=None):
    """Frames (R (N, 3, 3), weights (N, 3), default ones) -> odeco coefficients (N, 15)."""
    R = check_rotations(R, "R")
    if weights is None:
        weights = np.ones(R.shape[:-2] + (3,))
    weights = as_float_array(weights, "weights", (3,))
    if weights.shape[:-1] != R.shape[:-2]:
        raise ValueError(f"weights shape {weights.shape} does not match rotations shape {R.shape}")
    return np.einsum("...ij,...j->...i", sh.wigner_odeco(R), weights @ AXIS_COEFFS.T)


def frames_from_coeffs(q):
    """Odeco coefficients (N, 15) -> (rotations (N, 3, 3) det +1, weights (N, 3)).

    Exact on the whole variety (through the fourth-order tensor); project points off it first.
    """
    q = as_float_array(q, "q", (15,))
    single = q.ndim == 1
    c = np.atleast_2d(q).reshape(-1, 15) * BAND4_SCALE  # back to the actual polynomial
    R, lam = decompose_odeco(c)
    if single:
        return R[0], lam[0]
    return R, lam


def exp_map(q, w):
    """Rotate odeco frames q (N, 15) by exp_so3(w), w (N, 3) (closed form, as eqs. 8-9)."""
    q = as_float_array(q, "q", (15,))
    w = as_float_array(w, "w", (3,))
    return expm_generator_action(np.atleast_2d(w), np.atleast_2d(q), sh.generators_odeco()).reshape(q.shape)


def tangent_vectors(q):
    """Rotational tangent directions G_k q: (N, 15) -> (N, 15, 3)."""
    return np.einsum("kij,nj->nik", sh.generators_odeco(), np.asarray(q, dtype=np.float64))


@functools.lru_cache(maxsize=None)
def _aligned_basis():
    q_z = AXIS_COEFFS[:, 2].copy()
    # binary quartics in (x, y): the span of the odeco frames with the third axis weight 0
    rng = np.random.default_rng(5)
    samples = coeffs_from_frames(rotation_about_z(rng.uniform(0, 2 * np.pi, 40)),
                                 np.column_stack([rng.standard_normal((40, 2)), np.zeros(40)]))
    U, S, _ = np.linalg.svd(samples.T, full_matrices=False)
    B_z = U[:, :5]
    # deterministic signs so the basis is reproducible
    B_z *= np.sign(B_z[np.argmax(np.abs(B_z), axis=0), np.arange(5)])
    return q_z, B_z


#: odeco frames with axis e_z of weight 1 are Q_Z + B_Z s with s (5,) a binary odeco quartic
Q_Z, B_Z = _aligned_basis()


def aligned_coeffs(normals, angles, weights):
    """Frames with the axis ``normals`` (N, 3) of weight 1; the other two axes turned by ``angles``
    (N,) about it (from the image of e_x, e_y under r_n) with ``weights`` (N, 2)."""
    normals = as_float_array(normals, "normals", (3,))
    weights = as_float_array(weights, "weights", (2,))
    r_n = rotations_z_to(normals)
    R = r_n @ rotation_about_z(np.asarray(angles, dtype=np.float64))
    lam = np.column_stack([weights, np.ones(len(weights))])
    return coeffs_from_frames(R, lam)


def reduced_coordinates(q, normals, *, normal_wigner=None):
    """(q (N, 15), normals (N, 3)) -> (s (N, 5), residual (N,)) with q = rho(r_n)(Q_Z + B_Z s) + residual.

    ``normal_wigner`` (N, 15, 15) may pass ``rho(r_n)`` when the caller has it."""
    if normal_wigner is None:
        normal_wigner = sh.wigner_odeco(rotations_z_to(normals))
    local = np.einsum("nji,nj->ni", normal_wigner, q)
    s = (local - Q_Z) @ B_Z
    residual = np.linalg.norm(local - Q_Z - s @ B_Z.T, axis=1)
    return s, residual


def is_aligned(q, normals, *, tol=1e-8):
    """Whether each odeco frame has the axis ``normals`` with weight 1 (affine part only, eq. 13)."""
    _, residual = reduced_coordinates(q, normals)
    return residual <= tol


def anisotropy(q):
    """Norm of the band-2 part of odeco coefficients (N, 15) -> (N,): zero exactly for cubes."""
    q = as_float_array(q, "q", (15,))
    return np.linalg.norm(q[..., sh.ODECO_SLICES[2]], axis=-1)


#: the axis-aligned odeco frame with unit weights (equals the octahedral frame in band 4)
CANONICAL = coeffs_from_frames(np.eye(3)[None], np.ones((1, 3)))[0]


class OdecoManifold(FrameManifold):
    """State ``{"D": (n, 15, 3), "lam": (n, 3)}`` with q_i = D_i lam_i, D_i = rho(R_i) C the rotated
    axis quartics (C = :data:`AXIS_COEFFS`); coordinates (n, 6) = (w, delta), retracted as
    R_i -> exp(w_i) R_i, lam_i -> lam_i + delta_i (the paper's retraction). A constrained vertex keeps
    R_i e_z = n_i and lam_i[2] = 1: w along n_i, delta_i[2] = 0 (E = [n, 0, 0] (+) diag(1, 1, 0)).

    Second order: S_ww = sym(-(L_k G)^T L_l q) as for octahedral frames, S_{w_k, delta_j} =
    <G, L_k D_ij>, S_{delta, delta} = 0 (q is linear in lam)."""

    width = 6

    def constrained_basis(self, normals):
        E = np.zeros((len(normals), 6, 6))
        E[:, :3, 0] = normals
        E[:, 3, 3] = E[:, 4, 4] = 1.0
        return E

    def initial_state(self, q):
        p = self.problem
        q = np.asarray(q, dtype=np.float64)
        R = np.empty((p.n_vertices, 3, 3))
        lam = np.empty((p.n_vertices, 3))
        if p.n_free:
            R[p.free_indices], lam[p.free_indices] = frames_from_coeffs(q[p.free_indices])
        if p.n_constrained:
            # frame in the normal's local coordinates; put the axis nearest e_z last, weight 1
            local = np.einsum("bji,bj->bi", p.normal_wigner, q[p.constrained_indices])
            Rl, laml = frames_from_coeffs(local)
            kz = np.argmax(np.abs(Rl[:, 2, :]), axis=1)
            others = np.sort(np.where(np.arange(3)[None, :] == kz[:, None], 3, np.arange(3)[None, :]), axis=1)[:, :2]
            u = np.take_along_axis(Rl, others[:, None, :1].repeat(3, axis=1), axis=2)[:, :, 0]
            angle = np.arctan2(u[:, 1], u[:, 0])
            R[p.constrained_indices] = p.normal_rotations @ rotation_about_z(angle)
            lam[p.constrained_indices] = np.column_stack([np.take_along_axis(laml, others, axis=1),
                                                          np.ones(p.n_constrained)])
        D = np.einsum("nij,jk->nik", sh.wigner_odeco(R), AXIS_COEFFS)
        return {"D": D, "lam": lam}

    def coeffs(self, state):
        return np.einsum("nik,nk->ni", state["D"], state["lam"])

    def full_tangent_data(self, state):
        rot = generator_action(sh.generators_odeco(), self.coeffs(state))
        return np.concatenate([rot, state["D"]], axis=2)  # (n, 15, 6)

    def full_second_order(self, state, T, G):
        S = np.zeros((T.shape[0], 6, 6))
        LG_t = -np.swapaxes(generator_action(sh.generators_odeco(), G), 1, 2)  # rows -(L_k G)^T
        Sww = LG_t @ T[:, :, :3]
        S[:, :3, :3] = 0.5 * (Sww + np.swapaxes(Sww, 1, 2))
        Swd = LG_t @ state["D"]
        S[:, :3, 3:] = Swd
        S[:, 3:, :3] = np.swapaxes(Swd, 1, 2)
        return S

    def full_retract(self, state, v):
        # expm(sum_k w_k G_k) = rho(exp(w)) (checked in the tests); one (15, 15) Wigner matrix per
        # vertex moves its three axis columns at once, cheaper than the closed-form action on each.
        D_new = np.matmul(sh.wigner_odeco(exp_so3(v[:, :3])), state["D"])
        return {"D": D_new, "lam": state["lam"] + v[:, 3:]}


class OdecoVariety(Variety):
    """Odeco frames: three orthogonal axes with weights, in band-2 and band-4 coefficients
    (d = 15). The aligned set at a normal is affine (eq. 13): the normal's axis has weight 1."""

    name = "odeco"
    dim = 15
    reduced_dim = 5
    has_weights = True
    supports_ray_baseline = False
    is_cone = True
    coefficient_slice = slice(0, 15)
    seed_count = 480
    #: calibrated against an exhaustive seed search on Gaussian targets, with room to spare
    seed_margin = 0.025
    aligned_projection_methods = ("fast", "sdp")

    canonical = CANONICAL
    aligned_offset = Q_Z
    aligned_basis = B_Z
    axis_coeffs = AXIS_COEFFS

    def wigner(self, rotations):
        return sh.wigner_odeco(rotations)

    def manifold(self, problem):
        return OdecoManifold(problem)

    def frames(self, q):
        return frames_from_coeffs(q)

    def coeffs_from_frames(self, rotations, weights=None):
        return coeffs_from_frames(rotations, weights)

    def aligned_coeffs(self, normals, angles):
        return aligned_coeffs(normals, angles, np.ones((len(np.atleast_1d(angles)), 2)))

    def alignment_residuals(self, q, normals, *, normal_wigner=None):
        return reduced_coordinates(q, normals, normal_wigner=normal_wigner)[1]

    def exp_map(self, q, w):
        return exp_map(q, w)

    @property
    def generators(self):
        return sh.generators_odeco()

    def sample(self, count, rng):
        return coeffs_from_frames(random_rotations(count, rng), rng.standard_normal((count, 3)))

    def derive_quadrics(self, rng):
        full = null_space_quadrics(self.sample(600, rng))
        # aligned frames with in-plane weights of any sign: binary odeco quartics s
        lam = np.column_stack([rng.standard_normal((200, 2)), np.ones(200)])
        q = coeffs_from_frames(rotation_about_z(rng.uniform(0, 2 * np.pi, 200)), lam)
        return {"odeco": full, "odeco_aligned": null_space_quadrics((q - Q_Z) @ B_Z)}

    @property
    def quadrics(self):
        return cached_family("odeco", self.derive_quadrics)

    @property
    def aligned_quadrics(self):
        return cached_family("odeco_aligned", self.derive_quadrics)


ODECO = OdecoVariety()
