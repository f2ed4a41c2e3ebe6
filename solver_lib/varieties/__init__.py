"""Frame varieties: the :class:`Variety` interface and its two instances.

``OCTAHEDRAL`` (cubes, d = 9) and ``ODECO`` (orthogonal frames with axis weights, d = 15). Code
above this layer takes a Variety (or its name, through :func:`as_variety`) and never branches on
the name.
"""

import numpy as np

from ..options import VARIETIES as _NAMES
from .base import Variety
from .octahedral import OCTAHEDRAL
from .odeco import ODECO

__all__ = ["Variety", "OCTAHEDRAL", "ODECO", "BY_NAME", "variety_named", "as_variety", "derive_quadrics"]

BY_NAME = {v.name: v for v in (OCTAHEDRAL, ODECO)}
assert tuple(BY_NAME) == _NAMES


def variety_named(name):
    """The Variety called ``name`` ("octahedral" or "odeco"); ValueError for any other name."""
    try:
        return BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(f"variety must be one of {', '.join(map(repr, BY_NAME))}, got {name!r}") from None


def as_variety(variety):
    """``variety`` itself if it is a :class:`Variety`, else :func:`variety_named` of it."""
    return variety if isinstance(variety, Variety) else variety_named(variety)


def derive_quadrics(seed=0):
    """Fresh derivation of every variety's quadric families: dict key -> (k, m, m) (one rng)."""
    rng = np.random.default_rng(seed)
    families = {}
    for variety in BY_NAME.values():
        families.update(variety.derive_quadrics(rng))
    return families
