"""Riemannian trust region (solver_lib.optimize.rtr): derivatives, convergence, constant field on a box."""

import numpy as np
import pytest

from solver_lib.optimize import mbo, rtr
from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import random_initialization
from solver_lib.optimize.result import GRADIENT_TOLERANCE, ITERATION_CAP, TRUST_REGION_MINIMUM
from solver_lib.varieties import OCTAHEDRAL
from solver_lib.varieties.octahedral import OctahedralManifold
from solver_lib.mesh.tetmesh import TetMesh


def box_mesh(nx=4, ny=3, nz=3, size=(1.0, 0.8, 0.7)):
    """Axis-aligned box: structured grid, each cube split into 6 tets (Kuhn)."""
    g = np.stack(np.meshgrid(*(np.linspace(0, s, m + 1) for s, m in zip(size, (nx, ny, nz))), indexing="ij"), -1)
    vertices = g.reshape(-1, 3)
    index = np.arange(len(vertices)).reshape(nx + 1, ny + 1, nz + 1)
    corner = index[:-1, :-1, :-1].reshape(-1)
    steps = np.array([(nz + 1) * (ny + 1), nz + 1, 1])  # index offsets of +x, +y, +z
    tets = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        a = corner
        b = a + steps[perm[0]]
        c = b + steps[perm[1]]
        d = c + steps[perm[2]]
        tets.append(np.stack([a, b, c, d], axis=1))
    return TetMesh.from_arrays(vertices, np.concatenate(tets))


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_gradient_and_hessian_match_finite_differences(problems, variety):
    p = problems[variety]
    man = rtr.make_manifold(p)
    state = man.initial_state(random_initialization(p, seed=1))
    np.testing.assert_allclose(man.coeffs(state), random_initialization(p, seed=1), atol=1e-10)
    model = rtr._Model(p, man, state)
    rng = np.random.default_rng(0)
    u, v = (man.project(rng.standard_normal((p.n_vertices, man.width))) for _ in range(2))

    def f(t, s=0.0):
        return p.energy(man.coeffs(man.retract(state, t * v + s * u)))

    h = 1e-4
    grad_fd = (f(h) - f(-h)) / (2 * h)
    assert rtr._dot(model.grad, v) == pytest.approx(grad_fd, rel=1e-6)
    hess_fd = (f(h) - 2 * f(0) + f(-h)) / h ** 2
    assert rtr._dot(v, model.hessian(v)) == pytest.approx(hess_fd, rel=1e-5)
    mixed_fd = (f(h, h) - f(h, -h) - f(-h, h) + f(-h, -h)) / (4 * h * h)
    assert rtr._dot(u, model.hessian(v)) == pytest.approx(mixed_fd, rel=1e-4)
    assert rtr._dot(u, model.hessian(v)) == pytest.approx(rtr._dot(v, model.hessian(u)), rel=1e-12)
    # retraction keeps the constrained vertices aligned
    moved = man.coeffs(man.retract(state, 0.7 * v))
    assert p.alignment_residual(moved) < 1e-10


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_padded_coordinates_match_the_projected_full_formulas(problems, variety):
    # the slow exact reference: the variety's full coordinates with the orthogonal projector P onto
    # the admissible directions, g = P A^T G and H = P (A^T L A + S) P (the formulation before the
    # padded bases); the padded coordinates v stand for E v, so E g' = g and E H' v = H E v
    p = problems[variety]
    man = rtr.make_manifold(p)
    state = man.initial_state(random_initialization(p, seed=3))
    model = rtr._Model(p, man, state)
    T = man.full_tangent_data(state)
    G = p.L @ man.coeffs(state)
    S = man.full_second_order(state, T, G)
    b = p.constrained_indices
    projector = man.basis @ np.swapaxes(man.basis, 1, 2)

    def P(v):
        out = v.copy()
        out[b] = (projector @ v[b][:, :, None])[:, :, 0]
        return out

    def hessian_full(v):
        v = P(v)
        return P(np.einsum("ndk,nd->nk", T, p.L @ np.einsum("ndk,nk->nd", T, v)) + np.einsum("nkl,nl->nk", S, v))

    rng = np.random.default_rng(4)
    v = man.project(rng.standard_normal((p.n_vertices, man.width)))
    lift = man.full_coordinates
    np.testing.assert_allclose(lift(model.grad), P(np.einsum("ndk,nd->nk", T, G)), atol=1e-12)
    H_v = hessian_full(lift(v))
    np.testing.assert_allclose(lift(model.hessian(v)), H_v, atol=1e-10 * np.abs(H_v).max())
    np.testing.assert_array_equal(model.hessian_admissible(v), model.hessian(v))
    # padding stays zero, the coordinates are an isometry, and the dimension counts what is free
    assert np.all(model.hessian(v)[man.mask == 0] == 0) and np.all(model.grad[man.mask == 0] == 0)
    assert rtr._dot(lift(v), lift(v)) == pytest.approx(rtr._dot(v, v), rel=1e-12)
    per_vertex = {"octahedral": (3, 1), "odeco": (6, 3)}[variety]
    assert man.dimension() == per_vertex[0] * p.n_free + per_vertex[1] * p.n_constrained


