"""Projection onto the octahedral / odeco varieties: fast vs SDP reference, aligned, Ray, bad input.

SDP solves cost ~5 ms (octahedral) to ~50 ms (odeco) each, so only a few dozen per test.
Tolerance for fast vs SDP distances: 1e-9 (the polished SDP reference is accurate to ~1e-12).
"""

import warnings

import numpy as np
import pytest

from solver_lib import projection
from solver_lib.varieties import OCTAHEDRAL, ODECO, as_variety
from solver_lib.varieties import octahedral as oc
from solver_lib.varieties import odeco as od
from solver_lib.projection import aligned, newton, objective, retractions, search, seeds
from solver_lib.projection import ray as projection_ray
from solver_lib.varieties import quadrics
from solver_lib.core import spherical_harmonics as sh
from solver_lib.core.rotations import cube_group, exp_so3, random_rotations

DIM = {"octahedral": 9, "odeco": 15}


def _dist(q, y):
    return np.linalg.norm(q - y, axis=-1)


def _residual(variety, q):
    """Max |quadric residual| of points q, relative to |q|^2 for the (conic) odeco variety."""
    if variety == "octahedral":
        x = np.column_stack([np.ones(len(q)), q])
        return np.abs(quadrics.evaluate_quadrics(OCTAHEDRAL.quadrics, x)).max(axis=1)
    scale = np.maximum(np.sum(q * q, axis=1), 1e-300)
    return np.abs(quadrics.evaluate_quadrics(ODECO.quadrics, q)).max(axis=1) / scale


def positive_quartics(count, rng, terms=3):
    """Odeco-scaled coefficients of p(x) = sum_j (x^T A_j x)^2 with random symmetric A_j, unit norm."""
    A = rng.standard_normal((count, terms, 3, 3))
    A = A + np.swapaxes(A, -1, -2)
    out = []
    for Ai in A:
        c = sh.quartic_coefficients(lambda p, Ai=Ai: (np.einsum("pi,jik,pk->pj", p, Ai, p) ** 2).sum(axis=1))
        out.append(c / oc.BAND4_SCALE)
    out = np.array(out)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def random_odeco(count, rng, signed=True):
    lam = rng.standard_normal((count, 3)) if signed else rng.uniform(0.2, 2.0, (count, 3))
    return od.coeffs_from_frames(random_rotations(count, rng), lam)


# ------------------------------------------------------------------ algebra behind the fast path


def test_funk_hecke_frame_coefficients_match_the_frame_modules():
    rng = np.random.default_rng(0)
    R = random_rotations(50, rng)
    lam = rng.standard_normal((50, 3))
    np.testing.assert_allclose(objective.frame_coeffs(R), oc.coeffs_from_rotations(R), atol=1e-13)
    np.testing.assert_allclose(objective.frame_coeffs(R, lam), od.coeffs_from_frames(R, lam), atol=1e-13)
    # Gram matrix of the three axes is the same for every frame
    for Ri in R[:5]:
        C = np.stack([objective.frame_coeffs(Ri[None], np.eye(3)[k][None])[0] for k in range(3)], 1)
        np.testing.assert_allclose(C.T @ C, objective.axis_gram(ODECO), atol=1e-13)


