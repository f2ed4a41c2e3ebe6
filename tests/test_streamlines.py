"""Streamlines of frame axes: point location, known integral curves, invariances, bad input."""

import numpy as np
import pytest

from solver_lib.analysis import streamlines as SL
from solver_lib.core.rotations import cube_group, exp_so3, rotation_about_z
from solver_lib.mesh.tetmesh import box_mesh


def grid_mesh(shape, lo, hi):
    """Box [lo, hi] split into shape cells of 6 Kuhn tets: (vertices, tets) arrays."""
    mesh = box_mesh(shape, lo, hi)
    return np.array(mesh.vertices), np.array(mesh.tets)


BOX = grid_mesh((6, 5, 4), (0.0, 0.0, 0.0), (1.2, 1.0, 0.8))


def test_locator_agrees_with_brute_force():
    V, T = BOX
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.1, 1.3, size=(300, 3))
    tet, bary = SL.TetLocator(V, T).locate(pts)
    P = V[T]
    D = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], 2)
    lam = np.einsum("mij,smj->smi", np.linalg.inv(D), pts[:, None] - P[None, :, 0])
    full = np.concatenate([1 - lam.sum(2, keepdims=True), lam], 2)
    inside_any = (full.min(2) >= -1e-9).any(1)
    np.testing.assert_array_equal(tet >= 0, inside_any)
    ok = tet >= 0
    np.testing.assert_allclose(np.einsum("sk,skj->sj", bary[ok], P[tet[ok]]), pts[ok], atol=1e-12)
    assert np.all(bary[ok] >= -1e-9)


@pytest.mark.parametrize("method", ["euler", "rk2"])
def test_constant_field_gives_straight_lines_to_the_boundary(method):
    V, T = BOX
    R0 = rotation_about_z(np.array([0.3]))[0]
    R = np.repeat(R0[None], len(V), 0)
    seed = np.array([[0.6, 0.5, 0.4]])
    out = SL.frame_streamlines(V, T, R, seed, axes=(2,), method=method, max_steps=1000)
    (line,) = out.polylines
    # axis 2 is z: a vertical segment from the bottom to the top face
    np.testing.assert_allclose(line[:, :2], np.repeat(seed[:, :2], len(line), 0), atol=1e-12)
    assert abs(line[0, 2] - 0.0) < 1e-3 and abs(line[-1, 2] - 0.8) < 1e-3
    assert np.all(np.diff(line[:, 2]) > 0)
    assert out.axis.tolist() == [2] and out.seed_index.tolist() == [0]
    # axis 0 is (cos .3, sin .3, 0): the line is parallel to it
    (line0,) = SL.frame_streamlines(V, T, R, seed, axes=(0,), method=method).polylines
    d = line0 - seed
    np.testing.assert_allclose(np.cross(d, R0[:, 0]), 0.0, atol=1e-12)


def test_circular_field_gives_circles():
    """R = Rz(theta): axis 1 is the tangent of the circles around the z axis."""
    V, T = grid_mesh((16, 16, 2), (-1.0, -1.0, 0.0), (1.0, 1.0, 0.25))
    keep = np.hypot(*V[T].mean(1)[:, :2].T) > 0.3
    T = T[keep]
    R = rotation_about_z(np.arctan2(V[:, 1], V[:, 0]))
    r0 = 0.62
    seed = np.array([[r0, 0.0, 0.12]])
    for interpolation, tol in (("barycentric", 0.01), ("nearest", 0.06)):
        out = SL.frame_streamlines(V, T, R, seed, axes=(1,), both_directions=False,
                                   interpolation=interpolation, step=0.02, max_steps=150)
        (line,) = out.polylines
        assert len(line) == 151  # did not leave the domain
        radius = np.hypot(line[:, 0], line[:, 1])
        assert np.abs(radius - r0).max() < tol, interpolation
        # it turns: 150 steps of 0.02 = 3.0 of arc length, about 0.77 of a full turn
        turned = np.unwrap(np.arctan2(line[:, 1], line[:, 0]))
        assert abs(abs(turned[-1]) - 3.0 / r0) < 0.1
        np.testing.assert_allclose(line[:, 2], 0.12, atol=1e-12)


def test_streamlines_invariant_under_equivalent_frames():
    V, T = BOX
    rng = np.random.default_rng(3)
    R = exp_so3(0.5 * np.sin(3 * V) + 0.2)
    R2 = R @ cube_group()[rng.integers(0, 24, len(V))]
    seeds = rng.uniform([0.2, 0.2, 0.2], [1.0, 0.8, 0.6], size=(5, 3))
    d0 = rng.standard_normal((5, 3))
    for interpolation in ("nearest", "barycentric"):
        l1 = SL.trace_streamlines(V, T, R, seeds, d0, interpolation=interpolation, step=0.03, max_steps=60)
        l2 = SL.trace_streamlines(V, T, R2, seeds, d0, interpolation=interpolation, step=0.03, max_steps=60)
        assert any(len(p) > 10 for p in l1)
        for p, q in zip(l1, l2):
            np.testing.assert_allclose(p, q, atol=1e-12)


