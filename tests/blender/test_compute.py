"""Compute on primitives: glyph instances, rotations, curves, source untouched, rerun."""

import numpy as np
import bpy

from conftest import glyph_instances
from framefield_addon import results
from framefield_addon.compute import compute_field
from framefield_addon.solver_lib.rotations import rotations_from_quaternions


def _mesh_state(obj):
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    mods = [(m.name, m.type, getattr(m, "width", None)) for m in obj.modifiers]
    return co, mods, [tuple(r) for r in obj.matrix_world]


def _nearest(points, queries):
    d = np.linalg.norm(points[None, :, :] - queries[:, None, :], axis=2)
    return d.argmin(axis=1), d.min(axis=1)


def test_cube_glyphs_match_frames(cube, fast_settings):
    bpy.context.view_layer.objects.active = cube
    coll, data = compute_field(bpy.context, cube, fast_settings)
    assert coll.name == "FrameField Cube"
    assert coll.name in bpy.context.scene.collection.children
    n = len(data["vertices"])
    (glyphs,) = results.result_objects("Cube", "glyphs")
    assert len(glyphs.data.vertices) == n

    positions, parts = glyph_instances(glyphs)
    assert len(positions) == n
    index, dist = _nearest(np.asarray(data["vertices"]), positions)
    assert dist.max() < 1e-4
    assert len(set(index.tolist())) == n  # one glyph per frame

    # Instance matrix = R @ diag(scale * glyph size): normalised columns are the frame axes.
    glyph_size = fast_settings.glyph_size * glyphs["framefield_diagonal"]
    R = np.asarray(data["rotations"])[index]
    lengths = np.linalg.norm(parts, axis=1)
    np.testing.assert_allclose(lengths, np.asarray(data["scales"])[index] * glyph_size, rtol=1e-4)
    np.testing.assert_allclose(parts / lengths[:, None, :], R, atol=1e-4)

    # The quaternion attribute (w,x,y,z) round-trips to the solver rotations.
    q = np.empty(n * 4, dtype=np.float32)
    glyphs.data.attributes["frame_rotation"].data.foreach_get("value", q)
    np.testing.assert_allclose(rotations_from_quaternions(q.reshape(-1, 4)), data["rotations"], atol=1e-5)
    for name, kind in (("frame_scale", 'FLOAT_VECTOR'), ("energy_density", 'FLOAT'),
                       ("is_boundary", 'BOOLEAN')):
        assert glyphs.data.attributes[name].data_type == kind
    b = np.empty(n, dtype=bool)
    glyphs.data.attributes["is_boundary"].data.foreach_get("value", b)
    np.testing.assert_array_equal(b, data["boundary"])


def test_density_and_slice_select_exact_subset(cube, fast_settings):
    coll, data = compute_field(bpy.context, cube, fast_settings)
    (glyphs,) = results.result_objects("Cube", "glyphs")
    n = len(data["vertices"])
    ranks = np.empty(n, dtype=np.float32)
    glyphs.data.attributes["frame_rank"].data.foreach_get("value", ranks)

    results.set_glyph_inputs(glyphs, {"Density": 0.3})
    positions, _ = glyph_instances(glyphs)
    assert len(positions) == np.count_nonzero(ranks < np.float32(0.3))
    assert abs(len(positions) - 0.3 * n) <= 0.5 + 1e-9  # = round(0.3 n) up to ties

    # Slice along X, thickness 0.5: exactly the frames inside the slab are shown. The offset
    # is moved until no frame lies within 1e-3 of a slab face (no float32 ties).
    x = np.asarray(data["vertices"])[:, 0]
    offset = float(np.median(x))
    while np.any(np.abs(np.abs(x - offset) - 0.25) < 1e-3):
        offset += 7e-4
    results.set_glyph_inputs(glyphs, {"Density": 1.0, "Slice Axis": 0, "Slice Offset": offset,
                                      "Slice Thickness": 0.5})
    positions, _ = glyph_instances(glyphs)
    expected = np.flatnonzero(np.abs(x - offset) <= 0.25)
    assert 0 < len(positions) < n
    index, dist = _nearest(np.asarray(data["vertices"]), positions)
    assert dist.max() < 1e-4
    np.testing.assert_array_equal(np.sort(index), expected)

    # The panel settings drive the same inputs.
    props = bpy.context.scene.framefield
    props.slice_thickness = 0.0
    props.display_density = 1.0
    assert results.glyph_inputs(glyphs)["Slice Thickness"] == 0.0
    assert len(glyph_instances(glyphs)[0]) == n


def test_source_unchanged_and_rerun_replaces(cube, fast_settings):
    mod = cube.modifiers.new("Bevel", 'BEVEL')
    mod.width = 0.2
    before = _mesh_state(cube)
    compute_field(bpy.context, cube, fast_settings)
    fast_settings.seed = 3
    coll, data = compute_field(bpy.context, cube, fast_settings)
    after = _mesh_state(cube)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1:] == after[1:]
    assert [c.name for c in bpy.data.collections] == ["FrameField Cube"]
    # Exactly the new result exists: glyphs + tets + one curve object per curve type.
    curve_types = set(results.curves_by_type(data))
    roles = sorted(o["framefield_role"] for o in coll.objects)
    assert roles == sorted(["glyphs", "tets"] + ["singular_curves"] * len(curve_types))
    assert len(bpy.data.objects) == 1 + len(roles)
    assert len(bpy.data.meshes) == 1 + 2 and len(bpy.data.curves) == len(curve_types)
    # The bevelled (evaluated) surface was solved: frames reach the bevelled corners only.
    corner = np.array(cube.matrix_world) @ np.array([1.0, 1.0, 1.0, 1.0])
    assert np.linalg.norm(np.asarray(data["vertices"]) - corner[:3], axis=1).min() > 0.05


