"""Reference projection by semidefinite relaxation (paper §4.2, problem SDP_F), with certificates.

For a variety cut out by quadrics x^T P_i x = 0 on x = [1; q], the nearest point to y is

    minimize <Y, X>  over X PSD,  X_00 = 1,  <P_i, X> = 0,        Y = [[|y|^2, -y^T], [-y, I]],

which is exact when the optimum X* has rank one (X* = [1; q][1; q]^T); the certificate of a frame is
the eigenvalue ratio lambda_2(X*) / lambda_1(X*). Octahedral: X is 10x10 (15 inhomogeneous quadrics
on [1; q]); odeco: 16x16 (the 27 homogeneous quadrics on q lifted to [1; q]); aligned odeco: 6x6
(the quadrics of the reduced coordinates s lifted to [1; s]).

Each problem is built once with a cvxpy Parameter for y and re-solved per frame (DPP, so the
compilation is cached). The default solver is SCS with eps_abs = eps_rel = 1e-9 (measured: the
rounded solutions are within ~1e-9 of the exact projection, eigenvalue ratios ~1e-10 for rank-one
optima); SCS's defaults (1e-4) are far too loose, and Clarabel stalls at ~1e-7 on these problems
(status "optimal_inaccurate" even with tightened tolerances). The rank-one solution is then polished: the top eigenvector
gives a point near the variety, and Newton steps on the variety (``projection_fast``) make the
returned frame a stationary point accurate to ~1e-12.
"""

import dataclasses
import functools
import sys
import time
import warnings

import numpy as np

from ..varieties import quadrics

__all__ = ["NonExactProjectionWarning", "SDPCertificate", "DEFAULT_THRESHOLD", "SOLVER_OPTIONS",
           "solve_relaxation", "project", "project_aligned_odeco", "progress_printer"]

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


def _lift_homogeneous(mats):
    k, d, _ = mats.shape
    out = np.zeros((k, d + 1, d + 1))
    out[:, 1:, 1:] = mats
    return out


@functools.lru_cache(maxsize=None)
def _lifted_quadrics(kind):
    if kind == "octahedral":
        return quadrics.octahedral_quadrics()
    if kind == "odeco":
        return _lift_homogeneous(quadrics.odeco_quadrics())
    if kind == "odeco_aligned":
        return _lift_homogeneous(quadrics.odeco_aligned_quadrics())
    raise ValueError(f"unknown SDP kind {kind!r}")


@functools.lru_cache(maxsize=None)
def _problem(kind):
    """cvxpy problem for one family, built once: (problem, X variable, y parameter)."""
    import cvxpy as cp

    P = _lifted_quadrics(kind)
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


def solve_relaxation(kind, y, threshold=DEFAULT_THRESHOLD, progress=None, solver=DEFAULT_SOLVER,
                     solver_options=None):
    """Solve the relaxation for each target y (N, n-1) of family ``kind``.

    kind: "octahedral" (n = 10), "odeco" (16) or "odeco_aligned" (6).
    Returns (rounded points (N, n-1) from the top eigenvector, SDPCertificate).
    ``progress``: None, True (stderr progress line) or a callable(done, total).
    A frame is exact when the solver succeeded (optimal, or optimal_inaccurate) and its ratio is
    at most ``threshold``.
    """
    import cvxpy as cp

    problem, X, param = _problem(kind)
    if solver not in SOLVER_OPTIONS:
        raise ValueError(f"unknown SDP solver {solver!r}; choose one of {', '.join(SOLVER_OPTIONS)}")
    opts = dict(SOLVER_OPTIONS[solver] if solver_options is None else solver_options)
    N = len(y)
    if progress is True:
        progress = progress_printer(f"SDP {kind}")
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


def project(variety, y, return_certificate=False, threshold=DEFAULT_THRESHOLD, progress=None,
            polish=True, solver=DEFAULT_SOLVER, solver_options=None):
    """SDP projection of y (N, 9 | 15) onto the octahedral / odeco variety (validated input).

    Returns q (N, d), or (q, SDPCertificate) with ``return_certificate``. Without it, a
    NonExactProjectionWarning names the number of frames that are not certified exact.
    The rounded SDP solution is polished by Newton steps on the variety (``polish=True``).
    Octahedral y = 0 (all frames equally near) returns q0 without a solve (exact, ratio 0).
    """
    from . import fast as pf
    from ..varieties.octahedral import Q0, rotations_from_coeffs
    from ..varieties.odeco import frames_from_coeffs

    N = len(y)
    norms = np.linalg.norm(y, axis=1)
    if variety == "octahedral":
        zero = norms == 0
        solve = ~zero
        q = np.tile(Q0, (N, 1))
        rounded, cert_part = solve_relaxation("octahedral", y[solve], threshold, progress, solver, solver_options)
        if polish and len(rounded):
            rounded, _, _ = pf.polish_rotations("octahedral", rotations_from_coeffs(_nonzero(rounded, Q0)), y[solve])
            _check_bound(cert_part, rounded, y[solve])
        q[solve] = rounded
        cert = _expand(cert_part, solve, N, threshold)
    else:
        # the odeco variety is a cone: solve for unit targets (better conditioned) and scale back
        zero = norms == 0
        solve = ~zero
        u = y[solve] / norms[solve, None]
        rounded, cert_part = solve_relaxation("odeco", u, threshold, progress, solver, solver_options)
        if polish and len(rounded):
            R, _ = frames_from_coeffs(rounded)
            rounded, _, _ = pf.polish_rotations("odeco", R, u)
            _check_bound(cert_part, rounded, u)
        q = np.zeros((N, 15))
        q[solve] = rounded * norms[solve, None]
        cert = _expand(cert_part, solve, N, threshold)
    if return_certificate:
        return q, cert
    _warn_not_exact(cert, variety)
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


def project_aligned_odeco(y, normals, return_certificate=False, threshold=DEFAULT_THRESHOLD, progress=None,
                          polish=True, solver=DEFAULT_SOLVER, solver_options=None):
    """SDP (6x6) projection onto odeco frames with axis n of weight 1 (eq. 13); y (N, 15), unit normals.

    Returns q (N, 15) (and an SDPCertificate with ``return_certificate``).
    """
    from . import fast as pf
    from ..core import spherical_harmonics as sh
    from ..varieties.odeco import B_Z, Q_Z
    from ..core.rotations import rotations_z_to

    rho = sh.wigner_odeco(rotations_z_to(normals))
    local = np.einsum("nji,nj->ni", rho, y)
    t = (local - Q_Z) @ B_Z
    s, cert = solve_relaxation("odeco_aligned", t, threshold, progress, solver, solver_options)
    if polish and len(s):
        s = pf.polish_reduced_odeco(t, s)
        # <Y, X> on [1; s] minus |t|^2 is the relaxation value of |s - t|^2
        _check_bound(cert, s, t)
    q = np.einsum("nij,nj->ni", rho, Q_Z + s @ B_Z.T)
    if return_certificate:
        return q, cert
    _warn_not_exact(cert, "aligned odeco")
    return q
