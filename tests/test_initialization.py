"""Random and Laplace initializations (solver_lib.optimize.initialization) and FieldProblem conversions."""

import numpy as np
import pytest
import scipy.sparse as sp

from solver_lib.varieties import octahedral, odeco
from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import laplace_initialization, random_initialization


@pytest.fixture(scope="module", params=["octahedral", "odeco"])
def problem(request, mesh):
    return FieldProblem(mesh, request.param)


def test_random_init_on_variety_and_aligned(problem):
    q = random_initialization(problem, seed=3)
    assert q.shape == (problem.n_vertices, problem.dim)
    R, scales = problem.frames(q)
    np.testing.assert_allclose(problem.coeffs_from_frames(R, scales), q, atol=1e-9)
    np.testing.assert_allclose(scales, 1.0, atol=1e-9)
    assert problem.alignment_residual(q) < 1e-10
    assert np.all(problem.variety.alignment_residuals(q[problem.constrained_indices], problem.normals) <= 1e-8)


def test_random_init_deterministic(problem):
    a = random_initialization(problem, seed=7)
    b = random_initialization(problem, seed=7)
    c = random_initialization(problem, seed=8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1


def test_random_init_axes_spread(mesh):
    # z axes of the interior frames are spread over the sphere (not all near one direction)
    p = FieldProblem(mesh, "octahedral")
    R, _ = p.frames(random_initialization(p, seed=0))
    axes = np.abs(R[p.free_indices])  # cube symmetry: compare |components|
    assert np.abs(np.mean(R[p.free_indices][:, :, 0], axis=0)).max() < 0.2
    assert axes.std() > 0.2


def test_reduced_coordinates_roundtrip(problem):
    q = random_initialization(problem, seed=1)
    xi, s = problem.unknowns_from_coeffs(q)
    np.testing.assert_allclose(problem.coeffs_from_unknowns(xi, s), q, atol=1e-12)
    _, residual = problem.reduced_coordinates(q)
    assert residual.max() < 1e-10
    # the basis has orthonormal columns
    U = problem.constrained_basis
    np.testing.assert_allclose(np.einsum("bdk,bdl->bkl", U, U), np.broadcast_to(np.eye(problem.reduced_dim), U.shape[:1] + (problem.reduced_dim,) * 2), atol=1e-12)


def test_octahedral_reduced_coordinates_are_the_angle(mesh):
    p = FieldProblem(mesh, "octahedral")
    angles = np.linspace(0, 1, p.n_constrained)
    q = np.zeros((p.n_vertices, 9))
    q[p.constrained_indices] = octahedral.aligned_coeffs(p.normals, angles)
    s, residual = p.reduced_coordinates(q)
    assert residual.max() < 1e-12
    np.testing.assert_allclose(s / p.reduced_scale, np.column_stack([np.cos(4 * angles), np.sin(4 * angles)]), atol=1e-12)


def test_laplace_initialization_normal_equations(mesh):
    p = FieldProblem(mesh, "octahedral")
    y = laplace_initialization(p, penalty=100.0)
    w = 100.0 * np.mean(p.L.diagonal())

    def objective(q):
        s, _ = p.reduced_coordinates(q)
        dist = q[p.constrained_indices] - p.constrained_offset - np.einsum("bdk,bk->bd", p.constrained_basis, s)
        return p.energy(q) + w * np.sum(dist ** 2)

    f0 = objective(y)
    rng = np.random.default_rng(0)
    for _ in range(3):  # a minimizer of a convex quadratic: every perturbation increases it
        d = rng.standard_normal(y.shape) * 1e-3
        assert objective(y + d) > f0
        assert objective(y - d) > f0
    # stronger penalty pulls the boundary closer to its aligned span
    _, r_weak = p.reduced_coordinates(laplace_initialization(p, penalty=1.0))
    _, r_strong = p.reduced_coordinates(y)
    assert r_strong.mean() < r_weak.mean()
    assert np.linalg.norm(y[p.free_indices], axis=1).mean() > 1e-3  # not the trivial field


def test_bad_inputs(mesh):
    with pytest.raises(ValueError, match="variety"):
        FieldProblem(mesh, "tetrahedral")
    n = mesh.n_vertices
    with pytest.raises(ValueError, match="constrained"):
        FieldProblem(mesh, constrained=np.zeros(n + 1, bool), directions=np.zeros((n + 1, 3)))
    with pytest.raises(ValueError, match="unit"):
        c = np.zeros(n, bool)
        c[0] = True
        FieldProblem(mesh, constrained=c, directions=np.zeros((n, 3)))
    with pytest.raises(ValueError, match="L must have shape"):
        FieldProblem(mesh, L=sp.identity(3))
    p = FieldProblem(mesh)
    with pytest.raises(ValueError, match="penalty"):
        laplace_initialization(p, penalty=0.0)
    with pytest.raises(ValueError, match="shape"):
        p.check_coeffs(np.zeros((n, 15)))
    with pytest.raises(ValueError, match="NaN"):
        p.check_coeffs(np.full((n, 9), np.nan))


def test_laplace_initialization_cg_matches_direct_solve(mesh):
    p = FieldProblem(mesh, "octahedral")
    fast = laplace_initialization(p, method="cg")
    exact = laplace_initialization(p, method="direct")
    np.testing.assert_allclose(fast, exact, atol=1e-8 * np.abs(exact).max())
    with pytest.raises(ValueError, match="Laplace initialization method"):
        laplace_initialization(p, method="qr")


def test_problem_holds_the_variety_object(mesh):
    from solver_lib.varieties import ODECO, as_variety

    by_name, by_object = FieldProblem(mesh, "odeco"), FieldProblem(mesh, ODECO)
    assert by_name.variety is ODECO and by_object.variety is ODECO
    assert (by_name.dim, by_name.reduced_dim) == (ODECO.dim, ODECO.reduced_dim) == (15, 5)
    octa = FieldProblem(mesh)
    assert octa.variety is as_variety("octahedral") and (octa.dim, octa.reduced_dim) == (9, 2)
    # the constrained and free vertices partition the mesh; the constrained ones are the mask's
    assert np.array_equal(np.sort(np.concatenate([octa.constrained_indices, octa.free_indices])),
                          np.arange(mesh.n_vertices))
    assert np.array_equal(octa.constrained_indices, np.flatnonzero(octa.constrained))
    assert octa.n_constrained + octa.n_free == mesh.n_vertices