def test_weight_gram_comes_from_the_variety_axis_coefficients():
    # the constants the objective used to hold: G = C^T C of odeco's axis quartics, G^-1 = p I + r 1 1^T
    G = od.AXIS_COEFFS.T @ od.AXIS_COEFFS
    np.testing.assert_allclose(objective.axis_gram(ODECO), G, atol=1e-15)
    np.testing.assert_allclose(objective.axis_gram_inverse(ODECO), np.linalg.inv(G), atol=1e-12)
    p, r = objective._gram_inverse_parts(ODECO)
    np.testing.assert_allclose(p * np.eye(3) + r, np.linalg.inv(G), atol=1e-12)
    assert objective.axis_gram(ODECO) is objective.axis_gram(ODECO)  # cached per variety


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_objective_value_gradient_hessian(variety):
    rng = np.random.default_rng(1)
    y = rng.standard_normal((6, DIM[variety]))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    R = random_rotations(6, rng)
    F, g, H, b = objective.objective(as_variety(variety), y, R)
    if variety == "octahedral":
        np.testing.assert_allclose(F, np.sum(oc.coeffs_from_rotations(R) * y, axis=1), atol=1e-13)
    else:
        q = od.coeffs_from_frames(R, b @ np.linalg.inv(objective.axis_gram(ODECO)))
        np.testing.assert_allclose(F, np.sum(y * y, 1) - np.sum((q - y) ** 2, 1), atol=1e-13)
    f = lambda w: objective.objective(as_variety(variety), y, exp_so3(w) @ R)[0]  # noqa: E731
    h = 1e-4
    E = np.eye(3) * h
    g_num = np.stack([(f(np.tile(E[k], (6, 1))) - f(np.tile(-E[k], (6, 1)))) / (2 * h) for k in range(3)], 1)
    np.testing.assert_allclose(g, g_num, atol=1e-7)
    H_num = np.empty((6, 3, 3))
    for k in range(3):
        for l in range(3):
            ek, el = np.tile(E[k], (6, 1)), np.tile(E[l], (6, 1))
            H_num[:, k, l] = (f(ek + el) - f(ek - el) - f(el - ek) + f(-ek - el)) / (4 * h * h)
    np.testing.assert_allclose(H, H_num, atol=2e-6)


def test_seed_rotations_are_distinct_modulo_the_cube_group():
    S = seeds.seed_rotations(240)
    np.testing.assert_allclose(S[0], np.eye(3))
    q = oc.coeffs_from_rotations(S)
    d = np.linalg.norm(q[:, None] - q[None], axis=2) + 10 * np.eye(len(q))
    assert d.min() > 0.1  # well spread: no two seeds are the same frame


def _farthest_point_seeds(count, pool=20000, seed=12345):
    # the plain farthest-point sampling (differences over the whole pool each pick)
    from solver_lib.core.rotations import rotations_from_quaternions

    rng = np.random.default_rng(seed)
    P = rotations_from_quaternions(rng.standard_normal((pool, 4)))
    Q = objective.frame_coeffs(P)
    chosen = [np.eye(3)]
    d2 = np.sum((Q - objective.frame_coeffs(np.eye(3)[None])) ** 2, axis=1)
    for _ in range(count - 1):
        i = int(np.argmax(d2))
        chosen.append(P[i])
        d2 = np.minimum(d2, np.sum((Q - Q[i]) ** 2, axis=1))
    return np.array(chosen)


@pytest.mark.parametrize("count", [24, 240])
def test_seed_rotations_are_the_plain_farthest_point_picks(count):
    np.testing.assert_array_equal(seeds.seed_rotations(count), _farthest_point_seeds(count))


@pytest.mark.parametrize("variety", [OCTAHEDRAL, ODECO])
def test_projection_hooks_of_the_variety_are_consistent(variety):
    rng = np.random.default_rng(31)
    R = random_rotations(20, rng)
    q = variety.coeffs_from_frames(R)
    # generators: the derivative of the SO(3) action
    h = 1e-6
    for k in range(3):
        w = np.zeros((20, 3))
        w[:, k] = h
        numeric = (variety.exp_map(q, w) - variety.exp_map(q, -w)) / (2 * h)
        np.testing.assert_allclose(numeric, q @ variety.generators[k].T, atol=1e-8)
    # coefficient slice: the variety's coefficients inside a quartic's [band 0, 2, 4] vector
    full = objective.frame_coeffs(R, np.ones((20, 3)))
    np.testing.assert_allclose(full[:, variety.coefficient_slice], q, atol=1e-13)
    # cone: scaled samples stay on the variety; otherwise they leave it
    samples = variety.sample(30, rng)
    assert _residual(variety.name, samples).max() < 1e-10
    assert (_residual(variety.name, 1.5 * samples).max() < 1e-10) == variety.is_cone
    assert set(variety.aligned_projection_methods) <= set(projection.METHODS)


