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
from ..core.rotations import check_rotations, exp_so3, random_rotations, rotations_z_to
from .quadrics import cached_family, null_space_quadrics
from .base import Variety
from .manifold import FrameManifold, generator_action

__all__ = [
    "Q0", "ALPHA", "canonical_frame", "coeffs_from_rotations", "rotations_from_coeffs",
    "coeffs_from_axes", "exp_map", "expm_generator_action", "tangent_vectors", "Q_Z", "B_Z", "aligned_coeffs",
    "aligned_angles", "alignment_residuals", "is_aligned", "AXIS_COEFFS", "AXIS_QUARTICS", "OctahedralManifold", "OCTAHEDRAL",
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


def _axis_quartics():
    cols = []
    for k in range(3):
        c = sh.quartic_coefficients(lambda p, k=k: p[:, k] ** 4)
        c[np.abs(c) < 1e-12] = 0.0
        cols.append(c / BAND4_SCALE)
    out = np.stack(cols, axis=1)
    out.setflags(write=False)
    return out


#: (15, 3): column k holds the [band 0, 2, 4] coefficients of x_k^4 / BAND4_SCALE, the axis
#: quartics of a frame (odeco's ``AXIS_COEFFS``)
AXIS_QUARTICS = _axis_quartics()
#: (9, 3): their band-4 part; the columns sum to Q0
AXIS_COEFFS = AXIS_QUARTICS[sh.ODECO_SLICES[4]]


def _check_coeffs(q, name="q"):
    q = as_float_array(q, name, (9,))
    return q


def coeffs_from_rotations(R):
    """Rotations (N, 3, 3) (columns = axes) -> octahedral coefficients (N, 9): ``rho(R) Q0``,
    summed from the axes' harmonics (:func:`coeffs_from_axes`, 40x faster than forming the
    Wigner matrices; :func:`_coeffs_from_rotations_reference` is the Wigner formula)."""
    return coeffs_from_axes(check_rotations(R, "R"))


def _coeffs_from_rotations_reference(R):
    """``rho(R) Q0`` by the band-4 Wigner matrices (the reference of :func:`coeffs_from_rotations`)."""
    return sh.wigner(check_rotations(R, "R"), 4) @ Q0


@functools.lru_cache(maxsize=None)
def _axis_weight():
    """c with rho(R) q0 = c sum_k Y4(r_k) over the axes r_k (Funk-Hecke), fitted at R = I."""
    s = sh.basis(np.eye(3), (4,)).sum(axis=0)
    return float(Q0 @ s / (s @ s))


#: the 15 quartic monomials x^a y^b z^c as products of two of the quadratic ones (xx, yy, zz, xy, xz, yz)
_QUARTIC_AS_QUADRATICS = ((0, 0), (0, 3), (0, 4), (0, 1), (0, 5), (0, 2), (1, 3), (1, 4), (2, 3), (2, 4),
                          (1, 1), (1, 5), (1, 2), (2, 5), (2, 2))


@functools.lru_cache(maxsize=None)
def _monomial_frame_matrix():
    """(15, 9) A with c * Y4(r) = m(r) @ A for unit r (m: the quartic monomials of
    ``_QUARTIC_AS_QUADRATICS``, c = ``_axis_weight``); fitted exactly (a degree-4 identity) on
    random unit points."""
    pts = np.random.default_rng(5).standard_normal((80, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    x, y, z = pts.T
    quad = (x * x, y * y, z * z, x * y, x * z, y * z)
    mono = np.stack([quad[i] * quad[j] for i, j in _QUARTIC_AS_QUADRATICS], axis=1)
    A = np.linalg.lstsq(mono, sh.basis(pts, (4,)) * _axis_weight(), rcond=None)[0]
    A.setflags(write=False)
    return A


def coeffs_from_axes(R):
    """:func:`coeffs_from_rotations` without validation, from the band-4 harmonics of the three
    axes (no Wigner matrix): R (N, 3, 3) -> (N, 9).

    The harmonics are quartics, so their sum over the axes is the axes' summed quartic monomials
    times a fixed (15, 9) matrix: 15 fused products over the axes and one small GEMM, several times
    faster than evaluating the harmonics axis by axis (:func:`_coeffs_from_axes_reference`)."""
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    # component-major (9, N): rows 3 i + a hold component i of axis a for every frame
    C = np.ascontiguousarray(np.moveaxis(R.reshape(-1, 3, 3), 0, -1).reshape(9, -1))
    x, y, z = C[0:3], C[3:6], C[6:9]
    quad = (x * x, y * y, z * z, x * y, x * z, y * z)
    mono = np.empty((15, C.shape[1]))
    for j, (a, b) in enumerate(_QUARTIC_AS_QUADRATICS):
        t = quad[a] * quad[b]
        np.add(t[0], t[1], out=mono[j])
        mono[j] += t[2]
    return (mono.T @ _monomial_frame_matrix()).reshape(shape + (9,))


def _coeffs_from_axes_reference(R):
    """:func:`coeffs_from_axes` by evaluating the band-4 harmonics of each axis (the reference)."""
    return sh.basis(np.swapaxes(R, -1, -2), (4,)).sum(axis=-2) * _axis_weight()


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


def _taylor_order(theta_max, spectral_radius=4.0):
    """Terms K of the Taylor series of expm(A) with |A| <= spectral_radius * theta_max whose
    remainder (r theta)^(K+1) / (K+1)! is below 1e-17 (at most 12, enough for theta < 1e-3)."""
    x = spectral_radius * float(theta_max)
    order, term = 1, x * x / 2.0
    while term > 1e-17 and order < 12:
        order += 1
        term *= x / (order + 1)
    return order


def expm_generator_action(w, q, generators):
    """expm(sum_k w_k G_k) q for generators G with integer spectrum |m| <= 4 (bands <= 4).

    w (N, 3), q (N, d), generators (3, d, d) -> (N, d). Closed form; no matrix exponential.

    With theta = |w| and A = Ahat theta, expm(A) q = sum_j c_j(theta) Ahat^j q (j <= 9) with
    c_2k = sum_m P[m, k] cos(m theta), c_2k+1 = sum_m P[m, k] sin(m theta) / m, evaluated by
    Horner's rule; small theta (< 1e-3) uses the Taylor series, cut where its remainder is below
    rounding. The work is component-major: Ahat v = sum_k u_k (G_k v) for all frames at once is
    one (3d x d) @ (d x N) product, no per-frame matrix. :func:`_expm_generator_action_reference`
    is the term-by-term formula this is tested against.
    """
    w = np.asarray(w, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    d = q.shape[1]
    stacked = generators.reshape(3 * d, d)  # rows (k, i)
    theta = np.sqrt(np.einsum("nk,nk->n", w, w))
    out = np.empty((d, len(q)))

    def act(v, u):  # (sum_k u_k G_k) v for v (d, M), u (3, M)
        x = (stacked @ v).reshape(3, d, -1)
        return x[0] * u[0] + x[1] * u[1] + x[2] * u[2]

    small = theta < 1e-3
    big = np.flatnonzero(~small)
    if len(big):
        th = theta[big]
        v = q[big].T
        u = w[big].T / th
        m = np.arange(5)
        c_even = (np.cos(np.outer(m, th)).T @ _projector_polynomials()).T  # (5, M): c_0, c_2, ..
        c_odd = ((np.sin(np.outer(m[1:], th)) / m[1:, None]).T @ _projector_polynomials()[1:]).T
        acc = c_odd[4] * v
        for k in range(4, -1, -1):
            acc = act(acc, u) + c_even[k] * v
            if k:
                acc = act(acc, u) + c_odd[k - 1] * v
        out[:, big] = acc
    small = np.flatnonzero(small)
    if len(small):
        v = q[small].T
        u = w[small].T
        acc = v
        for k in range(_taylor_order(theta[small].max()), 0, -1):
            acc = v + act(acc, u) / k
        out[:, small] = acc
    return out.T.copy()


def _expm_generator_action_reference(w, q, generators):
    """The closed form term by term (powers of Ahat per frame; Taylor to 12 terms for theta < 1e-3):
    the slow reference of :func:`expm_generator_action`."""
    w = np.asarray(w, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)
    A = np.einsum("nk,kij->nij", w, generators)
    out = np.empty_like(q)
    small = theta < 1e-3
    if np.any(small):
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
            acc += np.cos(m * th)[:, None] * even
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


class OctahedralManifold(FrameManifold):
    """State ``{"q": (n, 9), "R": (n, 3, 3)}`` with q = rho(R) q0; coordinates (n, 3) angular
    velocities w, retracted as R -> exp(w) R, i.e. q -> rho(exp(w)) q (:func:`exp_map`), with q
    read off the new axes (:func:`coeffs_from_axes`, cheaper than the exponential's action); a
    constrained vertex turns only about its normal n (E = [n, 0, 0])."""

    width = 3

    def constrained_basis(self, normals):
        E = np.zeros((len(normals), 3, 3))
        E[:, :, 0] = normals
        return E

    def initial_state(self, q):
        q = np.array(q, dtype=np.float64)
        return {"q": q, "R": rotations_from_coeffs(q)}

    def coeffs(self, state):
        return state["q"]

    def full_tangent_data(self, state):
        """T[:, :, k] = L_k q."""
        return generator_action(sh.generators(4), state["q"])

    def full_second_order(self, state, T, G):
        """S_kl = 0.5 <G, (L_k L_l + L_l L_k) q>; L_k skew gives <G, L_k L_l q> = -<L_k G, L_l q>."""
        S = -np.swapaxes(generator_action(sh.generators(4), G), 1, 2) @ T
        return 0.5 * (S + np.swapaxes(S, 1, 2))

    def full_retract(self, state, v):
        R = exp_so3(v) @ state["R"]
        return {"q": coeffs_from_axes(R), "R": R}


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
    axis_coeffs = AXIS_COEFFS

    def wigner(self, rotations):
        return sh.wigner(rotations, 4)

    def manifold(self, problem):
        return OctahedralManifold(problem)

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
