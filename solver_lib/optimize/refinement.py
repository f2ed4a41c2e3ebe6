"""Perturb-and-polish rounds after RTR: an iterated local search over nearby local minima.

RTR stops at a local minimum. Fields that differ only in how singular curves meet at junctions
(one junction vs two joined by a short irregular segment) are separate local minima, a few tenths
of a percent to 2 % apart in energy, and no descent method crosses between them. A round:

1. blur: ``mbo_steps`` plain MBO steps (diffusion + projection) with ``tau = c h^2``, h the mean tet
   edge length, so that the field is smoothed over a few tets (most around singular curves, where it
   is rough) and then projected back onto the variety;
2. polish: RTR from the blurred field to a local minimum;
3. keep the polished field if its energy is strictly lower than the best so far.

The scales ``c`` are tried in turn; the search stops once ``DEFAULT_PATIENCE`` scales (3 of the
6) have failed in a row, or when the RTR iteration budget would not cover another round (its cost
is estimated by the median of the earlier polishes). Deterministic: no random numbers are drawn.
Waiting for all six scales to fail (the earlier rule) gave the same energy, bit for bit, on every
mesh of the benchmark family in docs/benchmarks/field.md (balls of 729-4 913 vertices, eight
spheres of 790-3 501 vertices, fTetWild prism, cube and cylinder): an acceptance came at most two
failures after the last one, and the last three failing rounds cost a quarter to a third of a
small mesh's field.

The default budget is a fixed amount of work (``DEFAULT_WORK`` vertex-channel RTR iterations),
so small meshes, where these junction minima decide the energy, get many rounds and large meshes
few or none; measured effect in ``scripts/compare_with_ray.py``.
"""

import time

import numpy as np

from .. import options
from .result import BUDGET_EXHAUSTED, NO_SCALE_IMPROVES, OptimizationResult

__all__ = ["refine", "default_rtr_budget", "DEFAULT_SCALES", "DEFAULT_MBO_STEPS", "DEFAULT_PATIENCE",
           "DEFAULT_WORK"]

#: blur time steps in units of h^2, tried in this order
DEFAULT_SCALES = (4.0, 16.0, 1.0, 8.0, 2.0, 32.0)
DEFAULT_MBO_STEPS = 5
#: scales failing in a row that end the search
DEFAULT_PATIENCE = 3
#: refinement work: RTR iterations x vertices x coefficients per vertex (6e6: ~440 RTR iterations on
#: a 1 500-vertex octahedral field, none on the 19 901-vertex hilbert mesh)
DEFAULT_WORK = 6.0e6
#: a polished field replaces the best one only if lower by more than this fraction
RELATIVE_IMPROVEMENT = 1e-9
#: a blur that moves the field by less than this (relative M-norm) left it where it was
FIXED_POINT_RTOL = 1e-10


