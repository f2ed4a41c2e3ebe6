"""Hostile but fair inputs to the solver and its CLI: each gets a clear message, a defined exit
code, no output left behind, and an existing output file left intact.

CLI cases run ``cli.main`` in-process (exit code = its return value) unless they need a real
signal; fTetWild runs are kept few and coarse.
"""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import meshio
import numpy as np
import pytest

from solver_lib import fieldio, pipeline
from solver_lib.commands import cli
from solver_lib.core.validation import MeshWarning
from solver_lib.mesh import tetwild_process, io as mesh_io
from solver_lib.mesh.tetrahedralize import enclosed_volume, tetrahedralize
from solver_lib.mesh.weld import tet_mesh
from solver_lib.mesh.tetmesh import TetMesh, box_mesh
from tests.child_signals import default_sigint

ROOT = Path(__file__).resolve().parents[1]
SPHERE = ROOT / "tests" / "data" / "arff" / "sphere_r0.17.mesh"
OLD = b"an earlier result that must survive\n"


@pytest.fixture(scope="module")
def ball():
    return mesh_io.load_mesh(SPHERE)


@pytest.fixture
def box_file(tmp_path):
    path = tmp_path / "box.mesh"
    mesh_io.save_medit(box_mesh((3, 2, 2)), path)
    return path


@pytest.fixture
def existing_out(tmp_path):
    path = tmp_path / "old.npz"
    path.write_bytes(OLD)
    return path


def run_cli(args, capsys):
    code = cli.main([str(a) for a in args])
    return code, capsys.readouterr().err


def assert_only(directory, *names):
    """The directory holds exactly these files (no partial or temporary ones)."""
    assert sorted(p.name for p in Path(directory).iterdir()) == sorted(names)


def _write_surface(path, vertices, triangles):
    meshio.write(path, meshio.Mesh(np.asarray(vertices, float), [("triangle", np.asarray(triangles))]))


# ----------------------------------------------------------------------------------- arguments
@pytest.mark.parametrize("option, value, message", [
    ("--seed", 2 ** 63, "--seed must be an integer in 0..4294967295, got 9223372036854775808"),
    ("--seed", -1, "--seed must be an integer in 0..4294967295"),
    ("--max-tets", 0, "--max-tets must be at least 1, got 0"),
    ("--max-iterations", 0, "--max-iterations must be at least 1, got 0"),
    ("--refine-budget", -1, "--refine-budget must be at least 0, got -1"),
    ("--envelope", 0.7, "--envelope must be less than 0.5 (a fraction of the bounding-box diagonal), got 0.7"),
    ("--tet-size", 0, "--tet-size must be a positive number (a fraction of the bounding-box diagonal), got 0"),
    ("--tet-size", 1, "--tet-size must be less than 1 (a fraction of the bounding-box diagonal), got 1"),
    ("--crease-angle", 200, "--crease-angle must be less than 180 degrees, got 200"),
    ("--crease-angle", "nan", "--crease-angle must be a finite number, got nan"),
])
def test_option_ranges_refused_before_work(tmp_path, capsys, monkeypatch, existing_out, option, value, message):
    monkeypatch.setattr(mesh_io, "read_input", lambda path: pytest.fail("work started"))
    code, err = run_cli(["solve", tmp_path / "x.mesh", option, value, "--out", existing_out], capsys)
    assert code == 2 and err.startswith("error: ") and message in err and "Traceback" not in err
    assert existing_out.read_bytes() == OLD


