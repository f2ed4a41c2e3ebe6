"""Batched 3D rotations: exponential/log maps, quaternions, the cube group, random rotations.

Conventions: rotations are arrays of shape (N, 3, 3) acting on column vectors; for a frame,
the columns are the frame axes. Angular velocities are (N, 3) vectors ``w`` with
``exp(w) = expm(hat(w))`` and ``hat(w) @ x = w x x`` (cross product).
Quaternions are (N, 4) in (w, x, y, z) order with non-negative w.
"""

import numpy as np

from .validation import as_float_array

__all__ = [
    "hat", "exp_so3", "log_so3", "check_rotations", "random_rotations", "cube_group",
    "rotations_from_quaternions", "quaternions_from_rotations", "rotations_z_to",
    "rotation_about_z", "project_to_so3",
]


def hat(w):
    """Skew matrices (..., 3, 3) of angular velocities w (..., 3): hat(w) @ x = cross(w, x)."""
    w = np.asarray(w, dtype=np.float64)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def exp_so3(w):
    """Rodrigues' formula: (..., 3) angular velocities -> (..., 3, 3) rotations."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def log_so3(R):
    """Inverse of :func:`exp_so3` with angles in [0, pi]: (..., 3, 3) -> (..., 3)."""
    R = np.asarray(R, dtype=np.float64)
    cos_t = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos_t)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin_t = np.sin(theta)
    small = theta < 1e-6
    scale = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin_t)))
    w = v * scale[..., None]
    # Near pi the antisymmetric part vanishes; read the axis off the symmetric part instead.
    near_pi = theta > np.pi - 1e-3
    if np.any(near_pi):
        Rs = R[near_pi]
        B = (Rs + np.swapaxes(Rs, -1, -2)) / 2.0 - np.eye(3) * cos_t[near_pi][..., None, None]
        col = np.argmax(np.linalg.norm(B, axis=-2), axis=-1)
        axis = np.take_along_axis(B, col[:, None, None].repeat(3, 1), axis=-1)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.sign(np.einsum("ni,ni->n", axis, v[near_pi]))
        sign[sign == 0] = 1.0
        w[near_pi] = axis * (sign * theta[near_pi])[:, None]
    return w


def check_rotations(R, name="rotations", *, tol=1e-6):
    """Validate an (N, 3, 3) or (3, 3) array of rotation matrices and return it as float64."""
    R = as_float_array(R, name, (3, 3))
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(R)
    bad = (err > tol) | (det < 0)
    if np.any(bad):
        raise ValueError(
            f"{name} must be rotation matrices (orthonormal, det +1); "
            f"{int(np.count_nonzero(bad))} are not (max |R^T R - I| = {float(err.max()):.2e}, min det = {float(det.min()):.3f})"
        )
    return R


def project_to_so3(A):
    """Nearest rotation (polar factor with det +1) of each (..., 3, 3) matrix."""
    U, _, Vt = np.linalg.svd(A)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def random_rotations(n, rng=None):
    """n rotations uniformly distributed (Haar) on SO(3), via random unit quaternions."""
    rng = np.random.default_rng(rng)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return rotations_from_quaternions(q)


def rotations_from_quaternions(q):
    """(..., 4) quaternions (w, x, y, z), any norm > 0 -> (..., 3, 3) rotations."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quaternions_from_rotations(R):
    """(..., 3, 3) rotations -> (..., 4) unit quaternions (w, x, y, z) with w >= 0.

    Uses the largest-diagonal branch per matrix (Shepperd), so it is stable for every rotation.
    """
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], 1)
    k = np.argmax(diag, axis=1)
    q = np.empty((R.shape[0], 4))
    # Four candidate formulas, one per largest entry; pick per row.
    c = np.empty((4, R.shape[0], 4))
    s0 = np.sqrt(np.maximum(1 + tr, 1e-300)) * 2
    c[0] = np.stack([s0 / 4, (R[:, 2, 1] - R[:, 1, 2]) / s0, (R[:, 0, 2] - R[:, 2, 0]) / s0, (R[:, 1, 0] - R[:, 0, 1]) / s0], 1)
    s1 = np.sqrt(np.maximum(1 + R[:, 0, 0] - R[:, 1, 1] - R[:, 2, 2], 1e-300)) * 2
    c[1] = np.stack([(R[:, 2, 1] - R[:, 1, 2]) / s1, s1 / 4, (R[:, 0, 1] + R[:, 1, 0]) / s1, (R[:, 0, 2] + R[:, 2, 0]) / s1], 1)
    s2 = np.sqrt(np.maximum(1 + R[:, 1, 1] - R[:, 0, 0] - R[:, 2, 2], 1e-300)) * 2
    c[2] = np.stack([(R[:, 0, 2] - R[:, 2, 0]) / s2, (R[:, 0, 1] + R[:, 1, 0]) / s2, s2 / 4, (R[:, 1, 2] + R[:, 2, 1]) / s2], 1)
    s3 = np.sqrt(np.maximum(1 + R[:, 2, 2] - R[:, 0, 0] - R[:, 1, 1], 1e-300)) * 2
    c[3] = np.stack([(R[:, 1, 0] - R[:, 0, 1]) / s3, (R[:, 0, 2] + R[:, 2, 0]) / s3, (R[:, 1, 2] + R[:, 2, 1]) / s3, s3 / 4], 1)
    q = c[k, np.arange(R.shape[0])]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(shape + (4,))


def cube_group():
    """The 24 rotations of the octahedral group O (signed permutation matrices with det +1), (24, 3, 3).

    The identity is element 0.
    """
    import itertools

    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                mats.append(M)
    mats.sort(key=lambda M: -np.trace(M))  # identity first
    return np.array(mats)


def rotation_about_z(angle):
    """(N,) angles -> (N, 3, 3) rotations about the z axis."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    R[..., 2, 2] = 1.0
    return R


#: below 1 + c = NEAR_ANTIPODE, rotations_z_to switches to the formula that stays orthonormal at -z
NEAR_ANTIPODE = 1e-4


def rotations_z_to(n):
    """Rotations r_n with r_n @ e_z = n for unit vectors n (..., 3): the minimal rotation.

    For n = -e_z (where the minimal rotation is not unique) the rotation by pi about x is used.
    """
    n = np.asarray(n, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, n)
    c = n[..., 2]
    K = hat(v)
    # K^2 / (1 + c) loses eps / (1 + c) near -z; there (1 - c) / |v|^2, equal in exact arithmetic,
    # keeps R orthonormal because K^2 / |v|^2 is formed from v itself.
    v2 = np.sum(v * v, axis=-1)
    near_antipode = c < -1 + NEAR_ANTIPODE
    denom = np.where(near_antipode, np.where(v2 > 0, v2, 1.0) / np.where(near_antipode, 1.0 - c, 1.0), 1.0 + c)
    R = np.eye(3) + K + (K @ K) / denom[..., None, None]
    flip = v2 == 0.0
    flip &= c < 0
    if np.any(flip):
        R[flip] = np.diag([1.0, -1.0, -1.0])
    return R
