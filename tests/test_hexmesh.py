"""Hex meshes from frame fields: per-tet frames and holonomy, cut, seamless map, rounding,
extraction, quality, CLI."""

import numpy as np
import pytest

from solver_lib import fieldio, pipeline
from solver_lib.hexmesh import hex_mesh, tet_frames as tf
from solver_lib.hexmesh import cut as cut_mod
from solver_lib.hexmesh.rim_snap import NEAR_MISS
from solver_lib.hexmesh.parametrization import build_problem
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, HEX_FACES, hex_edge_valences, scaled_jacobians
from solver_lib.hexmesh.untangle import on_surface, untangle_hexes
from solver_lib.core.rotations import exp_so3, rotation_about_z
from solver_lib.analysis.singularities import extract_singularities
from solver_lib.mesh.generation import prism_mesh
from solver_lib.mesh.tetmesh import TetMesh, box_mesh


def scrambled_identity(n, seed=0):
    """The constant axis-aligned field, each vertex with a random cube-group representative."""
    return tf.GROUP[np.random.default_rng(seed).integers(0, 24, n)]


@pytest.fixture(scope="module")
def prism():
    mesh = prism_mesh(9, 8)
    field = pipeline.solve(mesh, method="mmbo+rtr")
    return mesh, field, hex_mesh(mesh, field.rotations, hex_size=0.25)


# ------------------------------------------------------------------------------------ quality

def test_scaled_jacobian_of_cubes_and_invariance():
    cube = HEX_CORNER_OFFSETS.astype(float)
    hexes = np.arange(8)[None]
    assert np.allclose(scaled_jacobians(cube, hexes), 1.0)
    R = exp_so3(np.array([0.3, -0.7, 1.1]))
    moved = 2.5 * cube @ R.T + [1.0, -2.0, 3.0]
    sheared = cube + cube[:, 2:3] * [0.5, 0.0, 0.0]
    assert np.allclose(scaled_jacobians(moved, hexes), 1.0)
    assert np.allclose(scaled_jacobians(cube * [1, 1, -1], hexes), -1.0)  # mirrored: inverted
    sj = scaled_jacobians(sheared, hexes)
    assert np.allclose(sj[0, :4], 1 / np.sqrt(1.25)) and np.allclose(sj[0, 4:], 1 / np.sqrt(1.25))


# ------------------------------------------------------------------------------- frames, holonomy

def test_tet_frames_of_a_constant_field_are_that_field():
    mesh = box_mesh(3)
    R = exp_so3(np.array([0.2, 0.1, -0.4]))
    rot = R @ scrambled_identity(mesh.n_vertices)
    F = tf.tet_frames(mesh.tets, rot)
    g = tf.face_matchings(F, mesh.face_tets)
    # every tet frame equals R up to the cube group, so the face matchings carry no rotation
    M = np.einsum("ji,mjk->mik", R, F)
    assert np.allclose(np.abs(M).max(axis=2), 1.0)
    H = tf.edge_holonomy(tf.edge_stars(mesh), mesh.face_tets, g)
    assert not H.any()


def _axis_field(mesh, sign):
    p = mesh.vertices
    return rotation_about_z(sign * np.arctan2(p[:, 1], p[:, 0]) / 4)


@pytest.mark.parametrize("sign, kind", [(1, "valence3"), (-1, "valence5")])
def test_singular_edges_agree_with_singularities_module(sign, kind):
    mesh = box_mesh((6, 6, 3), lower=(-1, -1, 0), upper=(1, 1, 1))
    rot = _axis_field(mesh, sign)
    structure = extract_singularities(mesh.vertices, mesh.tets, rot)
    assert structure.curve_types == [kind]
    # the singular edges come from the frames stage: no boundary work needed
    r = hex_mesh(mesh, rot, hex_size=0.25, retries=0, untangle=False, fit_boundary=False)
    types = set(r.singular_edge_types.tolist())
    assert types == {kind}
    e = mesh.vertices[r.singular_edges]
    # straightened onto the z axis, from bottom to top, like the singularities module's curve
    assert np.allclose(e[..., :2], 0.0)
    assert np.isclose(np.abs(e[:, 1, 2] - e[:, 0, 2]).sum(), 1.0)
    curve = structure.curves[0]
    assert np.abs(curve[:, :2]).max() < 1.0 / 3.0  # within one grid cell of the same axis


