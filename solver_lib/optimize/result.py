"""What an optimizer returns: the field, its history, and why it stopped.

Every optimizer (``mbo.run_mbo``, ``rtr.run_rtr``, ``ray_baseline.run_ray``,
``refinement.refine``) returns an :class:`OptimizationResult` whose ``stop_reason`` is one of the
short strings below, as pymanopt's results name their stopping criterion.
"""

__all__ = ["OptimizationResult", "STOP_REASONS", "GRADIENT_TOLERANCE", "CHANGE_TOLERANCE",
           "ITERATION_CAP", "ENERGY_ROSE", "EVALUATION_CAP", "TRUST_REGION_MINIMUM", "REJECTED_STEPS",
           "LINE_SEARCH_FAILED", "NO_SCALE_IMPROVES", "BUDGET_EXHAUSTED", "NOTHING_TO_OPTIMIZE"]

#: the (Riemannian or projected) gradient norm met its tolerance (RTR, L-BFGS)
GRADIENT_TOLERANCE = "gradient norm below tolerance"
#: the relative change of the energy or of the field met its tolerance (MBO, L-BFGS)
CHANGE_TOLERANCE = "relative change below tolerance"
#: ``max_iterations`` iterations ran
ITERATION_CAP = "iteration cap reached"
#: MBO before RTR: the energy rose, so the previous (lower) iterate is returned
ENERGY_ROSE = "energy rose"
#: L-BFGS used up its function-evaluation budget
EVALUATION_CAP = "evaluation cap reached"
#: RTR's trust radius shrank below working precision
TRUST_REGION_MINIMUM = "trust region below minimum"
#: RTR rejected too many steps in a row
REJECTED_STEPS = "too many rejected steps"
#: L-BFGS's line search found no decrease
LINE_SEARCH_FAILED = "line search failed"
#: refinement: ``refinement.DEFAULT_PATIENCE`` blur scales in a row failed to lower the energy
NO_SCALE_IMPROVES = "no blur scale improves"
#: refinement: its RTR budget would not cover another round
BUDGET_EXHAUSTED = "RTR budget exhausted"
#: the problem has no free unknowns
NOTHING_TO_OPTIMIZE = "nothing to optimize"

STOP_REASONS = (GRADIENT_TOLERANCE, CHANGE_TOLERANCE, ITERATION_CAP, ENERGY_ROSE, EVALUATION_CAP,
                TRUST_REGION_MINIMUM, REJECTED_STEPS, LINE_SEARCH_FAILED, NO_SCALE_IMPROVES,
                BUDGET_EXHAUSTED, NOTHING_TO_OPTIMIZE)


class OptimizationResult:
    """Output of an optimizer.

    Attributes
    ----------
    coeffs : (n, d) array, the final field.
    history : list of dicts, one per iteration (``history[0]`` the start). Every entry has keys
        ``iteration``, ``energy``, ``grad_norm`` (None if n/a), ``tau`` (None if n/a), ``seconds``
        (cumulative since the optimizer started); some optimizers add more keys.
    stage : the optimizer's stage name ("mmbo", "rtr", "ray", "refine", ...).
    stop_reason : why it stopped, one of :data:`STOP_REASONS` (an L-BFGS-B stop that none of them
        names keeps scipy's own message).
    converged : whether the stop was a convergence test (as opposed to a cap or a breakdown).
    info : dict of optimizer-specific details.
    """

    def __init__(self, coeffs, history, *, stage="", stop_reason="", converged=False, info=None):
        self.coeffs = coeffs
        self.history = history
        self.stage = stage
        self.stop_reason = str(stop_reason)
        self.converged = bool(converged)
        self.info = dict(info or {})

    @property
    def energy(self):
        """Energy of the last history entry (None for an empty history)."""
        return self.history[-1]["energy"] if self.history else None

    @property
    def iterations(self):
        """Iterations run: history entries after the start."""
        return max(len(self.history) - 1, 0)

    def __repr__(self):
        return (f"OptimizationResult(stage={self.stage!r}, iterations={self.iterations}, "
                f"energy={self.energy}, stop_reason={self.stop_reason!r})")
