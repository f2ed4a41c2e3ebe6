"""MBO / mMBO / hybrid MBO (solver_lib.optimize.mbo)."""

import numpy as np
import pytest

from solver_lib.mesh.generation import ball_mesh
from solver_lib.optimize import mbo
from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import random_initialization
from solver_lib.optimize.result import CHANGE_TOLERANCE, ENERGY_ROSE, ITERATION_CAP


@pytest.mark.parametrize("variety,mult", [("octahedral", 50.0), ("octahedral", 1.0), ("octahedral", 0.01),
                                          ("odeco", 50.0), ("odeco", 0.01)])
def test_iterative_solve_matches_direct(problems, variety, mult):
    p = problems[variety]
    q_prev = random_initialization(p, seed=2)
    step = mbo.DiffusionStep(p, mult / p.lambda_1)
    q_direct, _ = step.solve(q_prev, method="direct")
    errors = []
    for rtol in (1e-4, 1e-8):
        q_iter, info = step.solve(q_prev, rtol=rtol)
        assert info["cg_converged"] and info["cg_iterations"] > 0
        # the error is bounded by the tolerance times the size of the update (warm start = q_prev)
        errors.append(np.abs(q_iter - q_direct).max() / np.abs(q_direct - q_prev).max())
    assert errors[1] < 1e-6 and errors[1] < errors[0] < 1e-1


@pytest.mark.parametrize("variety,mult", [("octahedral", 50.0), ("octahedral", 0.01), ("odeco", 50.0)])
def test_vertex_space_cg_is_the_packed_iteration(problems, variety, mult):
    # solve's CG runs on the lifted vectors A x; A has orthonormal columns, so it is pcg on the packed
    # unknowns (the reference) to rounding: the same iteration count and the same field
    p = problems[variety]
    q_prev = random_initialization(p, seed=3)
    step = mbo.DiffusionStep(p, mult / p.lambda_1)
    for rtol in (1e-4, 1e-8):
        fast, fast_info = step.solve(q_prev, rtol=rtol)
        packed, packed_info = step.solve_packed(q_prev, rtol=rtol)
        assert fast_info == packed_info and fast_info["cg_iterations"] > 0
        np.testing.assert_allclose(fast, packed, atol=1e-10 * np.abs(packed - q_prev).max())
        _, residual = p.reduced_coordinates(fast)
        assert residual.max() < 1e-12  # the constrained vertices stay in their aligned spans


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_cg_on_two_row_blocks_is_the_same_bits(problems, variety, monkeypatch):
    # the CG's product, projection and updates run row block by row block on two threads (the work
    # threshold lifted for this small mesh); its inner products stay whole: the same iterates
    from solver_lib.core import row_blocks
    p = problems[variety]
    q_prev = random_initialization(p, seed=5)
    step = mbo.DiffusionStep(p, 50.0 / p.lambda_1)
    step._K_blocks = row_blocks.RowBlocks(step.K, workers=1)
    whole, whole_info = step.solve(q_prev)
    monkeypatch.setattr(row_blocks, "PARALLEL_WORK_MIN", 1)
    step._K_blocks = row_blocks.RowBlocks(step.K, workers=2)
    assert len(step._K_blocks.blocks) == 2 and step._K_blocks.blocks[0][1] < p.n_free  # a block of each kind
    split, split_info = step.solve(q_prev)
    assert split_info == whole_info and whole_info["cg_iterations"] > 10
    np.testing.assert_array_equal(split, whole)


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_admissible_is_the_projector_onto_the_aligned_spans(problems, variety):
    # the CG's in-place projection A A^T of lifted vectors (vertex order) against the packed
    # reference: restrict (A^T) then lift (A); free rows untouched, idempotent
    p = problems[variety]
    step = mbo.DiffusionStep(p, 1.0 / p.lambda_1)
    v = np.random.default_rng(7).standard_normal((p.n_vertices, p.dim))
    projected = step._admissible(v.copy())
    np.testing.assert_allclose(projected, step._lift(step._restrict(v)), atol=1e-14)
    np.testing.assert_array_equal(projected[:p.n_free], v[:p.n_free])
    np.testing.assert_allclose(step._admissible(projected.copy()), projected, atol=1e-14)
    assert p.n_constrained > 0 and np.abs(projected - v).max() > 0.1
    # row ranges (as the CG's row blocks run it), cut in the free rows or inside the constrained
    # ones: the same bits as the whole
    for cut in (p.n_free // 2, p.n_free, p.n_free + p.n_constrained // 3):
        pieces = v.copy()
        step._admissible(pieces, 0, cut)
        step._admissible(pieces, cut, p.n_vertices)
        np.testing.assert_array_equal(pieces, projected)


def test_warm_start_reduces_iterations(problems):
    # a start close to the solution (the previous step's) needs fewer iterations for the same accuracy
    p = problems["octahedral"]
    q_prev = random_initialization(p, seed=4)
    step = mbo.DiffusionStep(p, 0.5 / p.lambda_1)
    q_direct, _ = step.solve(q_prev, method="direct")
    cold, cold_info = step.solve(q_prev, rtol=1e-10, x0=np.zeros_like(q_prev))
    near = q_direct + 1e-3 * (q_prev - q_direct)
    warm, warm_info = step.solve(q_prev, rtol=1e-10 * np.abs(q_direct).max() / np.abs(near - q_direct).max(), x0=near)
    assert warm_info["cg_iterations"] < cold_info["cg_iterations"]
    np.testing.assert_allclose(warm, q_direct, atol=1e-8 * np.abs(q_direct).max())


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_run_iterative_matches_direct(problems, variety):
    # mMBO lands where the exact solves do: the same field with tight CG, the same energy with the
    # default tolerance (the projections amplify small differences along the way)
    p = problems[variety]
    q0 = random_initialization(p, seed=1)
    direct = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=20, tol=0, linear_solver="direct")
    tight = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=20, tol=0, cg_rtol=1e-10)
    default = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=20, tol=0)
    assert len(tight.history) == len(direct.history) == 21
    np.testing.assert_allclose(tight.coeffs, direct.coeffs, atol=1e-5)
    assert default.energy == pytest.approx(direct.energy, rel=1e-3)


