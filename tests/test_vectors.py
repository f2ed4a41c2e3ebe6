import numpy as np
import pytest

from solver_lib.core.vectors import cross


@pytest.mark.parametrize("shape_a, shape_b", [((100, 3), (100, 3)), ((5, 7, 3), (7, 3)), ((3,), (4, 3)),
                                              ((2, 1, 3), (1, 6, 3))])
@pytest.mark.parametrize("scale", [1e-200, 1.0, 1e150])
def test_cross_is_numpys_bit_for_bit(shape_a, shape_b, scale):
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(shape_a) * scale, rng.standard_normal(shape_b)
    assert np.array_equal(cross(a, b), np.cross(a, b))


def test_cross_into_a_view_and_of_integers():
    rng = np.random.default_rng(1)
    J = rng.standard_normal((50, 3, 3))
    out = np.empty((50, 3, 3))
    cross(J[:, :, 1], J[:, :, 2], out=out[:, :, 0])
    assert np.array_equal(out[:, :, 0], np.cross(J[:, :, 1], J[:, :, 2]))
    a, b = rng.integers(-5, 5, (10, 3)), rng.integers(-5, 5, (10, 3))
    assert cross(a, b).dtype == np.cross(a, b).dtype and np.array_equal(cross(a, b), np.cross(a, b))


def test_cross_rejects_other_than_3_vectors():
    with pytest.raises(ValueError, match="3"):
        cross(np.zeros((4, 2)), np.zeros((4, 2)))
