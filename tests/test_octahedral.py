import math

import numpy as np
import pytest
from scipy.linalg import expm

from solver_lib.varieties import octahedral as oc
from solver_lib.varieties import odeco as od
from solver_lib.core import spherical_harmonics as sh
from solver_lib.core.rotations import cube_group, exp_so3, random_rotations


def _equal_up_to_cube(R1, R2, tol=1e-9):
    G = cube_group()
    d = np.einsum("nji,njk->nik", R1, R2)  # R1^T R2 should be a cube rotation
    return np.min(np.abs(d[:, None] - G[None]).max(axis=(2, 3)), axis=1) < tol


def test_canonical_frame_matches_reference_constants():
    expected = np.zeros(9)
    expected[4] = np.sqrt(7 / 12)
    expected[8] = np.sqrt(5 / 12)
    np.testing.assert_allclose(oc.Q0, expected, atol=1e-14)
    assert np.isclose(oc.ALPHA, np.sqrt(3 / 20), atol=1e-14)
    # q0 is the band-4 part of x^4 + y^4 + z^4 up to positive scale
    d = np.random.default_rng(0).standard_normal((40, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    f = (d**4).sum(1)
    np.testing.assert_allclose(oc.BAND0_COEFF * 0.5 / np.sqrt(np.pi) + oc.BAND4_SCALE * sh.evaluate(oc.Q0, d), f, atol=1e-13)


def test_cube_rotations_fix_q0_and_nothing_near_does():
    G = cube_group()
    np.testing.assert_allclose(sh.wigner(G, 4) @ oc.Q0, np.broadcast_to(oc.Q0, (24, 9)), atol=1e-13)
    # small non-trivial rotations move q0 at speed |w| / alpha
    rng = np.random.default_rng(1)
    w = rng.standard_normal((100, 3))
    w *= (rng.uniform(1e-3, 0.3, 100) / np.linalg.norm(w, axis=1))[:, None]
    moved = np.linalg.norm(sh.wigner(exp_so3(w), 4) @ oc.Q0 - oc.Q0, axis=1)
    assert np.all(moved > 0.5 * np.linalg.norm(w, axis=1) / oc.ALPHA * 0.9)


def test_isometry_speed_is_norm_of_angular_velocity():
    rng = np.random.default_rng(2)
    R = random_rotations(50, rng)
    K = rng.standard_normal((50, 3))
    h = 1e-6
    q_plus = oc.ALPHA * sh.wigner(R @ exp_so3(h * K), 4) @ oc.Q0
    q_minus = oc.ALPHA * sh.wigner(R @ exp_so3(-h * K), 4) @ oc.Q0
    speed = np.linalg.norm(q_plus - q_minus, axis=1) / (2 * h)
    np.testing.assert_allclose(speed, np.linalg.norm(K, axis=1), rtol=1e-7)
    assert np.isclose(1 / oc.ALPHA**2, 20 / 3)


def test_round_trip_rotation_coeffs_rotation_up_to_cube_symmetry():
    R = random_rotations(2000, rng=3)
    R = np.concatenate([R, cube_group(), cube_group() @ exp_so3([1e-9, 0, 0])])
    q = oc.coeffs_from_rotations(R)
    R2 = oc.rotations_from_coeffs(q)
    assert np.all(np.linalg.det(R2) > 0)
    assert np.all(_equal_up_to_cube(R, R2))
    np.testing.assert_allclose(oc.coeffs_from_rotations(R2), q, atol=1e-12)


def test_rotations_from_coeffs_normalizes_scale():
    R = random_rotations(5, rng=4)
    q = oc.coeffs_from_rotations(R)
    assert np.all(_equal_up_to_cube(R, oc.rotations_from_coeffs(3.7 * q)))


@pytest.mark.parametrize("scale", [1e-7, 0.5, 3.0, 20.0])
def test_exp_map_matches_generic_matrix_exponential(scale):
    rng = np.random.default_rng(5)
    q = oc.coeffs_from_rotations(random_rotations(20, rng))
    w = rng.standard_normal((20, 3)) * scale
    L = sh.generators(4)
    expected = np.stack([expm(np.einsum("k,kij->ij", wi, L)) @ qi for wi, qi in zip(w, q)])
    np.testing.assert_allclose(oc.exp_map(q, w), expected, atol=1e-11 * max(1, scale))
    # geodesic = rotating the frame: rho(exp(w)) q
    np.testing.assert_allclose(oc.exp_map(q, w), np.einsum("nij,nj->ni", sh.wigner(exp_so3(w), 4), q), atol=1e-11 * max(1, scale))


@pytest.mark.parametrize("band", ["octahedral", "odeco"])
def test_horner_exp_map_matches_the_term_by_term_reference(band):
    # the fast kernel (Horner, component-major, Taylor cut at rounding) against the old formula, on
    # both branches at once, the switch at theta = 1e-3 and a zero step
    rng = np.random.default_rng(11)
    L = sh.generators(4) if band == "octahedral" else sh.generators_odeco()
    q = rng.standard_normal((400, L.shape[1]))
    w = rng.standard_normal((400, 3)) * np.repeat([0.0, 1e-9, 1e-5, 9.9e-4, 1.01e-3, 0.3, 2.0, 7.0], 50)[:, None]
    reference = oc._expm_generator_action_reference(w, q, L)
    np.testing.assert_allclose(oc.expm_generator_action(w, q, L), reference, atol=1e-12 * np.abs(q).max())
    np.testing.assert_array_equal(oc.expm_generator_action(w[:50], q[:50], L), q[:50])  # w = 0
    # only small angles: the Taylor series alone, cut to few terms, still exact to rounding
    np.testing.assert_allclose(oc.expm_generator_action(w[50:100], q[50:100], L), reference[50:100], atol=1e-15)


def test_coefficients_from_axes_match_the_wigner_formula():
    R = random_rotations(200, rng=12)
    np.testing.assert_allclose(oc.coeffs_from_rotations(R), oc._coeffs_from_rotations_reference(R), atol=1e-14)
    np.testing.assert_allclose(oc.coeffs_from_rotations(R[3]), oc._coeffs_from_rotations_reference(R[3]), atol=1e-14)
    # the monomial form against the harmonics evaluated axis by axis, on any batch shape
    np.testing.assert_allclose(oc.coeffs_from_axes(R), oc._coeffs_from_axes_reference(R), atol=1e-14)
    np.testing.assert_allclose(oc.coeffs_from_axes(R.reshape(4, 50, 3, 3)),
                               oc._coeffs_from_axes_reference(R).reshape(4, 50, 9), atol=1e-14)
    np.testing.assert_allclose(oc.coeffs_from_axes(R[0]), oc._coeffs_from_axes_reference(R[0]), atol=1e-14)
    # the RTR retraction R -> exp(w) R read off the axes is the exponential map of the coefficients
    w = np.random.default_rng(13).standard_normal((200, 3))
    np.testing.assert_allclose(oc.coeffs_from_axes(exp_so3(w) @ R), oc.exp_map(oc.coeffs_from_rotations(R), w),
                               atol=1e-12)


def test_taylor_order_bounds_the_remainder():
    for theta in (0.0, 1e-12, 1e-8, 1e-5, 1e-3):
        K = oc._taylor_order(theta)
        x = 4.0 * theta
        assert 1 <= K <= 12 and x ** (K + 1) / math.factorial(K + 1) <= 1e-17
    assert oc._taylor_order(1e-3) > oc._taylor_order(1e-8) > oc._taylor_order(0.0) - 1


def test_axis_coefficients_sum_to_the_canonical_frame():
    np.testing.assert_allclose(oc.AXIS_COEFFS.sum(axis=1), oc.Q0, atol=1e-13)
    np.testing.assert_allclose(oc.AXIS_COEFFS, od.AXIS_COEFFS[sh.ODECO_SLICES[4]], atol=1e-13)


def test_tangent_vectors_are_derivatives():
    rng = np.random.default_rng(6)
    q = oc.coeffs_from_rotations(random_rotations(10, rng))
    w = rng.standard_normal((10, 3))
    h = 1e-6
    fd = (oc.exp_map(q, h * w) - oc.exp_map(q, -h * w)) / (2 * h)
    np.testing.assert_allclose(np.einsum("nik,nk->ni", oc.tangent_vectors(q), w), fd, atol=1e-8)


def test_aligned_parametrization_has_axis_along_normal():
    rng = np.random.default_rng(7)
    n = rng.standard_normal((300, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = rng.uniform(-5, 5, 300)
    q = oc.aligned_coeffs(n, a)
    assert np.all(oc.is_aligned(q, n))
    R = oc.rotations_from_coeffs(q)
    assert np.allclose(np.abs(np.einsum("nij,ni->nj", R, n)).max(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(oc.aligned_angles(q, n), np.mod(a, np.pi / 2), atol=1e-10)
    # Q_Z + B_Z (cos 4a, sin 4a) is rho(Rz(a)) q0
    from solver_lib.core.rotations import rotation_about_z
    local = oc.Q_Z + np.stack([np.cos(4 * a), np.sin(4 * a)], 1) @ oc.B_Z.T
    np.testing.assert_allclose(local, sh.wigner(rotation_about_z(a), 4) @ oc.Q0, atol=1e-13)
    # a generic frame is not aligned
    assert not np.any(oc.is_aligned(oc.coeffs_from_rotations(random_rotations(20, rng)), n[:20]))


def test_bad_input():
    with pytest.raises(ValueError, match="rotation"):
        oc.coeffs_from_rotations(np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match="shape"):
        oc.rotations_from_coeffs(np.ones((2, 8)))
    with pytest.raises(ValueError, match="NaN"):
        oc.rotations_from_coeffs(np.full((2, 9), np.nan))
    with pytest.raises(ValueError, match="zero"):
        oc.rotations_from_coeffs(np.zeros((1, 9)))
    with pytest.raises(ValueError, match="shape"):
        oc.exp_map(np.ones((2, 9)), np.ones((2, 2)))
