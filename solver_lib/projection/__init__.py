"""Projection onto the frame varieties: :func:`project`, :func:`project_aligned`, :func:`certify`.

Modules: ``api`` (these entry points and their checks); the fast projection: ``objective`` (value,
gradient, Hessian over rotations), ``newton`` (the Newton kernel), ``retractions`` (rotation
updates), ``seeds``, ``chunks``, ``search`` (adaptive seed search), ``aligned`` (boundary-aligned
frames); ``sdp`` (the certified reference) and ``ray`` (Ray et al.'s approximation).
"""

from .api import (ALIGNED_METHODS, DEFAULT_THRESHOLD, METHODS, CertificationReport, NonExactProjectionWarning,
                  SDPCertificate, certify, project, project_aligned)

__all__ = ["project", "project_aligned", "certify", "CertificationReport", "NonExactProjectionWarning",
           "SDPCertificate", "DEFAULT_THRESHOLD", "METHODS", "ALIGNED_METHODS"]
