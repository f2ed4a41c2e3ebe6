"""Blur-and-polish refinement after RTR (solver_lib.optimize.refinement) on the small ball."""

import numpy as np
import pytest

from solver_lib.varieties import octahedral, odeco
from solver_lib import pipeline
from solver_lib.optimize import refinement
from solver_lib.optimize.result import BUDGET_EXHAUSTED, NO_SCALE_IMPROVES
from solver_lib.mesh.tetmesh import box_mesh


@pytest.fixture(scope="module")
def local_minimum(mesh):
    """An mmbo+rtr local minimum on the small ball, without refinement: (coeffs, RTR iterations).

    Seed 5 ends at a poor one (40.62; seeds 0-3 reach 39.86 on this mesh)."""
    r = pipeline.solve(mesh, method="mmbo+rtr", seed=5, singularities=False, refine_budget=0)
    assert "refine" not in r.iterations
    return r.coeffs, r.iterations["rtr"] - 1


@pytest.fixture(scope="module")
def refined(problems, local_minimum):
    q, rtr_iterations = local_minimum
    return refinement.refine(problems["octahedral"], q, first_polish_iterations=rtr_iterations)


def test_refinement_lowers_energy_and_keeps_constraints(problems, local_minimum, refined):
    p = problems["octahedral"]
    q, _ = local_minimum
    e0 = p.energy(q)
    # Measured: three accepted rounds, 40.62 -> 40.54.
    assert refined.energy < e0 * (1 - 1e-3)
    assert np.isclose(p.energy(refined.coeffs), refined.energy, rtol=1e-12)
    # on the variety and aligned: a local minimum of the same constrained problem
    rotations, _ = p.frames(refined.coeffs)
    np.testing.assert_allclose(octahedral.coeffs_from_rotations(rotations), refined.coeffs, atol=1e-9)
    assert p.alignment_residual(refined.coeffs) < 1e-8


def test_refinement_history_and_budget(problems, refined):
    h = refined.history
    best = [e["energy"] for e in h]
    assert all(b <= a for a, b in zip(best, best[1:]))  # best so far never rises
    rounds = h[1:]
    assert len(rounds) == refined.info["rounds"] > refinement.DEFAULT_PATIENCE
    assert any(e["accepted"] for e in rounds)
    for prev, e in zip(h, rounds):
        if e["accepted"]:
            assert e["rtr_converged"] and e["candidate_energy"] == e["energy"] < prev["energy"]
        else:
            assert e["energy"] == prev["energy"]
    assert sum(e["rtr_iterations"] for e in rounds) == refined.info["rtr_iterations"]
    assert refined.info["rtr_iterations"] <= refinement.default_rtr_budget(problems["octahedral"])
    # stopped because DEFAULT_PATIENCE scales failed in a row, not by the budget
    assert refined.converged and not any(e["accepted"] for e in rounds[-refinement.DEFAULT_PATIENCE:])
    assert rounds[-refinement.DEFAULT_PATIENCE - 1]["accepted"] or len(rounds) == refinement.DEFAULT_PATIENCE
    assert refined.stop_reason == NO_SCALE_IMPROVES
    scales = [e["scale"] for e in rounds]
    assert scales == [refinement.DEFAULT_SCALES[i % len(refinement.DEFAULT_SCALES)] for i in range(len(rounds))]
    h2 = problems["octahedral"].mesh.mean_edge_length ** 2
    np.testing.assert_allclose([e["tau"] for e in rounds], np.array(scales) * h2)


def test_patience_only_cuts_the_failing_tail(problems, local_minimum, refined):
    # waiting for every scale to fail (the full search) runs the same rounds first, then only
    # failing ones: the patient search's history is a prefix of it, with the same field
    q, rtr_iterations = local_minimum
    full = refinement.refine(problems["octahedral"], q, first_polish_iterations=rtr_iterations,
                             patience=len(refinement.DEFAULT_SCALES))
    n = len(refined.history)
    assert len(full.history) >= n
    for a, b in zip(refined.history[1:], full.history[1:n]):
        assert (a["scale"], a["accepted"], a["candidate_energy"]) == (b["scale"], b["accepted"], b["candidate_energy"])
    assert not any(e["accepted"] for e in full.history[n:])
    np.testing.assert_array_equal(full.coeffs, refined.coeffs)
    assert refinement.refine(problems["octahedral"], q, rtr_budget=0, patience=99).info["rounds"] == 0