def test_prism_has_singular_curve_along_axis(prism):
    from framefield_addon.compute import Settings
    # fTetWild is not deterministic (different tets on every run, even single-threaded), so the
    # bounds hold for any tet mesh of this size. Measured at 0.09 (~370 vertices), 24 of the runs
    # with refinement: over 96 runs the median distance to the axis <= 0.082; over 54, the 80th
    # percentile <= 0.111 and the z-extent >= 1.42. The max is not bounded that well (once 0.29,
    # the inradius, where the curve bends into a cap).
    settings = Settings(edge_length_fac=0.09, max_iterations=60)
    coll, data = compute_field(bpy.context, prism, settings)
    curves = results.result_objects("Prism", "singular_curves")
    types = {o["singularity_type"] for o in curves}
    assert "valence3" in types, types
    (c3,) = [o for o in curves if o["singularity_type"] == "valence3"]
    assert c3.type == 'CURVE' and c3.data.bevel_depth > 0
    assert all(s.type == 'POLY' for s in c3.data.splines)
    pts = np.concatenate([[tuple(p.co)[:3] for p in s.points] for s in c3.data.splines])
    # Along the axis (x = y = 0) and spanning most of the prism length 1.5.
    distance_to_axis = np.linalg.norm(pts[:, :2], axis=1)
    assert np.median(distance_to_axis) < 0.12
    assert np.quantile(distance_to_axis, 0.8) < 0.17
    assert np.ptp(pts[:, 2]) > 1.0
    assert c3.active_material is not None


def test_operator_execute_reports_and_builds(cube, fast_settings):
    props = bpy.context.scene.framefield
    props.edge_length_fac = fast_settings.edge_length_fac
    props.max_iterations = fast_settings.max_iterations
    assert bpy.ops.framefield.compute() == {'FINISHED'}
    assert results.find_results("Cube") is not None
    assert bpy.ops.framefield.clear() == {'FINISHED'}
    assert results.find_results("Cube") is None
    assert not [o for o in bpy.data.objects if "framefield_role" in o]
    assert not [m for m in bpy.data.materials if "framefield_asset" in m]
    assert not bpy.data.node_groups


def test_odeco_scales_and_progress_lines(cube, fast_settings):
    fast_settings.variety = "odeco"
    fast_settings.method = "mbo"
    seen = []
    coll, data = compute_field(bpy.context, cube, fast_settings, progress=seen.append)
    stages = [m.get("stage") for m in seen]
    assert stages[0] == "start" and "tetrahedralize" in stages and seen[-1].get("done") is True
    assert all({"stage", "iteration", "energy", "tau"} <= set(m) for m in seen[:-1])
    assert data["coeffs"].shape == (len(data["vertices"]), 15)
    (glyphs,) = results.result_objects("Cube", "glyphs")
    assert glyphs["framefield_variety"] == "odeco"
    n = len(data["vertices"])
    s = np.empty(n * 3, dtype=np.float32)
    glyphs.data.attributes["frame_scale"].data.foreach_get("vector", s)
    np.testing.assert_allclose(s.reshape(-1, 3), data["scales"], rtol=1e-5, atol=1e-6)
    positions, parts = glyph_instances(glyphs)
    index, _ = _nearest(np.asarray(data["vertices"]), positions)
    glyph_size = fast_settings.glyph_size * glyphs["framefield_diagonal"]
    np.testing.assert_allclose(np.linalg.norm(parts, axis=1), np.asarray(data["scales"])[index] * glyph_size,
                               rtol=1e-4, atol=1e-7)


def test_refine_setting_reaches_the_solver(prism):
    from framefield_addon.compute import Settings
    # RTR converges well within the cap on this coarse prism, so refinement runs unless turned off.
    _, refined = compute_field(bpy.context, prism, Settings(edge_length_fac=0.2, max_iterations=200))
    assert "refine" in [str(s) for s in refined["stage_names"]]
    _, plain = compute_field(bpy.context, prism, Settings(edge_length_fac=0.2, max_iterations=200,
                                                          refine=False))
    assert "refine" not in [str(s) for s in plain["stage_names"]]
    assert "rtr" in [str(s) for s in plain["stage_names"]]


def test_rerun_on_the_same_surface_reuses_the_tet_mesh(cube, fast_settings):
    from framefield_addon.compute import format_summary, summary
    _, first = compute_field(bpy.context, cube, fast_settings)
    assert not first["tet_mesh_reused"]
    # Another seed and method on the same surface and tet size: the same tets (fTetWild would
    # give different ones), so the two fields can be compared vertex by vertex.
    fast_settings.seed, fast_settings.method = 4, "rtr"
    _, second = compute_field(bpy.context, cube, fast_settings)
    assert second["tet_mesh_reused"]
    np.testing.assert_array_equal(second["tets"], first["tets"])
    np.testing.assert_array_equal(second["vertices"], first["vertices"])
    assert "tet mesh of the previous result reused" in format_summary(summary(second))
    # A new tet size, or an edited surface, is tetrahedralized afresh.
    fast_settings.edge_length_fac = 0.3
    _, third = compute_field(bpy.context, cube, fast_settings)
    assert not third["tet_mesh_reused"]
    _, fourth = compute_field(bpy.context, cube, fast_settings)
    assert fourth["tet_mesh_reused"]
    cube.data.vertices[0].co.x += 0.1
    cube.data.update()
    _, fifth = compute_field(bpy.context, cube, fast_settings)
    assert not fifth["tet_mesh_reused"]
