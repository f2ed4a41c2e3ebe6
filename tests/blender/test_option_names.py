"""The add-on's options are generated from the schema (solver_lib.options): every option the add-on
offers is a scene property and a preference with the schema's label, default, tooltip, choices and
limits, a field of compute.Settings, a flag of the headless driver, and travels in the worker request."""

import dataclasses

import pytest

from framefield_addon import headless
from framefield_addon.compute import Settings
from framefield_addon.properties import (FrameFieldPreferences, FrameFieldSettings, HEX_SETTINGS, SOLVER_SETTINGS,
                                         description)
from framefield_addon.solver_lib.options import ADDON, HEADLESS, HexOptions, SolveOptions
from framefield_addon.worker import protocol
from framefield_addon.worker.job import HexMeshJob, SolveJob

SOLVER = SolveOptions.offered(ADDON)
HEX = HexOptions.offered(ADDON)


def _assert_property_is_the_option(prop, option):
    assert prop.name == option.label and prop.description == description(option)
    default = option.unset if option.default is None else option.default
    if option.type is float:
        assert prop.default == pytest.approx(default, rel=1e-6)  # stored as float32
    else:
        assert prop.default == default
    if option.choices is not None:
        items = prop.enum_items
        assert [i.identifier for i in items] == list(option.choices)
        assert [i.name for i in items] == [option.choice_labels[c] for c in option.choices]
        assert all(i.description.startswith(option.choice_help[i.identifier]) for i in items)
    elif option.type in (int, float):
        low, high, _, _ = option.limits(addon=True)
        low = option.unset if option.unset is not None else low
        if low is not None:
            assert prop.hard_min == pytest.approx(low)
        if high is not None:
            assert prop.hard_max == pytest.approx(high)
        # what the property accepts the schema accepts (except the add-on's "not set" stand-in)
        for value in (prop.hard_min, prop.hard_max):
            if abs(value) < 1e30 and value != option.unset:
                assert option.error(option.type(value)) is None, (option.name, value)


def test_the_add_on_offers_the_schema_options():
    assert SOLVER_SETTINGS == tuple(o.name for o in SOLVER) and HEX_SETTINGS == tuple(o.name for o in HEX)
    assert {"variety", "method", "tet_size", "seed", "max_iterations", "refine"} <= set(SOLVER_SETTINGS)
    assert HEX_SETTINGS == ("hex_size",)


@pytest.mark.parametrize("group, schema", [(FrameFieldSettings, SOLVER + HEX), (FrameFieldPreferences, SOLVER)])
def test_properties_are_generated_from_the_schema(blender, group, schema):
    properties = group.bl_rna.properties
    for option in schema:
        _assert_property_is_the_option(properties[option.name], option)
    assert properties["seed"].hard_max <= SolveOptions.option("seed").high  # bpy: 32-bit signed


def test_settings_are_the_add_on_options_with_their_defaults():
    assert [(f.name, f.default) for f in dataclasses.fields(Settings)] == [(o.name, o.default) for o in SOLVER]
    assert Settings().solve_options() == SolveOptions()
    assert Settings(seed=7).solve_options(max_tets=10) == SolveOptions(seed=7, max_tets=10)


def test_scene_settings_start_at_the_defaults(blender):
    settings = Settings.from_properties(blender.scene.framefield)
    assert dataclasses.asdict(settings) == pytest.approx(dataclasses.asdict(Settings()))


def test_headless_flags_are_the_add_on_options():
    args = headless.parse_args([])
    assert {o.name: getattr(args, o.name) for o in SolveOptions.offered(HEADLESS)} == \
        SolveOptions().to_dict(HEADLESS)
    args = headless.parse_args(["--seed", "7", "--no-refine", "--tet-size", "0.1", "--max-tets", "1000"])
    settings = Settings.from_properties(args)
    assert settings.seed == 7 and not settings.refine and settings.tet_size == 0.1 and args.max_tets == 1000


def test_the_worker_request_carries_every_option(tmp_path):
    import numpy as np

    options = SolveOptions(seed=7, refine=False, max_tets=1234, crease_angle=30.0)
    job = SolveJob(np.eye(3), np.array([[0, 1, 2]]), options)
    job.temp_dir = str(tmp_path)
    protocol.write_request(tmp_path / "request.json", job._request())
    request = protocol.read_request(tmp_path / "request.json")
    assert isinstance(request, protocol.SolveRequest) and request.tet_mesh is None
    assert SolveOptions.from_dict(request.options) == options

    hex_job = HexMeshJob(np.eye(3), np.array([[0, 1, 2, 0]]), np.tile(np.eye(3), (3, 1, 1)), HexOptions(hex_size=0.5))
    hex_job.temp_dir = str(tmp_path)
    protocol.write_request(tmp_path / "hex.json", hex_job._request())
    request = protocol.read_request(tmp_path / "hex.json")
    assert isinstance(request, protocol.HexRequest)
    assert HexOptions.from_dict(request.options) == HexOptions(hex_size=0.5)