@pytest.mark.parametrize("make_args, message", [
    (lambda d: ["--out", d], "is a directory; give a file name ending in .npz"),
    (lambda d: ["--out", d / "f.txt"], "the file name must end in .npz"),
    (lambda d: ["--out", d / "missing" / "f.npz"], "does not exist"),
    (lambda d: ["--out", d / "a_file" / "f.npz"], "does not exist"),
    (lambda d: ["--summary", d / "s.txt"], "--summary"),
    (lambda d: ["--summary", d / "missing" / "s.json"], "does not exist"),
    (lambda d: ["--curves-obj", d / "c.txt"], "must end in .obj"),
    (lambda d: ["--streamlines-obj", d], "is a directory"),
    (lambda d: ["--curves-obj", d / "c.obj", "--no-singularities"],
     "--curves-obj needs the singular curves, which --no-singularities skips"),
    (lambda d: ["--streamlines-obj", d / "s.obj", "--no-singularities"], "--streamlines-obj needs the singular curves"),
    (lambda d: ["--curves-obj", d / "c.obj", "--streamlines-obj", d / "c.obj"], "name the same file"),
])
def test_output_paths_checked_before_work(tmp_path, capsys, monkeypatch, box_file, make_args, message):
    (tmp_path / "a_file").write_text("not a directory")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    monkeypatch.setattr(mesh_io, "read_input", lambda path: pytest.fail("work started"))
    args = make_args(out_dir)
    if "--out" not in args:
        args += ["--out", out_dir / "f.npz"]
    code, err = run_cli(["solve", box_file, *args], capsys)
    assert code == 2 and err.startswith("error: ") and message in err, err
    assert_only(out_dir)


def test_outputs_appear_together_or_not_at_all(tmp_path, capsys, box_file, existing_out):
    # A box gets a constant field: no singular curves to seed streamlines from. The failure comes
    # after the solve, and must leave the existing --out untouched and write no summary.
    code, err = run_cli(["solve", box_file, "--method", "mmbo", "--max-iterations", "3", "--out", existing_out,
                         "--summary", tmp_path / "s.json", "--streamlines-obj", tmp_path / "s.obj", "--quiet"], capsys)
    assert code == 2 and "--streamlines-obj needs singular curves" in err
    assert existing_out.read_bytes() == OLD
    assert_only(tmp_path, "box.mesh", "old.npz")
    # The same run without streamlines replaces it with a complete result.
    code, err = run_cli(["solve", box_file, "--method", "mmbo", "--max-iterations", "3", "--out", existing_out,
                         "--summary", tmp_path / "s.json", "--quiet"], capsys)
    assert code == 0, err
    assert set(fieldio.load_npz(existing_out)) >= {"vertices", "tets", "coeffs", "energy", "singular_curve_points"}
    assert_only(tmp_path, "box.mesh", "old.npz", "s.json")


def test_save_npz_is_atomic_and_refuses_other_extensions(tmp_path, monkeypatch, ball):
    result = pipeline.solve(box_mesh(1), method="mmbo", max_iterations=2, singularities=False)
    with pytest.raises(ValueError, match="an .npz file name is needed"):
        fieldio.save_npz(result, tmp_path / "f.txt")
    target = tmp_path / "f.npz"
    target.write_bytes(OLD)

    def interrupted(path, **arrays):
        Path(path).write_bytes(b"PK\x03\x04 truncated")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fieldio.save_npz(result, target)
    assert target.read_bytes() == OLD
    assert_only(tmp_path, "f.npz")


# ----------------------------------------------------------------------------------- input files
def test_nan_in_medit_reported_with_location(tmp_path, capsys, existing_out):
    lines = SPHERE.read_text().splitlines()
    start = lines.index("Vertices") + 2
    lines[start + 11] = "NaN 0.5 0.25 0"
    path = tmp_path / "nan.mesh"
    path.write_text("\n".join(lines) + "\n")
    code, err = run_cli(["solve", path, "--out", existing_out], capsys)
    assert code == 2
    assert err.strip() == f"error: {path}: Vertices section has NaN values in 1 vertex (number 12, 1-based)"
    assert existing_out.read_bytes() == OLD


def test_nan_in_arrays_reported_with_index():
    v = np.array(box_mesh(1).vertices)
    v[5, 1] = np.inf
    with pytest.raises(ValueError, match=r"vertices contains 1 NaN or infinite value\(s\) \(first at index \(5, 1\)\)"):
        TetMesh.from_arrays(v, box_mesh(1).tets)