def test_manifold_is_the_variety_hook(problems):
    from solver_lib.varieties.manifold import FrameManifold

    for variety, p in problems.items():
        man = rtr.make_manifold(p)
        assert isinstance(man, FrameManifold) and man is not rtr.make_manifold(p)
        assert type(man) is type(p.variety.manifold(p)) and man.problem is p


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_superlinear_convergence_after_mmbo(problems, variety):
    p = problems[variety]
    start = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mmbo", max_iterations=15).coeffs
    result = rtr.run_rtr(p, start, max_iterations=200, grad_tol=1e-10)
    g = np.array([h["grad_norm"] for h in result.history])
    e = np.array([h["energy"] for h in result.history])
    assert result.converged and g[-1] <= 1e-10 * g[0] and result.stop_reason == GRADIENT_TOLERANCE
    assert e[-1] <= e[0] and np.all(np.diff(e) <= 1e-12 * e[0])  # accepted steps never increase E
    # superlinear: the last three iterations gain many orders of magnitude
    assert g[-1] <= 1e-5 * g[-4]
    assert p.alignment_residual(result.coeffs) < 1e-9
    R, scales = p.frames(result.coeffs)
    np.testing.assert_allclose(p.coeffs_from_frames(R, scales), result.coeffs, atol=1e-7)


def test_replayed_hessian_products_change_nothing(problems, monkeypatch):
    # after a rejected step tCG reads the same model's products back: the same iterates bit for bit,
    # with fewer products computed
    p = problems["octahedral"]
    q0 = random_initialization(p, seed=2)
    count = [0]
    product = rtr._Model.hessian_admissible

    def counted(self, v):
        count[0] += 1
        return product(self, v)

    monkeypatch.setattr(rtr._Model, "hessian_admissible", counted)
    runs = {}
    for budget in (0, rtr._REPLAY_BUDGET):
        monkeypatch.setattr(rtr, "_REPLAY_BUDGET", budget)
        count[0] = 0
        runs[budget] = (rtr.run_rtr(p, q0, max_iterations=40), count[0])
    (plain, plain_count), (replayed, replayed_count) = runs[0], runs[rtr._REPLAY_BUDGET]
    assert any(not h["accepted"] for h in plain.history[1:])  # the case the replay is for
    np.testing.assert_array_equal(replayed.coeffs, plain.coeffs)
    assert [h["energy"] for h in replayed.history] == [h["energy"] for h in plain.history]
    assert [h["inner_iterations"] for h in replayed.history[1:]] == [h["inner_iterations"] for h in plain.history[1:]]
    assert replayed_count < plain_count


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_newton_steps_reach_the_plain_tcg_minimum(problems, variety):
    # the block-Jacobi Newton step of the final phase lands on the minimum plain tCG reaches
    p = problems[variety]
    start = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mmbo", max_iterations=15).coeffs
    plain = rtr.run_rtr(p, start, max_iterations=200, newton=False)
    fast = rtr.run_rtr(p, start, max_iterations=200)
    assert plain.converged and fast.converged
    assert any(h["newton_iterations"] for h in fast.history[1:])
    assert not any(h["newton_iterations"] for h in plain.history[1:])
    assert fast.energy == pytest.approx(plain.energy, rel=1e-10)
    np.testing.assert_allclose(fast.coeffs, plain.coeffs, atol=1e-6)
    # the preconditioner is symmetric positive definite on the admissible coordinates, zero on padding
    man = rtr.make_manifold(p)
    model = rtr._Model(p, man, man.initial_state(fast.coeffs))
    P = rtr._BlockJacobi(model)
    rng = np.random.default_rng(1)
    u, v = (man.project(rng.standard_normal((p.n_vertices, man.width))) for _ in range(2))
    assert rtr._dot(u, P(v)) == pytest.approx(rtr._dot(v, P(u)), rel=1e-10)
    assert rtr._dot(v, P(v)) > 0 and np.all(P(v)[man.mask == 0] == 0)


