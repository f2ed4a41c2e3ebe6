"""End-to-end: pipeline.solve, npz/summary output and the CLI on the bundled small sphere."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver_lib import fieldio, pipeline
from solver_lib.commands import cli
from solver_lib.mesh import fem, io as mesh_io
from solver_lib.varieties import octahedral
from solver_lib.mesh.tetmesh import box_mesh
from solver_lib.optimize import result as stop, rtr
from solver_lib.varieties import ODECO

ROOT = Path(__file__).resolve().parents[1]
SPHERE = ROOT / "tests" / "data" / "arff" / "sphere_r0.17.mesh"


@pytest.fixture(scope="module")
def sphere():
    return mesh_io.load_mesh(SPHERE)


@pytest.fixture(scope="module")
def sphere_result(sphere):
    return pipeline.solve(sphere, method="mmbo+rtr", seed=0)


def test_result_is_consistent(sphere, sphere_result):
    r = sphere_result
    n = sphere.n_vertices
    assert r.coeffs.shape == (n, 9) and r.rotations.shape == (n, 3, 3) and r.scales.shape == (n, 3)
    np.testing.assert_allclose(octahedral.coeffs_from_rotations(r.rotations), r.coeffs, atol=1e-9)
    np.testing.assert_allclose(r.scales, 1.0)
    # energy density is per unit volume: integrating it with the lumped vertex volumes gives E
    vertex_volumes = fem.mass_matrix(sphere, lumped=True).diagonal()
    assert np.isclose(np.sum(r.energy_density * vertex_volumes), r.energy, rtol=1e-9)
    # boundary vertices (no creases on a sphere) have an axis along the outward normal
    assert r.constrained.sum() == r.boundary.sum()
    assert np.all(octahedral.is_aligned(r.coeffs[r.constrained], r.normals[r.constrained], tol=1e-8))
    stages = [h["stage"] for h in r.history]
    assert stages[0] == "mmbo" and "rtr" in stages and stages[-1] == "refine"
    assert list(r.stop_reasons) == ["mmbo", "rtr", "refine"]
    assert r.stop_reasons["rtr"] == stop.GRADIENT_TOLERANCE and r.stop_reasons["refine"] == stop.NO_SCALE_IMPROVES
    assert r.stop_reasons["mmbo"] in (stop.CHANGE_TOLERANCE, stop.ITERATION_CAP)
    # RTR ends at a critical point far below the initial gradient
    grads = [h["grad_norm"] for h in r.history if h["stage"] == "rtr"]
    assert grads[-1] <= rtr.GRAD_TOL * grads[0]
    assert r.singular is not None and r.singular.summary()["dangling_ends"] == 0


def test_mmbo_rtr_is_deterministic_and_beats_plain_mbo(sphere, sphere_result):
    again = pipeline.solve(sphere, method="mmbo+rtr", seed=0, singularities=False)
    np.testing.assert_allclose(again.coeffs, sphere_result.coeffs, atol=1e-9)  # BLAS threads may reorder sums
    mbo = pipeline.solve(sphere, method="mbo", seed=0, singularities=False, max_iterations=40)
    assert sphere_result.energy <= mbo.energy + 1e-9


def test_constant_field_on_axis_aligned_box():
    mesh = box_mesh((4, 3, 3), (0, 0, 0), (1.0, 0.8, 0.6))
    r = pipeline.solve(mesh, method="mmbo+rtr", seed=3)
    assert r.energy < 1e-8
    assert r.singular.summary()["singular_faces"] == 0


def test_odeco_solve(sphere):
    r = pipeline.solve(sphere, variety="odeco", method="mmbo+rtr", seed=0, singularities=False)
    assert r.coeffs.shape == (sphere.n_vertices, 15)
    # odeco can only lower the octahedral optimum (octahedral frames are odeco with unit weights)
    octa = pipeline.solve(sphere, method="mmbo+rtr", seed=0, singularities=False)
    assert r.energy <= octa.energy * 1.001
    assert np.all(r.scales[r.constrained].max(axis=1) > 0)


def test_bad_arguments(sphere):
    with pytest.raises(ValueError, match="unknown method"):
        pipeline.solve(sphere, method="newton")
    with pytest.raises(ValueError, match="unknown variety"):
        pipeline.solve(sphere, variety="cubic")
    with pytest.raises(ValueError, match="only the octahedral"):
        pipeline.solve(sphere, variety="odeco", method="ray")
    with pytest.raises(ValueError, match="only the octahedral"):
        pipeline.solve(sphere, variety=ODECO, method="ray+rtr")
    with pytest.raises(TypeError):
        pipeline.solve(sphere, "octahedral")  # options are keyword-only
    with pytest.raises(ValueError, match="max_iterations"):
        pipeline.solve(sphere, max_iterations=0)
    for seed in (-1, 2 ** 63, 1.5, None):
        with pytest.raises(ValueError, match=r"seed must be an integer in 0\.\.4294967295"):
            pipeline.solve(sphere, seed=seed)
    # the tet budget is passed through to tetrahedralize (refused before fTetWild runs)
    with pytest.raises(ValueError, match="above the limit of 10:"):
        pipeline.solve_surface(sphere.vertices, sphere.boundary_faces, tet_size=0.1, max_tets=10)


def test_progress_can_cancel(sphere):
    seen = []

    def progress(stage, iteration, energy, tau):
        seen.append(stage)
        if iteration >= 2:
            raise pipeline.Cancelled()

    with pytest.raises(pipeline.Cancelled):
        pipeline.solve(sphere, progress=progress)
    assert seen[:2] == ["operators", "init"]


def test_stages_reported_and_timed(sphere):
    seen = []
    r = pipeline.solve(sphere, method="mmbo", max_iterations=3,
                       progress=lambda stage, iteration, energy, tau: seen.append((stage, iteration)))
    starts = [stage for stage, iteration in seen if iteration == 0]
    assert starts == ["operators", "init", "mmbo", "singularities"]
    assert set(r.stage_seconds) == {"operators", "init", "mmbo", "singularities"}


def test_npz_and_summary(tmp_path, sphere_result):
    path = tmp_path / "field.npz"
    fieldio.save_npz(sphere_result, path)
    data = fieldio.load_npz(path)
    for key in ("vertices", "tets", "rotations", "scales", "coeffs", "boundary", "energy",
                "singular_curve_points", "singular_curve_offsets", "singular_curve_types"):
        assert key in data
    assert data["tets"].min() == 0
    np.testing.assert_array_equal(data["rotations"], sphere_result.rotations)
    offsets = data["singular_curve_offsets"]
    assert offsets[-1] == len(data["singular_curve_points"]) and len(offsets) == len(data["singular_curve_types"]) + 1
    s = pipeline.summary(sphere_result)
    json.dumps(s)
    assert s["vertices"] == len(sphere_result.vertices) and s["iterations"]["rtr"] >= 1
    assert s["energy_density"]["max"] >= s["energy_density"]["mean"] >= s["energy_density"]["min"]
    assert s["singularities"]["curves"] == len(sphere_result.singular.curves)
    assert "anisotropy" not in s  # octahedral frames have none
    # why each stage stopped: in the summary, its text and the npz (stage order kept)
    assert s["stop_reasons"] == sphere_result.stop_reasons
    assert f"rtr {stop.GRADIENT_TOLERANCE}" in pipeline.format_summary(s)
    assert list(data["stop_reason_stage"]) == list(sphere_result.stop_reasons)
    assert list(data["stop_reason"]) == list(sphere_result.stop_reasons.values())


def test_cli_end_to_end(tmp_path):
    out, summary, curves = tmp_path / "f.npz", tmp_path / "s.json", tmp_path / "c.obj"
    proc = subprocess.run(
        [sys.executable, "-m", "solver_lib", "solve", str(SPHERE), "--method", "mbo+rtr", "--seed", "1",
         "--out", str(out), "--summary", str(summary), "--curves-obj", str(curves),
         "--streamlines-obj", str(tmp_path / "stream.obj")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "[mbo] iteration" in proc.stderr and "[rtr] iteration" in proc.stderr
    assert "[refine] iteration" in proc.stderr
    assert "stopped: mbo " in proc.stderr and f"rtr {stop.GRADIENT_TOLERANCE}" in proc.stderr
    s = json.loads(summary.read_text())
    assert s["iterations"]["refine"] >= 1
    assert s["method"] == "mbo+rtr" and s["seconds"]["load"] >= 0
    assert np.load(out)["coeffs"].shape == (s["vertices"], 9)
    assert curves.read_text().startswith("#")
    stream = (tmp_path / "stream.obj").read_text().splitlines()
    assert sum(line.startswith("l ") for line in stream) > 0


@pytest.mark.parametrize("args, message", [
    (["solve", "missing.mesh"], "error: "),
    (["solve", str(SPHERE), "--max-iterations", "0"], "error: --max-iterations"),
    (["solve", str(SPHERE), "--tet-size", "2"], "error: --tet-size"),
    (["solve", str(SPHERE), "--refine-budget", "-1"], "error: --refine-budget"),
])
def test_cli_errors_are_one_line(args, message, capsys):
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1 and "Traceback" not in err


def test_cli_quiet_and_bad_mesh(tmp_path):
    bad = tmp_path / "bad.mesh"
    bad.write_text("MeshVersionFormatted 1\nDimension 3\nVertices\n1\n0 0 nan 0\nEnd\n")
    proc = subprocess.run([sys.executable, "-m", "solver_lib", "solve", str(bad), "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr


def test_iteration_cap_is_reported_per_stage(sphere):
    r = pipeline.solve(sphere, variety=ODECO, method="mmbo+rtr", max_iterations=1, singularities=False)
    assert r.variety == "odeco"  # the name, as in the npz and the summary
    # both stages capped at one iteration; RTR did not converge, so no refinement
    assert r.stop_reasons == {"mmbo": stop.ITERATION_CAP, "rtr": stop.ITERATION_CAP}
    assert r.iterations == {"mmbo": 2, "rtr": 2}


def test_method_stages_cover_every_method():
    from solver_lib import options

    assert tuple(pipeline.METHOD_STAGES) == options.FIELD_METHODS
    assert all(set(stages) <= set(pipeline.STAGES) for stages in pipeline.METHOD_STAGES.values())
