"""The option schema (solver_lib.options): one validation with its limits, and the command-line
flags generated from it (the add-on's properties are tested in tests/blender/test_option_names.py)."""

import argparse
import dataclasses
import inspect
import math
import re

import pytest

from solver_lib import options, pipeline
from solver_lib.commands import arguments, cli
from solver_lib.hexmesh import mesher
from solver_lib.mesh import tetrahedralize
from solver_lib.options import ADDON, CLI, HEADLESS, HexOptions, SolveOptions

SCHEMAS = (SolveOptions, HexOptions)
ALL = [(schema, option) for schema in SCHEMAS for option in schema.schema()]
NUMERIC = [(s, o) for s, o in ALL if o.type in (int, float)]


def _ids(pairs):
    return [o.name for _, o in pairs]


def _other_value(option):
    """A valid value other than the default."""
    if option.choices is not None:
        return option.choices[-1] if option.default != option.choices[-1] else option.choices[0]
    if option.type is bool:
        return not option.default
    low = option.low if option.low is not None else 0
    if option.type is int:
        value = (option.default or low) + 1
        return value if option.high is None or value <= option.high else option.default - 1
    high = option.high if option.high is not None else low + 2
    value = low + 0.37 * (high - low)
    return value if value != option.default else low + 0.61 * (high - low)


def _non_default(schema):
    return schema(**{o.name: _other_value(o) for o in schema.schema()})


def test_defaults_are_valid_and_are_the_default_constants():
    for schema in SCHEMAS:
        assert schema().validate() == schema()
        assert _non_default(schema).validate() == _non_default(schema)
    defaults = SolveOptions()
    assert (options.DEFAULT_VARIETY, options.DEFAULT_METHOD, options.DEFAULT_SEED, options.DEFAULT_MAX_ITERATIONS,
            options.DEFAULT_TET_SIZE, options.DEFAULT_MAX_TETS, options.DEFAULT_REFINE) == \
        (defaults.variety, defaults.method, defaults.seed, defaults.max_iterations, defaults.tet_size,
         defaults.max_tets, defaults.refine)
    assert inspect.signature(pipeline.solve).parameters["seed"].default == defaults.seed


def test_options_are_keyword_only_and_frozen():
    with pytest.raises(TypeError):
        SolveOptions("odeco")
    with pytest.raises(dataclasses.FrozenInstanceError):
        SolveOptions().seed = 3


@pytest.mark.parametrize("schema, option", NUMERIC, ids=_ids(NUMERIC))
def test_each_limit_accepts_its_side_and_refuses_the_other(schema, option):
    step = 1 if option.type is int else 1e-9
    for bound, is_open, outward in ((option.low, option.low_open, -1), (option.high, option.high_open, 1)):
        if bound is None:
            continue
        inside, outside = (bound - outward * step, bound) if is_open else (bound, bound + outward * step)
        assert option.error(option.type(inside)) is None, (bound, inside)
        message = option.error(option.type(outside))
        assert message is not None and message.startswith(option.name + " must be "), message
    for wrong in ("3", True, math.nan, [1]):
        if option.type is float and isinstance(wrong, float):
            assert "finite" in option.error(wrong)
        else:
            assert option.error(wrong) is not None, wrong
    if option.optional:
        assert option.error(None) is None
    else:
        assert option.error(None) is not None


@pytest.mark.parametrize("schema, option", ALL, ids=_ids(ALL))
def test_add_on_limits_lie_inside_the_limits(schema, option):
    if option.addon_range is not None:
        for value in option.addon_range:
            assert option.error(option.type(value)) is None, value
        assert option.addon_range[0] <= option.default <= option.addon_range[1]
    if option.unset is not None:
        assert option.optional and option.error(option.unset) is not None  # never a real value
    assert option.help and option.label and option.frontends and set(option.frontends) <= {CLI, ADDON, HEADLESS}
    if option.choices is not None:
        assert option.default in option.choices
        if ADDON in option.frontends:
            assert set(option.choice_labels) == set(option.choice_help) == set(option.choices)


@pytest.mark.parametrize("values, message", [
    ({"seed": -1}, "seed must be an integer in 0..4294967295, got -1"),
    ({"seed": 1.5}, "seed must be an integer in 0..4294967295, got 1.5"),
    ({"max_iterations": 0}, "max_iterations must be at least 1, got 0"),
    ({"tet_size": 1.0}, "tet_size must be less than 1 (a fraction of the bounding-box diagonal), got 1"),
    ({"crease_angle": 180.0}, "crease_angle must be less than 180 degrees, got 180"),
    ({"method": "newton"}, "unknown method 'newton'; choose one of 'rtr', 'mbo'"),
    ({"refine": 0}, "refine must be true or false, got 0"),
])
def test_messages_name_the_option_its_limit_and_the_value(values, message):
    with pytest.raises(ValueError) as info:
        SolveOptions(**values).validate()
    assert str(info.value).startswith(message)
    flag = SolveOptions.option(next(iter(values))).flag
    with pytest.raises(ValueError, match=f"^(unknown )?{re.escape(flag)} "):  # as the commands spell it
        SolveOptions(**values).validate(arguments.flag_of)


