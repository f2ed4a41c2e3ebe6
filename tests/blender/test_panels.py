"""The sidebar panels draw for a computed result, and every property they show resolves."""

import bpy

from framefield_addon import ui


class RecordingLayout:
    """Stands in for UILayout: checks that every prop() path exists and records the labels."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = False

    def _child(self, *args, **kwargs):
        return RecordingLayout(self.log)

    row = column = box = split = _child

    def prop(self, data, path, **kwargs):
        if path.startswith('["'):
            assert path[2:-2] in data.keys(), path
        else:
            assert hasattr(data, path), path
        self.log.append(("prop", kwargs.get("text", path)))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def separator(self, **kwargs):
        pass


class FakePanel:
    def __init__(self):
        self.log = []
        self.layout = RecordingLayout(self.log)


def _draw(panel_class, context):
    panel = FakePanel()
    if hasattr(panel_class, "poll") and not panel_class.poll(context):
        return None
    panel_class.draw(panel, context)
    return panel.log


def test_panels_show_the_active_results_settings_and_legend(computed_cube):
    context = bpy.context
    main = _draw(ui.VIEW3D_PT_framefield, context)
    assert ("operator", "framefield.compute") in main and ("operator", "framefield.export") in main
    solver = _draw(ui.VIEW3D_PT_framefield_solver, context)
    assert ("prop", "method") in solver and ("operator", "framefield.make_solid") in solver
    display = _draw(ui.VIEW3D_PT_framefield_display, context)
    shown = [text for kind, text in display if kind == "prop"]
    assert {"Slice Axis", "Slice Position", "Glyph Size", "Color By", "Curve Min Length",
            "Show Tet Mesh"} <= set(shown)
    legend = _draw(ui.VIEW3D_PT_framefield_curves, context)
    labels = " ".join(text for kind, text in legend if kind == "label")
    assert "Valence 3 (red)" in labels and "Valence 5 (blue)" in labels and "Irregular (grey)" in labels
    assert "hexahedra around the edge" in labels


def test_panels_without_a_result(cube):
    assert _draw(ui.VIEW3D_PT_framefield_display, bpy.context) is None
    main = _draw(ui.VIEW3D_PT_framefield, bpy.context)
    assert ("label", "'Cube': no frame field yet") in main