def test_holonomy_is_invariant_under_vertex_representatives():
    # off-centre, so that no two frames of a tet are exactly 45 deg apart (a tie of matchings)
    mesh = box_mesh((6, 6, 2), lower=(-1.1, -0.93, 0), upper=(0.9, 1.07, 1))
    rot = _axis_field(mesh, 1)
    stars = tf.edge_stars(mesh)

    def singular(rotations):
        F = tf.tet_frames(mesh.tets, rotations)
        return tf.edge_holonomy(stars, mesh.face_tets, tf.face_matchings(F, mesh.face_tets)) != 0

    base = singular(rot)
    assert base.any()
    for seed in range(3):
        assert np.array_equal(singular(rot @ scrambled_identity(mesh.n_vertices, seed)), base)


def _frames_and_cut(mesh, rotations):
    """Per-tet frames F, face matchings g, edge stars, edge holonomy H and the combed (unreduced) cut."""
    F = tf.tet_frames(mesh.tets, rotations)
    g = tf.face_matchings(F, mesh.face_tets)
    stars = tf.edge_stars(mesh)
    H = tf.edge_holonomy(stars, mesh.face_tets, g)
    cut = cut_mod.comb(mesh.vertices[mesh.tets].mean(axis=1), mesh.face_tets, g)
    return F, g, stars, H, cut


def test_combing_makes_tree_faces_identity_and_regular_edges_compose_to_identity(prism):
    mesh, field, _ = prism
    F, g, stars, H, cut = _frames_and_cut(mesh, field.rotations)
    assert np.all(cut.matching[cut.tree] == 0)
    assert cut.tree.sum() == mesh.n_tets - 1  # a spanning tree of the connected dual graph
    reduced = cut_mod.reduce_cut(cut, mesh.face_edges, stars.interior & (H == 0))
    assert reduced.cut.sum() < cut.cut.sum()
    inner = mesh.face_tets[:, 1] >= 0
    assert np.all(reduced.matching[inner & ~reduced.cut] == 0)  # glued faces carry no rotation
    # combing conjugates each holonomy: identity stays identity, quarter turns stay quarter turns
    Hc = tf.edge_holonomy(stars, mesh.face_tets, reduced.matching)
    assert np.array_equal(Hc == 0, H == 0)
    assert np.all(Hc[stars.interior & (H == 0)] == 0)


# --------------------------------------------------------------------------- seamless map

def test_continuous_map_has_the_frame_as_gradient_on_a_constant_field():
    mesh = box_mesh(4)
    rot = scrambled_identity(mesh.n_vertices, 1)
    F = tf.tet_frames(mesh.tets, rot)
    g = tf.face_matchings(F, mesh.face_tets)
    cut = cut_mod.comb(mesh.vertices[mesh.tets].mean(axis=1), mesh.face_tets, g)
    stars = tf.edge_stars(mesh)
    cut = cut_mod.reduce_cut(cut, mesh.face_edges, stars.interior)
    assert cut.cut.sum() == 0  # no singularity, simply connected: no transitions
    combed = F @ tf.GROUP[cut.combing]
    h = 0.3
    problem = build_problem(mesh, combed, cut, hex_size=h)
    sol = problem.solve()
    x, residual = sol.x, sol.residual
    assert residual < 1e-9
    assert np.allclose(problem.jacobians(x), np.swapaxes(combed, 1, 2) / h, atol=1e-6)


def _prism_problem(prism):
    """The seamless-map problem of the prism fixture's field (singular axis, cut, boundary)."""
    mesh, field, _ = prism
    F, _, stars, H, cut = _frames_and_cut(mesh, field.rotations)
    cut = cut_mod.reduce_cut(cut, mesh.face_edges, stars.interior & (H == 0))
    return build_problem(mesh, F @ tf.GROUP[cut.combing], cut, hex_size=0.25)


