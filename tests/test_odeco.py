import numpy as np
import pytest

from solver_lib.varieties import octahedral as oc
from solver_lib.varieties import odeco as od
from solver_lib.core import spherical_harmonics as sh
from solver_lib.core.rotations import cube_group, exp_so3, random_rotations


def test_unit_weights_embed_octahedral_frames():
    R = random_rotations(50, rng=0)
    q = od.coeffs_from_frames(R)
    np.testing.assert_allclose(q[:, 6:], oc.coeffs_from_rotations(R), atol=1e-13)
    np.testing.assert_allclose(q[:, 1:6], 0, atol=1e-13)
    np.testing.assert_allclose(od.anisotropy(q), 0, atol=1e-13)


def test_coefficients_are_the_weighted_quartic():
    rng = np.random.default_rng(1)
    R = random_rotations(5, rng)
    lam = rng.standard_normal((5, 3))
    q = od.coeffs_from_frames(R, lam)
    d = rng.standard_normal((30, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    poly = np.einsum("nk,npk->np", lam, np.einsum("pi,nik->npk", d, R) ** 4)
    np.testing.assert_allclose(sh.evaluate(q, d) * oc.BAND4_SCALE, poly, atol=1e-12)


def test_round_trip_frames_coeffs_frames():
    rng = np.random.default_rng(2)
    R = random_rotations(2000, rng)
    lam = rng.standard_normal((2000, 3))
    lam[:10] = 1.0  # repeated weights are still decomposed exactly
    lam[10:20, 0] = 0.0
    q = od.coeffs_from_frames(R, lam)
    R2, lam2 = od.frames_from_coeffs(q)
    np.testing.assert_allclose(od.coeffs_from_frames(R2, lam2), q, atol=1e-11)
    # weights match as a multiset
    np.testing.assert_allclose(np.sort(lam2, axis=1), np.sort(lam, axis=1), atol=1e-10)


def test_exp_map_rotates_frames():
    rng = np.random.default_rng(3)
    R = random_rotations(20, rng)
    lam = rng.uniform(0.5, 2, (20, 3))
    w = rng.standard_normal((20, 3)) * 2
    q = od.coeffs_from_frames(R, lam)
    np.testing.assert_allclose(od.exp_map(q, w), od.coeffs_from_frames(exp_so3(w) @ R, lam), atol=1e-11)


def test_cube_symmetry_with_permuted_weights():
    rng = np.random.default_rng(4)
    R = random_rotations(1, rng)[0]
    lam = np.array([1.0, 2.0, 3.0])
    q = od.coeffs_from_frames(R[None], lam[None])
    for g in cube_group():
        perm = np.argmax(np.abs(g), axis=0)  # column j of R g is +-R[:, perm[j]]
        np.testing.assert_allclose(od.coeffs_from_frames((R @ g)[None], lam[perm][None]), q, atol=1e-12)


def test_aligned_frames():
    rng = np.random.default_rng(5)
    n = random_rotations(100, rng)[:, :, 1]
    w = rng.uniform(0.2, 3, (100, 2))
    q = od.aligned_coeffs(n, rng.uniform(0, 7, 100), w)
    assert np.all(od.is_aligned(q, n))
    R, lam = od.frames_from_coeffs(q)
    k = np.argmax(np.abs(np.einsum("nij,ni->nj", R, n)), axis=1)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", R[np.arange(100), :, k], n)), 1, atol=1e-10)
    np.testing.assert_allclose(lam[np.arange(100), k], 1, atol=1e-10)
    # weight of the normal axis other than 1 is not aligned in the odeco sense
    q_bad = od.coeffs_from_frames(R, lam * 1.5)
    assert not np.any(od.is_aligned(q_bad, n))


def test_bad_input():
    with pytest.raises(ValueError, match="weights shape"):
        od.coeffs_from_frames(random_rotations(3, 0), np.ones((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        od.frames_from_coeffs(np.ones((3, 9)))
    with pytest.raises(ValueError, match="NaN"):
        od.frames_from_coeffs(np.full((3, 15), np.inf))