def test_lockstep_batch_equals_single_traces():
    V, T = BOX
    rng = np.random.default_rng(4)
    R = exp_so3(0.7 * np.cos(2 * V))
    seeds = rng.uniform([0.1, 0.1, 0.1], [1.1, 0.9, 0.7], size=(6, 3))
    dirs = rng.standard_normal((6, 3))
    batch = SL.trace_streamlines(V, T, R, seeds, dirs, max_steps=40)
    for i in range(6):
        (single,) = SL.trace_streamlines(V, T, R, seeds[i:i + 1], dirs[i:i + 1], max_steps=40)
        np.testing.assert_array_equal(single, batch[i])


def test_both_directions_joins_backward_and_forward():
    V, T = BOX
    R = exp_so3(0.4 * np.sin(2 * V))
    seed = np.array([[0.5, 0.5, 0.4]])
    both = SL.frame_streamlines(V, T, R, seed, axes=(1,), max_steps=30).polylines[0]
    fwd = SL.frame_streamlines(V, T, R, seed, axes=(1,), both_directions=False, max_steps=30).polylines[0]
    np.testing.assert_array_equal(both[-len(fwd):], fwd)
    assert len(both) > len(fwd)
    seg = np.diff(both, axis=0)
    # consecutive steps turn by less than 90 degrees: no reversal at the seed
    assert np.all(np.einsum("ij,ij->i", seg[1:], seg[:-1]) > 0)


def test_seed_helpers():
    curve = np.array([[0.1, 0.5, 0.4], [1.1, 0.5, 0.4]])
    seeds = SL.seeds_near_curves([curve], spacing=0.1, offset=0.05)
    assert len(seeds) == 10
    np.testing.assert_allclose(np.hypot(seeds[:, 1] - 0.5, seeds[:, 2] - 0.4), 0.05)
    np.testing.assert_allclose(np.sort(seeds[:, 0]), 0.15 + 0.1 * np.arange(10))
    V, T = BOX
    region = SL.seeds_in_region(V, T, center=[0.0, 0.0, 0.0], radius=0.5, count=200)
    assert 0 < len(region) < 200  # only the octant inside the box is kept
    assert np.all(np.linalg.norm(region, axis=1) <= 0.5) and np.all(region >= 0)
    with pytest.raises(ValueError, match="spacing"):
        SL.seeds_near_curves([curve])


def test_seeds_outside_are_skipped_and_bad_input_raises():
    V, T = BOX
    R = np.repeat(np.eye(3)[None], len(V), 0)
    out = SL.frame_streamlines(V, T, R, np.array([[5.0, 5, 5], [0.5, 0.5, 0.4]]))
    assert out.seed_index.tolist() == [1, 1, 1] and out.axis.tolist() == [0, 1, 2]
    seeds = np.array([[0.5, 0.5, 0.4]])
    with pytest.raises(ValueError, match="zero"):
        SL.trace_streamlines(V, T, R, seeds, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="same shape"):
        SL.trace_streamlines(V, T, R, seeds, np.ones((2, 3)))
    with pytest.raises(ValueError, match="method"):
        SL.trace_streamlines(V, T, R, seeds, np.ones((1, 3)), method="rk4")
    with pytest.raises(ValueError, match="interpolation"):
        SL.trace_streamlines(V, T, R, seeds, np.ones((1, 3)), interpolation="linear")
    with pytest.raises(ValueError, match="NaN"):
        SL.trace_streamlines(V, T, R, seeds * np.nan, np.ones((1, 3)))
    with pytest.raises(ValueError, match="step"):
        SL.trace_streamlines(V, T, R, seeds, np.ones((1, 3)), step=-1.0)
    with pytest.raises(ValueError, match="axes"):
        SL.frame_streamlines(V, T, R, seeds, axes=(3,))
    with pytest.raises(ValueError, match="rotation"):
        SL.frame_streamlines(V, T, R * 2, seeds)
    with pytest.raises(ValueError, match="out of range"):
        SL.frame_streamlines(V, T + len(V), R, seeds)
    flat = V.copy()
    flat[:, 2] = 0.0
    with pytest.raises(ValueError, match="degenerate"):
        SL.TetLocator(flat, T)


def test_default_step_is_half_the_mean_unique_edge_length():
    mesh = box_mesh((4, 3, 2), (0.0, 0.0, 0.0), (1.0, 0.9, 0.5))
    V, T = np.array(mesh.vertices), np.array(mesh.tets)
    R = np.repeat(np.eye(3)[None], len(V), 0)
    (line,) = SL.trace_streamlines(V, T, R, np.array([[0.05, 0.45, 0.25]]), np.array([[1.0, 0, 0]]))
    steps = np.linalg.norm(np.diff(line, axis=0), axis=1)
    assert line[-1, 0] == pytest.approx(1.0, abs=1e-3)  # ran to the far side of the box
    np.testing.assert_allclose(steps[:-1], 0.5 * mesh.mean_edge_length, rtol=1e-12)
    assert steps[-1] <= 0.5 * mesh.mean_edge_length  # the last step ends on the boundary
