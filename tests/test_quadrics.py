import numpy as np

from solver_lib.varieties import OCTAHEDRAL, ODECO, derive_quadrics
from solver_lib.varieties import octahedral as oc
from solver_lib.varieties import odeco as od
from solver_lib.varieties import quadrics as qd
from solver_lib.core.rotations import random_rotations, rotation_about_z


def _lift(q):
    return np.column_stack([np.ones(len(q)), q])


def test_counts_match_the_paper():
    assert OCTAHEDRAL.quadrics.shape == (15, 10, 10)
    assert ODECO.quadrics.shape == (27, 15, 15)
    assert ODECO.aligned_quadrics.shape == (3, 5, 5)
    assert OCTAHEDRAL.aligned_quadrics is None


def test_moment_quadrics_act_on_one_and_q():
    rng = np.random.default_rng(4)
    np.testing.assert_array_equal(OCTAHEDRAL.moment_quadrics, OCTAHEDRAL.quadrics)  # already on [1; q]
    q = od.coeffs_from_frames(random_rotations(50, rng), rng.standard_normal((50, 3)))
    assert ODECO.moment_quadrics.shape == (27, 16, 16)
    np.testing.assert_allclose(qd.evaluate_quadrics(ODECO.moment_quadrics, _lift(q)),
                               qd.evaluate_quadrics(ODECO.quadrics, q), atol=1e-12)
    assert ODECO.aligned_moment_quadrics.shape == (3, 6, 6)
    assert OCTAHEDRAL.aligned_moment_quadrics is None


def test_cache_matches_fresh_derivation():
    fresh = derive_quadrics(seed=42)
    for name, cached in [("octahedral", OCTAHEDRAL.quadrics), ("odeco", ODECO.quadrics),
                         ("odeco_aligned", ODECO.aligned_quadrics)]:
        A = cached.reshape(len(cached), -1)
        B = fresh[name].reshape(len(fresh[name]), -1)
        # same span: projecting B onto span(A) loses nothing (both are orthonormal sets)
        np.testing.assert_allclose(np.linalg.svd(A @ B.T, compute_uv=False), 1, atol=1e-9)


def test_quadrics_vanish_on_the_varieties():
    rng = np.random.default_rng(1)
    R = random_rotations(500, rng)
    assert np.abs(qd.evaluate_quadrics(OCTAHEDRAL.quadrics, _lift(oc.coeffs_from_rotations(R)))).max() < 1e-10
    q = od.coeffs_from_frames(R, rng.standard_normal((500, 3)) * 3)
    assert np.abs(qd.evaluate_quadrics(ODECO.quadrics, q)).max() < 1e-10
    lam = np.column_stack([rng.standard_normal((500, 2)), np.ones(500)])
    s = (od.coeffs_from_frames(rotation_about_z(rng.uniform(0, 7, 500)), lam) - od.Q_Z) @ od.B_Z
    assert np.abs(qd.evaluate_quadrics(ODECO.aligned_quadrics, s)).max() < 1e-10


def test_random_points_violate_them():
    rng = np.random.default_rng(2)
    y9 = rng.standard_normal((200, 9))
    assert np.all(np.abs(qd.evaluate_quadrics(OCTAHEDRAL.quadrics, _lift(y9))).max(axis=1) > 1e-3)
    y15 = rng.standard_normal((200, 15))
    assert np.all(np.abs(qd.evaluate_quadrics(ODECO.quadrics, y15)).max(axis=1) > 1e-3)
    # the octahedral variety lies on the unit sphere of R^9: scaled frames are off it
    q = oc.coeffs_from_rotations(random_rotations(50, rng))
    assert np.all(np.abs(qd.evaluate_quadrics(OCTAHEDRAL.quadrics, _lift(1.1 * q))).max(axis=1) > 1e-3)


def test_jacobian_rank_equals_codimension():
    rng = np.random.default_rng(3)
    P = OCTAHEDRAL.quadrics
    for q in oc.coeffs_from_rotations(random_rotations(20, rng)):
        J = 2 * np.einsum("kij,j->ki", P, np.concatenate([[1.0], q]))[:, 1:]
        assert np.linalg.matrix_rank(J, tol=1e-8) == 9 - 3
    P = ODECO.quadrics
    R = random_rotations(20, rng)
    for q in od.coeffs_from_frames(R, rng.uniform(0.3, 3, (20, 3))):
        J = 2 * np.einsum("kij,j->ki", P, q)
        assert np.linalg.matrix_rank(J, tol=1e-8) == 15 - 6
