"""Planes at the boundary ends of singular curves that run along the surface
(``build_problem(tangential_ends=...)``): the vectorized face selection against a per-face loop,
and the planes kept or freed as asked."""

import numpy as np
import pytest

from solver_lib import pipeline
from solver_lib.hexmesh import mesher
from solver_lib.hexmesh import curve_ends
from solver_lib.hexmesh import parametrization as P
from solver_lib.mesh.generation import ball_mesh


def _random_rotations(rng, k):
    q = rng.standard_normal((k, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def _reference(mesh, frames, faces_idx, rows, free, min_alignment):
    """Per face, per free corner, per singular edge ending there: the rule in plain loops."""
    out = np.zeros(len(faces_idx), dtype=bool)
    normals = dict(zip(mesh.boundary_face_indices.tolist(), mesh.boundary_face_normals))
    for i, fi in enumerate(faces_idx):
        F = frames[mesh.face_tets[fi, 0]]
        align = F.T @ normals[int(fi)]
        a = int(np.argmax(np.abs(align)))
        if abs(align[a]) < min_alignment:
            continue
        good = True
        for v in mesh.faces[fi]:
            if not free[v]:
                continue
            axes = [frames[r[0]][:, r[3]] for r in rows if v in (r[1], r[2])]
            if not axes or any(abs(F[:, a] @ w) >= np.sqrt(0.5) for w in axes):
                good = False
        out[i] = good
    return out


def test_tangential_faces_match_the_loop():
    rng = np.random.default_rng(3)
    mesh = ball_mesh(8)
    frames = _random_rotations(rng, mesh.n_tets)
    bverts = np.flatnonzero(mesh.boundary_vertices)
    # singular rows: edges from boundary vertices, axes at random, so ends are of both kinds
    edges = mesh.edges[np.any(mesh.boundary_vertices[mesh.edges], axis=1)]
    edges = edges[rng.choice(len(edges), 60, replace=False)]
    tets = np.array([np.flatnonzero(np.isin(mesh.tets, e).sum(axis=1) == 2)[0] for e in edges])
    rows = np.column_stack([tets, edges, rng.integers(0, 3, len(edges))])
    free = np.zeros(mesh.n_vertices, dtype=bool)
    free[edges.ravel()[mesh.boundary_vertices[edges.ravel()]]] = True
    free[rng.choice(bverts, 10, replace=False)] = True  # some free vertices with no row
    bf = mesh.boundary_face_indices
    bf = bf[free[mesh.faces[bf]].any(axis=1)]
    for min_alignment in (0.0, 0.9):
        fast = curve_ends.tangential_end_faces(mesh, frames, bf, rows, free, min_alignment)
        slow = _reference(mesh, frames, bf, rows, free, min_alignment)
        np.testing.assert_array_equal(fast, slow)
        assert fast.any() and not fast.all()  # the case is not trivial either way


@pytest.fixture(scope="module")
def ball_run():
    mesh = ball_mesh(10)
    rotations = pipeline.solve(mesh, method="mmbo+rtr").rotations
    run = mesher._Run(mesh, rotations, hex_size=mesh.mean_edge_length, batch_fraction=0.5, straighten=True,
                      align=True, free_singular_ends=True, untangle=True)
    for name in ("frames", "cut"):
        mesher.STAGES[name].run(run)
    ends = run.stars.edges[run.singular].ravel()
    free = np.zeros(run.mesh.n_vertices, dtype=bool)
    free[ends[run.mesh.boundary_vertices[ends]]] = True
    return run, free


def _held_spread(mesh, problem, x, faces_idx, frames):
    """Spread over each face's corners of the coordinate along its normal's nearest axis."""
    tb = mesh.face_tets[faces_idx, 0]
    loc = np.argmax(mesh.tets[tb][:, None, :] == mesh.faces[faces_idx][:, :, None], axis=2)
    uv = x[problem.groups[tb[:, None], loc]]
    n = mesh.boundary_face_normals[np.searchsorted(mesh.boundary_face_indices, faces_idx)]
    a = np.argmax(np.abs(np.einsum("fji,fj->fi", frames[tb], n)), axis=1)
    return np.ptp(uv[np.arange(len(tb)), :, a], axis=1)


def test_planes_kept_or_freed_as_asked(ball_run):
    run, free = ball_run
    mesh, h = run.mesh, run.hex_size
    rows = run.singular_rows
    assert free.any()
    kw = dict(hex_size=h, singular_edges=rows, free_boundary_vertices=free)
    # the ball's curves meet the sphere at right angles: nothing is tangential, all three agree
    bf = mesh.boundary_face_indices
    bf = bf[free[mesh.faces[bf]].any(axis=1)]
    assert not curve_ends.tangential_end_faces(mesh, run.combed, bf, rows, free, 0.9).any()
    base = P.build_problem(mesh, run.combed, run.cut, **kw)
    assert base.tangential_planes is None
    # turn the curves' axes (as if they ran along the surface): now their end faces qualify
    turned = rows.copy()
    turned[:, 3] = (turned[:, 3] + 1) % 3
    tangential = bf[curve_ends.tangential_end_faces(mesh, run.combed, bf, turned, free, 0.9)]
    assert len(tangential)
    kw["singular_edges"] = turned
    freed = P.build_problem(mesh, run.combed, run.cut, tangential_ends="free", **kw)
    kept = P.build_problem(mesh, run.combed, run.cut, tangential_ends="keep", **kw)
    assert kept.C.shape[0] > freed.C.shape[0]
    # the report's fields say what each choice did, also when it was asked for
    assert kept.tangential_planes == {"faces": len(tangential), "kept": True}
    xk, xf = kept.solve().x, freed.solve().x
    assert _held_spread(mesh, kept, xk, tangential, run.combed).max() <= 1e-8
    assert _held_spread(mesh, freed, xf, tangential, run.combed).max() > 1e-3
    auto = P.build_problem(mesh, run.combed, run.cut, tangential_ends="auto", **kw)
    tp = auto.tangential_planes
    assert tp["faces"] == len(tangential)
    flips = [int(np.count_nonzero(np.linalg.det(h * p.jacobians(x)) < -curve_ends.FLIP_DET)) for p, x in
             ((freed, xf), (kept, xk))]
    assert [tp["flipped_freed"], tp["flipped_kept"]] == flips
    chosen = kept if tp["kept"] else freed
    assert tp["kept"] == (flips[1] <= curve_ends.TANGENTIAL_FLIP_SLACK * flips[0] + 2)
    assert auto.C.shape == chosen.C.shape and auto.forms.shape == chosen.forms.shape


def test_bad_option_is_refused(ball_run):
    run, free = ball_run
    with pytest.raises(ValueError, match="tangential_ends"):
        P.build_problem(run.mesh, run.combed, run.cut, hex_size=run.hex_size, free_boundary_vertices=free,
                        tangential_ends="maybe")
