"""Foldover-free maps (:mod:`solver_lib.hexmesh.foldover`): the energy's gradient, untangling with
the constraints held, and the mesher's untangle_map stage."""

import numpy as np
import pytest
import scipy.sparse as sp

from solver_lib.hexmesh import hex_mesh, mesher
from solver_lib.hexmesh.foldover import map_energy, untangle_map
from solver_lib.hexmesh.tet_frames import GROUP
from solver_lib.mesh.tetmesh import box_mesh


def _rounded_run(divisions, hex_size, seed=0):
    mesh = box_mesh(divisions)
    rotations = GROUP[np.random.default_rng(seed).integers(0, 24, mesh.n_vertices)]
    run = mesher._Run(mesh, rotations, hex_size=hex_size, batch_fraction=0.5, straighten=True, align=True,
                      free_singular_ends=True, untangle=True)
    for name in ("frames", "cut", "parametrization", "rounding"):
        mesher.STAGES[name].run(run)
    return run


def _constraints(problem, rounded):
    M = sp.vstack([problem.C, problem.forms[np.flatnonzero(rounded.fixed)]]).tocsr()
    return M, np.concatenate([problem.d, rounded.targets[rounded.fixed]])


@pytest.mark.parametrize("eps", [1e-1, 1e-2])
def test_energy_gradient_matches_finite_differences(eps):
    rng = np.random.default_rng(3)
    J = rng.normal(size=(20, 3, 3))
    J[:5] *= -1  # flipped ones too
    w = rng.uniform(0.5, 1.5, 20)
    E, G = map_energy(J, w, eps)
    dJ = rng.normal(size=J.shape)
    s = 1e-5
    def energy(J):
        return map_energy(J, w, eps, gradient=False)[0]

    fd = (energy(J + s * dJ) - energy(J - s * dJ)) / (2 * s)
    assert np.isclose(fd, np.sum(G * dJ), rtol=1e-4)
    # rotations times a scale minimize the shape term: the identity's gradient is a multiple of it
    _, G1 = map_energy(np.eye(3)[None], np.ones(1), 1e-12)
    assert np.allclose(G1[0], G1[0, 0, 0] * np.eye(3), atol=1e-9)


def test_flipped_map_becomes_flip_free_with_constraints_held():
    run = _rounded_run(6, 1 / 6)
    problem, rounded = run.problem, run.rounded
    M, g = _constraints(problem, rounded)
    # move only corner groups that appear in no constraint: the map stays feasible, and folds
    used = np.zeros(M.shape[1], dtype=bool)
    used[sp.csr_matrix(sp.vstack([M, problem.forms])).indices] = True
    free = ~used.reshape(-1, 3).any(axis=1)
    assert free.sum() > 20
    x = rounded.x.copy()
    x[free] += np.random.default_rng(1).normal(scale=0.6, size=(free.sum(), 3))
    det = np.linalg.det(problem.jacobians(x))
    assert np.count_nonzero(det <= 0) >= 3
    assert np.abs(M @ x.ravel() - g).max() < 1e-9
    rounded.x = x
    res = untangle_map(problem, rounded, mesh=run.mesh, hex_size=1 / 6)
    assert res.report.flipped_before == np.count_nonzero(det <= 0)
    assert res.report.flipped_after == 0
    assert np.linalg.det(problem.jacobians(res.x)).min() > 0
    assert res.report.constraint_residual < 1e-9
    assert np.abs(M @ res.x.ravel() - g).max() < 1e-9


def test_a_flip_free_map_is_left_alone_and_the_stage_reports_it():
    run = _rounded_run(4, 1 / 4)
    res = untangle_map(run.problem, run.rounded, mesh=run.mesh, hex_size=1 / 4)
    assert res.report.iterations == 0 and res.report.flipped_after == 0 and res.report.fixed_by_constraints == 0
    assert np.array_equal(res.x, run.rounded.x)
    mesh = box_mesh(4)
    r = hex_mesh(mesh, GROUP[np.zeros(mesh.n_vertices, dtype=np.int64)], hex_size=1 / 4)
    assert r.report["untangle_map"].flipped_after == 0
    assert "untangle_map" in r.report.as_dict()
    assert len(r.hexes) == 64
    r2 = hex_mesh(mesh, GROUP[np.zeros(mesh.n_vertices, dtype=np.int64)], hex_size=1 / 4, untangle_map=False)
    assert "untangle_map" not in r2.report


@pytest.mark.parametrize("iterations", [1, 2, 5])
def test_the_stage_never_adds_flipped_tets(iterations):
    # a tangle far from any flip-free map, cut short: unguarded, the L-BFGS steps end with more
    # flipped tets (536 -> 566..591 here); the map returned has at most the rounded map's flips
    run = _rounded_run(6, 1 / 6, seed=2)
    problem, rounded = run.problem, run.rounded
    M, g = _constraints(problem, rounded)
    used = np.zeros(M.shape[1], dtype=bool)
    used[sp.csr_matrix(sp.vstack([M, problem.forms])).indices] = True
    free = ~used.reshape(-1, 3).any(axis=1)
    x = rounded.x.copy()
    x[free] += np.random.default_rng(9).normal(scale=3.0, size=(free.sum(), 3))
    rounded.x = x
    before = np.count_nonzero(np.linalg.det(problem.jacobians(x)) <= 1e-10 / (1 / 6) ** 3)
    res = untangle_map(problem, rounded, mesh=run.mesh, hex_size=1 / 6, max_iterations=iterations, max_rounds=1,
                       rings=1)
    after = np.count_nonzero(np.linalg.det(problem.jacobians(res.x)) <= 1e-10 / (1 / 6) ** 3)
    assert res.report.flipped_after <= res.report.flipped_before
    assert after <= before
    assert np.abs(M @ res.x.ravel() - g).max() < 1e-9
