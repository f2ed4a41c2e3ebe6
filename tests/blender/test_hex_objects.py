"""Hex meshes as Blender objects: Apply as Mesh gives the distinct faces of the cells with the
boundary marked and the cell id and scaled Jacobian as attributes, SJ classes show as material
colours in Workbench, Export writes Abaqus .inp and Gmsh .msh that meshio reads back, and the
panel shows the mesher's validity verdict when the report has one."""

import bpy
import numpy as np
import pytest

from framefield_addon.blender import hexmesh_results
from framefield_addon.solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, scaled_jacobians

from test_panels import _draw


def _grid(n=(3, 2, 2), size=0.4, shear=0.5):
    """A hex grid of n cells (VTK order) inside the 2x2x2 cube, sheared (parallelepipeds, SJ < 1)."""
    nx, ny, nz = n
    idx = np.arange((nx + 1) * (ny + 1) * (nz + 1)).reshape(nx + 1, ny + 1, nz + 1)
    points = np.stack(np.meshgrid(*[np.arange(k + 1) for k in n], indexing="ij"), -1).reshape(-1, 3) * size
    points = points - points.mean(axis=0)
    points[:, 0] += shear * points[:, 1]
    cells = np.array([[idx[i + a, j + b, k + c] for a, b, c in HEX_CORNER_OFFSETS]
                      for i in range(nx) for j in range(ny) for k in range(nz)])
    sj = scaled_jacobians(points, cells)
    return {"vertices": points, "hexes": cells, "scaled_jacobian": sj,
            "report": {"hex_size": size,
                       "validity": {"valid": False, "reason": "coverage 0.91 < 0.95", "coverage": 0.91,
                                    "inverted_hexes": 0, "max_boundary_distance": 0.02, "ignored": [1, 2]},
                       "features": {"curves": 12, "curves_met": 10, "corners": 8, "corners_met": 8,
                                    "length_met": 0.95, "where": [0.0, 0.0, 0.0]}}}


@pytest.fixture
def grid_hexes(computed_cube):
    data = _grid()
    cells, _ = hexmesh_results.build_hex_objects(computed_cube, data)
    return computed_cube, cells, data


def test_apply_as_mesh_gives_the_distinct_faces_with_boundary_cell_and_sj(grid_hexes):
    source, cells, data = grid_hexes
    bpy.context.view_layer.objects.active = source
    assert bpy.ops.framefield.apply_hex_mesh() == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj.type == 'MESH' and "framefield_role" not in obj and obj.parent is None
    mesh = obj.data
    nx, ny, nz = 3, 2, 2
    interior = (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    boundary_count = 2 * (nx * ny + ny * nz + nx * nz)
    assert len(mesh.polygons) == interior + boundary_count
    f = len(mesh.polygons)
    boundary = np.empty(f, dtype=bool)
    mesh.attributes["hex_boundary"].data.foreach_get("value", boundary)
    cell = np.empty(f, dtype=np.int32)
    mesh.attributes["hex_cell"].data.foreach_get("value", cell)
    sj = np.empty(f, dtype=np.float32)
    mesh.attributes["scaled_jacobian"].data.foreach_get("value", sj)
    assert boundary.sum() == boundary_count
    # every cell owns at least one face; the SJ of a face is at most its first cell's
    sj_min = data["scaled_jacobian"].min(axis=1)
    assert set(cell) == set(range(len(data["hexes"])))
    assert np.all(sj <= sj_min[cell] + 1e-6) and sj.min() < 0.99
    # boundary faces: a closed surface, oriented outward (positive signed volume)
    loops = np.empty(4 * f, dtype=np.int32)
    mesh.polygons.foreach_get("vertices", loops)
    quads = loops.reshape(-1, 4)[boundary]
    co = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    volume = np.einsum("ij,ij->i", co[tris[:, 0]], np.cross(co[tris[:, 1]], co[tris[:, 2]])).sum() / 6
    expected = sum(abs(np.linalg.det(data["vertices"][h[[1, 3, 4]]] - data["vertices"][h[0]]))
                   for h in data["hexes"])  # parallelepiped cells
    assert volume == pytest.approx(expected, rel=1e-5)
    # the material of each face is its SJ class; the colour attribute follows the SJ
    index = np.empty(f, dtype=np.int32)
    mesh.polygons.foreach_get("material_index", index)
    np.testing.assert_array_equal(index, hexmesh_results.sj_class(sj))
    assert mesh.color_attributes.active_color.name == hexmesh_results.COLOR_ATTRIBUTE
    # the applied mesh stays when the hex result is cleared
    hexmesh_results.clear_hex_objects(source)
    assert obj.name in bpy.data.objects


def test_sj_classes_are_red_to_green_and_reach_workbench(grid_hexes, tmp_path):
    _, cells, _ = grid_hexes
    colors = [np.array(m.diffuse_color[:3]) for m in hexmesh_results.sj_materials()]
    assert colors[0][0] > 0.6 and colors[0][1] < 0.2   # SJ <= 0: red
    assert colors[-1][1] > 0.5 and colors[-1][0] < 0.3  # SJ ~ 1: green
    assert list(hexmesh_results.sj_class([-0.5, 0.0, 0.1, 0.5, 0.95, 1.0])) == [0, 0, 1, 3, 5, 5]
    # a Workbench render of the cells alone is coloured, not grey. A scene of their own: with the
    # field's glyph objects merely hidden, the render still evaluates their Geometry Nodes, and in
    # this process (files reopened test after test) bpy 5.0.1 sometimes aborts there ("pure
    # virtual method called" in the lazy-function executor)
    scene = bpy.data.scenes.new("SJ classes")
    scene.collection.objects.link(cells)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -6.0, 3.0)
    cam.rotation_euler = (1.1, 0.0, 0.0)
    scene.camera = cam
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.color_type = 'MATERIAL'
    scene.render.resolution_x, scene.render.resolution_y = 96, 72
    scene.render.film_transparent = True
    scene.render.image_settings.color_mode = 'RGBA'
    scene.render.filepath = str(tmp_path / "sj.png")
    bpy.ops.render.render(write_still=True, scene=scene.name)
    image = bpy.data.images.load(str(tmp_path / "sj.png"))
    px = np.empty(96 * 72 * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    px = px.reshape(-1, 4)
    drawn = px[px[:, 3] > 0.5, :3]
    assert len(drawn) > 100
    chroma = drawn.max(axis=1) - drawn.min(axis=1)
    assert np.median(chroma) > 0.2


@pytest.mark.parametrize("suffix", [".inp", ".msh"])
def test_export_fe_formats_read_back_with_meshio(grid_hexes, tmp_path, suffix):
    import meshio

    source, _, data = grid_hexes
    bpy.context.view_layer.objects.active = source
    target = tmp_path / f"grid{suffix}"
    assert bpy.ops.framefield.export_hex_mesh(filepath=str(target)) == {'FINISHED'}
    written = meshio.read(str(target))
    np.testing.assert_array_equal(written.cells_dict["hexahedron"], data["hexes"])
    vertices, _, sj_min = hexmesh_results.hex_arrays(source)
    np.testing.assert_allclose(written.points, data["vertices"], atol=1e-6)
    np.testing.assert_allclose(vertices, data["vertices"], atol=1e-12)
    if suffix == ".msh":
        np.testing.assert_allclose(written.cell_data["scaled_jacobian_min"][0], sj_min, atol=1e-9)
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]  # no temp file left


