"""Compute on primitives: glyph bars, colours, slice, curves, source untouched, rerun."""

import numpy as np
import bpy

from conftest import bar_axes, glyph_bars, solved_arrays
from framefield_addon.blender import results
from framefield_addon.compute import Settings, compute_field
from framefield_addon.solver_lib.core.rotations import rotations_from_quaternions
from framefield_addon.worker import protocol

ALL_FRAMES = {"Slice": False, "Density": 1.0, "Show Curves": False}


def _mesh_state(obj):
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    mods = [(m.name, m.type, getattr(m, "width", None)) for m in obj.modifiers]
    return co, mods, [tuple(r) for r in obj.matrix_world]


def _nearest(points, queries):
    d = np.linalg.norm(points[None, :, :] - queries[:, None, :], axis=2)
    return d.argmin(axis=1), d.min(axis=1)


def _attribute(mesh, name, width, field="value", dtype=np.float32):
    values = np.empty(len(mesh.vertices) * width, dtype=dtype)
    mesh.attributes[name].data.foreach_get(field, values)
    return values.reshape(-1, width) if width > 1 else values


def test_cube_glyph_bars_match_frames(computed_cube):
    cube = computed_cube
    data = solved_arrays(cube)
    coll = results.find_results(cube)
    assert cube.framefield.results == coll and coll.name in bpy.context.scene.collection.children
    field = results.field_object(cube)
    assert field.parent == cube and field.framefield.source == cube
    n = len(data["vertices"])
    assert len(field.data.vertices) == n
    results.set_display(field, ALL_FRAMES)

    centres, directions, lengths, widths, colors = glyph_bars(field)
    assert len(centres) == 3 * n  # three bars per frame
    index, dist = _nearest(np.asarray(data["vertices"]), centres)
    assert dist.max() < 1e-4
    # Each frame has one bar along each of its axes ...
    R = np.asarray(data["rotations"])[index]
    bar, cosine = bar_axes(directions, R)
    np.testing.assert_allclose(cosine, 1.0, atol=1e-4)
    assert len(set(zip(index.tolist(), bar.tolist()))) == 3 * n
    axis = R[np.arange(len(bar)), :, bar]
    # ... of length Glyph Size * local spacing * scale_k ...
    spacing = _attribute(field.data, "local_spacing", 1)[index]
    size = results.display_settings(field)["Glyph Size"]
    scale = np.asarray(data["scales"])[index, bar]
    np.testing.assert_allclose(lengths, size * spacing * scale, rtol=1e-3)
    assert np.all(widths > 0.1 * lengths)  # thick enough to see
    # ... and its colour is |world direction|, whatever the axis order of the frame.
    np.testing.assert_allclose(colors[:, :3], np.abs(axis), atol=1e-3)

    # The quaternion attribute (w,x,y,z) round-trips to the solver rotations.
    q = _attribute(field.data, "frame_rotation", 4)
    np.testing.assert_allclose(rotations_from_quaternions(q), data["rotations"], atol=1e-5)
    b = _attribute(field.data, "is_boundary", 1, dtype=bool)
    np.testing.assert_array_equal(b, data["boundary"])
    np.testing.assert_allclose(_attribute(field.data, "energy_density", 1), data["energy_density"], rtol=1e-5)


def test_default_view_is_a_centred_slab_and_slice_selects_exact_subset(computed_cube):
    data = solved_arrays(computed_cube)
    field = results.field_object(computed_cube)
    settings = results.display_settings(field)
    assert settings["Slice"] and settings["Slice Axis"] == "Z" and settings["Slice Position"] == 0.5
    V = np.asarray(data["vertices"])
    edge = settings["Tet Edge"]

    def shown(axis, position, thickness):
        results.set_display(field, {"Slice": True, "Slice Axis": axis, "Slice Position": position,
                                    "Slice Thickness": thickness, "Density": 1.0, "Show Curves": False})
        centres = glyph_bars(field)[0]
        index, dist = _nearest(V, centres)
        assert dist.max() < 1e-4
        return np.unique(index)

    k = "XYZ".index("X")
    lo, hi = V[:, k].min(), V[:, k].max()
    position = 0.37
    plane = lo + position * (hi - lo)
    thickness = 1.3
    while np.any(np.abs(np.abs(V[:, k] - plane) - 0.5 * thickness * edge) < 1e-3 * edge):
        thickness += 0.01  # no float32 ties at the slab faces
    expected = np.flatnonzero(np.abs(V[:, k] - plane) <= 0.5 * thickness * edge)
    assert 0 < len(expected) < len(V)
    np.testing.assert_array_equal(shown("X", position, thickness), expected)

    # Density keeps the fixed random subset with rank < Density.
    ranks = _attribute(field.data, "frame_rank", 1)
    results.set_display(field, {"Slice": False, "Density": 0.3})
    index, _ = _nearest(V, glyph_bars(field)[0])
    np.testing.assert_array_equal(np.unique(index), np.flatnonzero(ranks < np.float32(0.3)))


