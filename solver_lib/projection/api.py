"""Projection onto the frame varieties: dispatcher and input validation.

``project(variety, y, method)`` returns the nearest point of the octahedral (R^9) or odeco (R^15)
variety to each row of y:

* ``"fast"`` (default): batched numpy seed search + Newton polish (``projection_fast``); agrees
  with the SDP reference to ~1e-9 and is the projector used by the optimizers.
* ``"sdp"``: cvxpy semidefinite relaxation with a per-frame rank-one certificate
  (``projection_sdp``); slow (milliseconds per frame), the reference. ``return_certificate=True``
  returns (q, SDPCertificate); otherwise frames that are not certified exact raise a
  NonExactProjectionWarning naming how many.
* ``"ray"``: Ray et al. 2016 approximate projection (``projection_ray``), the hybrid-MBO baseline.

``project_aligned(variety, y, normals, method)`` projects onto frames with an axis along the unit
normal: octahedral in closed form (eq. 12, method "fast"), odeco by the fast 1-D search ("fast")
or the 6x6 SDP ("sdp"). ``certify`` checks fast results against the SDP on all or a sample of
frames. Input is y (N, d) or a single (d,) vector; the output has the same shape.
"""

import dataclasses

import numpy as np

from ..core.validation import as_float_array, check_choice
from ..core.rotations import check_rotations
from .sdp import DEFAULT_THRESHOLD, NonExactProjectionWarning, SDPCertificate

__all__ = ["VARIETIES", "METHODS", "project", "project_aligned", "certify", "CertificationReport",
           "NonExactProjectionWarning", "SDPCertificate", "DEFAULT_THRESHOLD"]

VARIETIES = {"octahedral": 9, "odeco": 15}
METHODS = ("fast", "sdp", "ray")
ALIGNED_METHODS = {"octahedral": ("fast",), "odeco": ("fast", "sdp")}
_FAST_OPTIONS = {"seeds", "candidates", "keep", "iterations", "prune_after", "workers", "adaptive", "initial"}
_SDP_OPTIONS = {"return_certificate", "threshold", "progress", "polish", "solver", "solver_options"}
_RAY_OPTIONS = {"iterations", "step", "seeds"}


def _check_targets(variety, y, name="y"):
    check_choice(variety, "variety", tuple(VARIETIES))
    d = VARIETIES[variety]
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


def project(variety, y, method="fast", **options):
    """Nearest point of ``variety`` ("octahedral" | "odeco") to each row of y (N, d) or (d,).

    Options: fast -> seeds, candidates, keep, iterations, prune_after, workers, adaptive (False:
    exhaustive search on every frame), initial (warm-start rotations (N, 3, 3) or (3, 3), e.g. the
    previous iterate's frames: polished as extra candidates, never replacing the seed search);
    sdp -> return_certificate, threshold (default 1e-6), progress (True for stderr, or a
    callable(done, total)), polish, solver_options; ray -> iterations, step, seeds.
    """
    y, single = _check_targets(variety, y)
    check_choice(method, "method", METHODS)
    if method == "fast":
        from . import fast as pf

        _check_options(method, options, _FAST_OPTIONS)
        if options.get("initial") is not None:
            initial = check_rotations(options["initial"], "initial").reshape(-1, 3, 3)
            if len(initial) != len(y):
                raise ValueError(f"initial must hold one rotation per target ({len(y)}), got {len(initial)}")
            options["initial"] = initial
        fn = pf.project_octahedral if variety == "octahedral" else pf.project_odeco
        result = fn(y, **options)
    elif method == "sdp":
        from . import sdp as projection_sdp

        _check_options(method, options, _SDP_OPTIONS)
        result = projection_sdp.project(variety, y, **options)
    else:
        from . import ray as projection_ray

        _check_options(method, options, _RAY_OPTIONS)
        result = projection_ray.project(variety, y, **options)
    return _unbatch(result, single)


def project_aligned(variety, y, normals, method="fast", frames=None, **options):
    """Nearest frame with an axis along the unit normal (odeco: that axis of weight 1).

    y (N, d) or (d,), normals (N, 3) or (3,) (normalized here). octahedral: closed form (eq. 12),
    method "fast" only; odeco: "fast" (1-D angle search, weights in closed form, Newton polish) or
    "sdp" (6x6 relaxation; options as for ``project``).

    frames (method "fast" only): optional precomputed matrices rho(r_n) with
    r_n = ``rotations.rotations_z_to(normals)``: ``spherical_harmonics.wigner(r_n, 4)`` (N, 9, 9)
    for octahedral, ``spherical_harmonics.wigner_odeco(r_n)`` (N, 15, 15) for odeco. Callers that
    project the same boundary vertices every iteration pass them to skip recomputing the Wigner
    matrices; the result is the same as without them (normals are then only validated).
    """
    y, single = _check_targets(variety, y)
    normals = _check_normals(normals, len(y))
    check_choice(method, "aligned method", ALIGNED_METHODS[variety])
    if frames is not None:
        if method != "fast":
            raise ValueError("frames is only supported by the aligned method 'fast'")
        d = VARIETIES[variety]
        frames = as_float_array(frames, "frames", (d, d))
        frames = frames.reshape(-1, d, d)
        if len(frames) != len(y):
            raise ValueError(f"frames must have shape ({len(y)}, {d}, {d}) to match y, got {frames.shape}")
    if method == "fast":
        from . import fast as pf

        _check_options(method, options, set())
        fn = pf.project_aligned_octahedral if variety == "octahedral" else pf.project_aligned_odeco
        result = fn(y, normals, frames=frames)
    else:
        from . import sdp as projection_sdp

        _check_options(method, options, _SDP_OPTIONS)
        result = projection_sdp.project_aligned_odeco(y, normals, **options)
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


def certify(variety, y, q, sample=None, rng=None, tol=1e-9, threshold=DEFAULT_THRESHOLD, progress=None):
    """Certify projections q of y (both (N, d)) by SDP on all frames or a random ``sample`` of them.

    A frame is ok when its SDP is exact and |q - y| <= |q_sdp - y| + tol.
    """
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
    from . import sdp as projection_sdp

    q_sdp, cert = projection_sdp.project(variety, y[idx], return_certificate=True, threshold=threshold,
                                         progress=progress)
    dist = np.linalg.norm(q[idx] - y[idx], axis=1)
    sdp_dist = np.linalg.norm(q_sdp - y[idx], axis=1)
    gap = dist - sdp_dist
    return CertificationReport(indices=idx, distance=dist, sdp_distance=sdp_dist, gap=gap, ratio=cert.ratio,
                               exact=cert.exact, ok=cert.exact & (gap <= tol), tol=float(tol))