def test_cracked_mesh_is_welded_with_a_warning(ball, tmp_path):
    # every tet gets its own copies of its vertices: all faces would be boundary faces
    cracked_vertices = ball.vertices[ball.tets].reshape(-1, 3)
    cracked_tets = np.arange(len(cracked_vertices)).reshape(-1, 4)
    with pytest.warns(MeshWarning, match=f"welded {len(cracked_vertices) - ball.n_vertices} coincident vertices"):
        mesh = tet_mesh(cracked_vertices, cracked_tets)
    assert mesh.n_vertices == ball.n_vertices and mesh.n_tets == ball.n_tets
    assert mesh.boundary_vertices.sum() == ball.boundary_vertices.sum()
    # the file path welds too
    path = tmp_path / "cracked.vtu"
    meshio.write(path, meshio.Mesh(cracked_vertices, [("tetra", cracked_tets)]))
    with pytest.warns(MeshWarning, match="welded"):
        assert mesh_io.load_mesh(path).boundary_vertices.sum() == ball.boundary_vertices.sum()


def _sliver_ball(ball, height):
    """The ball plus one sliver glued on a boundary face: its apex ``height`` above the face."""
    face = ball.boundary_faces[0]
    p = ball.vertices[face]
    normal = np.cross(p[1] - p[0], p[2] - p[0])
    apex = p.mean(0) + height * normal / np.linalg.norm(normal)
    vertices = np.vstack([ball.vertices, apex])
    return vertices, np.vstack([ball.tets, [*face, len(ball.vertices)]])


def test_one_sliver_warned_with_count_and_worst_angle(ball):
    vertices, tets = _sliver_ball(ball, 1e-7)
    with pytest.warns(MeshWarning, match=r"1 of 3655 tets are slivers \(smallest dihedral angle below 1 deg, "
                                         r"worst [0-9.e-]+ deg\)"):
        TetMesh.from_arrays(vertices, tets)


def test_lone_sliver_refused_clearly(capsys, tmp_path):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1e-7]])
    with pytest.raises(ValueError, match=r"1 of 1 tets are slivers .*: the operators would be meaningless"):
        TetMesh.from_arrays(vertices, [[0, 1, 2, 3]])
    path = tmp_path / "sliver.mesh"
    path.write_text("MeshVersionFormatted 1\nDimension 3\nVertices\n4\n" + "".join(
        f"{x:.17g} {y:.17g} {z:.17g} 0\n" for x, y, z in vertices) + "Tetrahedra\n1\n1 2 3 4 0\nEnd\n")
    code, err = run_cli(["solve", path, "--out", tmp_path / "f.npz"], capsys)
    assert code == 2 and "operators would be meaningless" in err and "tau" not in err
    assert_only(tmp_path, "sliver.mesh")


def test_small_well_shaped_tets_among_large_ones_accepted():
    # A 10^3 box with a 1e-3 box hanging off one corner: tet volumes 1.7e-10 against 21, far below
    # 1e-12 * diagonal^3, yet every tet is well shaped (the HexMe bracket case).
    big = box_mesh(2, (0, 0, 0), (10, 10, 10))
    small = box_mesh(1, (-1e-3, -1e-3, -1e-3), (0, 0, 0))
    small_tets = small.tets + big.n_vertices
    small_tets[small.tets == 7] = 0  # the small box's corner (0, 0, 0) is the big box's vertex 0
    vertices = np.vstack([big.vertices, small.vertices])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mesh = tet_mesh(vertices, np.vstack([big.tets, small_tets]))
        assert mesh.volumes.min() < 1e-12 * mesh.bbox_diagonal ** 3  # the old rule refused this
        assert mesh.volumes.min() / mesh.volumes.mean() < 1e-8
        r = pipeline.solve(mesh, method="mmbo", max_iterations=5)
    assert np.isfinite(r.energy) and mesh.connected_components[0] == 1


