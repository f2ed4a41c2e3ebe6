"""The iterative solve of the seamless map: constraint elimination, then AMG-preconditioned CG.

:meth:`parametrization.SeamlessProblem.solve` with ``solver="iterative"`` comes here. Once the
two-term constraints have merged unknowns (``x = B y``), the remaining constraints ``C B y = d``
(the rotated edge vectors across cut faces) are eliminated by sparse Gaussian elimination
(:func:`core.linear_solvers.eliminate_constraints`): ``y = Z z + y0``, with hardly any fill, as
each eliminated unknown is its partner across the cut plus the cut patch's translation. The map
then minimizes an unconstrained SPD energy ``z^T Z^T H Z z / 2 - ...``, a vector Laplacian
solved by CG with a plain-aggregation AMG preconditioner. The integer forms fixed by the
rounding are eliminated on top of that (most fix a single unknown), and each re-solve starts
from the previous map, so no factorization is ever made.

Gauge: the energy and the constraints do not see a constant added to a component of the map
(where the merged unknowns keep the components apart); such a constant is pinned for the solve,
then chosen so that ``|y|`` is least, which is the solution the direct path's ``1e-9`` diagonal
shift aims at (that path leaves it only approximately determined).
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..core.linear_solvers import amg_solve, eliminate_constraints, sparse_product

__all__ = ["IterativeState", "solve_iterative"]

#: CG stops once the reduced gradient is below this fraction of the right-hand side (on the 31k
#: ball the map is then within 1e-8 of the exact one, a hundredth of the rounding's snap)
CG_RTOL = 1e-10
#: CG iterations before the solve gives up (reported as not converged)
CG_MAX_ITERATIONS = 3000


@dataclass
class IterativeState:
    """What every iterative solve of one problem shares: H = B^T A^T A B (n, n), rhs0 (n,),
    the reduced constraint rows Mr (r, n) with their right side d (r,), their elimination, and
    comp (n, 3) the unknowns holding each component of the map (AMG candidates), pure (3,) bool:
    whether that indicator is the constant of the component (no merge joined two components)."""

    H: sp.csr_matrix
    rhs0: np.ndarray
    base: object
    comp: np.ndarray
    pure: np.ndarray

    @classmethod
    def of(cls, problem, check=None):
        B = problem.basis
        H = (B.T @ (problem.A.T @ problem.A) @ B).tocsr()
        rhs0 = B.T @ (problem.A.T @ problem.b)
        Mr = (problem.C @ B).tocsr()
        Mr.eliminate_zeros()
        rows = np.flatnonzero(np.diff(Mr.indptr) > 0)
        base = eliminate_constraints(Mr[rows], np.asarray(problem.d)[rows], check=check)
        # constant of component i of x in y: the merged unknowns of component i (one component
        # per unknown, unless a merge joined two components: then no constant is representable)
        Bc = B.tocoo()
        comp = np.zeros((B.shape[1], 3))
        np.add.at(comp, (Bc.col, Bc.row % 3), 1.0)
        members = comp > 0
        mixed = members.sum(axis=1) > 1
        pure = ~np.any(members & mixed[:, None], axis=0)
        return cls(H=H, rhs0=rhs0, base=base, comp=members.astype(float), pure=pure)


def _constants(state, Z, free):
    """Columns of ``state.comp`` that the solutions ``Z z + y0`` can add (kernel of the energy)."""
    out = []
    for k in range(3):
        v = state.comp[:, k]
        if state.pure[k] and v.any() and np.abs(Z @ v[free] - v).max() <= 1e-9 and np.abs(state.H @ v).max() <= 1e-9 * (
                np.abs(state.H.data).max()):
            out.append(v)
    return np.stack(out, axis=1) if out else np.zeros((len(state.rhs0), 0))


def solve_iterative(problem, state, forms, values, *, start=None, check=None):
    """The map of ``problem`` with ``forms x = values`` fixed (either may be None).

    Returns (y (n,), elimination of the forms over the base or None, Z (n, k), free (k,),
    cg iterations, converged).
    """
    base = state.base
    Z, y0, free = base.Z, base.x0, base.free
    extra = None
    if forms is not None and forms.shape[0]:
        Lr = (forms @ problem.basis).tocsr()
        extra = eliminate_constraints(sparse_product(Lr, Z), np.asarray(values, float) - Lr @ y0, check=check)
        y0 = Z @ extra.x0 + y0
        Z = (Z @ extra.Z).tocsr()
        free = free[extra.free]
    kernel = _constants(state, Z, free)
    keep = np.ones(Z.shape[1], dtype=bool)
    for k in range(kernel.shape[1]):  # pin one unknown per kernel constant
        col = kernel[free, k]
        keep[np.flatnonzero(col * keep)[0]] = False
    Zk = Z[:, keep].tocsr()
    K = (Zk.T @ state.H @ Zk).tocsr()
    g = Zk.T @ (state.rhs0 - state.H @ y0)
    z0 = None if start is None else start[free[keep]]
    z, iterations, converged = np.zeros(0), 0, True
    if K.shape[0]:
        callback = None if check is None else (lambda it: check())
        z, iterations, converged, _ = amg_solve(K, g, z0, near_null=None, rtol=CG_RTOL,
                                                max_iterations=CG_MAX_ITERATIONS, callback=callback)
    y = Zk @ z + y0
    if kernel.shape[1]:  # the least |y| among the maps that differ by a kernel constant
        y -= kernel @ np.linalg.lstsq(kernel, y, rcond=None)[0]
    return y, extra, Z, free, int(iterations), bool(converged)