def test_direct_solve_is_constrained_minimizer(problems):
    # q = argmin |q - q_prev|_M^2 + tau q^T L q over the aligned affine span
    p = problems["octahedral"]
    q_prev = random_initialization(p, seed=4)
    tau = 3.0 / p.lambda_1
    step = mbo.DiffusionStep(p, tau)
    q, _ = step.solve(q_prev, method="direct")
    _, residual = p.reduced_coordinates(q)
    assert residual.max() < 1e-12

    def objective(z):
        d = z - q_prev
        return float(np.sum(d * (p.M @ d)) + tau * np.sum(z * (p.L @ z)))

    rng = np.random.default_rng(0)
    f0 = objective(q)
    for _ in range(3):
        xi = rng.standard_normal((p.n_free, 9)) * 1e-3
        s = rng.standard_normal((p.n_constrained, 2)) * 1e-3
        d = np.zeros_like(q)
        d[p.free_indices] = xi
        d[p.constrained_indices] = np.einsum("bdk,bk->bd", p.constrained_basis, s)
        assert objective(q + d) > f0 and objective(q - d) > f0
        # stationarity: the first-order change vanishes
        assert abs(objective(q + d) - objective(q - d)) < 1e-8 * abs(objective(q + d) - f0)


def test_no_constraints_is_plain_implicit_diffusion(mesh):
    p = FieldProblem(mesh, constrained=np.zeros(mesh.n_vertices, bool), directions=np.zeros((mesh.n_vertices, 3)))
    q_prev = random_initialization(p, seed=0)
    tau = 2.0 / p.lambda_1
    for method, options in (("direct", {}), ("iterative", {"rtol": 1e-12})):
        q, _ = mbo.DiffusionStep(p, tau).solve(q_prev, method=method, **options)
        np.testing.assert_allclose((p.M + tau * p.L) @ q, p.M @ q_prev, atol=1e-10)


def test_tau_schedule():
    assert mbo.tau_schedule(1, 8.0, "decreasing") == 8.0
    assert mbo.tau_schedule(2, 8.0, "decreasing") == 8.0
    assert mbo.tau_schedule(3, 8.0, "decreasing") == 1.0
    assert mbo.tau_schedule(5, 8.0, "constant") == 8.0


@pytest.mark.parametrize("variant,variety", [("mbo", "octahedral"), ("mmbo", "octahedral"),
                                             ("hybrid", "octahedral"), ("mmbo", "odeco")])
