"""Reference projection by semidefinite relaxation (paper §4.2, problem SDP_F), with certificates.

For a variety cut out by quadrics x^T P_i x = 0 on x = [1; q], the nearest point to y is

    minimize <Y, X>  over X PSD,  X_00 = 1,  <P_i, X> = 0,        Y = [[|y|^2, -y^T], [-y, I]],

which is exact when the optimum X* has rank one (X* = [1; q][1; q]^T); the certificate of a frame is
the eigenvalue ratio lambda_2(X*) / lambda_1(X*). Octahedral: X is 10x10 (15 inhomogeneous quadrics
on [1; q]); odeco: 16x16 (the 27 homogeneous quadrics on q lifted to [1; q]); aligned odeco: 6x6
(the quadrics of the reduced coordinates s lifted to [1; s]).

Each problem is built once with a cvxpy Parameter for y and re-solved per frame (DPP, so the
compilation is cached). The default solver is SCS with eps_abs = eps_rel = 1e-9: SCS's defaults
(1e-4) are far too loose for a reference, and Clarabel stalls at status "optimal_inaccurate" on
these problems even with tightened tolerances. The rank-one solution is then polished: the top
eigenvector gives a point near the variety, and Newton steps on the variety (``projection.newton``)
make the returned frame a stationary point to round-off.
"""

import dataclasses
import functools
import sys
import time
import warnings

import numpy as np

from .aligned import polish_reduced, reduced_targets
from .search import polish_rotations

__all__ = ["NonExactProjectionWarning", "SDPCertificate", "DEFAULT_THRESHOLD", "SOLVER_OPTIONS",
           "solve_relaxation", "project", "project_aligned", "progress_printer"]

#: frames whose eigenvalue ratio lambda_2 / lambda_1 exceeds this are reported as not exact
DEFAULT_THRESHOLD = 1e-6
#: default solver and per-solver settings (``solver`` / ``solver_options`` override them)
DEFAULT_SOLVER = "SCS"
SOLVER_OPTIONS = {
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
    "CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 400},
}


class NonExactProjectionWarning(UserWarning):
    """Some SDP projections were not certified exact (eigenvalue ratio above the threshold)."""


@dataclasses.dataclass
class SDPCertificate:
    """Per-frame certificate of an SDP projection.

    ratio : (N,) lambda_2 / lambda_1 of the SDP optimum (0 for frames that needed no solve, y = 0)
    exact : (N,) bool, ratio <= threshold and the solver reported success
    threshold : float
    status : (N,) solver status strings
    objective : (N,) SDP optimal value <Y, X*> (a lower bound on the squared distance)
    seconds : total solver wall time
    """

    ratio: np.ndarray
    exact: np.ndarray
    threshold: float
    status: np.ndarray
    objective: np.ndarray
    seconds: float = 0.0

    @property
    def n_not_exact(self):
        return int(np.count_nonzero(~self.exact))


def _cvxpy():
    # cvxpy takes seconds to import: only SDP users pay for it
    import cvxpy

    return cvxpy


@functools.lru_cache(maxsize=None)
def _problem(variety, aligned):
    """cvxpy problem of ``variety`` (its aligned set if ``aligned``), built once: (problem, X, y)."""
    cp = _cvxpy()
    P = variety.aligned_moment_quadrics if aligned else variety.moment_quadrics
    n = P.shape[1]
    X = cp.Variable((n, n), PSD=True)
    y = cp.Parameter(n - 1)
    A = P.reshape(len(P), -1)  # <P_i, X> = vec(P_i) . vec(X)
    constraints = [X[0, 0] == 1, A @ cp.vec(X, order="C") == 0]
    # <Y, X> - |y|^2 = trace(X[1:, 1:]) - 2 y . X[1:, 0]  (|y|^2 is added back to the value)
    objective = cp.Minimize(cp.trace(X[1:, 1:]) - 2 * (y @ X[1:, 0]))
    return cp.Problem(objective, constraints), X, y


