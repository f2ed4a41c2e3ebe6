"""Batched 3-vectors: the cross product.

``np.cross`` moves the component axis to the front and back on every call; for the (..., 3)
arrays of the hex stage (corner edges, triangle normals, cofactors) that costs more than the
arithmetic, 2-5x the time of the products below. These are numpy's own products and
differences, in its order (``a1 b2 - a2 b1``, ...), so the results are bit for bit ``np.cross``'s
(``tests/test_vectors.py``).
"""

import numpy as np

__all__ = ["cross"]


def cross(a, b, *, out=None):
    """``np.cross(a, b)`` of (..., 3) arrays that broadcast together, the same bits.

    out : optional (..., 3) array of the broadcast shape (a view, e.g. a column of cofactors,
        is fine); returned.
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.shape[-1:] != (3,) or b.shape[-1:] != (3,):
        raise ValueError(f"cross needs (..., 3) arrays, got {a.shape} and {b.shape}")
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out