def test_reduces_energy_and_keeps_alignment(problems, variant, variety):
    p = problems[variety]
    q0 = random_initialization(p, seed=0)
    seen = []

    def callback(k, q):
        seen.append(k)
        assert np.all(p.variety.alignment_residuals(q[p.constrained_indices], p.normals) <= 1e-9)

    calls = []
    result = mbo.run_mbo(p, q0, variant=variant, max_iterations=8,
                         progress=lambda *a: calls.append(a), callback=callback)
    hist = result.history
    assert hist[0]["iteration"] == 0 and hist[0]["energy"] == pytest.approx(p.energy(q0))
    assert result.energy < 0.5 * hist[0]["energy"]
    assert all(h["alignment_residual"] < 1e-9 for h in hist)
    assert seen == list(range(1, len(hist)))
    assert [c[1] for c in calls] == seen and calls[0][0] == variant
    assert all(h["seconds"] >= 0 for h in hist)
    taus = [h["tau"] for h in hist[1:]]
    if variant == "mmbo":
        assert taus[0] == pytest.approx(50.0 / p.lambda_1) and taus[2] == pytest.approx(taus[0] / 8)
    else:
        assert taus[0] == pytest.approx(1.0 / p.lambda_1) and len(set(taus)) == 1
    # the result lies on the variety
    R, scales = p.frames(result.coeffs)
    np.testing.assert_allclose(p.coeffs_from_frames(R, scales), result.coeffs, atol=1e-7)


def test_deterministic(problems):
    p = problems["octahedral"]
    a = mbo.run_mbo(p, random_initialization(p, seed=5), variant="mmbo", max_iterations=4)
    b = mbo.run_mbo(p, random_initialization(p, seed=5), variant="mmbo", max_iterations=4)
    np.testing.assert_array_equal(a.coeffs, b.coeffs)


def test_stops_on_tolerance(problems):
    p = problems["octahedral"]
    r = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mmbo", max_iterations=300, tol=1e-3)
    assert r.converged and len(r.history) < 300 and r.stop_reason == CHANGE_TOLERANCE
    last = r.history[-1]
    prev = r.history[-2]
    assert (abs(last["energy"] - prev["energy"]) / prev["energy"] < 1e-3) or last["relative_change"] < 1e-3


def test_bad_inputs(problems):
    p = problems["octahedral"]
    q0 = random_initialization(p, seed=0)
    with pytest.raises(ValueError, match="variant"):
        mbo.run_mbo(p, q0, variant="fast")
    with pytest.raises(ValueError, match="shape"):
        mbo.run_mbo(p, q0[:, :5])
    with pytest.raises(ValueError, match="shape"):
        mbo.run_mbo(problems["odeco"], q0)
    with pytest.raises(ValueError, match="tau_mult"):
        mbo.run_mbo(p, q0, tau_mult=-1)
    with pytest.raises(ValueError, match="linear solver"):
        mbo.run_mbo(p, q0, linear_solver="cholmod")
    with pytest.raises(ValueError, match="linear solver"):
        mbo.run_mbo(p, q0, linear_solver="fast")  # "fast" names a projection, not a linear solver
    with pytest.raises(ValueError, match="tau"):
        mbo.DiffusionStep(p, 0.0)
    with pytest.raises(ValueError, match="cg_rtol"):
        mbo.run_mbo(p, q0, cg_rtol=0.0)
    with pytest.raises(TypeError):
        mbo.DiffusionStep(p, 1.0, preconditioner="amg")  # the multigrid path lost every measurement
    with pytest.raises(TypeError):
        mbo.run_mbo(p, q0, "mmbo")  # options are keyword-only


def test_iteration_cap_is_the_stop_reason(problems):
    p = problems["octahedral"]
    capped = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mmbo", max_iterations=1)
    assert capped.stop_reason == ITERATION_CAP and not capped.converged and capped.iterations == 1
    none = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mbo", max_iterations=0)
    assert none.stop_reason == ITERATION_CAP and none.iterations == 0


def test_stop_at_energy_rise_returns_the_lower_iterate():
    # the same iterates as the plain run up to the first rise after min_iterations; the result is
    # the iterate before it, and the history ends with the rejected one (on this ball the energy
    # rises from iteration 10, and falls again later)
    p = FieldProblem(ball_mesh(10), "octahedral")
    q0 = random_initialization(p, seed=0)
    iterates = {}
    plain = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=40, tol=0.0,
                        callback=lambda k, q: iterates.__setitem__(k, q.copy()))
    energies = [h["energy"] for h in plain.history]
    rises = [k for k in range(10, len(energies)) if energies[k] > energies[k - 1]]
    assert rises, "the test needs a run whose energy rises"
    stopped = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=40, tol=0.0, stop_at_energy_rise=True)
    k = rises[0]
    assert stopped.stop_reason == ENERGY_ROSE and stopped.converged and stopped.iterations == k
    assert [h["energy"] for h in stopped.history] == energies[:k + 1]
    np.testing.assert_array_equal(stopped.coeffs, iterates[k - 1])
    assert p.energy(stopped.coeffs) < stopped.history[-1]["energy"]