def test_panel_shows_the_validity_verdict_and_apply(grid_hexes):
    from framefield_addon import ui

    source, cells, _ = grid_hexes
    bpy.context.view_layer.objects.active = source
    log = _draw(ui.VIEW3D_PT_framefield_hex_mesh, bpy.context)
    labels = [text for kind, text in log if kind == "label"]
    assert "Not valid: coverage 0.91 < 0.95" in labels
    assert "coverage 91.0 %, 0 inverted, boundary distance 0.02" in labels
    assert ("operator", "framefield.apply_hex_mesh") in log
    assert "Crease curves on hex edges: 10 of 12" in labels and "Corners on hex vertices: 8 of 8" in labels
    # no verdict and no features in the report: nothing drawn about them
    del cells["hex_validity"]
    del cells["hex_features"]
    labels = [text for kind, text in _draw(ui.VIEW3D_PT_framefield_hex_mesh, bpy.context) if kind == "label"]
    assert not any("valid" in text.lower() or "hex edges" in text for text in labels)


def test_panel_says_when_the_mesher_kept_another_hex_size(computed_cube):
    from framefield_addon import ui

    data = _grid()
    report = dict(data["report"])
    report["attempts"] = [{"factor": 1.0, "valid": False}, {"factor": 1.04, "valid": False},
                          {"factor": 0.96, "valid": True}]
    report["chosen_attempt"] = 2
    cells, _ = hexmesh_results.build_hex_objects(computed_cube, {**data, "report": report})
    assert hexmesh_results.hex_attempts(cells) == (3, 0.96)
    bpy.context.view_layer.objects.active = computed_cube
    labels = [text for kind, text in _draw(ui.VIEW3D_PT_framefield_hex_mesh, bpy.context) if kind == "label"]
    assert "Tried 3 hex sizes, kept 0.96 x the asked one" in labels
    # one attempt (or a report from before retries): no such line
    cells, _ = hexmesh_results.build_hex_objects(computed_cube, _grid())
    assert hexmesh_results.hex_attempts(cells) == (1, 1.0)
    labels = [text for kind, text in _draw(ui.VIEW3D_PT_framefield_hex_mesh, bpy.context) if kind == "label"]
    assert not any(text.startswith("Tried") for text in labels)
