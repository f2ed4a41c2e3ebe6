"""Batch command on Dask: bit-identity with serial ``solve``, failure rows, resume, external scheduler."""

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from solver_lib.commands import cli
from solver_lib.mesh import io as mesh_io, tetmesh
from solver_lib.commands.batch import inputs
from solver_lib.commands.batch import batch_settings, solve_args
from solver_lib.commands.batch.report import ProgressBar

ROOT = Path(__file__).resolve().parent.parent
SPHERE = ROOT / "tests" / "data" / "arff" / "sphere_r0.17.mesh"
# cheap but real solves: random init, 5 MBO steps, singular curves
OPTIONS = ["--method", "mbo", "--max-iterations", "5"]


def _write_tetgen(mesh, stem):
    n, m = mesh.n_vertices, mesh.n_tets
    rows = "".join(f"{i} {x!r} {y!r} {z!r}\n" for i, (x, y, z) in enumerate(mesh.vertices))
    Path(f"{stem}.node").write_text(f"{n} 3 0 0\n{rows}")
    tets = "".join(f"{i} {a} {b} {c} {d}\n" for i, (a, b, c, d) in enumerate(mesh.tets))
    Path(f"{stem}.ele").write_text(f"{m} 4 0\n{tets}")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Six meshes: two ``box.mesh`` in different folders, a slab, a TetGen pair, the bundled
    sphere (over 400 vertices: lambda_1 by ARPACK) and a corrupt Medit file."""
    root = tmp_path_factory.mktemp("dataset")
    for sub in ("a", "b", "c"):
        (root / sub).mkdir()
    mesh_io.save_medit(tetmesh.box_mesh(2), root / "a" / "box.mesh")
    mesh_io.save_medit(tetmesh.box_mesh((3, 2, 2)), root / "b" / "box.mesh")
    mesh_io.save_medit(tetmesh.box_mesh((4, 2, 1), upper=(2.0, 1.0, 0.5)), root / "c" / "slab.mesh")
    _write_tetgen(tetmesh.box_mesh((2, 2, 3)), root / "c" / "tower")
    shutil.copy(SPHERE, root / "sphere_r0.17.mesh")
    (root / "corrupt.mesh").write_text("MeshVersionFormatted 1\nDimension 3\nVertices\n3\n0 0 0 0\n1 0 0 0\n")
    return root


def _valid_meshes(root):
    return [root / "a" / "box.mesh", root / "b" / "box.mesh", root / "c" / "slab.mesh", root / "c" / "tower.node",
            root / "sphere_r0.17.mesh"]


@pytest.fixture(scope="module")
def serial_npz(dataset, tmp_path_factory):
    """npz bytes of ``python -m solver_lib solve`` (one fresh process per mesh), by input path."""
    out = tmp_path_factory.mktemp("serial")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    runs = {}
    for i, path in enumerate(_valid_meshes(dataset)):
        target = out / f"{i}.npz"
        cmd = [sys.executable, "-m", "solver_lib", "solve", str(path), *OPTIONS, "--out", str(target), "--quiet"]
        runs[path.resolve()] = (target, subprocess.Popen(cmd, env=env, cwd=out, stderr=subprocess.PIPE))
    result = {}
    for path, (target, proc) in runs.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err.decode()
        result[path] = target.read_bytes()
    return result


def _report(out_dir):
    with open(out_dir / "report.csv", newline="") as fh:
        csv_rows = list(csv.DictReader(fh))
    with open(out_dir / "report.json") as fh:
        return csv_rows, json.load(fh)


def _check_against_serial(out_dir, serial_npz, csv_rows):
    by_input = {Path(r["input"]): r for r in csv_rows}
    for path, expected in serial_npz.items():
        row = by_input[path]
        assert row["status"] == "ok", row["error"]
        assert (out_dir / f"{row['name']}.npz").read_bytes() == expected, f"{path} differs from serial solve"


def test_local_cluster_batch_matches_serial_and_resumes(dataset, serial_npz, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["batch", str(dataset / "a"), str(dataset / "b" / "*.mesh"), str(dataset / "c"),
            str(dataset / "c" / "tower.ele"), str(dataset / "*.mesh"), "--out-dir", str(out), *OPTIONS]
    assert cli.main([*args, "--workers", "2"]) == 1  # one mesh failed, the batch finished
    err = capsys.readouterr().err
    assert "ETA" in err and "6 meshes: 5 ok, 1 failed" in err

    csv_rows, report = _report(out)
    assert len(csv_rows) == 6 and len(report["meshes"]) == 6  # tower.node/.ele named twice: one mesh
    assert report["counts"] == {"ok": 5, "failed": 1, "cancelled": 0, "skipped": 0}
    names = [r["name"] for r in csv_rows]
    assert len(set(names)) == 6 and sum(n.startswith("box-") for n in names) == 2
    bad = next(r for r in csv_rows if r["input"].endswith("corrupt.mesh"))
    assert bad["status"] == "failed"
    assert bad["error"].startswith(f"{dataset / 'corrupt.mesh'}: ")  # the path of the input, not of a copy
    assert "Tetrahedra" in bad["error"]
    assert not (out / f"{bad['name']}.npz").exists() and (out / f"{bad['name']}.failed.json").exists()
    _check_against_serial(out, serial_npz, csv_rows)

    # rows hold the mesh sizes, stage seconds, curve counts and the worker's peak memory
    sphere = next(r for r in report["meshes"] if r["input"].endswith("sphere_r0.17.mesh"))
    mesh = mesh_io.load_mesh(SPHERE)
    assert (sphere["vertices"], sphere["tets"]) == (mesh.n_vertices, mesh.n_tets)
    assert sphere["curves"] == sphere["valence3_curves"] + sphere["valence5_curves"] + sphere["irregular_curves"]
    assert sphere["curves"] > 0
    stages = sum(v for k, v in sphere.items() if k.startswith("seconds_") and k != "seconds_total")
    assert sphere["seconds_total"] == pytest.approx(stages, abs=1e-3) and sphere["seconds_mbo"] > 0
    assert sphere["peak_rss_mib"] > 20  # the solver process: interpreter, numpy, scipy, the mesh
    with np.load(out / f"{sphere['name']}.npz") as npz:
        assert float(npz["energy"]) == sphere["energy"]
    summary = json.loads((out / f"{sphere['name']}.json").read_text())
    assert summary["batch"]["settings"]["method"] == "mbo" and summary["batch"]["input"] == str(dataset / "sphere_r0.17.mesh")
    assert (out / f"{sphere['name']}.curves.obj").read_text().count("\nl ") == sphere["curves"]

    # a rerun with the same settings computes nothing (no cluster is started) and rewrites no output
    stamps = {p: p.stat().st_mtime_ns for p in out.iterdir() if not p.name.startswith("report.")}
    assert cli.main(args) == 1
    assert "6 up to date from an earlier run" in capsys.readouterr().err
    csv_rows, report = _report(out)
    assert report["counts"] == {"ok": 5, "failed": 1, "cancelled": 0, "skipped": 6}
    assert all(r["skipped"] == "True" for r in csv_rows)
    assert next(r for r in csv_rows if r["name"] == bad["name"])["error"] == bad["error"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


@pytest.fixture(scope="module")
def external_cluster():
    """A cluster started in the test on 127.0.0.1, reached only through its address."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                      dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_batch_on_existing_scheduler_matches_serial_and_force_recomputes(dataset, serial_npz, external_cluster,
                                                                          tmp_path, capsys):
    assert external_cluster.startswith("tcp://127.0.0.1:")
    out = tmp_path / "out"
    meshes = [dataset / "b" / "box.mesh", dataset / "c" / "tower.node", dataset / "sphere_r0.17.mesh"]
    serial = {p: serial_npz[p] for p in meshes}
    args = ["batch", *map(str, meshes), "--out-dir", str(out), *OPTIONS, "--scheduler", external_cluster]
    assert cli.main(args) == 0
    csv_rows, _ = _report(out)
    assert len(csv_rows) == 3
    _check_against_serial(out, serial, csv_rows)

    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*.npz")}
    assert cli.main([*args, "--force"]) == 0
    assert "3 meshes: 3 ok; report" in capsys.readouterr().err
    csv_rows, report = _report(out)
    assert report["counts"]["skipped"] == 0 and report["counts"]["ok"] == 3
    assert len(stamps) == 3 and all(p.stat().st_mtime_ns != t for p, t in stamps.items())
    _check_against_serial(out, serial, csv_rows)


