"""untangle_hexes_slab: a boundary "doublet" (a hex with two boundary quads on one flat face of the
domain, 180 degrees between them) cannot be untangled by vertices that stay on the surface; it
opens when the vertices move together and its common edge stands a little out of the surface, and
every boundary quad stays within the judge's tolerance."""

import numpy as np
import pytest

from solver_lib.hexmesh.quality import hex_volumes, scaled_jacobians, surface_distances
from solver_lib.hexmesh.quality import quad_surface_distances
from solver_lib.hexmesh.untangle import boundary_quad_vertices, untangle_hexes
from solver_lib.hexmesh.untangle_slab import SolveBudget, untangle_hexes_slab

#: the box [0, 2] x [0, 1] x [0, 1] as 12 triangles (outward normals)
_BOX_V = np.array([[x, y, z] for x in (0.0, 2.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
_BOX_T = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def _doublet():
    """Three hexes filling the box, one layer in y; the section in the xz plane is three quads:
    two on the bottom meeting at an interior point (1, 0.5) and one above them whose corner
    (1, 1) lies in the top face between its two top edges (the doublet). Returns the vertices,
    hexes and the index of the doublet hex."""
    section = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [2, 1], [1, 0.5], [1, 1]], dtype=float)
    quads = [[0, 1, 5, 3], [1, 2, 4, 5], [3, 5, 4, 6]]  # counterclockwise in (x, z)
    vertices = np.array([[x, y, z] for y in (0.0, 1.0) for x, z in section])
    k = len(section)
    hexes = np.array([[q[0], q[1], q[2], q[3], q[0] + k, q[1] + k, q[2] + k, q[3] + k] for q in quads])
    if scaled_jacobians(vertices, hexes[:1]).min() < 0:  # the extrusion's handedness
        hexes = hexes[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    return vertices, hexes, 2


def test_the_doublet_is_flat_and_the_others_are_valid():
    vertices, hexes, d = _doublet()
    sj = scaled_jacobians(vertices, hexes).min(axis=1)
    assert sj[d] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.delete(sj, d) > 0.2)


def test_sliding_on_the_surface_cannot_open_it():
    vertices, hexes, d = _doublet()
    fixed = boundary_quad_vertices(hexes, len(vertices))
    project = lambda p: np.clip(p, [0, 0, 0], [2, 1, 1])  # noqa: E731 - onto the box (points inside it stay)
    slid, _, _ = untangle_hexes(vertices, hexes, fixed=fixed, slide=fixed, project=project)
    assert scaled_jacobians(slid, hexes)[d].min() <= 1e-12


@pytest.mark.parametrize("slack", [0.05, 0.02])
def test_the_slab_opens_it_within_the_tolerance(slack):
    vertices, hexes, d = _doublet()
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T),
                                             slacks=(slack,))
    assert (before, after) == (1, 0)
    assert np.all(scaled_jacobians(out, hexes).min(axis=1) > 0)
    quads = hexes[:, [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]]
    on = boundary_quad_vertices(hexes, len(vertices))
    # every vertex of a boundary quad within slack of the box's surface (the doublet's edge above it)
    assert surface_distances(out[on], _BOX_V, _BOX_T).max() <= slack + 1e-9
    top = out[[6, 13], 2]  # the doublet's edge, at (1, y, 1), stands out of the top face
    assert np.all(top > 1.0)
    quads = quads.reshape(-1, 4)
    _, inv, cnt = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    dist = quad_surface_distances(out, quads[cnt[inv.reshape(-1)] == 1], _BOX_V, _BOX_T)
    assert dist.max() <= 0.1
    assert hex_volumes(out, hexes).sum() >= (1 - 0.002) * hex_volumes(vertices, hexes).sum()  # the coverage stays


def test_nothing_to_do_leaves_the_mesh():
    vertices, hexes, d = _doublet()
    vertices[[6, 13], 2] += 0.05  # already open
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T))
    assert (before, after) == (0, 0) and np.array_equal(out, vertices)


def test_bad_slack_is_refused():
    vertices, hexes, _ = _doublet()
    with pytest.raises(ValueError, match="slacks"):
        untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.2,))


def test_a_group_larger_than_max_group_is_left_as_it_is():
    vertices, hexes, d = _doublet()  # all 14 vertices lie within two rings of the doublet: one group
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T),
                                             max_group=13)
    assert (before, after) == (1, 1) and np.array_equal(out, vertices)
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T),
                                             max_group=14)
    assert (before, after) == (1, 0)


def test_a_budget_bounds_the_solves_and_binds_only_when_spent():
    vertices, hexes, d = _doublet()
    free, _, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.05,))
    assert after == 0
    ample = SolveBudget(10**9)
    out, _, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.05,),
                                        budget=ample)
    assert after == 0 and np.array_equal(out, free)  # not binding: the same solves
    assert 0 < ample.spent < ample.limit and not ample.exhausted
    none = SolveBudget(0)
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.05,),
                                             budget=none)
    assert (before, after) == (1, 1) and np.array_equal(out, vertices) and none.spent == 0
    # a shared budget smaller than one untangling's work: the first call spends it (a line
    # search may pass it a little), the next one moves nothing
    small = SolveBudget(ample.spent // 4)
    untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.05,), budget=small)
    assert small.exhausted and small.spent < ample.spent
    spent = small.spent
    out, before, after = untangle_hexes_slab(vertices, hexes, hex_size=1.0, surface=(_BOX_V, _BOX_T), slacks=(0.05,),
                                             budget=small)
    assert after == 1 and np.array_equal(out, vertices) and small.spent == spent


def test_a_budget_counts_evaluations_times_moving_vertices():
    budget = SolveBudget(100)
    assert budget.evaluations(7) == 14
    budget.spend(10, 7)
    assert (budget.spent, budget.evaluations(7), budget.exhausted) == (70, 4, False)
    budget.spend(5, 7)
    assert budget.exhausted and budget.evaluations(7) == 0
