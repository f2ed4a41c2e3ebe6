"""Fast projection onto the boundary-aligned frames (paper eqs. 12-13).

A frame aligned with the unit normal n is ``rho(r_n) (Q_Z + B_Z s)`` (r_n takes e_z to n). In the
normal's local frame the problem is the nearest aligned point to ``local = rho(r_n)^T y``:

* without weights (octahedral) the aligned frames are the circle s = (cos 4a, sin 4a), whose
  nearest point is the normalized in-plane part (closed form, eq. 12);
* with weights (odeco) they are the binary odeco quartics s: a 1-D search over the in-plane angle
  a in [0, pi/2) with the two in-plane weights in closed form (2x2 least squares with a constant
  Gram matrix), then safeguarded 1-D Newton from the two best grid points.
"""

import functools

import numpy as np

from ..core import spherical_harmonics as sh
from ..core.rotations import rotations_z_to
from .objective import AXIS_WEIGHTS

__all__ = ["project_aligned_fast", "reduced_targets", "project_reduced", "polish_reduced"]


def _local_frames(variety, normals, frames):
    return variety.wigner(rotations_z_to(normals)) if frames is None else frames


def project_aligned_fast(variety, y, normals, *, frames=None):
    """Nearest frame aligned with the unit ``normals`` (N, 3) to each y (N, d) -> (N, d).

    frames: optional precomputed rho(r_n) = ``variety.wigner(rotations_z_to(normals))`` (N, d, d)
    (normals are then not used), for callers projecting the same vertices repeatedly.
    """
    rho = _local_frames(variety, normals, frames)
    local = np.einsum("nji,nj->ni", rho, y)  # rho(r_n)^T y
    Q_Z, B_Z = variety.aligned_offset, variety.aligned_basis
    if not variety.has_weights:
        s = local @ B_Z
        norm = np.linalg.norm(s, axis=1)
        small = norm <= 1e-300  # no in-plane part: every aligned frame is equally near
        s = np.where(small[:, None], np.array([1.0, 0.0]), s / np.where(small, 1.0, norm)[:, None])
    else:
        t = (local - Q_Z) @ B_Z  # B_Z orthonormal: |Q_Z + B_Z s - local|^2 = |s - t|^2 + const
        s = project_reduced(variety, t)[0]
    return np.einsum("nij,nj->ni", rho, Q_Z + s @ B_Z.T)


def reduced_targets(variety, y, normals):
    """(rho(r_n) (N, d, d), reduced targets t (N, r)) with |Q_Z + B_Z s - rho^T y|^2 = |s - t|^2 +
    const, for a variety whose aligned basis is orthonormal (odeco)."""
    rho = _local_frames(variety, normals, None)
    local = np.einsum("nji,nj->ni", rho, y)
    return rho, (local - variety.aligned_offset) @ variety.aligned_basis


@functools.lru_cache(maxsize=None)
def _binary_fourier(variety):
    """In-plane axis (cos a, sin a, 0) -> reduced coordinates d(a) = B_Z^T c(r(a)).

    d(a) is a trigonometric polynomial of degree 4 in a: returns its Fourier vectors
    (5 modes [1, cos 2a, sin 2a, cos 4a, sin 4a], 5) and the in-plane Gram matrix (2, 2).
    """
    a = np.arange(16) * (2 * np.pi / 16)
    r = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    d = (sh.basis(r, (0, 2, 4), homogeneous=True) * AXIS_WEIGHTS) @ variety.aligned_basis  # (16, 5)
    modes = np.stack([np.ones_like(a), np.cos(2 * a), np.sin(2 * a), np.cos(4 * a), np.sin(4 * a)], 1)
    fourier = np.linalg.lstsq(modes, d, rcond=None)[0]
    d0, d1 = d[0], d[4]  # axes at 0 and pi/2
    gram = np.array([[d0 @ d0, d0 @ d1], [d1 @ d0, d1 @ d1]])
    return fourier, gram


def _binary_terms(angles):
    """Fourier modes of d(a), d'(a), d''(a) at angles (..., ) -> three arrays (..., 5)."""
    c2, s2, c4, s4 = np.cos(2 * angles), np.sin(2 * angles), np.cos(4 * angles), np.sin(4 * angles)
    one, zero = np.ones_like(angles), np.zeros_like(angles)
    m0 = np.stack([one, c2, s2, c4, s4], -1)
    m1 = np.stack([zero, -2 * s2, 2 * c2, -4 * s4, 4 * c4], -1)
    m2 = np.stack([zero, -4 * c2, -4 * s2, -16 * c4, -16 * s4], -1)
    return m0, m1, m2


