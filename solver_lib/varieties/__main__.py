"""``python -m solver_lib.varieties``: rederive the quadrics of every variety and rewrite their cache."""

from . import derive_quadrics
from .quadrics import CACHE, save_cache

families = derive_quadrics()
save_cache(families)
print(CACHE, {k: v.shape for k, v in families.items()})