# ----------------------------------------------------------------------------------- scale
@pytest.mark.parametrize("scale", [1e-100, 1e100])
def test_tet_mesh_at_extreme_scales(ball, scale):
    coarse = ball
    reference = pipeline.solve(coarse, method="mmbo", max_iterations=5, singularities=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning (overflow) anywhere
        scaled = TetMesh.from_arrays(coarse.vertices * scale, coarse.tets)
        r = pipeline.solve(scaled, method="mmbo", max_iterations=5)
    assert r.constrained.sum() == reference.constrained.sum()
    np.testing.assert_allclose(r.coeffs, reference.coeffs, atol=1e-6)  # rounding of the scaled coordinates
    assert r.energy / scale == pytest.approx(reference.energy, rel=1e-9)


def test_coordinates_beyond_float_range_refused():
    coarse = box_mesh(1)
    with pytest.raises(ValueError, match=r"mesh coordinates span 1.73e\+200 .*outside \[1e-101, 1e\+102\]"):
        TetMesh.from_arrays(coarse.vertices * 1e200, coarse.tets)


def test_surface_scale_invariance(ball, monkeypatch, tmp_path):
    """A ball surface at scales 1e-6, 1, 1e6 and offset by 1e7 gives the same field up to similarity
    (fTetWild run on raw coordinates crashes on the small ball and loses the offset one's boundary)."""
    monkeypatch.setattr(tetwild_process.tempfile, "tempdir", str(tmp_path))
    surface_v, surface_f = np.array(ball.vertices), np.array(ball.boundary_faces)
    volume = enclosed_volume(surface_v, surface_f)
    cases = [(1.0, 0.0), (1e-6, 0.0), (1e6, 0.0), (1.0, 1e7)]
    seen, made, results = [], [], []
    real = tetwild_process.run_tetwild

    def spy(vertices, triangles, **options):
        seen.append(np.array(vertices))
        made.append(real(vertices, triangles, **options))
        return made[-1]

    monkeypatch.setattr(tetwild_process, "run_tetwild", spy)
    for scale, offset in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = pipeline.solve_surface(surface_v * scale + offset, surface_f, tet_size=0.1,
                                       method="mmbo", max_iterations=10, seed=1)
        results.append(r)
        assert r.constrained.sum() == r.boundary.sum() > 300  # every boundary vertex constrained
        assert len(r.singular.curves) > 0  # a boundary-aligned field in a ball must have some
        mesh_volume = TetMesh.from_arrays(r.vertices, r.tets).total_volume
        assert mesh_volume / scale ** 3 == pytest.approx(volume, rel=0.02)
        np.testing.assert_allclose((r.vertices.min(0) - offset) / scale, surface_v.min(0), atol=0.01)
        np.testing.assert_allclose((r.vertices.max(0) - offset) / scale, surface_v.max(0), atol=0.01)
    assert_only(tmp_path)  # no fTetWild scratch directory left
    # fTetWild saw the same unit-box surface every time ...
    for unit in seen[1:]:
        np.testing.assert_allclose(unit, seen[0], atol=1e-9)
    # ... and made meshes that differ only by its own run-to-run noise
    counts = [len(r.vertices) for r in results]
    assert max(counts) < 1.15 * min(counts)
    energies = [r.energy / scale for r, (scale, _) in zip(results, cases)]
    assert max(energies) < 1.1 * min(energies)

    # With fTetWild's output replayed, the whole path is similarity-invariant to rounding. Ten
    # mMBO steps amplify the rounding of the scaled coordinates, by how much depends on the mesh
    # fTetWild made this run (one of them gave 1.6e-6 on 3 of 4572 coefficients), so 1e-5.
    unit_v, unit_t = made[0]
    monkeypatch.setattr(tetwild_process, "run_tetwild", lambda *a, **k: (unit_v.copy(), unit_t.copy()))
    replayed = [pipeline.solve_surface(surface_v * s + o, surface_f, tet_size=0.1, method="mmbo",
                                       max_iterations=10, seed=1, singularities=False) for s, o in cases]
    base = replayed[0].energy
    for r, (scale, offset) in zip(replayed, cases):
        assert r.energy / scale == pytest.approx(base, rel=1e-6)
        np.testing.assert_allclose(r.coeffs, replayed[0].coeffs, atol=1e-5)


def test_tiny_cube_keeps_its_volume():
    cube = box_mesh(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)  # unoptimized fTetWild makes a few slivers
        mesh = tetrahedralize(cube.vertices * 1e-6, cube.boundary_faces, tet_size=0.2, optimize=False)
    assert mesh.total_volume == pytest.approx(1e-18, rel=1e-3)


# ----------------------------------------------------------------------------------- budget, failures
def test_tet_budget_refused_before_tetwild(tmp_path, capsys, monkeypatch, ball, existing_out):
    path = tmp_path / "ball.stl"
    _write_surface(path, ball.vertices, ball.boundary_faces)
    monkeypatch.setattr(tetwild_process, "run_tetwild", lambda *a, **k: pytest.fail("fTetWild started"))
    code, err = run_cli(["solve", path, "--tet-size", "1e-4", "--out", existing_out], capsys)
    assert code == 2
    assert "error: tet size 0.0001 of the diagonal would make about" in err
    assert "GiB), above the limit of 2,000,000: choose a larger tet size, or raise the limit (--max-tets)" in err
    assert existing_out.read_bytes() == OLD
    code, err = run_cli(["solve", path, "--tet-size", "0.1", "--max-tets", "50", "--out", existing_out], capsys)
    assert code == 2 and "above the limit of 50" in err


def test_tetwild_out_of_memory_reported_with_sizes(tmp_path, capsys, monkeypatch, ball, existing_out):
    path = tmp_path / "ball.stl"
    _write_surface(path, ball.vertices, ball.boundary_faces)

    def bad_alloc(*args, **kwargs):
        raise MemoryError("std::bad_alloc")

    monkeypatch.setattr(tetwild_process, "run_tetwild", bad_alloc)
    code, err = run_cli(["solve", path, "--out", existing_out], capsys)
    assert code == 3
    assert err.strip().splitlines()[-1].startswith(f"error: out of memory: fTetWild ran out of memory tetrahedralizing "
                                  f"{len(ball.boundary_faces):,} triangles at tet size 0.05 (about ")
    assert existing_out.read_bytes() == OLD


def test_solver_out_of_memory_reported_with_sizes(capsys, monkeypatch, box_file, existing_out):
    def bad_alloc(*args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr(pipeline, "solve", bad_alloc)
    code, err = run_cli(["solve", box_file, "--out", existing_out], capsys)
    assert code == 3
    assert err.strip() == ("error: out of memory: allocation failed (solving on 36 vertices, 72 tets); "
                           "use a larger --tet-size")
    assert existing_out.read_bytes() == OLD


def test_tetwild_crash_becomes_a_message(tmp_path, monkeypatch, ball):
    crasher = tmp_path / "crash.sh"
    crasher.write_text("#!/bin/sh\nkill -SEGV $$\n")
    crasher.chmod(0o755)
    monkeypatch.setattr(tetwild_process.sys, "executable", str(crasher))
    monkeypatch.setattr(tetwild_process.tempfile, "tempdir", str(tmp_path))
    with pytest.raises(ValueError, match=r"fTetWild was killed by SIGSEGV without a result on a surface of "
                                         r"\d+ triangles at tet size 0.1; try another tet size, or repair the surface"):
        tetrahedralize(ball.vertices, ball.boundary_faces, tet_size=0.1)
    assert_only(tmp_path, "crash.sh")


def test_prestarted_tetwild_child_is_the_one_that_runs(tmp_path, monkeypatch, ball):
    """tetrahedralize starts fTetWild's child before it simplifies; run_tetwild hands that child
    the job, and nothing is left behind."""
    monkeypatch.setattr(tetwild_process.tempfile, "tempdir", str(tmp_path))
    tetwild_process.prestart()
    child = tetwild_process._prestarted
    tetwild_process.prestart()  # a waiting child is kept
    assert tetwild_process._prestarted is child and child.alive()
    vertices, tets = tetwild_process.run_tetwild(ball.vertices, ball.boundary_faces, edge_length_fac=0.2,
                                                  epsilon=1e-3)
    assert len(tets) > 0 and tets.max() < len(vertices)
    assert tetwild_process._prestarted is None and not child.alive()
    assert_only(tmp_path)


def test_prestarted_tetwild_child_ended_when_tetrahedralize_fails_before_it(tmp_path, monkeypatch, ball):
    from solver_lib.mesh import simplify

    monkeypatch.setattr(tetwild_process.tempfile, "tempdir", str(tmp_path))
    started = []
    real = tetwild_process.TetwildProcess

    def spy(**kwargs):
        started.append(real(**kwargs))
        return started[-1]

    def failing(*args, **kwargs):
        assert started and started[0].alive()  # already loading while we simplify
        raise RuntimeError("simplification failed")

    monkeypatch.setattr(tetwild_process, "TetwildProcess", spy)
    monkeypatch.setattr(simplify, "simplify_surface", failing)
    with pytest.raises(RuntimeError, match="simplification failed"):
        tetrahedralize(ball.vertices, ball.boundary_faces, tet_size=0.1)
    assert len(started) == 1 and not started[0].alive()
    assert tetwild_process._prestarted is None
    assert_only(tmp_path)


def test_unused_prestarted_tetwild_child_ends_with_its_parent(tmp_path):
    # a worker that refuses its surface after prestarting leaves neither a process nor a scratch dir
    code = ("from solver_lib.mesh import tetwild_process as p; p.prestart(); "
            "print(p._prestarted.process.pid, flush=True)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**os.environ, "TMPDIR": str(tmp_path)},
                         capture_output=True, text=True, timeout=60, check=True)
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 10
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    assert_only(tmp_path)


def test_tetwild_error_becomes_a_message(ball):
    with pytest.raises(ValueError, match="fTetWild failed: TypeError"):
        tetwild_process.run_tetwild(ball.vertices, ball.boundary_faces, no_such_option=1)


def _wait_for(proc, text, timeout=60):
    """Read proc's stderr lines until one contains text; return everything read."""
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return seen
    pytest.fail(f"never saw {text!r}: {''.join(seen)}")


def _tetwild_children(parent_pid):
    """Live fTetWild child processes of ``parent_pid`` (their command line names it)."""
    proc = subprocess.run(["pgrep", "-f", f"tetwild_process.py {parent_pid} "], capture_output=True, text=True)
    return proc.stdout.split()


def _wait_for_tetwild(parent_pid, timeout=30):
    deadline = time.monotonic() + timeout
    while not _tetwild_children(parent_pid):
        if time.monotonic() > deadline:
            pytest.fail("fTetWild never started")
        time.sleep(0.1)


@pytest.mark.parametrize("stage, input_kind, how", [
    ("tetrahedralize", "surface", "ctrl-c"),   # SIGINT to the process group, as a terminal sends it
    ("tetrahedralize", "surface", "sigterm"),  # a job killed politely: only the CLI gets it
    ("mmbo", "tets", "ctrl-c"),
])
def test_interrupt_in_every_stage(tmp_path, ball, stage, input_kind, how):
    """Interrupted during fTetWild or the solve: exit 130 with a message, the old output intact,
    no new file, no scratch directory, no fTetWild process left."""
    if input_kind == "surface":
        path = tmp_path / "ball.stl"
        _write_surface(path, ball.vertices, ball.boundary_faces)
        extra = ["--tet-size", "0.015"]  # fTetWild takes many seconds here
    else:
        # 29k vertices: mMBO runs for seconds, so the signal lands inside it on any machine
        from solver_lib.mesh.generation import ball_mesh

        path = tmp_path / "ball.mesh"
        mesh_io.save_medit(ball_mesh(30), path)
        extra = ["--method", "mmbo", "--max-iterations", "100000", "--no-singularities"]
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    out = tmp_path / "f.npz"
    out.write_bytes(OLD)
    proc = subprocess.Popen(
        [sys.executable, "-m", "solver_lib", "solve", str(path), *extra, "--out", str(out)],
        cwd=ROOT, env={**os.environ, "TMPDIR": str(scratch)}, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=default_sigint)
    try:
        _wait_for(proc, f"[{stage}]")
        if stage == "tetrahedralize":
            _wait_for_tetwild(proc.pid)
        time.sleep(0.2)
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert rest.strip().splitlines()[-1] == "error: interrupted (no output written)"
    assert out.read_bytes() == OLD
    assert_only(tmp_path, path.name, "tmp", "f.npz")
    assert_only(scratch)
    assert not _tetwild_children(proc.pid)


def test_killed_parent_takes_tetwild_along(tmp_path, ball):
    """SIGKILL (the add-on killing its worker) cannot be cleaned up after, but fTetWild must not
    run on as an orphan."""
    path = tmp_path / "ball.stl"
    _write_surface(path, ball.vertices, ball.boundary_faces)
    proc = subprocess.Popen(
        [sys.executable, "-m", "solver_lib", "solve", str(path), "--tet-size", "0.015", "--out", str(tmp_path / "f.npz")],
        cwd=ROOT, env={**os.environ, "TMPDIR": str(tmp_path)}, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        _wait_for(proc, "[tetrahedralize]")
        _wait_for_tetwild(proc.pid)
        proc.kill()
        proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _tetwild_children(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _tetwild_children(proc.pid)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not (tmp_path / "f.npz").exists()


# ----------------------------------------------------------------------------------- warnings
def test_warnings_printed_and_listed_in_summary(tmp_path, capsys, ball):
    cracked_vertices = ball.vertices[ball.tets].reshape(-1, 3)
    path = tmp_path / "cracked.vtu"
    meshio.write(path, meshio.Mesh(cracked_vertices, [("tetra", np.arange(len(cracked_vertices)).reshape(-1, 4))]))
    code, err = run_cli(["solve", path, "--method", "mmbo", "--max-iterations", "3", "--no-singularities",
                         "--out", tmp_path / "f.npz", "--summary", tmp_path / "s.json", "--quiet"], capsys)
    assert code == 0, err
    note = f"welded {len(cracked_vertices) - ball.n_vertices} coincident vertices"
    assert err.startswith(f"warning: {note}")
    summary = json.loads((tmp_path / "s.json").read_text())
    assert len(summary["warnings"]) == 1 and summary["warnings"][0].startswith(note)
    assert summary["boundary_vertices"] == ball.boundary_vertices.sum()


def test_open_surface_filled_with_a_warning(tmp_path, capsys):
    # a cube without its top face: fTetWild's winding number fills it (as the add-on does)
    cube = box_mesh(1)
    faces = cube.boundary_faces
    top = np.all(cube.vertices[faces][:, :, 2] == 1.0, axis=1)
    path = tmp_path / "open_box.obj"
    _write_surface(path, cube.vertices, faces[~top])
    code, err = run_cli(["solve", path, "--tet-size", "0.2", "--method", "mmbo", "--max-iterations", "3",
                         "--out", tmp_path / "f.npz", "--quiet"], capsys)
    assert code == 0, err
    assert "warning: surface is open (4 boundary edges): it is filled by fTetWild's winding number" in err
    data = fieldio.load_npz(tmp_path / "f.npz")
    assert TetMesh.from_arrays(data["vertices"], data["tets"]).total_volume == pytest.approx(1.0, rel=0.03)
