"""Greedy integer rounding of the seamless map (in the manner of CoMISo's mixed-integer solver).

The integer forms of a :class:`parametrization.SeamlessProblem` are fixed to integers in rounds,
in two levels: first the transverse coordinates of singular vertices and the boundary planes,
then the cut translations (a translation around a singular edge is integral for a singular edge
at half-integer coordinates too, so fixing translations first could make the singular
coordinates infeasible). After each solve, every form already within ``snap`` of an integer is
fixed to it; of the others, those within ``near`` of an integer are all rounded, or else the
``batch_fraction`` closest (all when at most ``min_batch`` are left). Then the problem is solved
again.

Each feasible solve also returns random directions in the null space of the constraints met so
far: a form that is zero on all of them is fixed by those constraints, so it is either integral
already or can never be rounded (it is then left free and counted in ``unrounded``, without a
solve). A batch whose solve cannot meet the constraints is retried without its forms that carry
the constraints' least-squares residual (the forms in conflict), which then wait until the
level's other forms are fixed; a single form that fails is fixed by the others and left free.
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
              max_solves=24, conflict_share=1e-2, probes=2, seed=0, min_batch=64, solver="iterative", check=None):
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
    min_batch : when at most this many forms of the level are left, they are rounded together
    seed : seeds the null-space directions
    solver : the linear solver of every solve, "iterative" or "direct" (the exact reference; see
        :meth:`parametrization.SeamlessProblem.solve`); iterative re-solves start from the last map
    check : optional callable(), called between solver iterations (may raise to cancel)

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
    deferred = np.zeros(q, dtype=bool)  # forms seen in a conflict wait until the others are fixed
    targets = np.zeros(q)
    solves = 0
    if initial is None:
        initial = problem.solve(tol=tol, probes=probes, seed=seed, solver=solver, check=check)
        solves += 1
    sol = initial
    x = sol.x
    rounds = 0
    stale = False  # forms fixed since the last solve (all within snap of their integer)

    def attempt(choose, values):
        rows = np.flatnonzero(fixed | choose)
        t = targets.copy()
        t[choose] = values[choose]
        trial = problem.solve(L[rows], t[rows], tol=tol, probes=probes, seed=seed + solves + 1, solver=solver,
                              start=x, check=check)
        form_res = np.zeros(q)
        if trial.residual > feasible_tol:
            form_res[rows] = trial.form_residual
        return trial, t, form_res

    while not (fixed | given_up).all():
        rounds += 1
        val = L @ x.reshape(-1)
        near_int = np.rint(val)
        dist = np.abs(val - near_int)
        open_ = ~fixed & ~given_up
        if sol.directions is not None:
            sensitivity = np.abs(L @ sol.directions).max(axis=1)
            determined = open_ & (sensitivity <= 1e-6 * max(sensitivity.max(), 1e-300))
            hopeless = determined & (dist > snap)
            given_up |= hopeless
            open_ &= ~hopeless
            if not open_.any():
                break
        level = prio[open_].min()
        choose = open_ & (dist <= snap)
        cand = np.flatnonzero(open_ & ~choose & (prio == level))
        over_budget = solves >= max_solves
        fresh = cand[~deferred[cand]]
        if over_budget:
            pick = np.flatnonzero(open_ & ~choose)
        elif fresh.size:
            close = fresh[dist[fresh] <= near]
            if fresh.size <= min_batch:
                pick = fresh
            elif close.size:
                pick = close
            else:
                k = max(1, int(np.ceil(batch_fraction * fresh.size)))
                pick = fresh[np.argsort(dist[fresh], kind="stable")[:k]]
        elif cand.size:  # only forms seen in conflicts: an independent subset of them, closest first
            pick = _independent(L, cand[np.argsort(dist[cand], kind="stable")], sol, seed + solves)
        else:
            pick = cand
        # a conflict now (after the budget, or among forms that were independent on the null
        # space: nearly fixed by the others, a large move of the map) leaves the forms free
        last_chance = over_budget or not fresh.size
        new_sol = None
        while pick.size:
            trial = choose.copy()
            trial[pick] = True
            attempt_sol, t, form_res = attempt(trial, near_int)
            solves += 1
            if attempt_sol.residual <= feasible_tol:
                new_sol = attempt_sol
                break
            # the constraints' least-squares residual is nonzero only on forms in a conflict
            conflict = form_res[pick] > max(conflict_share * attempt_sol.residual, feasible_tol)
            if last_chance:  # the conflicting forms (all, if none stands out) stay free
                drop = conflict if conflict.any() else np.ones_like(conflict)
                given_up[pick[drop]] = True
                pick = pick[~drop]
                continue
            if pick.size == 1:
                # one form added to feasible constraints fails only if they fix its value (to a
                # non-integer, or it would have been snapped): no integer is feasible for it
                given_up[pick] = True
                pick = pick[:0]
                continue
            deferred[np.flatnonzero(form_res > max(conflict_share * attempt_sol.residual, feasible_tol))] = True
            if conflict.all() or not conflict.any():
                order = np.argsort(dist[pick], kind="stable")
                pick = pick[order[:1]] if conflict.all() else pick[order[: pick.size // 2]]
            else:
                pick = pick[~conflict]
        fixed |= choose
        targets[choose] = near_int[choose]
        if new_sol is not None:
            fixed[pick] = True
            targets = t
            sol, x = new_sol, new_sol.x
            stale = False
        else:
            stale = stale or bool(choose.any())
    if stale:  # enforce the snapped forms exactly
        rows = np.flatnonzero(fixed)
        final = problem.solve(L[rows], targets[rows], tol=tol, solver=solver, start=x, check=check)
        solves += 1
        x = final.x
    C = sp.vstack([problem.C, L[fixed]]).tocsr()
    d = np.concatenate([problem.d, targets[fixed]])
    residual = float(np.abs(C @ x.reshape(-1) - d).max()) if C.shape[0] else 0.0
    val = L @ x.reshape(-1)
    form_error = float(np.abs(val[fixed] - targets[fixed]).max()) if fixed.any() else 0.0
    return RoundingResult(x=x, fixed=fixed, targets=targets, residual=residual, form_error=form_error,
                          unrounded=int(given_up.sum()), rounds=rounds, solves=solves)


def _independent(L, order, solution, seed, rtol=1e-6):
    """The forms of ``order`` (indices, in priority order) that are independent on the null space
    of ``solution``'s constraints and of each other, kept greedily in that order: fixing them to
    any values keeps the constraints feasible."""
    S = solution.null_directions(len(order) + 2, seed, forms=L[order])  # (p, k) forms on null-space directions
    scale = max(float(np.abs(S).max()), 1e-300)
    keep, basis = [], np.zeros((0, S.shape[1]))
    for i, row in enumerate(S):
        rest = row - basis.T @ (basis @ row) if len(basis) else row
        if np.linalg.norm(rest) > rtol * scale:
            keep.append(i)
            basis = np.vstack([basis, rest / np.linalg.norm(rest)])
    return order[np.asarray(keep, dtype=np.int64)]
