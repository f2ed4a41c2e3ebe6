import numpy as np
import pytest
from scipy.linalg import expm

from solver_lib.core import spherical_harmonics as sh
from solver_lib.core.rotations import exp_so3, random_rotations


def test_basis_is_orthonormal_by_quadrature():
    pts, w = sh.sphere_quadrature(8)
    Y = sh.basis(pts, (0, 2, 4))
    gram = (Y * w[:, None]).T @ Y
    np.testing.assert_allclose(gram, np.eye(15), atol=1e-13)
    assert np.isclose(w.sum(), 4 * np.pi)


def test_basis_functions_are_harmonic_polynomials():
    # band-l functions are eigenfunctions of the spherical Laplacian: check via the homogeneous
    # extension being harmonic (zero Euclidean Laplacian) with a finite-difference stencil.
    rng = np.random.default_rng(0)
    x = rng.standard_normal((20, 3))
    h = 1e-3
    lap = -6 * sh.basis(x, (2, 4))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        lap = lap + sh.basis(x + e, (2, 4)) + sh.basis(x - e, (2, 4))
    np.testing.assert_allclose(lap / h**2, 0, atol=1e-4)


def test_evaluate_matches_basis_and_shapes():
    rng = np.random.default_rng(1)
    c = rng.standard_normal((4, 2, 15))
    d = rng.standard_normal((7, 3))
    values = sh.evaluate(c, d)
    assert values.shape == (4, 2, 7)
    Y = sh.basis(d / np.linalg.norm(d, axis=1, keepdims=True), (0, 2, 4))
    np.testing.assert_allclose(values, c @ Y.T)
    assert sh.evaluate(c[0, 0, 6:], d).shape == (7,)


def test_evaluate_reproduces_quartic():
    c = sh.quartic_coefficients(lambda p: (p**4).sum(axis=1))
    d = np.random.default_rng(2).standard_normal((50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    np.testing.assert_allclose(sh.evaluate(c, d), (d**4).sum(axis=1), atol=1e-13)


@pytest.mark.parametrize("band", [2, 4])
def test_wigner_is_orthogonal_homomorphism(band):
    R1, R2 = random_rotations(2, rng=3)
    W1, W2, W12 = sh.wigner(np.stack([R1, R2, R1 @ R2]), band)
    np.testing.assert_allclose(W1 @ W2, W12, atol=1e-13)
    np.testing.assert_allclose(W1 @ W1.T, np.eye(2 * band + 1), atol=1e-13)
    np.testing.assert_allclose(sh.wigner(np.eye(3), band), np.eye(2 * band + 1), atol=1e-14)


def test_wigner_rotates_functions():
    rng = np.random.default_rng(4)
    R = random_rotations(5, rng)
    c = rng.standard_normal((5, 9))
    d = rng.standard_normal((30, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rotated = np.einsum("nij,nj->ni", sh.wigner(R, 4), c)
    for n in range(5):  # f_{rho(R)c}(x) = f_c(R^T x)
        np.testing.assert_allclose(sh.evaluate(rotated[n], d), sh.evaluate(c[n], d @ R[n]), atol=1e-12)


def test_wigner_batched_shapes():
    R = random_rotations(6, rng=5).reshape(2, 3, 3, 3)
    assert sh.wigner(R, 4).shape == (2, 3, 9, 9)
    assert sh.wigner_odeco(R).shape == (2, 3, 15, 15)


@pytest.mark.parametrize("band", [2, 4])
def test_generators_commutation_and_exponential(band):
    L = sh.generators(band)
    np.testing.assert_allclose(L[0] @ L[1] - L[1] @ L[0], L[2], atol=1e-12)
    np.testing.assert_allclose(L[1] @ L[2] - L[2] @ L[1], L[0], atol=1e-12)
    np.testing.assert_allclose(L[2] @ L[0] - L[0] @ L[2], L[1], atol=1e-12)
    np.testing.assert_allclose(L, -np.swapaxes(L, 1, 2), atol=1e-15)
    w = np.random.default_rng(6).standard_normal((4, 3))
    for wi in w:
        np.testing.assert_allclose(expm(np.einsum("k,kij->ij", wi, L)), sh.wigner(exp_so3(wi), band), atol=1e-12)
    # Casimir: sum L_k^2 = -l(l+1) I on band l
    np.testing.assert_allclose(np.einsum("kij,kjl->il", L, L), -band * (band + 1) * np.eye(2 * band + 1), atol=1e-11)


def test_odeco_generators_exponentiate_to_the_odeco_wigner_matrix():
    # the odeco RTR retraction relies on expm(sum_k w_k G_k) = wigner_odeco(exp(w))
    G = sh.generators_odeco()
    for wi in np.random.default_rng(7).standard_normal((4, 3)) * 2.0:
        np.testing.assert_allclose(expm(np.einsum("k,kij->ij", wi, G)), sh.wigner_odeco(exp_so3(wi)), atol=1e-11)


def test_bad_input():
    with pytest.raises(ValueError, match="9 .* or 15"):
        sh.evaluate(np.zeros(7), np.ones((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        sh.evaluate(np.zeros(9), np.array([[np.nan, 0, 1.0]]))
    with pytest.raises(ValueError, match="non-zero"):
        sh.evaluate(np.zeros(9), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="shape"):
        sh.wigner(np.eye(4))
    with pytest.raises(ValueError, match="band"):
        sh.wigner(np.eye(3), 3)
