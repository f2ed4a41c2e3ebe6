"""Rotation updates R -> U(w) R of the Newton ascents, for angular velocities w.

Arrays are component-major: w (3, M), R (3, 3, M) with R[i, a] component i of axis a.
"""

import numpy as np

__all__ = ["rotate", "cayley"]


def _left_multiply(E, R):
    out = np.empty_like(R)
    for i in range(3):
        out[i] = E[i][0] * R[0] + E[i][1] * R[1] + E[i][2] * R[2]
    return out


def rotate(w, R):
    """exp(hat w) @ R for w (3, M), R (3, 3, M) (Rodrigues, with sinc so theta = 0 is exact)."""
    x, y, z = w
    t = np.sqrt(x * x + y * y + z * z) / np.pi
    A = np.sinc(t)  # sin(theta) / theta
    B = 0.5 * np.sinc(0.5 * t) ** 2  # (1 - cos(theta)) / theta^2
    Bxy, Bxz, Byz = B * x * y, B * x * z, B * y * z
    Ax, Ay, Az = A * x, A * y, A * z
    E = ((1.0 - B * (y * y + z * z), Bxy - Az, Bxz + Ay),
         (Bxy + Az, 1.0 - B * (x * x + z * z), Byz - Ax),
         (Bxz - Ay, Byz + Ax, 1.0 - B * (x * x + y * y)))
    return _left_multiply(E, R)


def cayley(w, R):
    """cay(hat w) @ R for w (3, M), R (3, 3, M): (I - W/2)^-1 (I + W/2), exactly orthogonal and
    equal to exp(hat w) up to O(|w|^3), so Newton keeps its quadratic convergence; no sin/cos."""
    x, y, z = 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]
    s = 2.0 / (1.0 + x * x + y * y + z * z)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    E = ((1.0 - s * (yy + zz), s * (xy - z), s * (xz + y)),
         (s * (xy + z), 1.0 - s * (xx + zz), s * (yz - x)),
         (s * (xz - y), s * (yz + x), 1.0 - s * (xx + yy)))
    return _left_multiply(E, R)