def test_block_jacobi_closed_form_is_the_eigen_pseudo_inverse(problems):
    # the 3 x 3 closed-form inverses agree with the eigendecomposition's |Lambda|^+ (the exact
    # reference) where they are used, and the other blocks (indefinite, singular, padded) fall back
    p = problems["octahedral"]
    start = mbo.run_mbo(p, random_initialization(p, seed=0), variant="mmbo", max_iterations=15).coeffs
    man = rtr.make_manifold(p)
    model = rtr._Model(p, man, man.initial_state(start))
    T, _, S, _ = model._derivatives
    blocks = p.L.diagonal()[:, None, None] * (np.swapaxes(T, 1, 2) @ T) + S
    reference = rtr._pseudo_inverse_abs(blocks) * man.mask[:, :, None] * man.mask[:, None, :]
    _, closed = rtr._inverse_3x3_positive(blocks)
    assert 0 < closed.sum() < len(blocks)  # both paths are taken
    np.testing.assert_allclose(rtr._BlockJacobi(model).inverse, reference, rtol=1e-9,
                               atol=1e-12 * np.abs(reference).max())
    # indefinite and nearly singular blocks are left to the eigendecomposition
    B = np.array([np.diag([1.0, -1.0, 2.0]), np.diag([1.0, 1.0, 1e-9]), np.diag([3.0, 1.0, 2.0])])
    inverse, ok = rtr._inverse_3x3_positive(B)
    assert ok.tolist() == [False, False, True]
    np.testing.assert_allclose(inverse[2], np.diag([1 / 3, 1.0, 0.5]), rtol=1e-15)


def test_reduces_energy_from_random_init(problems):
    p = problems["octahedral"]
    q0 = random_initialization(p, seed=2)
    calls = []
    result = rtr.run_rtr(p, q0, max_iterations=25, progress=lambda *a: calls.append(a))
    assert result.energy < 0.5 * p.energy(q0)
    assert len(calls) == len(result.history) - 1 and calls[0][0] == "rtr" and calls[0][3] is None
    keys = {"iteration", "energy", "grad_norm", "tau", "seconds"}
    assert all(keys <= set(h) for h in result.history)


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_box_reaches_constant_field(variety):
    mesh = box_mesh()
    p = FieldProblem(mesh, variety, crease_mode="exclude")
    # flat faces: aligned to axes; edges and corners unconstrained
    assert p.n_constrained > 0
    np.testing.assert_allclose(np.sort(np.abs(p.normals), axis=1), np.broadcast_to([0, 0, 1], p.normals.shape), atol=1e-12)
    q0 = random_initialization(p, seed=0)
    q = mbo.run_mbo(p, q0, variant="mmbo", max_iterations=30).coeffs
    result = rtr.run_rtr(p, q, max_iterations=200, grad_tol=1e-12)
    assert result.energy < 1e-8 * p.energy(q0)
    R, scales = p.frames(result.coeffs)
    # every frame is (a cube-symmetric copy of) the identity
    assert np.allclose(np.sort(np.abs(R), axis=2)[:, :, -1], 1.0, atol=1e-4)
    np.testing.assert_allclose(scales, 1.0, atol=1e-4)


