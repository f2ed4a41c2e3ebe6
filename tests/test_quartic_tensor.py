"""core.quartic_tensor: the odeco decomposition, against the tensor contraction it stands for."""

import numpy as np

from solver_lib.core.quartic_tensor import _contraction_matrices, decompose_odeco, polynomial_at_axes, tensor_map
from solver_lib.varieties import odeco


def _random_rotations(rng, n):
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q *= np.sign(np.einsum("nii->ni", r))[:, None, :]
    q[np.linalg.det(q) < 0] *= -1
    return q


def test_the_contractions_equal_the_three_operand_einsum():
    c = np.random.default_rng(0).normal(size=(50, 15))
    reference = np.einsum("ijklc,wij,nc->nwkl", tensor_map(), _contraction_matrices(), c)
    from solver_lib.core.quartic_tensor import _contracted_tensor_map

    fast = (c @ _contracted_tensor_map()).reshape(50, 3, 3, 3)
    np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-13)


def test_odeco_quartics_decompose_into_their_axes_and_weights():
    rng = np.random.default_rng(1)
    R = _random_rotations(rng, 40)
    lam = rng.uniform(0.5, 2.0, size=(40, 3))
    q = odeco.coeffs_from_frames(R, lam)
    R_found, lam_found = odeco.frames_from_coeffs(q)  # through decompose_odeco
    c = q * odeco.BAND4_SCALE
    # same axes up to order and sign, and p(r_k) = lam_k
    cos = np.abs(np.einsum("nik,nil->nkl", R, R_found))
    assert np.allclose(np.sort(cos.max(axis=1), axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.sort(lam_found, axis=1), np.sort(lam, axis=1), atol=1e-9)
    np.testing.assert_allclose(polynomial_at_axes(c, R_found), lam_found, atol=0)
    assert np.all(np.linalg.det(R_found) > 0)
