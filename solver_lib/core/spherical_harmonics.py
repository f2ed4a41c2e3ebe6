"""Real spherical harmonics of bands 0, 2 and 4 and the rotation action on them.

Conventions
-----------
* Basis functions are orthonormal in L2 on the unit sphere and ordered m = -l..l.
  Each is written as a homogeneous harmonic polynomial of degree l in (x, y, z), so the
  same formulas also evaluate at points off the sphere (used to recover quartic tensors).
* Band-4 coefficient vectors have shape (..., 9). "Odeco" vectors have shape (..., 15) and stack
  [band 0 (1), band 2 (5), band 4 (9)].
* ``wigner(R, l)`` is the matrix rho(R) with (rho(R) q) the coefficients of x -> f_q(R^T x),
  i.e. the function rotated by R. It is a homomorphism: rho(R1 R2) = rho(R1) rho(R2).
* ``generators(l)`` are L_k = d/dt rho(exp(t hat(e_k))) at t = 0, skew-symmetric, with
  [L_x, L_y] = L_z. They are computed from the basis by exact (complex-step) differentiation.
"""

import functools

import numpy as np

from .validation import as_float_array

__all__ = [
    "BAND_SIZES", "ODECO_SLICES", "basis", "evaluate", "wigner", "wigner_odeco", "generators",
    "generators_odeco", "sphere_quadrature", "fibonacci_sphere", "quartic_coefficients",
]

BAND_SIZES = {0: 1, 2: 5, 4: 9}
ODECO_SLICES = {0: slice(0, 1), 2: slice(1, 6), 4: slice(6, 15)}


def _band0(x, y, z):
    return (0.5 / np.sqrt(np.pi)) * np.ones_like(x)[..., None]


def _band2(x, y, z):
    r2 = x * x + y * y + z * z
    c = 0.5 * np.sqrt(15.0 / np.pi)
    return np.stack([
        c * x * y,
        c * y * z,
        0.25 * np.sqrt(5.0 / np.pi) * (3 * z * z - r2),
        c * x * z,
        0.5 * c * (x * x - y * y),
    ], axis=-1)


def _band4(x, y, z):
    r2 = x * x + y * y + z * z
    x2, y2, z2 = x * x, y * y, z * z
    return np.stack([
        0.75 * np.sqrt(35.0 / np.pi) * x * y * (x2 - y2),
        0.75 * np.sqrt(35.0 / (2 * np.pi)) * (3 * x2 - y2) * y * z,
        0.75 * np.sqrt(5.0 / np.pi) * x * y * (7 * z2 - r2),
        0.75 * np.sqrt(5.0 / (2 * np.pi)) * y * z * (7 * z2 - 3 * r2),
        (3.0 / 16.0) * np.sqrt(1.0 / np.pi) * (35 * z2 * z2 - 30 * z2 * r2 + 3 * r2 * r2),
        0.75 * np.sqrt(5.0 / (2 * np.pi)) * x * z * (7 * z2 - 3 * r2),
        0.375 * np.sqrt(5.0 / np.pi) * (x2 - y2) * (7 * z2 - r2),
        0.75 * np.sqrt(35.0 / (2 * np.pi)) * (x2 - 3 * y2) * x * z,
        (3.0 / 16.0) * np.sqrt(35.0 / np.pi) * (x2 * (x2 - 3 * y2) - y2 * (3 * x2 - y2)),
    ], axis=-1)


_BANDS = {0: _band0, 2: _band2, 4: _band4}