def test_bad_inputs(problems):
    p = problems["octahedral"]
    q0 = random_initialization(p, seed=0)
    with pytest.raises(ValueError, match="shape"):
        rtr.run_rtr(p, q0[:-1])
    with pytest.raises(ValueError, match="max_iterations"):
        rtr.run_rtr(p, q0, max_iterations=-1)
    with pytest.raises(ValueError, match="grad_tol"):
        rtr.run_rtr(p, q0, grad_tol=-1.0)


def test_stop_reasons(problems, monkeypatch):
    p = problems["octahedral"]
    q0 = random_initialization(p, seed=2)
    capped = rtr.run_rtr(p, q0, max_iterations=1)
    assert capped.stop_reason == ITERATION_CAP and not capped.converged and capped.iterations == 1

    class Uphill(OctahedralManifold):
        """Every retraction doubles the field: the energy only rises, every step is rejected."""

        def retract(self, state, v):
            return {"q": 2.0 * state["q"]}

    monkeypatch.setattr(OCTAHEDRAL, "manifold", Uphill)
    stuck = rtr.run_rtr(p, q0, max_iterations=100)
    assert stuck.stop_reason == TRUST_REGION_MINIMUM and not stuck.converged
    assert stuck.iterations < 100 and not any(h.get("accepted") for h in stuck.history[1:])
    np.testing.assert_array_equal(stuck.coeffs, q0)


def test_a_field_at_its_minimum_to_rounding_stops_at_once():
    # the box's constant field has zero energy: its gradient is rounding noise, which no
    # relative tolerance of that noise can reach; RTR stops on the rounding floor instead of
    # spending max_iterations
    p = FieldProblem(box_mesh(), "octahedral", crease_mode="exclude")
    identity = np.broadcast_to(np.eye(3), (p.n_vertices, 3, 3))
    q = p.coeffs_from_frames(identity, np.ones((p.n_vertices, 3)))
    assert p.energy(q) < 1e-12
    result = rtr.run_rtr(p, q, max_iterations=200)
    assert result.stop_reason == GRADIENT_TOLERANCE and result.converged and result.iterations <= 2
    assert result.energy < 1e-12


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_hessian_products_on_two_row_blocks_are_the_same_bits(problems, variety, monkeypatch):
    # the tangent and pull-back einsums run on L's row blocks: each row from its own rows, so
    # split (the work threshold lifted for this small mesh) or whole, the same bits
    from solver_lib.core import row_blocks
    p = problems[variety]
    man = rtr.make_manifold(p)
    state = man.initial_state(random_initialization(p, seed=4))
    v = man.project(np.random.default_rng(2).standard_normal((p.n_vertices, man.width)))
    whole = rtr._Model(p, man, state, row_blocks.RowBlocks(p.L, workers=1)).hessian_admissible(v)
    monkeypatch.setattr(row_blocks, "PARALLEL_WORK_MIN", 1)
    split_L = row_blocks.RowBlocks(p.L, workers=2)
    assert len(split_L.blocks) == 2
    model = rtr._Model(p, man, state, split_L)
    calls = []
    run_blocks = split_L.run_blocks
    monkeypatch.setattr(split_L, "run_blocks", lambda work, size: (calls.append(size), run_blocks(work, size=size)))
    split = model.hessian_admissible(v)
    assert len(calls) == 3  # the tangent map, L's product, the pull-back
    np.testing.assert_array_equal(split, whole)
