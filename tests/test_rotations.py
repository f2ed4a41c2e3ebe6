import numpy as np
import pytest

from solver_lib.core import rotations as rot


def test_exp_log_round_trip_including_near_pi():
    rng = np.random.default_rng(0)
    axes = rng.standard_normal((200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 190), np.pi - np.logspace(-9, -2, 10)])
    w = axes * angles[:, None]
    np.testing.assert_allclose(rot.log_so3(rot.exp_so3(w)), w, atol=1e-6)
    R = rot.exp_so3(w)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-13)


def test_quaternion_round_trip():
    R = rot.random_rotations(500, rng=1)
    q = rot.quaternions_from_rotations(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(rot.rotations_from_quaternions(q), R, atol=1e-12)


def test_cube_group_is_a_group_of_24_rotations():
    G = rot.cube_group()
    assert G.shape == (24, 3, 3)
    np.testing.assert_array_equal(G[0], np.eye(3))
    products = np.einsum("aij,bjk->abik", G, G).reshape(-1, 9)
    idx = np.unique(np.round(products).astype(int), axis=0)
    assert len(idx) == 24  # closed under multiplication


def test_rotations_z_to():
    n = np.random.default_rng(2).standard_normal((100, 3))
    n = np.vstack([n, [[0, 0, 1.0], [0, 0, -1.0]]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = rot.rotations_z_to(n)
    np.testing.assert_allclose(R[:, :, 2], n, atol=1e-12)
    rot.check_rotations(R)


def test_check_rotations_errors():
    with pytest.raises(ValueError, match="rotation matrices"):
        rot.check_rotations(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="rotation matrices"):
        rot.check_rotations(2 * np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        rot.check_rotations(np.eye(2))
    with pytest.raises(ValueError, match="NaN"):
        rot.check_rotations(np.full((3, 3), np.nan))


@pytest.mark.parametrize("gap", [5e-5, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14, 0.0])
def test_rotations_z_to_stays_orthonormal_next_to_minus_z(gap):
    """Normals with 1 + n_z = gap: R is a rotation to round-off and takes e_z exactly onto n."""
    rng = np.random.default_rng(3)
    t = rng.standard_normal((40, 2))
    t *= np.sqrt(2 * gap) / np.linalg.norm(t, axis=1, keepdims=True)
    n = np.column_stack([t, -np.ones(40)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = rot.rotations_z_to(n)
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_allclose(R[:, :, 2], n, atol=1e-15)
