"""bpy fixtures for the add-on tests: factory settings per test, add-on registered."""

import os

import pytest

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

bpy = pytest.importorskip("bpy")

import framefield_addon  # noqa: E402


@pytest.fixture
def blender():
    """Empty factory scene with the add-on registered; unregistered afterwards."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    framefield_addon.register()
    yield bpy.context
    if hasattr(bpy.types.Scene, "framefield"):
        framefield_addon.unregister()


@pytest.fixture
def fast_settings():
    """Coarse, quick solver settings."""
    from framefield_addon.compute import Settings
    return Settings(tet_size=0.25, max_iterations=15)


@pytest.fixture
def cube(blender):
    """Active 2x2x2 cube mesh object, rotated and moved so world space differs from local."""
    return _add_cube()


def _add_cube(location=(0.5, -0.25, 1.0)):
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=location, rotation=(0.3, 0.2, 0.1))
    return bpy.context.active_object


@pytest.fixture(scope="session")
def computed_cubes_file(tmp_path_factory):
    """A .blend with two computed cubes ("Cube", "Cube.001"), made once per session."""
    from framefield_addon.compute import Settings, compute_field
    bpy.ops.wm.read_factory_settings(use_empty=True)
    framefield_addon.register()
    try:
        for location in ((0.5, -0.25, 1.0), (4.0, 0.0, 0.0)):
            compute_field(bpy.context, _add_cube(location), Settings(tet_size=0.25, max_iterations=15))
        path = tmp_path_factory.mktemp("computed") / "cubes.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
    finally:
        framefield_addon.unregister()
    return path


@pytest.fixture
def computed_cube(blender, computed_cubes_file):
    """The computed "Cube" of computed_cubes_file, opened afresh (results included)."""
    bpy.ops.wm.open_mainfile(filepath=str(computed_cubes_file))
    return bpy.data.objects["Cube"]


def solved_arrays(source):
    """The solver arrays packed in source's result (what compute_field returned as data)."""
    from framefield_addon.blender import results
    return results.unpack_field(results.field_object(source))


@pytest.fixture
def prism(blender):
    from framefield_addon.blender.demo import add_triangular_prism
    return add_triangular_prism(blender)


def glyph_bars(field_obj):
    """Bars drawn by a field object's modifier, in world space.

    Returns (centres (k,3), unit directions (k,3), lengths (k,), widths (k,), colours (k,4)).
    The bars are instances; with "Realize Glyphs" (set here for the read, then restored) the
    modifier gives one cube (eight vertices, in order) per bar.
    """
    import numpy as np
    from framefield_addon.blender import results
    realized = results.display_settings(field_obj)["Realize Glyphs"]
    results.set_display(field_obj, {"Realize Glyphs": True})
    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = field_obj.evaluated_get(depsgraph)
        mesh = evaluated.data
        return _bars_of(mesh, field_obj)
    finally:
        results.set_display(field_obj, {"Realize Glyphs": realized})


def _bars_of(mesh, field_obj):
    import numpy as np
    n = len(mesh.vertices)
    co = np.empty(n * 3)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(field_obj.matrix_world)
    co = co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
    colors = np.zeros(n * 4, dtype=np.float32)
    if "glyph_color" in mesh.attributes:
        mesh.attributes["glyph_color"].data.foreach_get("color", colors)
    colors = colors.reshape(-1, 4)
    # Glyph cubes have 8 vertices each, in order; curve tubes have glyph_color 0.
    is_bar = np.any(colors[:, :3] > 0, axis=1)
    bars = int(np.count_nonzero(is_bar)) // 8
    cubes = co[is_bar].reshape(bars, 8, 3)
    centres = cubes.mean(axis=1)
    offsets = cubes - centres[:, None]
    _, s, vt = np.linalg.svd(offsets)
    # A cube's 8 corners: singular values 2*sqrt(2)*half-extent along each principal axis.
    extents = s / np.sqrt(2.0)
    return centres, vt[:, 0, :], extents[:, 0], extents[:, 2], colors[is_bar][::8]


def bar_axes(directions, rotations):
    """(k,) index of the frame axis (column of rotations (k,3,3)) each bar direction lies along,
    and (k,) |cos| of the angle to it."""
    import numpy as np
    cosines = np.abs(np.einsum("ki,kij->kj", directions, rotations))
    return cosines.argmax(axis=1), cosines.max(axis=1)
