"""The seamless map's iterative solves (constraint elimination + AMG-preconditioned CG) against the
exact direct path (method of multipliers on a sparse LU): same map, residuals, rounding and hexes."""

import numpy as np
import pytest
import scipy.sparse as sp

from solver_lib import pipeline
from solver_lib.hexmesh import hex_mesh
from solver_lib.hexmesh import mesher
from solver_lib.hexmesh.parametrization import build_problem
from solver_lib.hexmesh.rounding import round_map
from solver_lib.mesh.generation import ball_mesh, prism_mesh
from solver_lib.mesh.tetmesh import box_mesh


# ------------------------------------------------------------------------ the seamless map


def _problem(mesh, rotations, hex_size):
    """The SeamlessProblem the mesher builds for this field, and the run it came from."""
    run = mesher._Run(mesh, rotations, hex_size=hex_size, batch_fraction=0.5, straighten=True, align=True,
                      free_singular_ends=True, untangle=True)
    for name in ("frames", "cut"):
        mesher.STAGES[name].run(run)
    free = None
    if len(run.singular):
        ends = run.stars.edges[run.singular].ravel()
        free = np.zeros(run.mesh.n_vertices, dtype=bool)
        free[ends[run.mesh.boundary_vertices[ends]]] = True
    return build_problem(run.mesh, run.combed, run.cut, hex_size=hex_size, singular_edges=run.singular_rows,
                         free_boundary_vertices=free)


@pytest.fixture(scope="module")
def ball_field():
    mesh = ball_mesh(10)
    return mesh, pipeline.solve(mesh, method="mmbo+rtr").rotations


@pytest.fixture(scope="module")
def ball_problem(ball_field):
    mesh, rotations = ball_field
    return _problem(mesh, rotations, mesh.mean_edge_length)


def _energy(problem, x):
    return float(np.sum((problem.A @ x.reshape(-1) - problem.b) ** 2))


def test_iterative_map_is_the_direct_map(ball_problem):
    p = ball_problem
    assert len(p.cut_faces) > 0  # the field is singular: the map has transitions
    direct, iterative = p.solve(solver="direct"), p.solve(solver="iterative")
    assert iterative.residual <= 1e-12 and direct.residual <= 1e-10
    # the energy does not see a constant per component, which the direct path leaves loosely
    # set (its 1e-9 diagonal shift): compare the maps up to that constant
    shift = (iterative.x - direct.x).mean(axis=0)
    scale = np.abs(direct.x).max()
    np.testing.assert_allclose(iterative.x - shift, direct.x, atol=1e-6 * scale)
    assert np.abs(shift).max() < 1e-2 * scale
    assert _energy(p, iterative.x) <= _energy(p, direct.x) * (1 + 1e-10)
    # the gauge of the iterative map is the least-norm one: over the merged unknowns y, each
    # component sums to zero
    B = p.basis
    y = (B.T @ iterative.x.reshape(-1)) / np.asarray(B.sum(axis=0)).ravel()
    component = np.asarray(B.T @ np.tile(np.arange(3), p.n_groups)).ravel() / np.asarray(B.sum(axis=0)).ravel()
    for k in range(3):
        assert abs(y[component == k].sum()) < 1e-8 * scale * len(y)


def test_iterative_rounding_is_the_direct_rounding(ball_problem):
    p = ball_problem
    direct = round_map(p, solver="direct")
    iterative = round_map(p, solver="iterative")
    assert np.array_equal(direct.fixed, iterative.fixed) and direct.unrounded == iterative.unrounded
    np.testing.assert_array_equal(direct.targets, iterative.targets)
    assert iterative.residual <= 1e-9 and iterative.form_error <= 1e-9
    np.testing.assert_allclose(iterative.x, direct.x, atol=1e-6 * np.abs(direct.x).max())


def test_forms_fixed_on_top_agree_and_conflicts_show_in_the_form_residual(ball_problem):
    p = ball_problem
    L = p.forms
    base = p.solve(solver="iterative", probes=1)
    # values a feasible map takes (the map moved along a null-space direction of the constraints)
    values = L @ (base.x.reshape(-1) + 0.3 * base.directions[:, 0] / np.abs(base.directions).max())
    rows = np.arange(0, L.shape[0], 3)
    d, it = (p.solve(L[rows], values[rows], solver=s, probes=2) for s in ("direct", "iterative"))
    np.testing.assert_allclose(it.x, d.x, atol=1e-6 * np.abs(d.x).max())
    assert it.residual <= 1e-10 and np.all(it.form_residual <= 1e-10)
    assert it.directions.shape == (L.shape[1], 2)
    np.testing.assert_allclose(p.C @ it.directions, 0, atol=1e-10)
    np.testing.assert_allclose(L[rows] @ it.directions, 0, atol=1e-10)
    # a form fixed twice to values a half apart: both solvers put the largest residual on one of
    # those rows (the iterative one: the least-squares residual of the forms, base constraints held)
    conflict = sp.vstack([L[rows], L[rows[:1]]]).tocsr()
    bad = np.concatenate([values[rows], values[rows[:1]] + 0.5])
    d, it = (p.solve(conflict, bad, solver=s) for s in ("direct", "iterative"))
    assert d.residual > 1e-3 and it.residual > 1e-3
    for sol in (d, it):
        assert np.argmax(sol.form_residual) in (0, len(rows))
    state = p._iterative
    Lz, vz = (conflict @ p.basis @ state.base.Z).toarray(), bad - conflict @ p.basis @ state.base.x0
    reference = Lz @ np.linalg.lstsq(Lz, vz, rcond=None)[0] - vz
    np.testing.assert_allclose(it.form_residual, np.abs(reference), atol=1e-9)


@pytest.mark.parametrize("case", ["cube", "prism", "ball"])
def test_hex_meshes_of_both_solvers_are_identical(case, ball_field):
    if case == "ball":
        mesh, rotations = ball_field
        hex_size = None
    else:
        mesh = box_mesh(6) if case == "cube" else prism_mesh(6, 4)
        rotations = pipeline.solve(mesh, method="mmbo+rtr").rotations
        hex_size = 1 / 8 if case == "cube" else 0.25
    direct = hex_mesh(mesh, rotations, hex_size=hex_size, solver="direct")
    iterative = hex_mesh(mesh, rotations, hex_size=hex_size, solver="iterative")
    assert len(iterative.hexes) == len(direct.hexes) > 0
    assert iterative.report.quality["frac_above_0"] == direct.report.quality["frac_above_0"]
    assert iterative.report["rounding"].unrounded == direct.report["rounding"].unrounded
    np.testing.assert_array_equal(iterative.hexes, direct.hexes)
    # the maps agree to round-off; the boundary stages (fitting, untangling, straddling: minima and
    # maxima over samples) carry that to ~1e-5 in a corner's SJ
    np.testing.assert_allclose(iterative.scaled_jacobian, direct.scaled_jacobian, atol=1e-4)


def test_unknown_solver_is_refused(ball_problem, ball_field):
    with pytest.raises(ValueError, match="solver"):
        ball_problem.solve(solver="cholmod")
    with pytest.raises(ValueError, match="solver"):
        hex_mesh(*ball_field, solver="cholmod")
