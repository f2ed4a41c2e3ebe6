"""The add-on's choices and defaults are solver_lib.options': properties, preferences, Settings, job."""

import dataclasses

import numpy as np
import pytest

from framefield_addon.compute import Settings
from framefield_addon.properties import FrameFieldPreferences, FrameFieldSettings, SOLVER_SETTINGS
from framefield_addon.solver_lib import options
from framefield_addon.worker.job import DEFAULT_OPTIONS, WorkerJob

DEFAULTS = {"variety": options.DEFAULT_VARIETY, "method": options.DEFAULT_METHOD,
            "tet_size": options.DEFAULT_TET_SIZE, "seed": options.DEFAULT_SEED,
            "max_iterations": options.DEFAULT_MAX_ITERATIONS, "refine": options.DEFAULT_REFINE}
CHOICES = {"variety": (options.VARIETIES, options.VARIETY_LABELS),
           "method": (options.FIELD_METHODS, options.METHOD_LABELS)}


@pytest.mark.parametrize("group", [FrameFieldSettings, FrameFieldPreferences])
def test_property_defaults_and_items_are_the_solver_options(blender, group):
    properties = group.bl_rna.properties
    assert set(SOLVER_SETTINGS) == set(DEFAULTS)
    for name, default in DEFAULTS.items():
        value = properties[name].default
        if isinstance(default, float):
            assert value == pytest.approx(default, rel=1e-6), name  # stored as float32
        else:
            assert value == default, name
    for name, (names, labels) in CHOICES.items():
        items = properties[name].enum_items
        assert [item.identifier for item in items] == list(names)
        assert [item.name for item in items] == [labels[n] for n in names]
    assert properties["seed"].hard_max <= options.SEED_MAX


def test_settings_and_worker_defaults_are_the_solver_options():
    assert {f.name: f.default for f in dataclasses.fields(Settings)} == DEFAULTS
    assert DEFAULT_OPTIONS == DEFAULTS
    assert Settings().solver_options() == DEFAULTS


def test_scene_settings_start_at_the_defaults(blender):
    props = blender.scene.framefield
    assert dataclasses.asdict(Settings.from_properties(props)) == pytest.approx(DEFAULTS)


def test_worker_command_line_fills_in_the_defaults(tmp_path):
    surface = (np.eye(3), np.array([[0, 1, 2]]))
    job = WorkerJob(*surface, {"seed": 7})
    job.temp_dir = str(tmp_path)
    arguments = job._arguments()
    value = dict(zip(arguments, arguments[1:]))
    assert value["--variety"] == options.DEFAULT_VARIETY and value["--method"] == options.DEFAULT_METHOD
    assert float(value["--tet-size"]) == options.DEFAULT_TET_SIZE and value["--seed"] == "7"
    assert int(value["--max-iterations"]) == options.DEFAULT_MAX_ITERATIONS
    assert ("--no-refine" in arguments) == (not options.DEFAULT_REFINE)