def test_refinement_is_deterministic(problems, local_minimum, refined):
    q, rtr_iterations = local_minimum
    again = refinement.refine(problems["octahedral"], q, first_polish_iterations=rtr_iterations)
    np.testing.assert_allclose(again.coeffs, refined.coeffs, atol=1e-9)


def test_budget_limits_rounds(problems, local_minimum):
    p = problems["octahedral"]
    q, rtr_iterations = local_minimum
    none = refinement.refine(p, q, rtr_budget=0)
    assert none.info["rounds"] == 0 and none.coeffs is not None and len(none.history) == 1
    assert none.stop_reason == BUDGET_EXHAUSTED and not none.converged
    np.testing.assert_array_equal(none.coeffs, q)
    # a budget below the cost estimate of one polish runs no round
    short = refinement.refine(p, q, rtr_budget=rtr_iterations - 1, first_polish_iterations=rtr_iterations)
    assert short.info["rounds"] == 0 and not short.converged and short.stop_reason == BUDGET_EXHAUSTED
    # without an estimate the first round runs, its RTR capped by the budget
    capped = refinement.refine(p, q, rtr_budget=3)
    assert capped.info["rounds"] == 1 and capped.info["rtr_iterations"] <= 3
    assert capped.stop_reason == BUDGET_EXHAUSTED
    assert capped.energy <= p.energy(q)


def test_odeco_refinement_keeps_weights_and_alignment(mesh, problems):
    p = problems["odeco"]
    r = pipeline.solve(mesh, variety="odeco", method="mmbo+rtr", seed=0, singularities=False,
                       refine_budget=0)
    out = refinement.refine(p, r.coeffs, rtr_budget=150)
    assert out.energy <= r.energy
    assert p.alignment_residual(out.coeffs) < 1e-8
    rotations, weights = p.frames(out.coeffs)
    np.testing.assert_allclose(odeco.coeffs_from_frames(rotations, weights), out.coeffs, atol=1e-8)


def test_pipeline_runs_refinement_after_converged_rtr(mesh):
    r = pipeline.solve(mesh, method="mmbo+rtr", seed=0, singularities=False)
    stages = [e["stage"] for e in r.history]
    assert stages[-1] == "refine" and "refine" in r.stage_seconds
    assert list(r.stop_reasons) == ["mmbo", "rtr", "refine"] and r.stop_reasons["refine"] == NO_SCALE_IMPROVES
    assert r.energy == pytest.approx(min(e["energy"] for e in r.history if e["stage"] == "refine"))
    # RTR cut short by max_iterations: no refinement (the user capped the work)
    short = pipeline.solve(mesh, method="mmbo+rtr", seed=0, singularities=False, max_iterations=3)
    assert "refine" not in short.iterations and list(short.stop_reasons) == ["mmbo", "rtr"]
    assert "refine" not in pipeline.solve(mesh, method="mmbo", seed=0, singularities=False,
                                          max_iterations=5).iterations


def test_bad_arguments(mesh, problems, local_minimum):
    p = problems["octahedral"]
    q, _ = local_minimum
    with pytest.raises(ValueError, match="rtr_budget"):
        refinement.refine(p, q, rtr_budget=-1)
    with pytest.raises(ValueError, match="scales"):
        refinement.refine(p, q, scales=())
    with pytest.raises(ValueError, match="scales"):
        refinement.refine(p, q, scales=(1.0, -2.0))
    with pytest.raises(ValueError, match="mbo_steps"):
        refinement.refine(p, q, mbo_steps=0)
    with pytest.raises(ValueError, match="patience"):
        refinement.refine(p, q, patience=0)
    with pytest.raises(ValueError, match="refine_budget"):
        pipeline.solve(mesh, refine_budget=-5)


def test_constant_field_is_a_fixed_point_and_costs_no_rtr():
    # RTR from a critical point could never meet a tolerance relative to its own initial gradient
    mesh = box_mesh((4, 3, 3), (0, 0, 0), (1.0, 0.8, 0.6))
    r = pipeline.solve(mesh, method="mmbo+rtr", seed=3, singularities=False)
    rounds = [e for e in r.history if e["stage"] == "refine"]
    assert len(rounds) == refinement.DEFAULT_PATIENCE
    assert all(e["rtr_iterations"] == 0 and not e["accepted"] for e in rounds)
    assert r.energy < 1e-8
