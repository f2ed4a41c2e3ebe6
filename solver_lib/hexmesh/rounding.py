"""Greedy integer rounding of the seamless map (in the manner of CoMISo's mixed-integer solver).

The integer forms of a :class:`parametrization.SeamlessProblem` (cut translations, transverse
coordinates of singular vertices, boundary plane coordinates) are fixed to integers in rounds:
after each solve, every form already within ``snap`` of an integer is fixed to it, and of the
others the ``batch_fraction`` closest to an integer (at least one) are rounded; then the
constrained problem is solved again. Forms that repeat one quantity (the faces of one boundary
patch, the faces of one cut sheet) become integral together once one of them is fixed.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["RoundingResult", "round_map"]


@dataclass
class RoundingResult:
    """x (N, 3) rounded map; fixed (q,) bool; targets (q,) integer values of the forms;
    residual: ``|C x - d|_inf`` over all constraints with the integer ones;
    form_error: largest distance of a form from an integer; rounds; solve_iterations (list)."""

    x: np.ndarray
    fixed: np.ndarray
    targets: np.ndarray
    residual: float
    form_error: float
    rounds: int
    solve_iterations: list


def round_map(problem, x0=None, *, batch_fraction=0.25, near=0.1, snap=1e-6, max_rounds=60, tol=1e-10):
    """Round the integer forms of ``problem`` greedily, re-solving after each batch.

    Parameters
    ----------
    problem : parametrization.SeamlessProblem
    x0 : (N, 3) continuous solution, computed if None
    batch_fraction : float, share of the unfixed forms rounded per round when none is within
        ``near`` of an integer (forms within ``near`` are all rounded together: with at most a few
        forms per relation their rounding errors cannot add up to an inconsistent integer)
    snap : forms within this of an integer count as integral and are fixed without a choice
    max_rounds : int, after which every remaining form is rounded at once

    Returns
    -------
    RoundingResult
    """
    L = problem.forms
    q = L.shape[0]
    fixed = np.zeros(q, dtype=bool)
    targets = np.zeros(q)
    lam = None
    iterations = []
    if x0 is None:
        x0, lam, _, it = problem.solve(tol=tol)
        iterations.append(it)
    x = x0
    rounds = 0
    while not fixed.all():
        rounds += 1
        val = L @ x.reshape(-1)
        near_int = np.rint(val)
        dist = np.abs(val - near_int)
        free = ~fixed
        choose = free & (dist <= snap)
        candidates = np.flatnonzero(free & ~choose)
        if candidates.size:
            close = candidates[dist[candidates] <= near]
            if close.size and rounds < max_rounds:
                choose[close] = True
            elif rounds < max_rounds:
                k = max(1, int(np.ceil(batch_fraction * candidates.size)))
                choose[candidates[np.argsort(dist[candidates], kind="stable")[:k]]] = True
            else:
                choose[candidates] = True
        targets[choose] = near_int[choose]
        fixed |= choose
        C = sp.vstack([problem.C, L[fixed]]).tocsr()
        d = np.concatenate([problem.d, targets[fixed]])
        if lam is not None and rounds > 1:  # warm start: earlier rows keep their multipliers
            lam = _carry(lam, problem.C.shape[0], prev_fixed, fixed)
        x, lam, residual, it = problem.solve(C, d, lam=lam, tol=tol)
        iterations.append(it)
        prev_fixed = fixed.copy()
    val = L @ x.reshape(-1)
    C = sp.vstack([problem.C, L[fixed]]).tocsr()
    d = np.concatenate([problem.d, targets[fixed]])
    residual = float(np.abs(C @ x.reshape(-1) - d).max()) if C.shape[0] else 0.0
    form_error = float(np.abs(val - np.rint(val)).max()) if q else 0.0
    return RoundingResult(x=x, fixed=fixed, targets=targets, residual=residual, form_error=form_error,
                          rounds=rounds, solve_iterations=iterations)


def _carry(lam, n_base, prev_fixed, fixed):
    """Multipliers for the new row set: base rows and previously fixed forms keep theirs."""
    out = np.zeros(n_base + int(fixed.sum()))
    out[:n_base] = lam[:n_base]
    pos_new = np.cumsum(fixed) - 1
    out[n_base + pos_new[prev_fixed]] = lam[n_base:]
    return out