def progress_printer(label, every=1.0):
    """A progress callable(done, total) printing a rate line to stderr at most every ``every`` s."""
    start = time.perf_counter()
    last = [start]

    def report(done, total):
        now = time.perf_counter()
        if done == total or now - last[0] >= every:
            last[0] = now
            rate = done / max(now - start, 1e-9)
            print(f"\r{label}: {done}/{total} SDP solves ({rate:.0f}/s)", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)

    return report


def solve_relaxation(variety, y, *, aligned=False, threshold=DEFAULT_THRESHOLD, progress=None,
                     solver=DEFAULT_SOLVER, solver_options=None):
    """Solve the relaxation of ``variety`` (its aligned set if ``aligned``) for each target.

    Parameters
    ----------
    variety : Variety
    y : (N, m) targets: coefficients (m = d), or reduced coordinates (m = reduced_dim) if ``aligned``.
    aligned : use :attr:`Variety.aligned_moment_quadrics` ((m + 1) x (m + 1) moment matrix).
    threshold : a frame is exact when the solver succeeded (optimal, or optimal_inaccurate) and
        its eigenvalue ratio is at most this.
    progress : None, True (stderr progress line) or a callable(done, total).
    solver, solver_options : cvxpy solver name and its settings (default ``SOLVER_OPTIONS[solver]``).

    Returns
    -------
    rounded : (N, m) points from the top eigenvector of each optimum;  certificate : SDPCertificate
    """
    cp = _cvxpy()
    label = f"{variety.name}_aligned" if aligned else variety.name
    problem, X, param = _problem(variety, aligned)
    if solver not in SOLVER_OPTIONS:
        raise ValueError(f"unknown SDP solver {solver!r}; choose one of {', '.join(SOLVER_OPTIONS)}")
    opts = dict(SOLVER_OPTIONS[solver] if solver_options is None else solver_options)
    N = len(y)
    if progress is True:
        progress = progress_printer(f"SDP {label}")
    if callable(progress):
        report = lambda done: progress(done, N)  # noqa: E731
    else:
        report = None
    rounded = np.zeros((N, y.shape[1]))
    ratio = np.zeros(N)
    ok = np.zeros(N, dtype=bool)
    status = np.empty(N, dtype=object)
    value = np.full(N, np.nan)
    t0 = time.perf_counter()
    for i in range(N):
        param.value = y[i]
        try:
            with warnings.catch_warnings():  # inaccuracy is reported through the certificate
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **opts)
            status[i] = problem.status
        except cp.error.SolverError as exc:  # report, never hide
            status[i] = f"error: {exc}"
        Xv = X.value
        if Xv is not None and status[i] in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            Xv = 0.5 * (Xv + Xv.T)
            evals, evecs = np.linalg.eigh(Xv)
            top = evals[-1]
            ratio[i] = max(evals[-2], 0.0) / top if top > 0 else np.inf
            v = evecs[:, -1] * np.sqrt(max(top, 0.0))
            v = v * (1.0 if v[0] >= 0 else -1.0)
            rounded[i] = v[1:] / v[0] if v[0] > 1e-8 else v[1:]
            ok[i] = True
            value[i] = problem.value + float(y[i] @ y[i])
        else:
            ratio[i] = np.inf
        if report is not None:
            report(i + 1)
    seconds = time.perf_counter() - t0
    cert = SDPCertificate(ratio=ratio, exact=ok & (ratio <= threshold), threshold=float(threshold),
                          status=status, objective=value, seconds=seconds)
    return rounded, cert


def _warn_not_exact(cert, what):
    if cert.n_not_exact:
        warnings.warn(f"{cert.n_not_exact} of {len(cert.exact)} {what} SDP projections are not exact "
                      f"(eigenvalue ratio > {cert.threshold:g}); their frames are the rounded, locally "
                      f"polished SDP solution, not certified nearest points. Pass return_certificate=True "
                      f"to see which.", NonExactProjectionWarning, stacklevel=4)