# ------------------------------------------------------------------ fast vs SDP reference


@pytest.fixture(scope="module")
def octahedral_sdp_case():
    rng = np.random.default_rng(10)
    y = np.concatenate([
        rng.standard_normal((30, 9)),  # general Gaussian points
        0.2 * rng.standard_normal((6, 9)),  # near the origin
        oc.coeffs_from_rotations(random_rotations(6, rng)) + 0.3 * rng.standard_normal((6, 9)),  # near V
    ])
    q, cert = projection.project(OCTAHEDRAL, y, method="sdp", return_certificate=True)
    return y, q, cert


def test_octahedral_sdp_is_exact_on_the_variety_and_certified(octahedral_sdp_case):
    y, q, cert = octahedral_sdp_case
    assert cert.exact.all() and cert.ratio.max() < 1e-6
    assert _residual("octahedral", q).max() < 1e-10
    # the SDP value is a lower bound on the squared distance, attained by the polished frame
    np.testing.assert_allclose(_dist(q, y) ** 2, cert.objective, atol=1e-7)


def test_octahedral_fast_matches_sdp(octahedral_sdp_case):
    y, q_sdp, _ = octahedral_sdp_case
    q = projection.project(OCTAHEDRAL, y)
    gap = _dist(q, y) - _dist(q_sdp, y)
    assert gap.max() <= 1e-9
    assert gap.min() >= -1e-9  # the certified SDP frame is the global minimum
    assert _residual("octahedral", q).max() < 1e-10


@pytest.fixture(scope="module")
def odeco_sdp_case():
    rng = np.random.default_rng(11)
    y = np.concatenate([rng.standard_normal((16, 15)), positive_quartics(10, rng)])
    q, cert = projection.project(ODECO, y, method="sdp", return_certificate=True)
    return y, q, cert


def test_odeco_fast_matches_sdp(odeco_sdp_case):
    y, q_sdp, cert = odeco_sdp_case
    assert cert.exact.mean() > 0.9  # exactness is typical (paper: 60 of 10^5 Gaussian points fail)
    assert cert.exact[16:].all()  # positive quartics
    q = projection.project(ODECO, y)
    gap = _dist(q, y) - _dist(q_sdp, y)
    assert gap[cert.exact].max() <= 1e-9
    assert gap[cert.exact].min() >= -1e-9
    assert _residual("odeco", q).max() < 1e-10
    assert _residual("odeco", q_sdp).max() < 1e-10


def test_certify_accepts_the_fast_projection_and_rejects_a_wrong_one():
    rng = np.random.default_rng(12)
    y = rng.standard_normal((6, 9))
    q = projection.project(OCTAHEDRAL, y)
    report = projection.certify("octahedral", y, q)
    assert report.all_ok and np.all(np.abs(report.gap) < 1e-9)
    wrong = q.copy()
    wrong[2] = oc.Q0 if _dist(oc.Q0, y[2]) > _dist(q[2], y[2]) + 1e-3 else oc.coeffs_from_rotations(exp_so3([0.4, 0, 0]))
    report = projection.certify("octahedral", y, wrong, sample=6)
    assert not report.ok[2] and report.ok[[0, 1, 3, 4, 5]].all()
    sampled = projection.certify("octahedral", y, q, sample=3, rng=0)
    assert len(sampled.indices) == 3 and sampled.all_ok


def test_non_exact_sdp_frames_are_reported_never_silent():
    y = np.random.default_rng(13).standard_normal((3, 9))
    # a threshold below the solver accuracy makes every certificate fail: must warn with the count
    with pytest.warns(projection.NonExactProjectionWarning, match="3 of 3"):
        projection.project(OCTAHEDRAL, y, method="sdp", threshold=1e-16)
    q, cert = projection.project(OCTAHEDRAL, y, method="sdp", threshold=1e-16, return_certificate=True)
    assert not cert.exact.any() and cert.n_not_exact == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error", projection.NonExactProjectionWarning)
        projection.project(OCTAHEDRAL, y, method="sdp")  # exact: no warning