def test_merged_unknowns_give_the_solution_of_the_full_problem(prism):
    import dataclasses

    import scipy.sparse as sp

    problem = _prism_problem(prism)
    B = problem.basis
    assert B.shape[1] < B.shape[0]  # boundary planes and glued equations merge unknowns
    two_term = np.diff(problem.C.indptr) == 2
    assert abs(problem.C[two_term] @ B).max() < 1e-12  # merged rows hold for every y
    full = dataclasses.replace(problem, basis=sp.identity(B.shape[0], format="csr"), _reduced=None)
    forms = problem.forms[:40]
    values = np.rint(forms @ problem.solve().x.reshape(-1))
    a, b = problem.solve(forms, values), full.solve(forms, values)
    assert a.residual < 1e-9 and b.residual < 1e-9
    # the same map up to the translation gauge (which the tiny regularization picks per basis)
    assert np.allclose(problem.jacobians(a.x), problem.jacobians(b.x), atol=1e-7)
    assert np.allclose(problem.translations(a.x), problem.translations(b.x), atol=1e-7)


def test_null_space_probes_tell_fixed_forms_from_free_ones(prism):
    problem = _prism_problem(prism)
    sol = problem.solve(probes=3)
    Z = sol.directions
    assert Z.shape == (problem.basis.shape[0], 3)
    assert abs(problem.C @ Z).max() < 1e-8 * abs(Z).max()
    # a constraint row is fixed (zero on every probe); an unconstrained variable is free
    fixed_row = problem.C[:1].toarray().ravel()
    assert abs(fixed_row @ Z).max() < 1e-8 * abs(Z).max()
    assert np.abs(problem.forms @ Z).max(axis=1).max() > 1e-3


def test_rounding_never_forces_a_form_the_others_fix_to_a_half_integer(prism):
    import dataclasses

    import scipy.sparse as sp

    from solver_lib.hexmesh.parametrization import FORM_KINDS
    from solver_lib.hexmesh.rounding import round_map

    problem = _prism_problem(prism)
    translation = np.flatnonzero(problem.form_kind == FORM_KINDS.index("translation"))
    value = problem.forms @ problem.solve().x.reshape(-1)
    near = translation[np.abs(value[translation] - np.rint(value[translation])) < 0.05]
    odd = np.flatnonzero(np.rint(value[near]) % 2 != np.rint(value[near[0]]) % 2)
    a, b = near[0], near[odd[0]]
    # (L_a + L_b) / 2: once L_a and L_b are rounded (to integers of odd sum) it is fixed to a
    # half-integer; it must be left free, the others still rounded, the constraints still met
    half = 0.5 * (problem.forms[a] + problem.forms[b])
    forms = sp.vstack([problem.forms, half]).tocsr()
    kinds = np.append(problem.form_kind, FORM_KINDS.index("translation"))
    extra = dataclasses.replace(problem, forms=forms, form_kind=kinds, _reduced=None)
    r = round_map(extra)
    assert r.residual < 1e-8
    assert np.allclose(r.targets[r.fixed], np.rint(r.targets[r.fixed]))
    values = forms @ r.x.reshape(-1)
    assert np.abs(values[r.fixed] - r.targets[r.fixed]).max() < 1e-8
    assert r.fixed[:-1].all()  # every original form is rounded
    # the extra form is integral if the others' rounding made the sum even, else left free
    assert r.unrounded == int(not r.fixed[-1])
    if not r.fixed[-1]:
        assert np.isclose(abs(values[-1] - np.rint(values[-1])), 0.5, atol=1e-6)


def _toy_problem(target, forms, kinds):
    """A SeamlessProblem whose energy is |x - target|^2 on one group (3 unknowns), no
    constraints, and the given integer forms (rows over the 3 unknowns)."""
    import scipy.sparse as sp

    from solver_lib.hexmesh.parametrization import SeamlessProblem

    return SeamlessProblem(
        A=sp.identity(3, format="csr"), b=np.asarray(target, float), C=sp.csr_matrix((0, 3)), d=np.zeros(0),
        forms=sp.csr_matrix(np.asarray(forms, float)), form_kind=np.asarray(kinds, np.int8),
        groups=np.zeros((0, 4), np.int64), n_groups=1, grads=np.zeros((0, 4, 3)), cut_faces=np.zeros(0, np.int64),
        cut_groups=np.zeros((0, 2, 3), np.int64), cut_rotation=np.zeros((0, 3, 3)))


