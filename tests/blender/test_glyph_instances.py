"""The glyph bars stay instances unless "Realize Glyphs" is on: one instance per bar, each with
the material of the world axis its bar is closest to (Color By Direction) or the ramp material,
the same bars as the realized mesh; and the display defaults follow the projected size."""

import bpy
import numpy as np

from conftest import glyph_bars, solved_arrays
from framefield_addon.blender import attributes, results

ALL_FRAMES = {"Slice": False, "Density": 1.0, "Show Curves": False}


def _bar_instances(field):
    """[(material name, world matrix (4, 4))] of the bar instances the field object draws."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = []
    for inst in depsgraph.object_instances:
        if inst.is_instance and inst.parent is not None and inst.parent.original == field:
            mats = [m.name for m in inst.object.data.materials if m is not None]
            out.append((mats[0] if mats else None, np.array(inst.matrix_world)))
    return out


def test_bars_are_instances_with_per_axis_materials(computed_cube):
    field = results.field_object(computed_cube)
    results.set_display(field, ALL_FRAMES)
    data = solved_arrays(computed_cube)
    n = len(data["vertices"])
    evaluated = field.evaluated_get(bpy.context.evaluated_depsgraph_get())
    assert len(evaluated.data.vertices) == 0  # nothing realized (curves hidden)
    bars = _bar_instances(field)
    assert len(bars) == 3 * n
    # bar k of a frame gets the material of the world axis closest to frame axis k
    closest = np.abs(np.asarray(data["rotations"])).argmax(axis=1)  # (n, 3): world axis per frame axis
    expected = np.bincount(closest.ravel(), minlength=3)
    counts = [sum(1 for name, _ in bars if name == f"FrameField Axis {axis}") for axis in "XYZ"]
    np.testing.assert_array_equal(counts, expected)
    # the same bars as the realized mesh: instance translations are the frame positions
    centres = glyph_bars(field)[0]
    assert len(centres) == 3 * n
    positions = np.array([m[:3, 3] for _, m in bars])
    np.testing.assert_allclose(np.sort(positions, axis=0), np.sort(centres, axis=0), atol=1e-4)
    assert results.display_settings(field)["Realize Glyphs"] is False  # glyph_bars restored it

    # a ramp colour mode: every bar uses the ramp material
    results.set_display(field, {"Color By": "Energy Density"})
    assert {name for name, _ in _bar_instances(field)} == {"FrameField Glyph Ramp"}


def test_display_defaults_follow_the_projected_size():
    rng = np.random.default_rng(0)
    vertices = rng.random((20000, 3)) * [2.0, 2.0, 0.5]  # flat along Z: the Z slab
    spacing = np.full(len(vertices), 0.02)
    big = attributes.display_defaults(vertices, spacing, 0.02, pixels=4000)
    small = attributes.display_defaults(vertices, spacing, 0.02, pixels=400)
    assert big["Slice Axis"] == small["Slice Axis"] == 2
    # at 400 px a 0.016 bar is ~2 px: lengthened to MIN_BAR_PIXELS and thinned by the square
    bar_px = 0.8 * 0.02 / (np.linalg.norm(np.ptp(vertices, axis=0)) / 400)
    grow = attributes.MIN_BAR_PIXELS / bar_px
    assert np.isclose(small["Glyph Size"], 0.8 * grow)
    assert small["Density"] <= 1 / grow ** 2 + 1e-12
    assert big["Glyph Size"] == 0.8
    # tubes a fixed number of pixels wide: thinner in tet edges on a bigger picture, capped
    assert big["Curve Radius"] < small["Curve Radius"] <= attributes.MAX_CURVE_RADIUS
    # a tall thin object slices across its largest cross-section
    assert attributes.slice_axis(vertices[:, [2, 0, 1]]) == 0
