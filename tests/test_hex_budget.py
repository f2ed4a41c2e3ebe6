"""The hex stage's budget (solver_lib.hexmesh.budget): estimated hex count and memory, and the
refusal of a run that would not fit, before any work."""

import time

import numpy as np
import pytest

from solver_lib.hexmesh import budget, hex_mesh
from solver_lib.hexmesh.tet_frames import GROUP
from solver_lib.mesh.generation import ball_mesh
from solver_lib.mesh.tetmesh import box_mesh


def test_hex_count_is_the_volume_over_the_hex_volume():
    cube = box_mesh(4)
    b = budget.estimate(cube, 1 / 8)
    assert b.hexes == 512 and b.tets == cube.n_tets and b.hex_size == 0.125
    # the estimate of a ball's count is its volume over h^3; halving h gives 8 times the hexes
    ball = ball_mesh(10)
    h = ball.mean_edge_length
    assert budget.estimate(ball, h / 2).hexes == pytest.approx(8 * budget.estimate(ball, h).hexes, rel=1e-3)
    # memory grows with the tets and the hexes
    assert budget.estimate(ball, h / 2).memory_bytes > budget.estimate(ball, h).memory_bytes > budget.MEMORY_BASE_BYTES
    with pytest.raises(ValueError, match="positive"):
        budget.estimate(ball, 0.0)


def test_estimate_follows_the_hexes_actually_made():
    mesh = box_mesh(4)
    rotations = GROUP[np.random.default_rng(0).integers(0, 24, mesh.n_vertices)]  # the constant frame
    for h in (1 / 4, 1 / 8):
        r = hex_mesh(mesh, rotations, hex_size=h)
        assert len(r.hexes) == budget.estimate(mesh, h).hexes


def test_oversized_runs_are_refused_early_with_the_estimate():
    mesh = ball_mesh(40)  # 69k vertices, 384k tets: work of minutes if it were started
    rotations = np.broadcast_to(np.eye(3), (mesh.n_vertices, 3, 3))
    h = mesh.mean_edge_length
    started = time.perf_counter()
    with pytest.raises(ValueError, match=r"would not fit in memory: about [\d,]+ hexes .* GiB"):
        hex_mesh(mesh, rotations, hex_size=h, max_memory_bytes=2 ** 30)
    with pytest.raises(ValueError, match=r"too large: about [\d,]+ hexes .* above the limit of 1,000 hexes"):
        hex_mesh(mesh, rotations, hex_size=h, max_hexes=1000)
    assert time.perf_counter() - started < 10  # the bar is 5 s each; nothing of the stages ran
    # within the limits the budget passes and says what it expects
    b = budget.check_budget(mesh, h, max_hexes=10 ** 7, max_memory_bytes=64 * 2 ** 30)
    assert b.hexes > 1000 and b.memory_bytes > 2 ** 30
    assert budget.check_budget(mesh, h, max_memory_bytes=0) == b  # 0: no memory limit


def test_available_memory_is_known_here():
    available = budget.available_memory_bytes()
    assert available is None or available > 0