# ------------------------------------------------------------------ properties of the fast path


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_fast_projection_is_never_beaten_by_a_dense_seed_search(variety):
    rng = np.random.default_rng(14)
    y = rng.standard_normal((400, DIM[variety]))
    q = projection.project(variety, y)
    q_ref = projection.project(variety, y, seeds=1000, candidates=24, keep=24, iterations=10, adaptive=False)
    assert (_dist(q, y) - _dist(q_ref, y)).max() <= 1e-9


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_adaptive_search_matches_the_exhaustive_one(variety):
    # the adaptive search polishes only the best seed unless another basin may be higher; the
    # exhaustive one polishes six diverse seeds on every frame
    rng = np.random.default_rng(26)
    y = rng.standard_normal((3000, DIM[variety]))
    q = projection.project(variety, y)
    q_ref = projection.project(variety, y, adaptive=False)
    gap = _dist(q, y) - _dist(q_ref, y)
    assert gap.max() <= 1e-9 and gap.min() >= -1e-9


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_single_candidate_evaluation_and_newton_ascent(variety):
    rng = np.random.default_rng(27)
    y = rng.standard_normal((40, DIM[variety]))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    R = random_rotations(40, rng)
    V = as_variety(variety)
    Zm = objective.monomial_operators(V, y)
    Rc = np.ascontiguousarray(np.moveaxis(R, 0, -1))
    single = objective.evaluate_single(V, Zm, Rc)
    batched = objective.evaluate(V, Zm, Rc, 1)  # checked against finite differences above
    for a, b in zip(single, batched):
        if a is not None:
            np.testing.assert_allclose(a, b, atol=1e-13)
    R_end, F_end, g_end, _, travelled = newton.newton_ascent(V, Zm, Rc, single, 30, 0.2)
    assert np.all(F_end >= single[0] - 1e-15)  # ascent
    assert np.sqrt((g_end**2).sum(axis=0)).max() <= 1e-9  # stationary
    R_end = np.moveaxis(R_end, -1, 0)
    np.testing.assert_allclose(R_end @ np.swapaxes(R_end, 1, 2), np.broadcast_to(np.eye(3), (40, 3, 3)), atol=1e-12)
    F_chk, g_chk, H_chk, _ = objective.objective(as_variety(variety), y, R_end)
    np.testing.assert_allclose(F_chk, F_end, atol=1e-13)
    assert np.linalg.eigvalsh(H_chk).max() <= 1e-9  # a local maximum, not a saddle
    # travelled bounds the rotation angle from the start (up to the cube symmetry: use <= directly)
    angle = np.arccos(np.clip((np.trace(np.swapaxes(R, 1, 2) @ R_end, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert np.all(angle <= travelled + 1e-9)


def test_cayley_retraction_is_orthogonal_and_second_order():
    rng = np.random.default_rng(28)
    R = random_rotations(20, rng)
    for scale in (1e-2, 1e-3):
        w = scale * rng.standard_normal((20, 3))
        out = np.moveaxis(retractions.cayley(w.T, np.ascontiguousarray(np.moveaxis(R, 0, -1))), -1, 0)
        np.testing.assert_allclose(out @ np.swapaxes(out, 1, 2), np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-14)
        err = np.abs(out - exp_so3(w) @ R).max()
        assert err <= 0.5 * (3 * scale) ** 3  # cay(W) = exp(W) + W^3 / 12 + O(|W|^4)


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_warm_start_is_never_worse_and_keeps_the_global_search(variety):
    rng = np.random.default_rng(29)
    y = rng.standard_normal((300, DIM[variety]))
    q = projection.project(variety, y)
    # previous iterate: the exact frames slightly rotated, or random frames (a bad warm start)
    _, (R, _) = search.project_fast(as_variety(variety), y, return_frames=True)
    near = exp_so3(0.05 * rng.standard_normal((300, 3))) @ R
    for initial in (near, random_rotations(300, rng)):
        q_warm = projection.project(variety, y, initial=initial)
        assert (_dist(q_warm, y) - _dist(q, y)).max() <= 1e-12
        assert (_dist(q, y) - _dist(q_warm, y)).max() <= 1e-9  # same optimum
    with pytest.raises(ValueError, match="initial"):
        projection.project(variety, y, initial=R[:10])
    with pytest.raises(ValueError, match="initial"):
        projection.project(variety, y, initial=2 * R)


def test_octahedral_idempotent_including_far_rotations():
    rng = np.random.default_rng(15)
    R = np.concatenate([random_rotations(200, rng), cube_group(),
                        exp_so3(np.pi * np.array([[1, 0, 0], [0, 1, 1], [1, 1, 1]]) / np.sqrt([[1], [2], [3]]))])
    q = oc.coeffs_from_rotations(R)
    for method in ("fast", "ray"):
        np.testing.assert_allclose(projection.project(OCTAHEDRAL, q, method=method), q, atol=1e-10)
    np.testing.assert_allclose(projection.project(OCTAHEDRAL, q[:5], method="sdp"), q[:5], atol=1e-9)


def test_odeco_idempotent_including_far_rotations_and_signed_weights():
    rng = np.random.default_rng(16)
    q = np.concatenate([random_odeco(100, rng), random_odeco(50, rng, signed=False),
                        od.coeffs_from_frames(exp_so3(np.array([[np.pi - 1e-3, 0, 0]])), np.array([[3.0, -1.0, 0.5]]))])
    np.testing.assert_allclose(projection.project(ODECO, q), q, atol=1e-10)
    np.testing.assert_allclose(projection.project(ODECO, q[:4], method="sdp"), q[:4], atol=1e-9)


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_fast_projection_is_rotation_equivariant(variety):
    rng = np.random.default_rng(17)
    y = rng.standard_normal((50, DIM[variety]))
    R = random_rotations(50, rng)
    rho = sh.wigner(R, 4) if variety == "octahedral" else sh.wigner_odeco(R)
    proj = lambda v: projection.project(variety, v)  # noqa: E731
    rotated = proj(np.einsum("nij,nj->ni", rho, y))
    # compare distances (the nearest point can be non-unique on measure-zero sets)
    np.testing.assert_allclose(_dist(rotated, np.einsum("nij,nj->ni", rho, y)), _dist(proj(y), y), atol=1e-10)


def test_scaling():
    rng = np.random.default_rng(18)
    y = rng.standard_normal((40, 9))
    np.testing.assert_allclose(projection.project(OCTAHEDRAL, 3.5 * y), projection.project(OCTAHEDRAL, y), atol=1e-10)  # argmax of <q, y>
    y = rng.standard_normal((40, 15))
    # cone: the nearest point scales with y (compared by distance: near-degenerate frames have
    # flat directions along which q itself is only determined to ~1e-7)
    np.testing.assert_allclose(_dist(projection.project(ODECO, 3.5 * y), 3.5 * y), 3.5 * _dist(projection.project(ODECO, y), y), atol=1e-9)


def test_single_vector_and_empty_batch():
    y = np.random.default_rng(19).standard_normal(9)
    q = projection.project(OCTAHEDRAL, y)
    assert q.shape == (9,)
    np.testing.assert_allclose(q, projection.project(OCTAHEDRAL, y[None])[0])
    assert projection.project(OCTAHEDRAL, np.zeros((0, 9))).shape == (0, 9)
    q, cert = projection.project(ODECO, np.random.default_rng(20).standard_normal(15), method="sdp", return_certificate=True)
    assert q.shape == (15,) and cert.exact.shape == (1,)


def test_zero_target_returns_a_valid_frame():
    for method in ("fast", "sdp", "ray"):
        q = projection.project(OCTAHEDRAL, np.zeros((2, 9)), method=method)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert _residual("octahedral", q).max() < 1e-10
        q = projection.project(ODECO, np.zeros((2, 15)), method=method)  # the odeco cone contains 0: nearest point
        np.testing.assert_allclose(q, 0.0, atol=1e-12)
        R, lam = od.frames_from_coeffs(q)
        assert np.all(np.isfinite(R))


# ------------------------------------------------------------------ Ray et al. baseline


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_ray_is_on_the_variety_and_never_better_than_exact(variety):
    rng = np.random.default_rng(21)
    y = rng.standard_normal((500, DIM[variety]))
    q_ray = projection.project(variety, y, method="ray")
    q = projection.project(variety, y)
    assert _residual(variety, q_ray).max() < 1e-10
    gap = _dist(q_ray, y) - _dist(q, y)
    assert gap.min() >= -1e-10
    if variety == "octahedral":
        assert np.median(gap) < 1e-6  # usually it does find the optimum


def test_ray_uses_five_seed_rotations_and_step_one_eighth():
    assert projection_ray.SEED_COUNT == 5 and projection_ray.STEP == 1 / 8
    S = projection_ray.seed_rotations()
    assert S.shape == (5, 3, 3)
    np.testing.assert_allclose(S @ np.swapaxes(S, 1, 2), np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-12)


# ------------------------------------------------------------------ boundary-aligned projections


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_octahedral_aligned_closed_form_is_aligned_and_optimal():
    rng = np.random.default_rng(22)
    N = 40
    n = _unit(rng.standard_normal((N, 3)))
    n[0] = [0, 0, -1.0]  # the special case of rotations_z_to
    y = rng.standard_normal((N, 9))
    q = projection.project_aligned(OCTAHEDRAL, y, n)
    assert oc.is_aligned(q, n).all()
    angles = np.linspace(0, np.pi / 2, 1441, endpoint=False)
    dense = oc.aligned_coeffs(np.repeat(n, len(angles), 0), np.tile(angles, N)).reshape(N, len(angles), 9)
    best = _dist(dense, y[:, None]).min(axis=1)
    assert np.all(_dist(q, y) <= best + 1e-12)
    assert np.all(_dist(q, y) >= best - 1e-5)  # grid resolution
    # idempotent on aligned frames; no in-plane part -> still a valid aligned frame
    np.testing.assert_allclose(projection.project_aligned(OCTAHEDRAL, dense[:, 100], n), dense[:, 100], atol=1e-12)
    q_flat = projection.project_aligned(OCTAHEDRAL, np.zeros((N, 9)), n)
    assert oc.is_aligned(q_flat, n).all()


def _dense_aligned_odeco(y, n, count=721):
    """Brute force: angle grid, the two in-plane weights by least squares per angle."""
    best = np.full(len(y), np.inf)
    for a in np.linspace(0, np.pi / 2, count, endpoint=False):
        a = np.full(len(y), a)
        base = od.aligned_coeffs(n, a, np.zeros((len(y), 2)))
        B = np.stack([od.aligned_coeffs(n, a, np.tile(w, (len(y), 1))) - base for w in ([1.0, 0], [0, 1.0])], -1)
        w = np.einsum("nij,nj->ni", np.linalg.pinv(B), y - base)
        best = np.minimum(best, _dist(base + np.einsum("nij,nj->ni", B, w), y))
    return best


def test_odeco_aligned_fast_is_aligned_optimal_and_matches_sdp():
    rng = np.random.default_rng(23)
    N = 20
    n = _unit(rng.standard_normal((N, 3)))
    y = rng.standard_normal((N, 15))
    q = projection.project_aligned(ODECO, y, n)
    assert od.is_aligned(q, n).all()
    assert _residual("odeco", q).max() < 1e-10
    best = _dense_aligned_odeco(y, n)
    assert np.all(_dist(q, y) <= best + 1e-12) and np.all(_dist(q, y) >= best - 1e-4)
    q_sdp, cert = projection.project_aligned(ODECO, y, n, method="sdp", return_certificate=True)
    assert cert.exact.all()
    assert od.is_aligned(q_sdp, n).all()
    assert np.abs(_dist(q, y) - _dist(q_sdp, y)).max() <= 1e-9


@pytest.mark.parametrize("variety", ["octahedral", "odeco"])
def test_aligned_with_precomputed_frames_is_identical(variety):
    from solver_lib.core.rotations import rotations_z_to

    rng = np.random.default_rng(30)
    N = 25
    n = _unit(rng.standard_normal((N, 3)))
    n[0] = [0, 0, -1.0]
    y = rng.standard_normal((N, DIM[variety]))
    r_n = rotations_z_to(n)
    frames = sh.wigner(r_n, 4) if variety == "octahedral" else sh.wigner_odeco(r_n)
    np.testing.assert_array_equal(projection.project_aligned(variety, y, n, frames=frames), projection.project_aligned(variety, y, n))
    # single vector (Wigner matrices of one rotation may round differently from a batch's)
    np.testing.assert_allclose(projection.project_aligned(variety, y[3], n[3], frames=frames[3]), projection.project_aligned(variety, y[3], n[3]), atol=1e-14)
    with pytest.raises(ValueError, match="frames"):
        projection.project_aligned(variety, y, n, frames=frames[:3])
    with pytest.raises(ValueError, match="frames"):
        projection.project_aligned(variety, y, n, frames=frames[..., :5])


def test_odeco_aligned_idempotent():
    rng = np.random.default_rng(24)
    N = 30
    n = _unit(rng.standard_normal((N, 3)))
    q = od.aligned_coeffs(n, rng.uniform(0, 2 * np.pi, N), rng.standard_normal((N, 2)))
    np.testing.assert_allclose(projection.project_aligned(ODECO, q, n), q, atol=1e-10)


def test_reduced_odeco_projection_quadrics_vanish():
    rng = np.random.default_rng(25)
    t = rng.standard_normal((50, 5))
    s, angles, weights = aligned.project_reduced(ODECO, t)
    P = ODECO.aligned_quadrics
    assert np.abs(quadrics.evaluate_quadrics(P, s)).max() < 1e-10
    # s is the binary quartic with those axes and weights
    n = np.tile([0.0, 0, 1], (50, 1))
    np.testing.assert_allclose(od.Q_Z + s @ od.B_Z.T, od.aligned_coeffs(n, angles, weights), atol=1e-12)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("bad, match", [
    (np.full((2, 9), np.nan), "NaN"),
    (np.array([[np.inf] + [0.0] * 8]), "NaN or infinite"),
    (np.zeros((2, 8)), "shape"),
    (np.zeros((2, 3, 9)), "shape"),
    ("abc", "numeric"),
])
def test_bad_targets_raise_value_error(bad, match):
    with pytest.raises(ValueError, match=match):
        projection.project(OCTAHEDRAL, bad)


def test_bad_arguments_raise_value_error():
    y = np.zeros((2, 9))
    with pytest.raises(ValueError, match="method"):
        projection.project(OCTAHEDRAL, y, method="newton")
    with pytest.raises(ValueError, match="variety"):
        projection.project("tetrahedral", y)
    with pytest.raises(ValueError, match="option"):
        projection.project(OCTAHEDRAL, y, return_certificate=True)  # sdp-only option on the fast path
    with pytest.raises(ValueError, match="shape"):
        projection.project(ODECO, y)  # 9 entries for odeco
    with pytest.raises(ValueError, match="normals"):
        projection.project_aligned(OCTAHEDRAL, y, np.zeros((3, 3)) + 1)
    with pytest.raises(ValueError, match="zero"):
        projection.project_aligned(OCTAHEDRAL, y, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        projection.project_aligned(ODECO, np.zeros((1, 15)), np.array([[np.nan, 0, 1]]))
    with pytest.raises(ValueError, match="aligned method"):
        projection.project_aligned(OCTAHEDRAL, y, np.eye(3)[:2], method="sdp")
    with pytest.raises(ValueError, match="solver"):
        projection.project(OCTAHEDRAL, y, method="sdp", solver="MOSEK-ish")
    with pytest.raises(ValueError, match="shape"):
        projection.certify("octahedral", y, np.zeros((3, 9)))