def project(variety, y, *, return_certificate=False, threshold=DEFAULT_THRESHOLD, progress=None,
            polish=True, solver=DEFAULT_SOLVER, solver_options=None):
    """SDP projection of validated targets y (N, d) onto ``variety`` (a Variety).

    Returns q (N, d), or (q, SDPCertificate) with ``return_certificate``. Without it, a
    NonExactProjectionWarning names the number of frames that are not certified exact.
    The rounded SDP solution is polished by Newton steps on the variety (``polish=True``).
    y = 0 needs no solve (exact, ratio 0): on a cone it projects to 0, otherwise every frame is
    equally near and it returns the canonical frame.
    """
    N = len(y)
    norms = np.linalg.norm(y, axis=1)
    zero = norms == 0
    solve = ~zero
    # a cone's projection scales with the target: solve for unit targets (better conditioned)
    scale = norms[solve, None] if variety.is_cone else 1.0
    targets = y[solve] / scale
    rounded, cert_part = solve_relaxation(variety, targets, threshold=threshold, progress=progress, solver=solver,
                                          solver_options=solver_options)
    if polish and len(rounded):
        R, _ = variety.frames(_nonzero(rounded, variety.canonical))
        rounded, _, _ = polish_rotations(variety, R, targets)
        _check_bound(cert_part, rounded, targets)
    q = np.zeros((N, variety.dim)) if variety.is_cone else np.tile(variety.canonical, (N, 1))
    q[solve] = rounded * scale
    cert = _expand(cert_part, solve, N, threshold)
    if return_certificate:
        return q, cert
    _warn_not_exact(cert, variety.name)
    return q


def _check_bound(cert, q, y, rtol=1e-7):
    """The SDP value is a lower bound on |q - y|^2: a rank-one certificate must be attained."""
    d2 = np.sum((q - y) ** 2, axis=1)
    attained = d2 <= cert.objective + rtol * (1.0 + np.abs(cert.objective))
    cert.exact &= attained


def _nonzero(q, fallback):
    bad = np.linalg.norm(q, axis=1) < 1e-12
    if np.any(bad):
        q = q.copy()
        q[bad] = fallback
    return q


def _expand(cert, mask, N, threshold):
    """Certificate of the solved frames -> certificate of all N (unsolved: exact, ratio 0)."""
    ratio = np.zeros(N)
    exact = np.ones(N, dtype=bool)
    status = np.full(N, "trivial", dtype=object)
    value = np.zeros(N)
    ratio[mask], exact[mask], status[mask], value[mask] = cert.ratio, cert.exact, cert.status, cert.objective
    return SDPCertificate(ratio=ratio, exact=exact, threshold=float(threshold), status=status,
                          objective=value, seconds=cert.seconds)


def project_aligned(variety, y, normals, *, return_certificate=False, threshold=DEFAULT_THRESHOLD,
                    progress=None, polish=True, solver=DEFAULT_SOLVER, solver_options=None):
    """SDP projection onto the frames aligned with unit ``normals`` (N, 3), for a variety with
    :attr:`Variety.aligned_quadrics` (odeco: the normal's axis of weight 1, eq. 13, a 6x6 relaxation).

    y (N, d) validated. Returns q (N, d) (and an SDPCertificate with ``return_certificate``).
    """
    if variety.aligned_quadrics is None:
        raise ValueError(f"the {variety.name} variety has no aligned SDP")
    rho, t = reduced_targets(variety, y, normals)
    s, cert = solve_relaxation(variety, t, aligned=True, threshold=threshold, progress=progress, solver=solver,
                               solver_options=solver_options)
    if polish and len(s):
        s = polish_reduced(variety, t, s)
        # <Y, X> on [1; s] minus |t|^2 is the relaxation value of |s - t|^2
        _check_bound(cert, s, t)
    q = np.einsum("nij,nj->ni", rho, variety.aligned_offset + s @ variety.aligned_basis.T)
    if return_certificate:
        return q, cert
    _warn_not_exact(cert, f"aligned {variety.name}")
    return q