def basis(points, bands=(4,), *, homogeneous=False):
    """Basis functions at ``points`` (..., 3) -> (..., sum of band sizes).

    With ``homogeneous=True`` every band is extended to a homogeneous quartic (band l multiplied
    by |x|^(4-l)); this is the polynomial whose restriction to the sphere has the given coefficients.
    Complex input is allowed (used for complex-step derivatives).
    """
    points = np.asarray(points)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    parts = []
    for l in bands:
        values = _BANDS[l](x, y, z)
        if homogeneous and l < 4:
            values = values * ((x * x + y * y + z * z) ** ((4 - l) // 2))[..., None]
        parts.append(values)
    return np.concatenate(parts, axis=-1)


def _bands_for(size):
    if size == 9:
        return (4,)
    if size == 15:
        return (0, 2, 4)
    if size == 5:
        return (2,)
    raise ValueError(f"coefficient vectors must have 9 (band 4) or 15 (bands 0, 2, 4) entries, got {size}")


def evaluate(coeffs, directions):
    """Evaluate coefficient vectors as functions on the sphere.

    Parameters
    ----------
    coeffs : (..., 9) or (..., 15) array
    directions : (P, 3) array of directions (normalized here).

    Returns
    -------
    (..., P) array of function values.
    """
    coeffs = np.asarray(coeffs, dtype=np.float64)
    bands = _bands_for(coeffs.shape[-1])
    directions = as_float_array(directions, "directions", (3,))
    norms = np.linalg.norm(directions, axis=-1, keepdims=True)
    if np.any(norms == 0):
        raise ValueError("directions must be non-zero vectors")
    Y = basis(directions / norms, bands)
    return np.einsum("...k,pk->...p", coeffs, Y)


@functools.lru_cache(maxsize=None)
def fibonacci_sphere(count=64):
    """``count`` well-spread unit vectors (count, 3) on the sphere (Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


@functools.lru_cache(maxsize=None)
def sphere_quadrature(degree=8):
    """Product Gauss-Legendre x trapezoid rule exact for polynomials up to ``degree`` on S^2.

    Returns (points (P, 3), weights (P,)) with weights summing to 4 pi.
    """
    n_theta = degree // 2 + 1
    n_phi = degree + 1
    t, wt = np.polynomial.legendre.leggauss(n_theta)
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    z = np.repeat(t, n_phi)
    r = np.sqrt(1 - z * z)
    ph = np.tile(phi, n_theta)
    pts = np.stack([r * np.cos(ph), r * np.sin(ph), z], axis=1)
    w = np.repeat(wt, n_phi) * (2 * np.pi / n_phi)
    return pts, w


def quartic_coefficients(func, bands=(0, 2, 4)):
    """SH coefficients of a function given as a callable on (P, 3) points, by exact quadrature.

    Exact for polynomials of degree <= 4 (the quadrature integrates degree 8).
    """
    pts, w = sphere_quadrature(8)
    return (w * func(pts)) @ basis(pts, bands)


@functools.lru_cache(maxsize=None)
def _sampling_pinv(bands):
    # rho(R) = pinv(B) A with B[p] = Y(x_p), A[p] = Y(R^T x_p); exact because rotation preserves bands.
    pts = fibonacci_sphere(24)  # well-conditioned for 9 functions (checked in tests to 1e-13)
    B = basis(pts, bands)
    return pts, np.linalg.pinv(B)


def _wigner_bands(R, bands):
    pts, pinv = _sampling_pinv(bands)
    rotated = pts @ R  # row p is R^T x_p, batched over the leading axes of R
    A = basis(rotated, bands)  # (..., P, d)
    # one BLAS product over the whole batch instead of many small matmuls
    return np.moveaxis(np.tensordot(pinv, A, axes=([1], [-2])), 0, -2)


def wigner(R, band=4):
    """Rotation matrices rho(R) of one band: R (..., 3, 3) -> (..., 2l+1, 2l+1), orthogonal."""
    if band not in (2, 4):
        raise ValueError(f"band must be 2 or 4, got {band!r}")
    R = as_float_array(R, "R", (3, 3))
    return _wigner_bands(R, (band,))


def wigner_odeco(R):
    """Block-diagonal rho(R) on [band0, band2, band4] coefficients: (..., 3, 3) -> (..., 15, 15)."""
    R = as_float_array(R, "R", (3, 3))
    out = np.zeros(R.shape[:-2] + (15, 15))
    out[..., 0, 0] = 1.0
    out[..., 1:6, 1:6] = _wigner_bands(R, (2,))
    out[..., 6:15, 6:15] = _wigner_bands(R, (4,))
    return out


@functools.lru_cache(maxsize=None)
def _generators(band):
    pts, pinv = _sampling_pinv((band,))
    h = 1e-30
    gens = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        # d/dt Y(exp(-t hat(e)) x) = Y'(x) . (-e x x); complex step gives it to machine precision.
        moved = pts - 1j * h * np.cross(e, pts)
        A = basis(moved, (band,)).imag / h
        gens.append(pinv @ A)
    gens = np.array(gens)
    gens = 0.5 * (gens - np.swapaxes(gens, 1, 2))  # remove round-off; exact generators are skew
    gens.setflags(write=False)
    return gens


def generators(band=4):
    """Lie algebra generators (L_x, L_y, L_z) of band ``band`` (2 or 4): array (3, d, d)."""
    if band not in (2, 4):
        raise ValueError(f"band must be 2 or 4, got {band!r}")
    return _generators(band)


@functools.lru_cache(maxsize=None)
def _generators_odeco():
    out = np.zeros((3, 15, 15))
    out[:, 1:6, 1:6] = _generators(2)
    out[:, 6:15, 6:15] = _generators(4)
    out.setflags(write=False)
    return out


def generators_odeco():
    """Block-diagonal generators acting on 15-vectors [band0, band2, band4]: (3, 15, 15)."""
    return _generators_odeco()
