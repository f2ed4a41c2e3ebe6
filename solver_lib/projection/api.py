"""Projection onto the frame varieties: the public entry points and their input checks.

``project(variety, y, method=...)`` returns the nearest point of the variety (a
:class:`~solver_lib.varieties.Variety` or its name) to each row of y:

* ``"fast"`` (default): batched seed search + Newton polish (:mod:`.search`); agrees with the SDP
  reference to round-off and is the projector used by the optimizers.
* ``"sdp"``: cvxpy semidefinite relaxation with a per-frame rank-one certificate (:mod:`.sdp`);
  slow (milliseconds per frame), the reference.
* ``"ray"``: Ray et al. 2016 approximate projection (:mod:`.ray`), the hybrid-MBO baseline.

``project_aligned(variety, y, normals, method=...)`` projects onto the frames with an axis along
the unit normal (:mod:`.aligned`; methods: ``variety.aligned_projection_methods``). ``certify``
checks given projections against the SDP on all or a sample of frames.
"""

import dataclasses

import numpy as np

from ..options import PROJECTION_METHODS, VARIETIES
from ..core.validation import as_float_array, check_choice
from ..core.rotations import check_rotations
from ..varieties import BY_NAME, as_variety
from . import ray, sdp
from .aligned import project_aligned_fast
from .sdp import DEFAULT_THRESHOLD, NonExactProjectionWarning, SDPCertificate
from .search import project_fast

__all__ = ["VARIETIES", "METHODS", "ALIGNED_METHODS", "project", "project_aligned", "certify",
           "CertificationReport", "NonExactProjectionWarning", "SDPCertificate", "DEFAULT_THRESHOLD"]

METHODS = PROJECTION_METHODS
#: aligned projection methods of each variety, by name (read from the varieties)
ALIGNED_METHODS = {name: variety.aligned_projection_methods for name, variety in BY_NAME.items()}
_FAST_OPTIONS = {"seeds", "candidates", "keep", "iterations", "prune_after", "workers", "adaptive", "initial"}
_SDP_OPTIONS = {"return_certificate", "threshold", "progress", "polish", "solver", "solver_options"}
_RAY_OPTIONS = {"iterations", "step", "seeds"}


def _check_targets(variety, y, name="y"):
    d = variety.dim
    y = as_float_array(y, name, (d,))
    if y.ndim > 2:
        raise ValueError(f"{name} must have shape (N, {d}) or ({d},), got {y.shape}")
    single = y.ndim == 1
    return np.atleast_2d(y), single


