"""Ctrl-C and SIGTERM stop the hex stage of ``python -m solver_lib hexmesh`` within 2 s, in the
middle of the seamless map or of the rounding, and leave no output file."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from solver_lib.mesh.generation import ball_mesh
from tests.child_signals import default_sigint

ROOT = Path(__file__).resolve().parents[1]
#: the bar of issue 19: a stop within this many seconds of the signal
STOP_SECONDS = 2.0


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    """A field .npz on a ball large enough that the map and the rounding take seconds."""
    mesh = ball_mesh(22)
    # a smooth field twisting about z: the map has work to do in every stage
    angle = 0.6 * mesh.vertices[:, 2]
    c, s = np.cos(angle), np.sin(angle)
    rotations = np.zeros((mesh.n_vertices, 3, 3))
    rotations[:, 0, 0], rotations[:, 0, 1], rotations[:, 1, 0], rotations[:, 1, 1] = c, -s, s, c
    rotations[:, 2, 2] = 1.0
    path = tmp_path_factory.mktemp("field") / "ball.npz"
    np.savez(path, vertices=mesh.vertices, tets=mesh.tets, rotations=rotations)
    return path


@pytest.mark.parametrize("stage, signum", [("parametrization", signal.SIGTERM), ("rounding", signal.SIGINT)])
def test_signal_stops_the_hex_stage_quickly_and_writes_nothing(field, tmp_path, stage, signum):
    out = tmp_path / "hexes.vtk"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "solver_lib", "hexmesh", str(field), "--out", str(out)],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
                            preexec_fn=default_sigint)
    try:
        seen = []
        for line in proc.stderr:  # wait until the stage has started
            seen.append(line)
            if line.strip() == f"[hexmesh] {stage}":
                break
        else:
            pytest.fail(f"the command ended before {stage}: {''.join(seen)}")
        time.sleep(0.5)  # inside the stage's solves
        assert proc.poll() is None, "the hex stage finished before the signal: use a larger mesh"
        sent = time.monotonic()
        proc.send_signal(signum)
        proc.wait(timeout=60)
        stopped = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    rest = proc.stderr.read()
    assert proc.returncode == 130, rest
    assert "interrupted" in rest
    assert stopped <= STOP_SECONDS, f"took {stopped:.2f} s to stop after the signal"
    assert not out.exists() and list(tmp_path.iterdir()) == []
