"""Ray et al. 2016 baseline (solver_lib.optimize.ray_baseline)."""

from pathlib import Path

import numpy as np
import pytest

from solver_lib.varieties import octahedral
from solver_lib.optimize import ray_baseline
from solver_lib.optimize.problem import FieldProblem
from solver_lib.optimize.initialization import random_initialization
from solver_lib.optimize import result as stop
from solver_lib.mesh.io import load_mesh
from solver_lib.core.rotations import random_rotations

SPHERE = Path(__file__).parent / "data" / "arff" / "sphere_r0.17.mesh"


@pytest.fixture(scope="module")
def problem():
    return FieldProblem(load_mesh(SPHERE), "octahedral")


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_euler_angles_roundtrip():
    R = random_rotations(50, rng=0)
    R = np.concatenate([R, [np.eye(3), _rz(0.3), _rz(0.4) @ _ry(np.pi)]])
    ang = ray_baseline.euler_zyz_from_rotations(R)
    back = np.array([_rz(a) @ _ry(b) @ _rz(c) for a, b, c in ang])
    np.testing.assert_allclose(back, R, atol=1e-9)


def test_parametrization_and_gradient(problem):
    param = ray_baseline.EulerParametrization(problem)
    q = random_initialization(problem, seed=0)
    x = param.angles_from_coeffs(q)
    np.testing.assert_allclose(param.coeffs(x), q, atol=1e-8)

    def f(z):
        qz, cache = param.coeffs(z, with_derivatives=True)
        G = problem.L @ qz
        return problem.energy(qz), param.pullback(G, qz, cache)

    rng = np.random.default_rng(1)
    x = x + rng.normal(0, 0.1, x.shape)
    g = f(x)[1]
    h = 1e-5
    for _ in range(3):
        d = rng.standard_normal(x.shape)
        fd = (f(x + h * d)[0] - f(x - h * d)[0]) / (2 * h)
        assert g @ d == pytest.approx(fd, rel=1e-6)


@pytest.mark.parametrize("laplacian", ["geometric", "graph"])
def test_run_ray_reduces_energy(problem, laplacian):
    calls = []
    result = ray_baseline.run_ray(problem, seed=0, laplacian=laplacian, max_iterations=60,
                                  progress=lambda *a: calls.append(a))
    hist = result.history
    assert hist[-1]["objective"] < hist[0]["objective"]
    if laplacian == "geometric":
        assert result.energy < hist[0]["energy"]
        assert result.energy == pytest.approx(problem.energy(result.coeffs))
    assert problem.alignment_residual(result.coeffs) < 1e-10
    assert len(calls) == len(hist) - 1 and calls[0][0] == "ray"
    R = octahedral.rotations_from_coeffs(result.coeffs)
    np.testing.assert_allclose(octahedral.coeffs_from_rotations(R), result.coeffs, atol=1e-8)


def test_bad_inputs(problem):
    with pytest.raises(ValueError, match="only octahedral"):
        ray_baseline.run_ray(FieldProblem(problem.mesh, "odeco"))
    with pytest.raises(ValueError, match="laplacian"):
        ray_baseline.run_ray(problem, laplacian="cotan")
    with pytest.raises(ValueError, match="max_iterations"):
        ray_baseline.run_ray(problem, max_iterations=-2)


def test_closed_form_axis_rotations_match_the_exponential():
    from solver_lib.varieties import octahedral
    from solver_lib.core import spherical_harmonics as sh
    from solver_lib.optimize.ray_baseline import EulerParametrization

    param = EulerParametrization.__new__(EulerParametrization)
    EulerParametrization.__init__(param, problem=None)
    rng = np.random.default_rng(0)
    v = rng.standard_normal((50, 9))
    t = rng.uniform(-7, 7, 50)
    for axis in (1, 2):
        w = np.zeros((50, 3))
        w[:, axis] = t
        np.testing.assert_allclose(param._exp(axis, t, v), octahedral.expm_generator_action(w, v, sh.generators(4)),
                                   atol=1e-12)


def test_stop_reasons(problem):
    capped = ray_baseline.run_ray(problem, max_iterations=5)
    assert capped.stop_reason == stop.ITERATION_CAP and not capped.converged
    none = ray_baseline.run_ray(problem, max_iterations=0)
    assert none.stop_reason == stop.ITERATION_CAP and none.iterations == 0


def test_lbfgs_messages_map_to_stop_reasons():
    # scipy's own status codes and messages on a quadratic, not copies of them
    import scipy.optimize

    def quadratic(x):
        return float(x @ x + np.sin(x).sum()), 2 * x + np.cos(x)

    cases = [({"maxiter": 1}, stop.ITERATION_CAP), ({"maxfun": 2, "ftol": 0.0, "gtol": 0.0}, stop.EVALUATION_CAP),
             ({"ftol": 1e-12, "gtol": 1e-3}, stop.GRADIENT_TOLERANCE),
             ({"ftol": 1e-3, "gtol": 0.0}, stop.CHANGE_TOLERANCE)]
    for options, reason in cases:
        res = scipy.optimize.minimize(quadratic, np.ones(5), jac=True, method="L-BFGS-B", options=options)
        assert ray_baseline._lbfgs_stop_reason(res.status, str(res.message)) == reason, res.message
