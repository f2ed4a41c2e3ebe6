"""Multigrid V-cycle and PCG of the pencil M + tau L (solver_lib.core.linear_solvers), constraint
elimination and AMG-CG (the seamless map's solvers), the LOBPCG lambda_1, and the deterministic
ball meshes (solver_lib.mesh.generation)."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver_lib.mesh import fem
from solver_lib.core.linear_solvers import (Pencil, amg_solve, eliminate_constraints, least_squares_residual, pcg,
                                         sparse_product)
from solver_lib.mesh.generation import ball_divisions_for, ball_mesh, dihedral_angles


@pytest.fixture(scope="module")
def ball():
    return ball_mesh(10)


@pytest.fixture(scope="module")
def pencil(ball):
    return Pencil(fem.mass_matrix(ball), fem.stiffness_matrix(ball))


def test_ball_mesh_is_deterministic_and_well_shaped(ball):
    assert ball.n_vertices == 11 ** 3 and ball.n_tets == 6 * 10 ** 3 and ball.n_flipped == 0
    again = ball_mesh(10)
    np.testing.assert_array_equal(again.vertices, ball.vertices)
    np.testing.assert_array_equal(again.tets, ball.tets)
    radii = np.linalg.norm(ball.vertices[ball.boundary_vertices], axis=1)
    np.testing.assert_allclose(radii, 1.0, atol=1e-12)
    assert np.linalg.norm(ball.vertices, axis=1).max() <= 1.0 + 1e-12
    angles = dihedral_angles(ball)
    assert angles.min() > 25.0 and angles.max() < 130.0
    # the volume converges to the ball's from below (inscribed polyhedron)
    assert 0.97 * 4 * np.pi / 3 < ball.volumes.sum() < 4 * np.pi / 3
    assert ball_divisions_for(30_000) == 30 and ball_divisions_for(1) == 2
    with pytest.raises(ValueError, match="even"):
        ball_mesh(5)


def test_dihedral_angles_of_the_regular_tet():
    from solver_lib.mesh.tetmesh import TetMesh

    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    mesh = TetMesh.from_arrays(v, [[0, 1, 2, 3]])
    np.testing.assert_allclose(dihedral_angles(mesh), np.degrees(np.arccos(1 / 3)), rtol=1e-12)


@pytest.mark.parametrize("tau", [1e-4, 1e-2, 1.0, 100.0])
def test_vcycle_is_a_symmetric_positive_definite_preconditioner(pencil, tau):
    V = pencil.vcycle(tau)
    rng = np.random.default_rng(0)
    X = rng.standard_normal((pencil.n, 3))
    VX = V(X)
    np.testing.assert_allclose(VX[:, 1], V(X[:, 1]), rtol=1e-12)  # columns are independent
    assert X[:, 0] @ VX[:, 1] == pytest.approx(X[:, 1] @ VX[:, 0], rel=1e-9)
    assert np.all(np.einsum("ic,ic->c", X, VX) > 0)
    # as a CG preconditioner it solves M + tau L in few iterations, and exactly
    K = pencil.matrix(tau)
    b = rng.standard_normal(pencil.n)
    x, iterations, converged = pcg(lambda v: K @ v, V, b, np.zeros_like(b), rtol=1e-10, max_iterations=200)
    assert converged and iterations < 30
    np.testing.assert_allclose(K @ x, b, atol=1e-8 * np.abs(b).max())
    assert pencil.stiffness_ratio(2 * tau) == pytest.approx(2 * pencil.stiffness_ratio(tau))


def test_pcg_warm_start_and_tolerance(pencil):
    K = pencil.matrix(1e-2)
    d = 1.0 / K.diagonal()
    rng = np.random.default_rng(1)
    b = rng.standard_normal(pencil.n)
    exact = spla.spsolve(K.tocsc(), b)
    x, it, ok = pcg(lambda v: K @ v, lambda r: d * r, b, exact, rtol=1e-8, max_iterations=100)
    assert ok and it == 0  # the solution is a fixed point
    x, it, ok = pcg(lambda v: K @ v, lambda r: d * r, b, np.zeros_like(b), rtol=1e-3, max_iterations=100)
    assert ok and np.linalg.norm(b - K @ x) <= 1e-3 * np.linalg.norm(b)
    _, it, ok = pcg(lambda v: K @ v, lambda r: d * r, b, np.zeros_like(b), rtol=1e-14, max_iterations=2)
    assert not ok and it == 2


def test_lobpcg_lambda_1_matches_shift_invert(ball, pencil):
    L, M = pencil.L, pencil.M
    reference = fem.smallest_nonzero_eigenvalue(L, M, method="shift-invert")
    assert fem.smallest_nonzero_eigenvalue(L, M, method="lobpcg", pencil=pencil) == pytest.approx(reference, rel=1e-8)
    assert fem.smallest_nonzero_eigenvalue(L, M, method="lobpcg") == pytest.approx(reference, rel=1e-8)
    # scale invariance of the tolerance: lambda_1 of the ball of radius 10 is 1/100 of it
    big = ball_mesh(10, radius=10.0)
    lam = fem.smallest_nonzero_eigenvalue(fem.stiffness_matrix(big), fem.mass_matrix(big), method="lobpcg")
    assert lam == pytest.approx(reference / 100, rel=1e-8)


def test_hierarchy_is_reproducible_whatever_numpy_global_state(ball):
    # pyamg draws its spectral-radius start vectors from numpy's global generator
    M, L = fem.mass_matrix(ball), fem.stiffness_matrix(ball)
    np.random.seed(1)
    first = Pencil(M, L).hierarchy
    np.random.seed(2)
    state = np.random.get_state()
    second = Pencil(M, L).hierarchy
    assert np.random.get_state()[1].tolist() == state[1].tolist()  # the caller's generator is untouched
    assert len(first) == len(second) > 1
    for (P1, M1, L1), (P2, M2, L2) in zip(first[1:], second[1:]):
        assert (P1 != P2).nnz == 0 and (L1 != L2).nnz == 0 and (M1 != M2).nnz == 0


# ------------------------------------------------------------------------- constraint elimination

def _random_constraints(seed, n=40, r=30):
    """Sparse signed 0/1 rows (like the seamless map's), some redundant: (M, d, x_feasible)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(r):
        cols = rng.choice(n, size=rng.integers(1, 5), replace=False)
        rows.append(dict(zip(cols.tolist(), rng.choice([-1.0, 1.0], size=len(cols)).tolist())))
    rows += [{**rows[0], **{k: -v for k, v in rows[1].items()}}, rows[2]]  # dependent rows
    M = sp.lil_matrix((len(rows), n))
    for i, row in enumerate(rows):
        for j, a in row.items():
            M[i, j] += a
    M = M.tocsr()
    x = rng.standard_normal(n)
    return M, M @ x, x


@pytest.mark.parametrize("seed", range(4))
def test_elimination_spans_exactly_the_solutions(seed):
    M, d, _ = _random_constraints(seed)
    E = eliminate_constraints(M, d)
    dense = M.toarray()
    rank = np.linalg.matrix_rank(dense)
    assert E.Z.shape == (M.shape[1], M.shape[1] - rank)
    assert len(E.inconsistent) == 0 and E.redundant == M.shape[0] - rank
    np.testing.assert_allclose(M @ E.Z.toarray(), 0, atol=1e-12)  # Z in the null space ...
    assert np.linalg.matrix_rank(E.Z.toarray()) == E.Z.shape[1]  # ... and a basis of it
    np.testing.assert_allclose(M @ E.x0, d, atol=1e-12)
    np.testing.assert_array_equal(E.Z[E.free].toarray(), np.eye(len(E.free)))
    assert np.all(E.x0[E.free] == 0)


def _integer_rows(rng, n, r):
    """(r, n) rows of 2-5 entries in {-1, 1, 2, 3}, as the merged map's constraints hold."""
    M = np.zeros((r, n))
    for i in range(r):
        cols = rng.choice(n, size=rng.integers(2, 6), replace=False)
        M[i, cols] = rng.choice([-1.0, 1.0, 2.0, 3.0], size=len(cols))
    return M


def _implied_rows(rng, M, k):
    """(k, n) integer combinations of three rows of M each: rows M already implies."""
    return np.array([rng.choice([-2.0, -1.0, 1.0, 3.0], size=3) @ M[rng.choice(len(M), size=3, replace=False)]
                     for _ in range(k)])


@pytest.mark.parametrize("seed", range(6))
def test_elimination_of_integer_rows_whose_redundant_rows_cancel_only_to_rounding(seed):
    # the merged map's rows hold 2s, and pivots of 3 make thirds: a row implied by the others then
    # reduces to rounding noise, which must count as empty (solving for it added a constraint the
    # system does not have, and folded the paper's genus3 map)
    rng = np.random.default_rng(seed)
    n, r = 40, 30
    M = _integer_rows(rng, n, r)
    M = np.vstack([M, _implied_rows(rng, M, r // 2)])[rng.permutation(r + r // 2)]
    x = rng.standard_normal(n)
    E = eliminate_constraints(sp.csr_matrix(M), M @ x)
    rank = np.linalg.matrix_rank(M)
    assert E.Z.shape == (n, n - rank) and len(E.inconsistent) == 0 and E.redundant == len(M) - rank
    np.testing.assert_allclose(M @ E.Z.toarray(), 0, atol=1e-12)
    # every solution, the one we started from included, is some x0 + Z z
    np.testing.assert_allclose(E.Z @ x[E.free] + E.x0, x, atol=1e-10)


@pytest.mark.parametrize("seed", range(6))
def test_forms_fixed_by_the_constraints_vanish_on_their_solutions(seed):
    # the rounding fixes forms over the solutions x0 + Z z of the map's constraints; a form the
    # constraints fix is zero on Z, but forms @ Z holds 1e-17s where Z's thirds cancel, and the
    # elimination solved for them (hilbert: 65 of 2 711 form rows then "inconsistent" and missed
    # by up to 10 while the system was consistent)
    rng = np.random.default_rng(seed)
    n = 40
    C = _integer_rows(rng, n, 25)
    x = rng.standard_normal(n)
    base = eliminate_constraints(sp.csr_matrix(C), C @ x)
    fixed_by_c = _implied_rows(rng, C, 8)
    free = np.zeros((8, n))
    for i in range(8):
        free[i, rng.choice(n, size=3, replace=False)] = rng.choice([-1.0, 1.0], size=3)
    F = sp.csr_matrix(np.vstack([fixed_by_c, free])[rng.permutation(16)])
    P = sparse_product(F, base.Z)
    raw = (F @ base.Z).toarray()
    # the same product, less entries that are noise against the terms they were summed from
    dropped = (P.toarray() == 0) & (raw != 0)
    np.testing.assert_array_equal(P.toarray()[~dropped], raw[~dropped])
    assert np.all(np.abs(raw[dropped]) <= 1e-12 * (abs(F) @ abs(base.Z)).toarray()[dropped])
    E = eliminate_constraints(P, F @ x - F @ base.x0)
    rank = np.linalg.matrix_rank(np.vstack([C, F.toarray()]))
    assert len(E.inconsistent) == 0 and E.Z.shape[1] == n - rank
    # every solution of both, the one we started from included, is some x0 + Z z
    np.testing.assert_allclose(base.Z @ (E.Z @ x[base.free][E.free] + E.x0) + base.x0, x, atol=1e-10)


def test_sparse_product_keeps_every_entry_that_is_not_cancellation():
    rng = np.random.default_rng(1)
    A = sp.random(30, 20, density=0.2, random_state=rng, format="csr")
    B = sp.random(20, 25, density=0.2, random_state=rng, format="csr")
    np.testing.assert_array_equal(sparse_product(A, B).toarray(), (A @ B).toarray())
    A, B = sp.csr_matrix([[1.0, 1.0, -1.0]]), sp.csr_matrix([[0.1], [0.2], [0.3]])
    assert (A @ B).toarray()[0, 0] != 0  # 0.1 + 0.2 - 0.3 is 0 only in exact arithmetic
    P = sparse_product(A, B)
    assert P.nnz == 0 and P.shape == (1, 1)


def test_elimination_reports_inconsistent_rows():
    M = sp.csr_matrix(np.array([[1.0, -1, 0], [0, 1, -1], [1, 0, -1], [0, 0, 1]]))
    E = eliminate_constraints(M, np.array([1.0, 1.0, 3.0, 5.0]))  # row 2 says 3, rows 0 + 1 say 2
    assert E.inconsistent.tolist() == [2] and E.redundant == 0
    E = eliminate_constraints(M, np.array([1.0, 1.0, 2.0, 5.0]))
    assert len(E.inconsistent) == 0 and E.redundant == 1 and E.Z.shape[1] == 0
    np.testing.assert_allclose(E.x0, [7.0, 6.0, 5.0])


def test_amg_solve_matches_a_direct_solve_and_can_be_cancelled():
    mesh = ball_mesh(8)
    K = (fem.stiffness_matrix(mesh) + fem.mass_matrix(mesh)).tocsr()
    b = np.random.default_rng(0).standard_normal(K.shape[0])
    x, iterations, converged, hierarchy = amg_solve(K, b, rtol=1e-12)
    assert converged and 0 < iterations < 60
    np.testing.assert_allclose(K @ x, b, atol=1e-10 * np.linalg.norm(b))
    again, warm_iterations, _, _ = amg_solve(K, b, x, rtol=1e-12, hierarchy=hierarchy)
    assert warm_iterations == 0 and np.array_equal(again, x)  # a solution is a fixed point

    class Stop(Exception):
        pass

    def stop(iteration):
        raise Stop

    with pytest.raises(Stop):
        pcg(lambda v: K @ v, hierarchy.aspreconditioner(), b, np.zeros_like(b), rtol=1e-12, max_iterations=50,
            callback=stop)


@pytest.mark.parametrize("seed", range(3))
def test_least_squares_residual_is_exact(seed):
    M, d, _ = _random_constraints(seed, n=20, r=30)
    d = d + np.random.default_rng(seed).standard_normal(len(d))  # inconsistent
    A = M.toarray()
    reference = A @ np.linalg.lstsq(A, d, rcond=None)[0] - d
    assert np.abs(reference).max() > 1e-3
    np.testing.assert_allclose(least_squares_residual(M, d), reference, atol=1e-10)