def _check_options(method, options, allowed):
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(f"unknown option(s) {', '.join(unknown)} for method {method!r}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def _check_normals(normals, count):
    normals = as_float_array(normals, "normals", (3,))
    normals = np.atleast_2d(normals)
    if normals.ndim != 2 or len(normals) != count:
        raise ValueError(f"normals must have shape ({count}, 3) to match y, got {normals.shape}")
    norms = np.linalg.norm(normals, axis=1)
    if np.any(norms < 1e-12):
        raise ValueError(f"normals contains {int(np.count_nonzero(norms < 1e-12))} zero vector(s)")
    return normals / norms[:, None]


def _unbatch(result, single):
    if not single:
        return result
    if isinstance(result, tuple):
        return (result[0][0],) + result[1:]
    return result[0]


def project(variety, y, *, method="fast", **options):
    """Nearest point of ``variety`` to each target.

    Parameters
    ----------
    variety : Variety or its name ("octahedral" | "odeco")
    y : (N, d) or (d,) array, d = ``variety.dim`` (9 octahedral, 15 odeco)
    method : "fast" | "sdp" | "ray"
    **options
        fast: ``seeds`` (default ``variety.seed_count``), ``candidates``, ``keep``, ``iterations``,
        ``prune_after``, ``workers``, ``adaptive`` (False: exhaustive search on every frame),
        ``initial`` (warm-start rotations (N, 3, 3) or (3, 3), e.g. the previous iterate's frames:
        polished as extra candidates, never replacing the seed search).
        sdp: ``return_certificate``, ``threshold`` (default 1e-6), ``progress`` (True for stderr,
        or a callable(done, total)), ``polish``, ``solver``, ``solver_options``.
        ray: ``iterations``, ``step``, ``seeds``.

    Returns
    -------
    q : array of y's shape. With sdp's ``return_certificate``, ``(q, SDPCertificate)``; without
    it, frames that are not certified exact raise a NonExactProjectionWarning naming how many.
    """
    variety = as_variety(variety)
    y, single = _check_targets(variety, y)
    check_choice(method, "method", METHODS)
    if method == "fast":
        _check_options(method, options, _FAST_OPTIONS)
        if options.get("initial") is not None:
            initial = check_rotations(options["initial"], "initial").reshape(-1, 3, 3)
            if len(initial) != len(y):
                raise ValueError(f"initial must hold one rotation per target ({len(y)}), got {len(initial)}")
            options["initial"] = initial
        result = project_fast(variety, y, **options)
    elif method == "sdp":
        _check_options(method, options, _SDP_OPTIONS)
        result = sdp.project(variety, y, **options)
    else:
        _check_options(method, options, _RAY_OPTIONS)
        result = ray.project(variety, y, **options)
    return _unbatch(result, single)


def project_aligned(variety, y, normals, *, method="fast", frames=None, **options):
    """Nearest frame with an axis along the unit normal (odeco: that axis of weight 1).

    Parameters
    ----------
    variety : Variety or its name
    y : (N, d) or (d,) array
    normals : (N, 3) or (3,) array, normalized here
    method : one of ``variety.aligned_projection_methods``: "fast" (octahedral: closed form,
        eq. 12; odeco: 1-D angle search, weights in closed form, Newton polish) or "sdp" (odeco:
        6x6 relaxation; options as for :func:`project`).
    frames : (N, d, d) array or None, method "fast" only: precomputed rho(r_n) =
        ``variety.wigner(rotations.rotations_z_to(normals))``. Callers that project the same
        boundary vertices every iteration pass them to skip recomputing the Wigner matrices; the
        result is the same as without them (normals are then only validated).

    Returns
    -------
    q : array of y's shape (with ``return_certificate``, ``(q, SDPCertificate)``).
    """
    variety = as_variety(variety)
    y, single = _check_targets(variety, y)
    normals = _check_normals(normals, len(y))
    check_choice(method, "aligned method", variety.aligned_projection_methods)
    if frames is not None:
        if method != "fast":
            raise ValueError("frames is only supported by the aligned method 'fast'")
        d = variety.dim
        frames = as_float_array(frames, "frames", (d, d))
        frames = frames.reshape(-1, d, d)
        if len(frames) != len(y):
            raise ValueError(f"frames must have shape ({len(y)}, {d}, {d}) to match y, got {frames.shape}")
    if method == "fast":
        _check_options(method, options, set())
        result = project_aligned_fast(variety, y, normals, frames=frames)
    else:
        _check_options(method, options, _SDP_OPTIONS)
        result = sdp.project_aligned(variety, y, normals, **options)
    return _unbatch(result, single)


@dataclasses.dataclass
class CertificationReport:
    """SDP check of given projections q of targets y on a set of frames.

    indices : (K,) frames checked;  distance, sdp_distance : (K,) |q - y| and |q_sdp - y|
    gap : distance - sdp_distance (> tol means q is not the nearest point)
    ratio, exact : the SDP certificate of each checked frame;  ok : exact and gap <= tol
    """

    indices: np.ndarray
    distance: np.ndarray
    sdp_distance: np.ndarray
    gap: np.ndarray
    ratio: np.ndarray
    exact: np.ndarray
    ok: np.ndarray
    tol: float

    @property
    def all_ok(self):
        return bool(np.all(self.ok))


def certify(variety, y, q, *, sample=None, rng=None, tol=1e-9, threshold=DEFAULT_THRESHOLD, progress=None):
    """Certify projections q of y by SDP on all frames or a random ``sample`` of them.

    Parameters
    ----------
    variety : Variety or its name
    y, q : (N, d) arrays, targets and their claimed projections
    sample : int or None, number of frames to check (None: all)
    rng : seed or Generator choosing the sample
    tol : a frame is ok when its SDP is exact and |q - y| <= |q_sdp - y| + tol
    threshold, progress : as for the "sdp" method of :func:`project`

    Returns
    -------
    CertificationReport
    """
    variety = as_variety(variety)
    y, _ = _check_targets(variety, y)
    q, _ = _check_targets(variety, q, "q")
    if q.shape != y.shape:
        raise ValueError(f"q shape {q.shape} does not match y shape {y.shape}")
    N = len(y)
    if sample is None or sample >= N:
        idx = np.arange(N)
    else:
        if int(sample) < 1:
            raise ValueError(f"sample must be a positive count, got {sample!r}")
        idx = np.sort(np.random.default_rng(rng).choice(N, int(sample), replace=False))
    q_sdp, cert = sdp.project(variety, y[idx], return_certificate=True, threshold=threshold, progress=progress)
    dist = np.linalg.norm(q[idx] - y[idx], axis=1)
    sdp_dist = np.linalg.norm(q_sdp - y[idx], axis=1)
    gap = dist - sdp_dist
    return CertificationReport(indices=idx, distance=dist, sdp_distance=sdp_dist, gap=gap, ratio=cert.ratio,
                               exact=cert.exact, ok=cert.exact & (gap <= tol), tol=float(tol))
