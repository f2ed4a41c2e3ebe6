"""Greedy integer rounding of the seamless map (in the manner of CoMISo's mixed-integer solver).

The integer forms of a :class:`parametrization.SeamlessProblem` are fixed to integers in rounds,
in two levels: first the transverse coordinates of singular vertices and the boundary planes,
then the cut translations (a translation around a singular edge is integral for a singular edge
at half-integer coordinates too, so fixing translations first could make the singular
coordinates infeasible). After each solve, every form already within ``snap`` of an integer is
fixed to it; of the others, those within ``near`` of an integer are all rounded, or else the
``batch_fraction`` closest. Then the problem is solved again. A batch whose solve cannot meet the
constraints is halved and retried; a single form that cannot be rounded either way is left free
and counted in ``unrounded``.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .parametrization import FORM_KINDS

__all__ = ["RoundingResult", "round_map", "ROUNDING_ORDER"]

#: rounding levels: each level's forms are all fixed before the next level starts
ROUNDING_ORDER = (("singular", "boundary"), ("translation",))


@dataclass
class RoundingResult:
    """x (N, 3) rounded map; fixed (q,) bool; targets (q,) integer values of the fixed forms;
    residual: ``|C x - d|_inf`` over all constraints with the integer ones; form_error: largest
    distance of a fixed form from its integer; unrounded: forms left free; rounds; solves."""

    x: np.ndarray
    fixed: np.ndarray
    targets: np.ndarray
    residual: float
    form_error: float
    unrounded: int
    rounds: int
    solves: int


def round_map(problem, x0=None, *, batch_fraction=0.5, near=0.1, snap=1e-6, feasible_tol=1e-7, tol=1e-10,
              max_solves=24, conflict_share=1e-2):
    """Round the integer forms of ``problem`` greedily, re-solving after each batch.

    Parameters
    ----------
    problem : parametrization.SeamlessProblem
    x0 : (N, 3) continuous solution, computed if None
    batch_fraction : float, share of a kind's unfixed forms rounded per round when none is
        within ``near`` of an integer
    snap : forms within this of an integer count as integral and are fixed to it
    feasible_tol : a solve whose constraint residual exceeds this rejects its batch
    max_solves : once this many solves are spent, all remaining forms are rounded in one last
        solve whatever its residual (which is then reported)
    conflict_share : after an infeasible solve, the batch's forms whose constraint residual
        exceeds this share of the largest are taken out of the batch before it is retried

    Returns
    -------
    RoundingResult
    """
    L = problem.forms
    q = L.shape[0]
    kind = np.asarray(problem.form_kind)
    priority = np.empty(len(FORM_KINDS), dtype=np.int64)
    for p, names in enumerate(ROUNDING_ORDER):
        for name in names:
            priority[FORM_KINDS.index(name)] = p
    prio = priority[kind] if q else np.zeros(0, dtype=np.int64)
    fixed = np.zeros(q, dtype=bool)
    given_up = np.zeros(q, dtype=bool)
    targets = np.zeros(q)
    solves = 0
    if x0 is None:
        x0, _, _, _ = problem.solve(tol=tol)
        solves += 1
    x = x0
    rounds = 0

    n_c = problem.C.shape[0]

    def attempt(choose, values):
        rows = np.flatnonzero(fixed | choose)
        C = sp.vstack([problem.C, L[rows]]).tocsr()
        t = targets.copy()
        t[choose] = values[choose]
        d = np.concatenate([problem.d, t[rows]])
        xn, _, residual, _ = problem.solve(C, d, tol=tol)
        form_res = np.zeros(q)
        if residual > feasible_tol:
            form_res[rows] = np.abs(C[n_c:] @ xn.reshape(-1) - d[n_c:])
        return xn, residual, t, form_res

    while not (fixed | given_up).all():
        rounds += 1
        val = L @ x.reshape(-1)
        near_int = np.rint(val)
        dist = np.abs(val - near_int)
        open_ = ~fixed & ~given_up
        level = prio[open_].min()
        choose = open_ & (dist <= snap)
        cand = np.flatnonzero(open_ & ~choose & (prio == level))
        if cand.size:
            close = cand[dist[cand] <= near]
            if close.size:
                pick = close
            else:
                k = max(1, int(np.ceil(batch_fraction * cand.size)))
                pick = cand[np.argsort(dist[cand], kind="stable")[:k]]
        else:
            pick = cand
        if solves >= max_solves:
            pick = np.flatnonzero(open_)
        while True:
            trial = choose.copy()
            trial[pick] = True
            xn, residual, t, form_res = attempt(trial, near_int)
            solves += 1
            if residual <= feasible_tol or solves > max_solves:
                break
            if pick.size > 1:
                # the constraints' least-squares residual is nonzero only on forms in a conflict:
                # retry without the batch's conflicting forms (the closest one if all conflict)
                conflict = form_res[pick] > max(conflict_share * residual, feasible_tol)
                if conflict.all() or not conflict.any():
                    order = np.argsort(dist[pick], kind="stable")
                    pick = pick[order[:1]] if conflict.all() else pick[order[: pick.size // 2]]
                else:
                    pick = pick[~conflict]
                continue
            if pick.size == 1:  # the other side of the nearest integer, else leave it free
                other = near_int.copy()
                other[pick] = near_int[pick] + np.where(val[pick] > near_int[pick], 1.0, -1.0)
                xn, residual, t, _ = attempt(trial, other)
                solves += 1
                if residual <= feasible_tol:
                    break
                given_up[pick] = True
                pick = pick[:0]
                continue
            break  # only already-integral forms, which cannot fail
        fixed |= choose
        fixed[pick] = True
        targets = t
        x = xn
    C = sp.vstack([problem.C, L[fixed]]).tocsr()
    d = np.concatenate([problem.d, targets[fixed]])
    residual = float(np.abs(C @ x.reshape(-1) - d).max()) if C.shape[0] else 0.0
    val = L @ x.reshape(-1)
    form_error = float(np.abs(val[fixed] - targets[fixed]).max()) if fixed.any() else 0.0
    return RoundingResult(x=x, fixed=fixed, targets=targets, residual=residual, form_error=form_error,
                          unrounded=int(given_up.sum()), rounds=rounds, solves=solves)