def test_rounding_leaves_free_what_the_others_fix_to_a_half_integer_and_rounds_the_rest():
    from solver_lib.hexmesh.parametrization import FORM_KINDS
    from solver_lib.hexmesh.rounding import round_map

    t = FORM_KINDS.index("translation")
    # x0 and x1 round to 1 and 2; then (x0 + x1) / 2 is fixed at 1.5; x2 is free of them
    problem = _toy_problem([0.97, 2.04, 0.3], [[1, 0, 0], [0, 1, 0], [0.5, 0.5, 0], [0, 0, 1]], [t] * 4)
    r = round_map(problem)
    assert r.fixed.tolist() == [True, True, False, True] and r.unrounded == 1
    assert np.allclose(r.x[0], [1.0, 2.0, 0.0], atol=1e-8)
    # x0 -> 1 and x0 / 2 -> 1 (from 1.3 and 0.65) conflict in one batch: the conflict is found,
    # x1 is rounded, then x0 alone, and x0 / 2 (then 0.5) stays free
    problem = _toy_problem([1.3, 0.0, 0.0], [[1, 0, 0], [0.5, 0, 0], [0, 1, 0]], [t] * 3)
    r = round_map(problem)
    assert r.residual < 1e-8
    values = problem.forms @ r.x.reshape(-1)
    assert np.allclose(values[r.fixed], r.targets[r.fixed]) and np.allclose(r.targets, np.rint(r.targets))
    assert r.fixed.tolist() == [True, False, True] and r.unrounded == 1


def test_straightening_keeps_holonomy_consistent_and_lowers_singular_edges(prism):
    from solver_lib.hexmesh.straighten import straighten_singular_edges

    mesh = prism_mesh(6, 6)
    # a vertex field turning about a tilted axis: its singular curve crosses the tets diagonally
    axis_tilt = exp_so3(np.array([0.3, 0.2, 0.0]))
    p = (mesh.vertices - [0.0, 1 / np.sqrt(3), 0.0]) @ axis_tilt.T
    angle = np.arctan2(p[:, 1], p[:, 0]) * 3 / 4
    rot = axis_tilt.T @ rotation_about_z(angle)
    F = tf.tet_frames(mesh.tets, rot)
    g = tf.face_matchings(F, mesh.face_tets)
    stars = tf.edge_stars(mesh)
    H = tf.edge_holonomy(stars, mesh.face_tets, g)
    g2, H2, moves = straighten_singular_edges(mesh, F, stars, g, H, mesh.face_edges)
    assert np.array_equal(H2, tf.edge_holonomy(stars, mesh.face_tets, g2))
    assert moves > 0
    assert np.count_nonzero(H2[stars.interior]) < np.count_nonzero(H[stars.interior])


# ------------------------------------------------------------------------------ hex meshes

@pytest.mark.parametrize("divisions", [8, 5, 11])
def test_unit_cube_gives_512_cubes(divisions):
    mesh = box_mesh(divisions)  # 8: tets aligned with the hex grid; 5, 11: not aligned
    r = hex_mesh(mesh, scrambled_identity(mesh.n_vertices), hex_size=1 / 8)
    assert r.hexes.shape == (512, 8)
    assert r.scaled_jacobian.min() > 0.99
    assert np.allclose(r.vertices * 8, np.rint(r.vertices * 8), atol=1e-8)
    assert len(r.vertices) == 9 ** 3
    assert r.report["extraction"].skipped_cells == {}


def test_unit_cube_with_a_computed_field():
    mesh = box_mesh(6)
    field = pipeline.solve(mesh, method="mmbo+rtr")
    r = hex_mesh(mesh, field.rotations, hex_size=1 / 8)
    assert len(r.hexes) == 512
    assert r.scaled_jacobian.min() > 0.99


def test_prism_hex_mesh_is_valid_with_a_valence3_axis(prism):
    mesh, field, r = prism
    rep = r.report
    assert rep["rounding"].residual < 1e-8 and rep["rounding"].unrounded == 0
    assert rep["rounding"].flipped_tets == 0
    assert rep["extraction"].skipped_cells == {} and rep["extraction"].non_manifold_faces == 0
    assert len(r.hexes) > 100
    assert r.scaled_jacobian.min(axis=1).min() > 0
    edges, valence, interior = hex_edge_valences(r.hexes)
    irregular = interior & (valence != 4)
    assert irregular.any()
    assert np.all(valence[irregular] == 3)
    p = r.vertices[edges[irregular]]
    d = p[:, 1] - p[:, 0]
    assert np.all(np.abs(d[:, 2]) > 0.99 * np.linalg.norm(d, axis=1))  # along the axis
    assert np.allclose(p[..., :2], [0.0, 1 / np.sqrt(3)], atol=0.05)
    assert np.isclose(np.abs(d[:, 2]).sum(), 2.0)  # the whole height
    # the hexes fill the prism
    vol = _hex_volumes(r.vertices, r.hexes)
    assert np.isclose(vol.sum(), mesh.total_volume, rtol=0.02)
    # the near-miss pull never leaves more quads off the surface than it found, and the
    # vertices it moved are among the stage's
    st = rep["straddle"]
    assert st.quads_off_after_pull <= st.quads_off_before_pull
    assert st.pulled_vertices <= st.moved_vertices
    # the rim snap runs only where quads are still off after the pull, and no hex is inverted or
    # the inverted hexes and quads off are a near miss
    if st.quads_off_after_pull == 0:
        assert "rim_snap" not in rep.stages
    if "rim_snap" in rep.stages:
        rs = rep["rim_snap"]
        assert rs.inverted_before == 0 or rs.inverted_before + rs.quads_off_before <= NEAR_MISS * len(r.hexes)