def test_display_settings_belong_to_each_result(computed_cube):
    a, b = computed_cube, bpy.data.objects["Cube.001"]
    fa, fb = results.field_object(a), results.field_object(b)
    before = results.display_settings(fb)
    results.set_display(fa, {"Slice Axis": "X", "Slice Position": 0.2, "Glyph Size": 0.5})
    assert results.display_settings(fb) == before
    assert results.display_settings(fa)["Slice Axis"] == "X"


def test_results_follow_the_source_when_moved(computed_cube):
    cube = computed_cube
    field = results.field_object(cube)
    results.set_display(field, ALL_FRAMES)
    before = glyph_bars(field)[0]
    objects = results.result_objects(cube)
    assert objects and all(o.parent == cube for o in objects)
    old = np.array(cube.matrix_world)
    cube.location.x += 2.5
    cube.rotation_euler.z += 0.4
    bpy.context.view_layer.update()
    after = glyph_bars(field)[0]
    # Every bar centre moved with the source: after = M_new M_old^-1 before.
    delta = np.array(cube.matrix_world) @ np.linalg.inv(old)
    expected = before @ delta[:3, :3].T + delta[:3, 3]
    np.testing.assert_allclose(after, expected, atol=1e-4)


def test_results_survive_a_rename(computed_cube):
    cube = computed_cube
    coll = results.find_results(cube)
    cube.name = "Renamed"
    coll.name = "Someone renamed this too"
    assert results.find_results(cube) == coll
    bpy.context.view_layer.objects.active = results.field_object(cube)  # a result selects its source
    assert bpy.ops.framefield.clear() == {'FINISHED'}
    assert results.find_results(cube) is None and "Someone renamed this too" not in bpy.data.collections
    assert results.find_results(bpy.data.objects["Cube.001"]) is not None  # the other result stays


def test_operator_builds_and_a_user_collection_is_left_alone(cube, fast_settings):
    user = bpy.data.collections.new("FrameField Cube")  # a user's collection with "our" name
    bpy.context.scene.collection.children.link(user)
    props = bpy.context.scene.framefield
    props.tet_size = fast_settings.tet_size
    props.max_iterations = fast_settings.max_iterations
    assert bpy.ops.framefield.compute() == {'FINISHED'}
    coll = results.find_results(cube)
    assert coll is not None and coll != user and len(user.objects) == 0
    field = results.field_object(cube)
    assert "tetrahedralize" in field["framefield_report"] and "build" in field["framefield_report"]
    assert bpy.ops.framefield.clear() == {'FINISHED'}
    assert results.find_results(cube) is None
    assert not [o for o in bpy.data.objects if "framefield_role" in o]
    assert not [m for m in bpy.data.materials if "framefield_asset" in m]
    assert not bpy.data.node_groups
    assert list(bpy.data.collections) == [user] and user.name == "FrameField Cube"


def test_source_unchanged_rerun_replaces_and_reuses_the_tet_mesh(cube, fast_settings):
    from framefield_addon.compute import format_summary, summary
    mod = cube.modifiers.new("Bevel", 'BEVEL')
    mod.width = 0.2
    before = _mesh_state(cube)
    _, first = compute_field(bpy.context, cube, fast_settings)
    assert not first["tet_mesh_reused"]
    fast_settings.seed = 3
    coll, data = compute_field(bpy.context, cube, fast_settings)
    after = _mesh_state(cube)
    np.testing.assert_array_equal(before[0], after[0])
    assert before[1:] == after[1:]
    assert len(bpy.data.collections) == 1
    roles = sorted(o["framefield_role"] for o in coll.objects)
    assert roles == sorted(["field", "tets"] + ["singular_curves"] * 3)
    assert len(bpy.data.objects) == 1 + len(roles)
    assert len(bpy.data.meshes) == 1 + 2 and len(bpy.data.curves) == 3
    # The bevelled (evaluated) surface was solved: frames reach the bevelled corners only.
    corner = np.array(cube.matrix_world) @ np.array([1.0, 1.0, 1.0, 1.0])
    assert np.linalg.norm(np.asarray(data["vertices"]) - corner[:3], axis=1).min() > 0.05
    # Same surface and tet size: the tets of the previous result were reused (fTetWild would
    # give different ones), so the two fields can be compared vertex by vertex.
    assert data["tet_mesh_reused"]
    np.testing.assert_array_equal(data["vertices"], first["vertices"])
    assert "tet mesh of the previous result reused" in format_summary(summary(data))
    # An edited surface is tetrahedralized afresh.
    cube.data.vertices[0].co.x += 0.1
    cube.data.update()
    _, third = compute_field(bpy.context, cube, fast_settings)
    assert not third["tet_mesh_reused"]