def _binary_objective(gram, t_modes, angles):
    """F(a) = b^T G^-1 b with b = (d(a).t, d(a + pi/2).t); t_modes (N, 5) = fourier @ t.

    angles (N, K) -> F, F', F'' each (N, K), and the weights u (N, K, 2).
    """
    Ginv = np.linalg.inv(gram)
    out = []
    for shift in (0.0, np.pi / 2):
        m0, m1, m2 = _binary_terms(angles + shift)
        out.append([np.einsum("nkf,nf->nk", m, t_modes) for m in (m0, m1, m2)])
    b = np.stack([out[0][0], out[1][0]], -1)
    db = np.stack([out[0][1], out[1][1]], -1)
    ddb = np.stack([out[0][2], out[1][2]], -1)
    u = b @ Ginv
    F = np.einsum("nki,nki->nk", u, b)
    dF = 2 * np.einsum("nki,nki->nk", u, db)
    ddF = 2 * np.einsum("nki,ij,nkj->nk", db, Ginv, db) + 2 * np.einsum("nki,nki->nk", u, ddb)
    return F, dF, ddF, u


def _reduced_newton(gram, t_modes, a, step_max, iterations):
    """Safeguarded 1-D Newton ascent of the binary objective from angles a (N, K)."""
    F, dF, ddF, u = _binary_objective(gram, t_modes, a)
    step_max = np.broadcast_to(step_max, a.shape).copy()
    for _ in range(iterations):
        curvature = np.minimum(ddF, -1e-9 * (np.abs(ddF) + np.abs(F)) - 1e-300)
        step = np.clip(-dF / curvature, -step_max, step_max)
        Fn, dFn, ddFn, un = _binary_objective(gram, t_modes, a + step)
        ok = Fn >= F - 1e-15 * np.abs(F)
        a = np.where(ok, a + step, a)
        F, dF, ddF = np.where(ok, Fn, F), np.where(ok, dFn, dF), np.where(ok, ddFn, ddF)
        u = np.where(ok[..., None], un, u)
        step_max = np.where(ok, 2.0 * step_max, 0.25 * step_max)
    return a, F, u


def _reduced_result(fourier, a, F, u):
    best = np.argmax(F, axis=1)
    idx = np.arange(len(a))
    a, u = a[idx, best], u[idx, best]
    m0a, _, _ = _binary_terms(a)
    m0b, _, _ = _binary_terms(a + np.pi / 2)
    s = u[:, :1] * (m0a @ fourier) + u[:, 1:] * (m0b @ fourier)
    return s, np.mod(a, np.pi / 2), u


def _check_weighted(variety):
    if not variety.has_weights:
        raise ValueError(f"the reduced aligned search is for varieties with weights, not {variety.name}")


def project_reduced(variety, t, *, grid=48, iterations=6):
    """Nearest aligned frame in reduced coordinates, for a variety with weights (odeco).

    Parameters
    ----------
    variety : Variety with ``has_weights``
    t : (N, r) reduced targets (see :func:`reduced_targets`)
    grid, iterations : angle grid over [0, pi/2) and Newton steps from its two best points.

    Returns
    -------
    s : (N, r) reduced coordinates (a binary odeco quartic); angles : (N,) in [0, pi/2);
    weights : (N, 2) the in-plane axis weights.
    """
    _check_weighted(variety)
    fourier, gram = _binary_fourier(variety)
    t_modes = t @ fourier.T  # d(a) . t = modes(a) . (fourier @ t)
    a_grid = np.broadcast_to(np.arange(grid) * (np.pi / 2 / grid), (len(t), grid))
    F, _, _, _ = _binary_objective(gram, t_modes, a_grid)
    top = np.argsort(-F, axis=1)[:, :2]  # the objective can have two near-equal maxima
    a = np.take_along_axis(a_grid, top, axis=1)
    return _reduced_result(fourier, *_reduced_newton(gram, t_modes, a, np.pi / 2 / grid, iterations))


def polish_reduced(variety, t, s_start, *, iterations=8):
    """Newton-polish reduced coordinates s_start (N, r) (e.g. rounded SDP solutions) for reduced
    targets t (N, r) -> s (N, r); a variety with weights (odeco)."""
    _check_weighted(variety)
    fourier, gram = _binary_fourier(variety)
    R, _ = variety.frames(s_start @ variety.aligned_basis.T)
    # the in-plane axes are the two with the smallest z component; take the first of them
    k = np.argsort(np.abs(R[:, 2, :]), axis=1)[:, 0]
    axis = R[np.arange(len(R)), :, k]
    a0 = np.arctan2(axis[:, 1], axis[:, 0])[:, None]
    return _reduced_result(fourier, *_reduced_newton(gram, t @ fourier.T, a0, 0.02, iterations))[0]