def _hex_volumes(v, hexes):
    """Volume of each hex as 6 tets around its 0-6 diagonal (exact for planar-faced hexes)."""
    p = v[hexes]
    tets = [(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)]
    vol = 0.0
    for a, b, c, d in tets:
        vol = vol + np.einsum("ij,ij->i", np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a]), p[:, d] - p[:, a]) / 6
    return vol


def test_bad_inputs_fail_early():
    mesh = box_mesh(2)
    rot = scrambled_identity(mesh.n_vertices)
    with pytest.raises(ValueError, match="hex_size"):
        hex_mesh(mesh, rot, hex_size=-1.0)
    with pytest.raises(ValueError, match="shape"):
        hex_mesh(mesh, rot[:-1], hex_size=0.5)


# ---------------------------------------------------------------------------------------- CLI

@pytest.mark.parametrize("suffix", [".vtk", ".vtu", ".mesh", ".inp", ".msh"])
def test_cli_hex_mesh_loads_back_with_positive_jacobians(tmp_path, suffix, capsys):
    import meshio

    from solver_lib.commands.cli import main

    mesh = box_mesh(4)
    field = pipeline.solve(mesh, method="mmbo+rtr", max_iterations=50)
    npz = tmp_path / "field.npz"
    fieldio.save_npz(field, npz)
    out = tmp_path / f"hex{suffix}"
    assert main(["hexmesh", str(npz), "--hex-size", "0.25", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "hexes: 64" in printed and "scaled Jacobian" in printed and "skipped cells: none" in printed
    back = meshio.read(out)
    hexes = back.cells_dict["hexahedron"]
    assert hexes.shape == (64, 8)
    assert scaled_jacobians(back.points, hexes).min() > 0.99
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["field.npz", out.name])


def test_cli_rejects_bad_output_before_work(tmp_path, capsys):
    from solver_lib.commands.cli import main

    npz = tmp_path / "missing.npz"
    assert main(["hexmesh", str(npz), "--out", str(tmp_path / "h.obj")]) == 2
    assert "--out" in (err := capsys.readouterr().err) and "must end in .vtk or .vtu or .mesh" in err
    assert main(["hexmesh", str(npz), "--out", str(tmp_path / "h.vtk")]) == 2
    assert "not found" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _write_tet_mesh(path, mesh):
    import meshio

    meshio.Mesh(mesh.vertices, [("tetra", mesh.tets)]).write(path)


def test_solve_hex_out_writes_the_hex_mesh_of_the_solved_field(tmp_path, capsys):
    import json

    import meshio

    from solver_lib.commands.cli import main

    source = tmp_path / "box.mesh"
    _write_tet_mesh(source, box_mesh(4))
    npz, out, summary = tmp_path / "field.npz", tmp_path / "hex.vtk", tmp_path / "summary.json"
    assert main(["solve", str(source), "--out", str(npz), "--max-iterations", "50", "--hex-out", str(out),
                 "--hex-size", "0.25", "--summary", str(summary), "--quiet"]) == 0
    back = meshio.read(out)
    hexes = back.cells_dict["hexahedron"]
    assert hexes.shape == (64, 8)
    assert scaled_jacobians(back.points, hexes).min() > 0.99
    assert json.loads(summary.read_text())["hex_mesh"]["quality"]["hexes"] == 64
    # the same hex mesh as the hexmesh command on the written field
    again = tmp_path / "again.vtk"
    assert main(["hexmesh", str(npz), "--hex-size", "0.25", "--out", str(again), "--quiet"]) == 0
    other = meshio.read(again)
    assert np.array_equal(other.cells_dict["hexahedron"], hexes) and np.allclose(other.points, back.points)


def test_solve_hex_out_rejects_bad_options_before_work(tmp_path, capsys):
    from solver_lib.commands.cli import main

    source = tmp_path / "box.mesh"
    _write_tet_mesh(source, box_mesh(2))
    npz = str(tmp_path / "field.npz")
    cases = [(["--hex-out", str(tmp_path / "h.obj")], "--hex-out"),
             (["--hex-out", str(tmp_path / "missing" / "h.vtk")], "does not exist"),
             (["--hex-size", "0.25"], "--hex-size needs --hex-out"),
             (["--hex-out", str(tmp_path / "h.vtk"), "--hex-size", "-1"], "positive")]
    for extra, message in cases:
        assert main(["solve", str(source), "--out", npz, "--quiet", *extra]) == 2
        assert message in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["box.mesh"]


class _FieldSolved(Exception):
    pass


def test_solve_hex_out_refuses_what_the_mesh_cannot_take_before_the_field(tmp_path, capsys, monkeypatch):
    from solver_lib.commands import cli
    from solver_lib.commands.cli import main
    from solver_lib.hexmesh import budget

    source = tmp_path / "box.mesh"
    _write_tet_mesh(source, box_mesh(2))

    def field(*args, **kwargs):
        raise _FieldSolved

    monkeypatch.setattr(pipeline, "solve", field)
    monkeypatch.setattr(budget, "available_memory_bytes", lambda: 2 ** 30)

    def run(size):
        return main(["solve", str(source), "--out", str(tmp_path / "field.npz"), "--quiet",
                     "--hex-out", str(tmp_path / "h.vtk"), "--hex-size", size])

    for size, message in [("0.001", "too small for a domain of diagonal 1.73"),  # 1 732 along it
                          ("0.01", "would not fit in memory: about 1,000,000 hexes")]:  # 1 GiB available
        assert run(size) == 2 and message in capsys.readouterr().err
    with pytest.raises(_FieldSolved):  # 37k hexes fit in 1 GiB: the request passes, the field is next
        run("0.03")
    # a surface's extent is checked before fTetWild runs
    surface = tmp_path / "box.obj"
    import meshio

    cube = box_mesh(2)
    meshio.Mesh(cube.vertices, [("triangle", cube.boundary_faces)]).write(surface)
    monkeypatch.setattr(cli, "tetrahedralize", field)
    assert main(["solve", str(surface), "--out", str(tmp_path / "field.npz"), "--quiet",
                 "--hex-out", str(tmp_path / "h.vtk"), "--hex-size", "0.001"]) == 2
    assert "too small for a domain of diagonal 1.73" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.mesh", "box.obj"]


def _hex_grid(n):
    """(vertices, hexes) of an n x n x n grid of unit cubes, VTK order."""
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    g = np.stack(np.meshgrid(*[np.arange(n + 1)] * 3, indexing="ij"), axis=-1).reshape(-1, 3).astype(float)
    base = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    corners = base[:, None, :] + HEX_CORNER_OFFSETS[None]
    return g, idx[corners[..., 0], corners[..., 1], corners[..., 2]]


def test_untangle_leaves_a_cube_grid_alone_and_untangles_a_pushed_vertex():
    v, hexes = _hex_grid(4)
    same, moved, _ = untangle_hexes(v, hexes)
    assert moved == 0 and np.array_equal(same, v)
    pushed = v.copy()
    inner = int(np.flatnonzero(np.all(v == 2, axis=1))[0])
    pushed[inner] += [1.4, 1.2, 0.9]  # past the neighbours: several hexes invert
    bad0 = np.count_nonzero(scaled_jacobians(pushed, hexes).min(axis=1) <= 0)
    assert bad0 > 0
    fixed, moved, _ = untangle_hexes(pushed, hexes)
    assert moved >= 1
    assert np.all(scaled_jacobians(fixed, hexes).min(axis=1) > 0)
    on_boundary = np.any((v == 0) | (v == 4), axis=1)
    assert np.array_equal(fixed[on_boundary], pushed[on_boundary])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_untangle_never_adds_inverted_hexes_nor_moves_boundary_vertices(seed):
    v, hexes = _hex_grid(5)
    rng = np.random.default_rng(seed)
    on_boundary = np.any((v == 0) | (v == 5), axis=1)
    noisy = v + np.where(on_boundary[:, None], 0.0, rng.uniform(-0.6, 0.6, v.shape))
    sj0 = scaled_jacobians(noisy, hexes).min(axis=1)
    out, moved, rounds = untangle_hexes(noisy, hexes, max_rounds=30)
    sj1 = scaled_jacobians(out, hexes).min(axis=1)
    assert np.count_nonzero(sj1 <= 0) <= np.count_nonzero(sj0 <= 0)
    assert np.count_nonzero(sj1 <= 0) < np.count_nonzero(sj0 <= 0) or np.count_nonzero(sj0 <= 0) == 0
    assert np.array_equal(out[on_boundary], noisy[on_boundary])
    assert 0 < rounds <= 30 and moved > 0


def test_untangle_moves_the_rim_of_a_hole_only_when_told_it_is_inside_the_domain():
    v, hexes = _hex_grid(4)
    centre = hexes.reshape(4, 4, 4, 8)[1, 1, 1]  # an interior cell is skipped: its rim is a boundary
    hexes = hexes[~np.all(hexes == centre, axis=1)]
    corner = int(np.flatnonzero(np.all(v == 2, axis=1))[0])
    assert corner in centre
    pushed = v.copy()
    pushed[corner] += [1.4, 1.2, 0.9]
    assert np.any(scaled_jacobians(pushed, hexes).min(axis=1) <= 0)
    same, _, _ = untangle_hexes(pushed, hexes)  # default: every boundary-quad vertex stays
    rim = np.unique(centre)
    assert np.array_equal(same[rim], pushed[rim])
    surface = np.any((v == 0) | (v == 4), axis=1)
    assert np.array_equal(on_surface(v, v, _grid_surface(hexes, v), tol=1e-9), surface)
    fixed_out, moved, _ = untangle_hexes(pushed, hexes, fixed=surface)
    assert moved >= 1 and np.all(scaled_jacobians(fixed_out, hexes).min(axis=1) > 0)
    assert np.array_equal(fixed_out[surface], pushed[surface])


def _grid_surface(hexes, v):
    """Triangles of the quads of the grid's outer surface (not of the hole)."""
    quads = hexes[:, HEX_FACES].reshape(-1, 4)
    _, inv, cnt = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    outer = quads[(cnt[inv.reshape(-1)] == 1) & np.all(np.any((v[quads] == 0) | (v[quads] == 4), axis=2), axis=1)]
    return np.concatenate([outer[:, [0, 1, 2]], outer[:, [0, 2, 3]]])


def test_on_surface_tells_surface_points_from_points_just_inside():
    mesh = box_mesh(3)
    tri = mesh.boundary_faces
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(3), size=200)
    on = np.einsum("pk,pki->pi", w, mesh.vertices[tri[rng.integers(0, len(tri), 200)]])
    assert np.all(on_surface(on, mesh.vertices, tri, tol=1e-9))
    inward = on + 1e-4 * np.sign(0.5 - on) * (np.abs(on - 0.5) > 0.5 - 1e-12)  # off each face it lies on
    assert not np.any(on_surface(inward, mesh.vertices, tri, tol=1e-9))
    assert not np.any(on_surface(rng.uniform(0.1, 0.9, (50, 3)), mesh.vertices, tri, tol=1e-9))


def test_hex_mesh_untangling_keeps_the_cells_and_the_surface(prism):
    mesh, field, r = prism
    plain = hex_mesh(mesh, field.rotations, hex_size=0.25, untangle=False)
    assert np.array_equal(plain.hexes, r.hexes)
    assert "untangle" in r.report and "untangle" not in plain.report
    surface = on_surface(plain.vertices, mesh.vertices, mesh.boundary_faces, tol=1e-6 * mesh.bbox_diagonal)
    assert surface.any()
    assert np.array_equal(r.vertices[surface], plain.vertices[surface])
    moved = np.any(r.vertices != plain.vertices, axis=1)
    assert moved.sum() == r.report["untangle"].moved_vertices
    assert np.count_nonzero(r.scaled_jacobian.min(axis=1) <= 0) <= np.count_nonzero(plain.scaled_jacobian.min(axis=1) <= 0)