def test_prism_curve_is_smooth_red_and_in_the_legend(prism):
    # fTetWild is not deterministic, so the bounds hold for any tet mesh of this size: at 0.07 the
    # curve lies within 0.02 of the axis (0.09, about 370 vertices, resolved it to 0.06-0.14).
    coll, data = compute_field(bpy.context, prism, Settings(tet_size=0.07, max_iterations=60))
    curves = {o["singularity_type"]: o for o in results.result_objects(prism, "singular_curves")}
    assert set(curves) == {"valence3", "valence5", "irregular"}
    c3 = curves["valence3"]
    assert c3.type == 'CURVE' and len(c3.data.splines) >= 1
    pts = np.concatenate([[tuple(p.co)[:3] for p in s.points] for s in c3.data.splines])
    distance_to_axis = np.linalg.norm(pts[:, :2], axis=1)
    assert np.median(distance_to_axis) < 0.12
    assert np.ptp(pts[:, 2]) > 1.0
    # Smoothed: the longest curve is not much longer than its end-to-end span (prism length 1.5).
    longest = max(c3.data.splines, key=lambda s: len(s.points))
    line = np.array([tuple(p.co)[:3] for p in longest.points])
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    assert length < 1.25 * np.ptp(line[:, 2]) + 0.1
    legend = dict((kind, (count, total)) for kind, count, total in results.curve_legend(prism))
    assert legend["valence3"][0] >= 1 and legend["valence3"][1] > 1.0
    # The modifier draws the tubes with the valence-3 material (red).
    field = results.field_object(prism)
    evaluated = field.evaluated_get(bpy.context.evaluated_depsgraph_get())
    names = [m.name for m in evaluated.data.materials if m is not None]
    assert "FrameField Singular valence3" in names
    red = bpy.data.materials["FrameField Singular valence3"].diffuse_color
    assert red[0] > 0.8 and red[1] < 0.2 and red[2] < 0.2

    # Curve Min Length and Clip Curves change the tubes the modifier draws.
    results.set_display(field, {"Show Glyphs": False})

    def tube_vertices():
        return len(field.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.vertices)

    full = tube_vertices()
    assert full > 0
    results.set_display(field, {"Clip Curves": True, "Slice Axis": "Z", "Slice Thickness": 2.0})
    clipped = tube_vertices()
    assert 0 < clipped < full
    results.set_display(field, {"Clip Curves": False, "Curve Min Length": 1e5})
    assert tube_vertices() == 0
    assert all(count == 0 for _, count, _ in results.curve_legend(prism))


def test_odeco_scales_and_progress_lines(cube, fast_settings):
    fast_settings.variety = "odeco"
    fast_settings.method = "mbo"
    seen = []
    coll, data = compute_field(bpy.context, cube, fast_settings, progress=seen.append)
    stages = [m.stage for m in seen if isinstance(m, protocol.Progress)]
    assert stages[0] == "start" and {"tetrahedralize", "operators", "mbo", "singularities"} <= set(stages)
    assert isinstance(seen[-1], protocol.Done) and "tetrahedralize" in seen[-1].stage_seconds
    assert set(data["stage_seconds"]) >= {"tetrahedralize", "operators", "mbo", "build"}
    assert data["coeffs"].shape == (len(data["vertices"]), 15)
    field = results.field_object(cube)
    assert field["framefield_variety"] == "odeco"
    s = _attribute(field.data, "frame_scale", 3, field="vector")
    np.testing.assert_allclose(s, data["scales"], rtol=1e-5, atol=1e-6)
    results.set_display(field, dict(ALL_FRAMES, **{"Color By": "Anisotropy"}))
    centres, directions, lengths, _, colors = glyph_bars(field)
    index, _ = _nearest(np.asarray(data["vertices"]), centres)
    bar, _ = bar_axes(directions, np.asarray(data["rotations"])[index])
    spacing = _attribute(field.data, "local_spacing", 1)[index]
    size = results.display_settings(field)["Glyph Size"]
    np.testing.assert_allclose(lengths, size * spacing * np.asarray(data["scales"])[index, bar], rtol=1e-3)
    aniso = _attribute(field.data, "anisotropy_color", 4, field="color")[index]
    np.testing.assert_allclose(colors, aniso, atol=1e-3)


def test_refine_setting_reaches_the_solver(prism):
    # RTR converges well within the cap on this coarse prism, so refinement runs unless turned off.
    _, refined = compute_field(bpy.context, prism, Settings(tet_size=0.2, max_iterations=200))
    assert "refine" in refined["stage_seconds"]
    _, plain = compute_field(bpy.context, prism, Settings(tet_size=0.2, max_iterations=200, refine=False))
    assert "refine" not in plain["stage_seconds"] and "rtr" in plain["stage_seconds"]
    # The second run reused the first one's tet mesh (same surface, same tet size).
    assert plain["tet_mesh_reused"]
    np.testing.assert_array_equal(plain["tets"], refined["tets"])


def test_suzanne_with_default_settings(blender):
    # An open surface (holes at the eyes and the neck): filled by the solver with a warning.
    bpy.ops.mesh.primitive_monkey_add()
    suzanne = blender.active_object
    coll, data = compute_field(blender, suzanne, Settings())
    assert any("open" in w or "fill" in w for w in data["warnings"]), data["warnings"]
    field = results.field_object(suzanne)
    assert len(field.data.vertices) == len(data["vertices"]) > 1000
    assert field["framefield_warnings"]
    assert sum(count for _, count, _ in results.curve_legend(suzanne)) >= 1
