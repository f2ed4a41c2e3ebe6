"""A JSON-ready report of a computed field: singular structure, energy, anisotropy."""

import numpy as np

from ..core.validation import as_float_array
from ..varieties.odeco import anisotropy

__all__ = ["field_report"]


def _stats(x):
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return {"min": 0.0, "mean": 0.0, "max": 0.0}
    return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())}


def field_report(structure, *, energy=None, energy_density=None, coeffs=None):
    """JSON-ready report of a field.

    Parameters
    ----------
    structure : SingularStructure or None
        Its :meth:`~singular_curves.SingularStructure.summary` starts the report.
    energy : float, optional
        Passed through.
    energy_density : (n,) float, optional
        Reported as min / mean / max.
    coeffs : (n, 9) or (n, 15) float, optional
        For odeco coefficients (n, 15), min / mean / max of ``varieties.odeco.anisotropy``.

    Returns
    -------
    dict
    """
    report = structure.summary() if structure is not None else {}
    if energy is not None:
        report["energy"] = float(energy)
    if energy_density is not None:
        report["energy_density"] = _stats(as_float_array(energy_density, "energy_density"))
    if coeffs is not None:
        c = np.asarray(coeffs)
        if c.ndim == 2 and c.shape[1] == 15:
            report["anisotropy"] = _stats(anisotropy(c))
        elif not (c.ndim == 2 and c.shape[1] == 9):
            raise ValueError(f"coeffs must have shape (N, 9) or (N, 15), got {c.shape}")
    return report
