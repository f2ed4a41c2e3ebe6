"""Input checks shared by the public functions: each raises ValueError naming the problem."""

import numpy as np


def as_float_array(values, name, trailing_shape=None, *, allow_single=True):
    """Return ``values`` as a float64 array, checking finiteness and trailing shape.

    Parameters
    ----------
    values : array_like
    name : str
        Used in the error message.
    trailing_shape : tuple of int or None
        Required trailing dimensions, e.g. ``(9,)`` or ``(3, 3)``.
    allow_single : bool
        Whether an array with exactly ``trailing_shape`` (no batch axis) is accepted.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array ({exc})") from None
    if trailing_shape is not None:
        k = len(trailing_shape)
        if arr.ndim < k or tuple(arr.shape[arr.ndim - k:]) != tuple(trailing_shape):
            raise ValueError(
                f"{name} must have shape (..., {', '.join(map(str, trailing_shape))}), got {arr.shape}"
            )
        if not allow_single and arr.ndim == k:
            raise ValueError(f"{name} must have a batch axis: shape (N, {', '.join(map(str, trailing_shape))})")
    if not np.all(np.isfinite(arr)):
        bad = ~np.isfinite(arr)
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f" (first at index {first[0] if len(first) == 1 else first})" if arr.ndim else ""
        raise ValueError(f"{name} contains {int(np.count_nonzero(bad))} NaN or infinite value(s){where}")
    return arr


def check_choice(value, name, choices):
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(map(repr, choices))}")
    return value


class MeshWarning(UserWarning):
    """A non-fatal finding about an input mesh (holes filled, vertices welded, sliver tets, ...).

    Issued with ``warnings.warn(message, MeshWarning)``; the message is one sentence with numbers.
    The CLI prints these as ``warning: ...`` lines; the add-on's worker records and shows them.
    """