def test_time_limit_turns_a_run_into_a_failed_row(dataset, external_cluster, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["batch", str(SPHERE), str(dataset / "a"), "--out-dir", str(out), "--method", "mbo",
            "--max-iterations", "1000", "--time-limit", "0.001", "--scheduler", external_cluster]
    assert cli.main(args) == 1
    csv_rows, _ = _report(out)
    assert [r["status"] for r in csv_rows] == ["failed", "failed"]
    assert all(r["error"] == "time limit of 0.001 s exceeded" for r in csv_rows)
    # the failure is remembered for these limits; another limit computes the mesh again
    assert cli.main(args) == 1
    assert "2 up to date" in capsys.readouterr().err
    job = inputs.discover([str(SPHERE)])[0]
    record = json.loads(job.outputs(out)["failure"].read_text())["batch"]
    assert record["limits"] == {"time_limit": 0.001, "memory_limit": None}


def test_discover_files_folders_patterns(dataset):
    jobs = inputs.discover([str(dataset / "c"), str(dataset / "**" / "*.node"), str(dataset / "c" / "tower.ele")])
    assert [j.path.name for j in jobs] == ["slab.mesh", "tower.node"]
    assert jobs[1].files == (dataset / "c" / "tower.node", dataset / "c" / "tower.ele")
    every = inputs.discover([str(dataset)])
    assert len(every) == 6 and len({j.name for j in every}) == 6
    # the name depends on the resolved path only: the same file reached another way has the same outputs
    assert inputs.discover([str(dataset / "a" / ".." / "a" / "box.mesh")])[0].name == every[0].name
    for bad, message in [([str(dataset / "missing.mesh")], "not found"),
                         ([str(dataset / "*.stl")], "matches no mesh"),
                         ([str(dataset / "corrupt.txt")], "not found")]:
        with pytest.raises(ValueError, match=message):
            inputs.discover(bad)
    (dataset / "notes.txt").write_text("x")
    try:
        with pytest.raises(ValueError, match="unsupported mesh format"):
            inputs.discover([str(dataset / "notes.txt")])
    finally:
        (dataset / "notes.txt").unlink()


def test_content_change_makes_outputs_stale(dataset, tmp_path):
    job = inputs.discover([str(dataset / "a" / "box.mesh")])[0]
    paths = job.outputs(tmp_path)
    settings = {"method": "mbo", "singularities": True}
    record = {"batch": {"input_sha256": job.sha256(), "settings": settings}}
    paths["summary"].write_text(json.dumps(record))
    paths["npz"].write_bytes(b"")
    assert inputs.earlier_outcome(job, tmp_path, settings, job.sha256(), {}) is None  # curves missing
    paths["curves"].write_text("")
    assert inputs.earlier_outcome(job, tmp_path, settings, job.sha256(), {})[0] == "ok"
    assert inputs.earlier_outcome(job, tmp_path, {**settings, "seed": 1}, job.sha256(), {}) is None
    assert inputs.earlier_outcome(job, tmp_path, settings, "0" * 64, {}) is None


def test_bad_arguments_fail_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["batch", str(tmp_path / "none.mesh"), "--out-dir", str(out)]) == 2
    assert "input not found" in capsys.readouterr().err and not out.exists()
    assert cli.main(["batch", str(SPHERE), "--out-dir", str(out), "--scheduler", "tcp://127.0.0.1:1",
                     "--workers", "2"]) == 2
    assert "--workers and --memory-limit configure the local cluster" in capsys.readouterr().err
    for option, value, message in [("--workers", "0", "--workers must be at least 1"),
                                   ("--time-limit", "-1", "--time-limit must be positive"),
                                   ("--memory-limit", "lots", "--memory-limit must be a positive size")]:
        assert cli.main(["batch", str(SPHERE), "--out-dir", str(out), option, value]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("options", [[], OPTIONS + ["--seed", "3", "--no-singularities"],
                                     ["--variety", "odeco", "--refine-budget", "0", "--tet-size", "0.1",
                                      "--crease-mode", "tangent", "--crease-angle", "30.5"],
                                     ["--max-tets", "12345", "--envelope", "0.002"]])
def test_solve_args_round_trip_every_solve_option(options):
    parser = cli.build_parser()
    batch = parser.parse_args(["batch", "in.mesh", "--out-dir", "out", *options])
    settings = batch_settings(batch)
    solve = parser.parse_args(["solve", "in.mesh", *solve_args(settings)])
    assert batch_settings(solve) == settings
    with pytest.raises(ValueError, match="cannot pass these solve options on: colour"):
        solve_args({**settings, "colour": "red"})


def test_memory_limit_fails_the_mesh_not_the_worker(external_cluster, tmp_path):
    out = tmp_path / "out"
    from solver_lib.commands.batch import run_batch

    settings = batch_settings(cli.build_parser().parse_args(["solve", "x", *OPTIONS]))
    rows = run_batch([str(SPHERE)], out, settings, scheduler=external_cluster, memory_limit=None)
    assert rows[0]["status"] == "ok"
    from solver_lib.commands.batch.task import solve_mesh

    files = {SPHERE.name: SPHERE.read_bytes()}
    result = solve_mesh(files, SPHERE.name, solve_args(settings), memory_limit=20 * 2**20)
    assert result["error"] == "memory limit of 20 MiB exceeded"


def test_progress_bar_estimates_from_computed_meshes():
    import io

    stream = io.StringIO()
    bar = ProgressBar(4, stream, width=8)
    bar.advance({"status": "ok", "skipped": True})
    assert bar.text().endswith("ETA --")  # nothing computed yet: no rate
    bar.start -= 10.0  # one computed mesh in 10 s, two to go: 20 s
    bar.advance({"status": "failed"})
    assert "[####....] 2/4 done, 1 failed" in bar.text() and bar.text().endswith("ETA 0:20")
    assert stream.getvalue().count("\n") == 2