def default_rtr_budget(problem, *, work=DEFAULT_WORK):
    """RTR iterations the refinement may spend on ``problem``: ``work / (n_vertices * dim)``."""
    return int(float(work) // (problem.n_vertices * problem.dim))


def refine(problem, q, *, rtr_budget=None, scales=DEFAULT_SCALES, mbo_steps=DEFAULT_MBO_STEPS,
           patience=DEFAULT_PATIENCE, first_polish_iterations=None, linear_solver=options.DEFAULT_LINEAR_SOLVER, progress=None):
    """Improve a local minimum ``q`` by blur-and-polish rounds (module docstring).

    Parameters
    ----------
    problem : FieldProblem with n vertices and coefficient dimension d.
    q : (n, d) array, a local minimum from ``rtr.run_rtr`` (on the variety, constrained vertices
        aligned).
    rtr_budget : total RTR iterations for all polishes (default :func:`default_rtr_budget`); 0 runs
        no round.
    scales : blur time steps in units of h^2 (h = ``TetMesh.mean_edge_length``), tried cyclically.
    mbo_steps : MBO steps per blur.
    patience : the search ends once this many rounds in a row failed (at most ``len(scales)``:
        more would retry a scale on the same field).
    first_polish_iterations : cost estimate of one polish before any has run (e.g. the iterations
        the RTR that produced ``q`` took); default ``rtr_budget`` (the first round always runs).
    linear_solver : the blur's diffusion solver (``mbo.run_mbo``).
    progress : ``progress("refine", round, energy, tau)`` during every round (the current energy
        of its blur or polish) and after it (the best energy); raising stops the search.

    Returns
    -------
    OptimizationResult
        ``coeffs`` (n, d), the best field; ``history[0]`` is ``q``, then one entry per round
        (``energy`` is the best so far, ``candidate_energy`` the polished one, ``tau``, ``scale``,
        ``accepted``, ``rtr_iterations``, ``rtr_converged``). ``stop_reason`` is
        ``NO_SCALE_IMPROVES`` when ``patience`` scales failed in a row (``converged`` True) or
        ``BUDGET_EXHAUSTED`` when the RTR budget would not cover another round.
    """
    from . import mbo, rtr

    q = problem.check_coeffs(q, "q")
    scales = tuple(float(c) for c in scales)
    if not scales or not all(np.isfinite(c) and c > 0 for c in scales):
        raise ValueError(f"scales must be positive numbers, got {scales}")
    if int(mbo_steps) < 1:
        raise ValueError(f"mbo_steps must be at least 1, got {mbo_steps}")
    if int(patience) < 1:
        raise ValueError(f"patience must be at least 1, got {patience}")
    patience = min(int(patience), len(scales))
    budget = default_rtr_budget(problem) if rtr_budget is None else int(rtr_budget)
    if budget < 0:
        raise ValueError(f"rtr_budget must be >= 0, got {rtr_budget}")
    start = time.perf_counter()
    h2 = problem.mesh.mean_edge_length ** 2
    best_q, best = q, problem.energy(q)
    history = [{"iteration": 0, "energy": best, "grad_norm": None, "tau": None,
                "seconds": time.perf_counter() - start}]
    polish_counts = []
    failures = 0
    remaining = budget
    round_index = 0
    while failures < patience:
        estimate = np.median(polish_counts) if polish_counts else (
            budget if first_polish_iterations is None else int(first_polish_iterations))
        if remaining < 1 or remaining < estimate:
            break
        c = scales[round_index % len(scales)]
        tau = c * h2
        round_index += 1
        inner = None if progress is None else (
            lambda stage, iteration, energy, _tau, r=round_index, t=tau: progress("refine", r, energy, t))
        blurred = mbo.run_mbo(problem, best_q, variant="mbo", tau_mult=tau * problem.lambda_1,
                              max_iterations=int(mbo_steps), tol=0.0, progress=inner,
                              linear_solver=linear_solver)
        if problem.m_norm(blurred.coeffs - best_q) <= FIXED_POINT_RTOL * problem.m_norm(best_q):
            # A fixed point of the blur (e.g. a constant field): nothing to polish, and RTR from a
            # critical point could not meet a gradient tolerance relative to its own start.
            polished = OptimizationResult(best_q, [{"energy": best, "grad_norm": None}], converged=False)
        else:
            polished = rtr.run_rtr(problem, blurred.coeffs, max_iterations=remaining, progress=inner)
        used = len(polished.history) - 1
        remaining -= used
        if used:
            polish_counts.append(used)
        candidate = polished.energy
        accepted = bool(polished.converged and candidate < best * (1.0 - RELATIVE_IMPROVEMENT))
        if accepted:
            best_q, best, failures = polished.coeffs, candidate, 0
        else:
            failures += 1
        history.append({"iteration": round_index, "energy": best, "candidate_energy": candidate,
                        "grad_norm": polished.history[-1]["grad_norm"], "tau": tau, "scale": c,
                        "accepted": accepted, "rtr_iterations": used,
                        "rtr_converged": bool(polished.converged),
                        "seconds": time.perf_counter() - start})
        if progress is not None:
            progress("refine", round_index, best, tau)
    converged = failures >= patience
    return OptimizationResult(best_q, history, stage="refine", converged=converged,
                              stop_reason=NO_SCALE_IMPROVES if converged else BUDGET_EXHAUSTED,
                              info={"rtr_budget": budget, "rtr_iterations": budget - remaining,
                                    "rounds": round_index, "h": float(np.sqrt(h2))})
