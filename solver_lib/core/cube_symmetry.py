"""Tables of the cube's rotation group and the matching of two frames up to that group.

Elements are indices into :func:`rotations.cube_group` (24 signed permutation matrices, the
identity first), so products, inverses and rotation angles are table look-ups on integer arrays.
The singular structure (``analysis.singularities``) and the hex mesher's tet frames share them.
"""

import numpy as np

from .rotations import cube_group, log_so3

__all__ = ["GROUP", "PRODUCT", "INVERSE", "ANGLE", "AXIS", "IS_QUARTER_TURN", "matchings"]


def _tables():
    group = cube_group()
    # Signed permutation matrices have entries in {-1, 0, 1}: base-3 keys look them up exactly.
    weights = 3 ** np.arange(9)

    def keys(matrices):
        return (np.rint(matrices).astype(np.int64).reshape(matrices.shape[:-2] + (9,)) + 1) @ weights

    index_of = {int(k): i for i, k in enumerate(keys(group))}
    lookup = np.vectorize(index_of.__getitem__)
    product = lookup(keys(np.einsum("iab,jbc->ijac", group, group))).astype(np.int64)
    inverse = lookup(keys(np.swapaxes(group, 1, 2))).astype(np.int64)
    w = log_so3(group)
    angle = np.linalg.norm(w, axis=1)
    axis = np.where(angle[:, None] > 1e-9, w / np.maximum(angle, 1e-300)[:, None], 0.0)
    return group, product, inverse, angle, axis


#: GROUP (24, 3, 3) the rotations; PRODUCT (24, 24) index of GROUP[i] @ GROUP[j]; INVERSE (24,);
#: ANGLE (24,) rotation angle in radians; AXIS (24, 3) unit rotation axis (zeros for the identity).
GROUP, PRODUCT, INVERSE, ANGLE, AXIS = _tables()
for _table in (GROUP, PRODUCT, INVERSE, ANGLE, AXIS):
    _table.flags.writeable = False
#: (24,) True for the six quarter turns (+-90 degrees about a coordinate axis).
IS_QUARTER_TURN = np.isclose(ANGLE, np.pi / 2)
IS_QUARTER_TURN.flags.writeable = False


def matchings(rotations_a, rotations_b):
    """Group element ``g`` with ``R_b GROUP[g]`` closest to ``R_a``, for each pair of frames.

    Parameters
    ----------
    rotations_a, rotations_b : (E, 3, 3) float
        Frames (columns are the axes).

    Returns
    -------
    (E,) int64
        Indices into :data:`GROUP` maximising ``trace(R_a^T R_b g)`` (one einsum over all 24).
    """
    ra = np.asarray(rotations_a, dtype=np.float64)
    rb = np.asarray(rotations_b, dtype=np.float64)
    relative = np.einsum("eki,ekj->eij", ra, rb)  # R_a^T R_b
    scores = np.einsum("eij,gji->eg", relative, GROUP)  # trace(R_a^T R_b g)
    return np.argmax(scores, axis=1)
