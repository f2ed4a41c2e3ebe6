"""The worker protocol (framefield_addon/worker/protocol.py): messages and requests round-trip,
anything else is refused with a clear error, and the real worker speaks it (no bpy needed)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver_lib import fieldio
from solver_lib.mesh.generation import ball_mesh
from solver_lib.options import HexOptions, SolveOptions

ROOT = Path(__file__).resolve().parents[1]
WORKER = ROOT / "framefield_addon" / "worker" / "worker.py"


def _load_protocol():
    # by path: importing the framefield_addon package would import bpy
    spec = importlib.util.spec_from_file_location("framefield_worker_protocol", WORKER.parent / "protocol.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


protocol = _load_protocol()

MESSAGES = [protocol.Progress("start"), protocol.Progress("rtr", 12, 3.5, None), protocol.Progress("mmbo", 3, 1.25, 0.5),
            protocol.Warning("welded 3 coincident vertices"), protocol.Done(1.5, {"rtr": 0.25}),
            protocol.Error("ValueError", "unknown method 'newton'")]


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.type)
def test_messages_round_trip_with_type_and_version(message):
    line = protocol.encode(message)
    assert "\n" not in line
    data = json.loads(line)
    assert data["type"] == message.type and data["protocol"] == protocol.PROTOCOL_VERSION
    assert protocol.decode(line) == message


def test_every_message_type_is_one_class():
    assert set(protocol.MESSAGES) == {"progress", "warning", "done", "error"}
    assert str(protocol.Error("RuntimeError", "boom")) == "RuntimeError: boom"
    with pytest.raises(protocol.ProtocolError, match="not a protocol message"):
        protocol.encode({"stage": "rtr"})


@pytest.mark.parametrize("line, message", [
    ('{"protocol": 1, "type": "shout", "text": "hi"}', "unknown message type .* known: progress, warning, done, error"),
    ('{"protocol": 1, "type": "progress", "colour": "red"}', "bad progress message"),
    ('{"protocol": 1, "stage": "rtr"}', "unknown message type"),
    ('[1, 2]', "not a protocol message"),
    ("Loading mesh...", "not a JSON line"),
])
def test_other_lines_are_refused(line, message):
    with pytest.raises(protocol.ProtocolError, match=message):
        protocol.decode(line)


@pytest.mark.parametrize("version", [0, 2, None])
def test_another_version_is_a_clear_error(version):
    data = json.loads(protocol.encode(protocol.Progress("rtr", 1)))
    data["protocol"] = version
    if version is None:
        del data["protocol"]
    with pytest.raises(protocol.VersionMismatch,
                       match=f"uses worker protocol version {version}, expected 1 .*reinstall the extension"):
        protocol.decode(json.dumps(data))


def test_requests_round_trip_and_check_version_and_kind(tmp_path):
    requests = [protocol.SolveRequest(solver="/s", input="in.npz", output="f.npz", options=SolveOptions().to_dict()),
                protocol.SolveRequest(solver="/s", input="in.npz", output="f.npz", options={}, tet_mesh="t.npz"),
                protocol.HexRequest(solver="/s", field="f.npz", output="h.npz", options=HexOptions().to_dict())]
    for request in requests:
        protocol.write_request(tmp_path / "r.json", request)
        assert protocol.read_request(tmp_path / "r.json") == request
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["kind"] == "hexmesh" and data["protocol"] == protocol.PROTOCOL_VERSION
    for change, message in (({"protocol": 7}, "uses worker protocol version 7, expected 1"),
                            ({"kind": "render"}, "unknown request kind .*; known: solve, hexmesh"),
                            ({"colour": "red"}, "bad hexmesh request")):
        (tmp_path / "bad.json").write_text(json.dumps({**data, **change}))
        with pytest.raises(protocol.ProtocolError, match=message):
            protocol.read_request(tmp_path / "bad.json")


def _run_worker(request, tmp_path, command=(str(WORKER),)):
    path = tmp_path / "request.json"
    protocol.write_request(path, request)
    proc = subprocess.run([sys.executable, *command, str(path)], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300)
    return proc, [protocol.decode(line) for line in proc.stdout.splitlines()]  # only protocol lines


def test_worker_solves_a_request_and_reports_in_messages(tmp_path):
    ball = ball_mesh(4)
    np.savez(tmp_path / "tets.npz", vertices=ball.vertices, tets=ball.tets)
    options = SolveOptions(method="mmbo", max_iterations=3, singularities=False, seed=2)
    request = protocol.SolveRequest(solver=str(ROOT), input=str(tmp_path / "unused.npz"),
                                    output=str(tmp_path / "field.npz"), options=options.to_dict(),
                                    tet_mesh=str(tmp_path / "tets.npz"))
    proc, messages = _run_worker(request, tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert messages[0] == protocol.Progress("start") and isinstance(messages[-1], protocol.Done)
    stages = {m.stage for m in messages if isinstance(m, protocol.Progress)}
    assert {"operators", "init", "mmbo"} <= stages and "singularities" not in stages
    assert set(messages[-1].stage_seconds) >= {"operators", "mmbo"}
    field = fieldio.load_npz(tmp_path / "field.npz")
    assert int(field["seed"]) == 2 and str(field["method"]) == "mmbo"


@pytest.mark.parametrize("killed", [False, True])
def test_worker_prestarts_tetwild_inside_its_job_folder(tmp_path, killed):
    """On a surface the worker starts fTetWild's child before it imports the solver, with its
    scratch in the job's folder (which the add-on removes even after killing the worker), never
    in the temporary directory; finished or killed, no child and no scratch is left."""
    import os
    import signal
    import time

    job, temp = tmp_path / "job", tmp_path / "tmp"
    job.mkdir(), temp.mkdir()
    ball = ball_mesh(4)
    np.savez(job / "surface.npz", vertices=ball.vertices, triangles=ball.boundary_faces)
    options = SolveOptions(method="mmbo", max_iterations=3, singularities=False, tet_size=0.2)
    request = protocol.SolveRequest(solver=str(ROOT), input=str(job / "surface.npz"), output=str(job / "field.npz"),
                                    options=options.to_dict())
    protocol.write_request(job / "request.json", request)
    proc = subprocess.Popen([sys.executable, str(WORKER), str(job / "request.json")], cwd=job, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env={**os.environ, "TMPDIR": str(temp)})
    try:
        stages = []
        for line in proc.stdout:
            stages.append(getattr(protocol.decode(line), "stage", None))
            if killed and stages[-1] == "tetrahedralize":
                assert [p.name for p in job.iterdir() if p.name.startswith("framefield-tetwild-")]
                proc.kill()
                break
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == (-signal.SIGKILL if killed else 0)
    assert "tetrahedralize" in stages and list(temp.iterdir()) == []
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and subprocess.run(
            ["pgrep", "-f", f"tetwild_process.py {proc.pid} "], capture_output=True).returncode == 0:
        time.sleep(0.1)
    assert subprocess.run(["pgrep", "-f", f"tetwild_process.py {proc.pid} "], capture_output=True).returncode != 0
    if not killed:
        assert sorted(p.name for p in job.iterdir()) == ["field.npz", "request.json", "surface.npz"]


def test_worker_refuses_a_bad_request_with_an_error_message(tmp_path):
    request = protocol.SolveRequest(solver=str(ROOT), input="in.npz", output=str(tmp_path / "field.npz"),
                                    options={**SolveOptions().to_dict(), "method": "newton"})
    proc, messages = _run_worker(request, tmp_path)
    assert proc.returncode == 1 and messages[0] == protocol.Progress("start")
    assert messages[-1] == protocol.Error("ValueError", messages[-1].text)
    assert messages[-1].text.startswith("unknown method 'newton'") and "Traceback" in proc.stderr
    assert not (tmp_path / "field.npz").exists()
    request = protocol.HexRequest(solver=str(tmp_path), field="f.npz", output="h.npz", options={})
    proc, messages = _run_worker(request, tmp_path)
    assert proc.returncode == 1 and messages[-1].kind == "ImportError" and "no solver_lib package" in messages[-1].text


def test_other_output_of_the_worker_goes_to_stderr(tmp_path):
    request = protocol.HexRequest(solver=str(ROOT), field="f.npz", output="h.npz", options={})
    proc, messages = _run_worker(request, tmp_path, command=(str(ROOT / "tests" / "worker_hooks.py"), "chatty"))
    assert proc.returncode == 1 and [m.type for m in messages] == ["progress", "error"]
    assert "failing on purpose" in messages[-1].text
    assert "a library prints to stdout" in proc.stderr and "C code writes to file descriptor 1" in proc.stderr


def test_worker_hex_meshes_a_request(tmp_path):
    ball = ball_mesh(4)
    rotations = np.tile(np.eye(3), (ball.n_vertices, 1, 1))  # a constant field
    np.savez(tmp_path / "field.npz", vertices=ball.vertices, tets=ball.tets, rotations=rotations)
    request = protocol.HexRequest(solver=str(ROOT), field=str(tmp_path / "field.npz"),
                                  output=str(tmp_path / "hexes.npz"), options=HexOptions(hex_size=0.5).to_dict())
    proc, messages = _run_worker(request, tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert isinstance(messages[-1], protocol.Done) and {"frames", "extraction"} <= set(messages[-1].stage_seconds)
    assert [m.stage for m in messages[1:-1]][:2] == ["frames", "cut"]
    hexes = fieldio.load_npz(tmp_path / "hexes.npz")
    assert len(hexes["hexes"]) > 0 and hexes["hexes"].shape[1] == 8
    assert json.loads(str(hexes["report_json"]))["hex_size"] == 0.5
