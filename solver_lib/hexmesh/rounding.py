"""Greedy integer rounding of the seamless map (in the manner of CoMISo's mixed-integer solver).

The integer forms of a :class:`parametrization.SeamlessProblem` are fixed to integers in rounds,
in two levels: first the transverse coordinates of singular vertices and the boundary planes,
then the cut translations (a translation around a singular edge is integral for a singular edge
at half-integer coordinates too, so fixing translations first could make the singular
coordinates infeasible). After each solve, every form already within ``snap`` of an integer is
fixed to it; of the others, those within ``near`` of an integer are all rounded, or else the
``batch_fraction`` closest. Then the problem is solved again.

Each feasible solve also returns random directions in the null space of the constraints met so
far: a form that is zero on all of them is fixed by those constraints, so it is either integral
already or can never be rounded (it is then left free and counted in ``unrounded``, without a
solve). A batch whose solve cannot meet the constraints is retried without its forms that carry
the constraints' least-squares residual (the forms in conflict); a single form that fails is
fixed by the others and left free.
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


def round_map(problem, initial=None, *, batch_fraction=0.5, near=0.1, snap=1e-6, feasible_tol=1e-7, tol=1e-10,
              max_solves=24, conflict_share=1e-2, probes=2, seed=0):
    """Round the integer forms of ``problem`` greedily, re-solving after each batch.

    Parameters
    ----------
    problem : parametrization.SeamlessProblem
    initial : parametrization.Solution of ``problem.solve(probes=probes)``, computed if None
    batch_fraction : float, share of a kind's unfixed forms rounded per round when none is
        within ``near`` of an integer
    snap : forms within this of an integer count as integral and are fixed to it
    feasible_tol : a solve whose constraint residual exceeds this rejects its batch
    max_solves : once this many solves are spent, all remaining forms are rounded in one last
        solve whatever its residual (which is then reported)
    conflict_share : after an infeasible solve, the batch's forms whose constraint residual
        exceeds this share of the largest are taken out of the batch before it is retried
    probes : null-space directions per feasible solve that tell which forms are already fixed
    seed : seeds the null-space directions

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
    if initial is None:
        initial = problem.solve(tol=tol, probes=probes, seed=seed)
        solves += 1
    x, directions = initial.x, initial.directions
    rounds = 0

    def attempt(choose, values):
        rows = np.flatnonzero(fixed | choose)
        t = targets.copy()
        t[choose] = values[choose]
        sol = problem.solve(L[rows], t[rows], tol=tol, probes=probes, seed=seed + solves + 1)
        form_res = np.zeros(q)
        if sol.residual > feasible_tol:
            form_res[rows] = np.abs(L[rows] @ sol.x.reshape(-1) - t[rows])
        return sol, t, form_res

    while not (fixed | given_up).all():
        rounds += 1
        val = L @ x.reshape(-1)
        near_int = np.rint(val)
        dist = np.abs(val - near_int)
        open_ = ~fixed & ~given_up
        if directions is not None and solves < max_solves:
            sensitivity = np.abs(L @ directions).max(axis=1)
            determined = open_ & (sensitivity <= 1e-6 * max(sensitivity.max(), 1e-300))
            hopeless = determined & (dist > snap)
            given_up |= hopeless
            open_ &= ~hopeless
            if not open_.any():
                break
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
            sol, t, form_res = attempt(trial, near_int)
            solves += 1
            if sol.residual <= feasible_tol or solves > max_solves:
                break
            if pick.size > 1:
                # the constraints' least-squares residual is nonzero only on forms in a conflict:
                # retry without the batch's conflicting forms (the closest one if all conflict)
                conflict = form_res[pick] > max(conflict_share * sol.residual, feasible_tol)
                if conflict.all() or not conflict.any():
                    order = np.argsort(dist[pick], kind="stable")
                    pick = pick[order[:1]] if conflict.all() else pick[order[: pick.size // 2]]
                else:
                    pick = pick[~conflict]
                continue
            if pick.size == 1:
                # one form added to feasible constraints fails only if they fix its value (to a
                # non-integer, or it would have been snapped): no integer is feasible for it
                given_up[pick] = True
                pick = pick[:0]
                continue
            break  # only already-integral forms, which cannot fail
        fixed |= choose
        fixed[pick] = True
        targets = t
        x, directions = sol.x, sol.directions
    C = sp.vstack([problem.C, L[fixed]]).tocsr()
    d = np.concatenate([problem.d, targets[fixed]])
    residual = float(np.abs(C @ x.reshape(-1) - d).max()) if C.shape[0] else 0.0
    val = L @ x.reshape(-1)
    form_error = float(np.abs(val[fixed] - targets[fixed]).max()) if fixed.any() else 0.0
    return RoundingResult(x=x, fixed=fixed, targets=targets, residual=residual, form_error=form_error,
                          unrounded=int(given_up.sum()), rounds=rounds, solves=solves)