def test_hex_size_is_refused_past_400_hexes_along_the_diagonal():
    assert HexOptions(hex_size=0.01).validate(diagonal=4.0).hex_size == 0.01
    with pytest.raises(ValueError, match=r"hex_size 0.009 is too small for a domain of diagonal 4 \(at most 400"):
        HexOptions(hex_size=0.009).validate(diagonal=4.0)
    assert HexOptions().validate(diagonal=4.0).hex_size is None  # the mesher's default then
    with pytest.raises(ValueError, match="hex_size must be a positive number, got -1"):
        HexOptions(hex_size=-1.0).validate()


def test_dicts_round_trip_and_unknown_names_are_refused():
    for schema in SCHEMAS:
        values = _non_default(schema)
        assert schema.from_dict(values.to_dict()) == values
    with pytest.raises(ValueError, match="tet_size must be less than 1"):  # JSON's 1 is the float 1.0
        SolveOptions.from_dict({"tet_size": 1})
    assert isinstance(SolveOptions.from_dict({"crease_angle": 30}).crease_angle, float)
    with pytest.raises(ValueError, match="unknown SolveOptions option"):
        SolveOptions.from_dict({"colour": "red"})


def test_keyword_arguments_are_those_of_the_solver_functions():
    values = _non_default(SolveOptions)
    solve = set(inspect.signature(pipeline.solve).parameters)
    surface = set(inspect.signature(tetrahedralize.tetrahedralize).parameters)
    assert set(values.solve_kwargs()) <= solve and set(values.surface_kwargs()) <= surface
    assert set(HexOptions().kwargs("hex")) <= set(inspect.signature(mesher.hex_mesh).parameters)
    fed = {o.name for o in SolveOptions.schema() if o.feeds is not None}
    assert fed | {"refine"} == {o.name for o in SolveOptions.schema()}  # refine folds into refine_budget
    assert SolveOptions(refine=False, refine_budget=9).solve_kwargs()["refine_budget"] == 0
    assert SolveOptions(crease_angle=30.0).solve_kwargs()["crease_angle_deg"] == 30.0
    assert SolveOptions(envelope=0.002).surface_kwargs()["epsilon"] == 0.002


@pytest.mark.parametrize("command", ["solve", "batch"])
def test_every_cli_option_is_a_flag_with_its_default(command):
    parser = cli.build_parser()
    extra = ["--out-dir", "o"] if command == "batch" else []
    args = parser.parse_args([command, "in.mesh", *extra])
    assert arguments.solve_options(args) == SolveOptions()
    values = _non_default(SolveOptions)
    args = parser.parse_args([command, "in.mesh", *extra, *arguments.option_flags(values)])
    parsed = arguments.solve_options(args)
    for option in SolveOptions.schema():
        expected = getattr(values, option.name) if CLI in option.frontends else option.default
        assert getattr(parsed, option.name) == expected, option.name


def test_hex_flags_on_solve_and_hexmesh():
    parser = cli.build_parser()
    for argv in (["hexmesh", "f.npz", "--out", "h.vtk"], ["solve", "in.mesh"]):
        assert arguments.hex_options(parser.parse_args(argv)) == HexOptions()
        assert arguments.hex_options(parser.parse_args(argv + ["--hex-size", "0.25"])) == HexOptions(hex_size=0.25)


def test_checked_flags_refuse_bad_values_with_the_add_on_limits(capsys):
    parser = argparse.ArgumentParser()
    arguments.add_option_flags(parser, SolveOptions, HEADLESS, check=True)
    assert parser.parse_args([]).max_tets == SolveOptions().max_tets  # HEADLESS offers the tet budget too
    for argv, message in ((["--seed", str(2 ** 31)], "argument --seed: must be an integer in 0..2147483647"),
                          (["--tet-size", "0.6"], "argument --tet-size: must be at most 0.5 (a fraction of the bounding-box diagonal), got 0.6"),
                          (["--max-iterations", "x"], "argument --max-iterations: must be an integer in 1..100000")):
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert message in capsys.readouterr().err
    assert {o.name for o in SolveOptions.offered(HEADLESS)} >= {o.name for o in SolveOptions.offered(ADDON)}


@pytest.mark.parametrize("choice", ["direct", "iterative"])
def test_linear_solver_flag_reaches_mbo(tmp_path, monkeypatch, choice):
    """The option added through the schema alone: ``solve --linear-solver`` reaches every MBO run."""
    from solver_lib.mesh import io as mesh_io
    from solver_lib.mesh.generation import ball_mesh
    from solver_lib.optimize import mbo

    seen = []
    run_mbo = mbo.run_mbo

    def spy(*args, linear_solver, **kwargs):
        seen.append(linear_solver)
        return run_mbo(*args, linear_solver=linear_solver, **kwargs)

    monkeypatch.setattr(mbo, "run_mbo", spy)
    path = tmp_path / "ball.mesh"
    mesh_io.save_medit(ball_mesh(4), path)
    assert cli.main(["solve", str(path), "--method", "mmbo", "--max-iterations", "3", "--no-singularities",
                     "--linear-solver", choice, "--out", str(tmp_path / "f.npz"), "--quiet"]) == 0
    assert seen == [choice]
