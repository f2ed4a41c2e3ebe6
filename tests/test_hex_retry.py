"""The hex mesher's retries at other hex sizes (:func:`mesher.hex_mesh` ``retries``): a valid first
attempt is returned as it is; otherwise the first valid attempt, else the best, agreeing with
separate runs at those sizes; every attempt's verdict in the report and its JSON form."""

import json
from dataclasses import replace

import numpy as np
import pytest

from solver_lib.hexmesh import mesher
from solver_lib.hexmesh.mesher import Stage, hex_mesh
from solver_lib.mesh.tetmesh import box_mesh
from solver_lib.options import DEFAULT_HEX_RETRIES, HEX_RETRY_FACTORS, HexOptions
from solver_lib.core.rotations import exp_so3

H = 0.25


@pytest.fixture(scope="module")
def box():
    """A unit cube and a constant field tilted a little: valid at hex size 1/4."""
    mesh = box_mesh(4)
    rotations = np.broadcast_to(exp_so3(np.array([0.05, -0.03, 0.02])), (mesh.n_vertices, 3, 3)).copy()
    return mesh, rotations


@pytest.fixture(autouse=True)
def any_failure_is_a_near_miss(monkeypatch):
    """The forced failures below are many for the box's 64 hexes; the gate has its own test."""
    monkeypatch.setattr(mesher, "RETRY_NEAR_MISS", np.inf)


def _same_mesh(a, b):
    return (a.vertices.tobytes() == b.vertices.tobytes() and a.hexes.tobytes() == b.hexes.tobytes()
            and a.report.hex_size == b.report.hex_size)


def _judge_fails_at(monkeypatch, sizes):
    """Make the ``validity`` stage call the attempts at ``sizes`` not valid (the rest as judged);
    ``sizes``: hex size -> (inverted hexes, boundary quads off) to report for it."""
    judge = mesher.STAGES["validity"].run

    def validity(run):
        verdict = judge(run)
        for size, (inverted, off) in sizes.items():
            if np.isclose(run.hex_size, size, rtol=1e-12):
                return replace(verdict, valid=False, criterion="forced", reason="forced by the test",
                               inverted_hexes=inverted, boundary_faces_off_surface=off)
        return verdict

    monkeypatch.setitem(mesher.STAGES, "validity", Stage(validity))


def test_a_valid_first_attempt_is_returned_as_it_is_with_one_attempt(box):
    mesh, rotations = box
    alone = hex_mesh(mesh, rotations, hex_size=H, retries=0)
    assert alone.report.validity.valid
    for retries in range(1, len(HEX_RETRY_FACTORS) + 1):
        r = hex_mesh(mesh, rotations, hex_size=H, retries=retries)
        assert _same_mesh(r, alone)
        assert len(r.report.attempts) == 1 and r.report.chosen_attempt == 0
        a = r.report.attempts[0]
        assert a.valid and a.factor == 1.0 and a.hex_size == H and a.hexes == len(r.hexes)
        assert "other_attempts" not in r.report.seconds


def test_the_first_valid_retry_wins_and_agrees_with_a_run_at_its_size(box, monkeypatch):
    mesh, rotations = box
    # the references: each retry size run on its own, judged as it is
    refs = {f: hex_mesh(mesh, rotations, hex_size=H * f, retries=0) for f in HEX_RETRY_FACTORS}
    # the asked size and the first retry size fail; the first later size the judge finds valid wins
    _judge_fails_at(monkeypatch, {H: (2, 5), H * HEX_RETRY_FACTORS[0]: (1, 0)})
    r = hex_mesh(mesh, rotations, hex_size=H)
    later = [i for i, f in enumerate(HEX_RETRY_FACTORS) if i > 0 and refs[f].report.validity.valid]
    assert later, "no retry size of the box is valid: the test has no case"
    winner = later[0] + 1  # attempts count the first one too
    rep = r.report
    assert len(rep.attempts) == winner + 1 and rep.chosen_attempt == winner
    assert [a.valid for a in rep.attempts] == [False] * winner + [True]
    assert [a.factor for a in rep.attempts] == [1.0, *HEX_RETRY_FACTORS[:winner]]
    assert rep.attempts[0].inverted_hexes == 2 and rep.attempts[1].boundary_faces_off_surface == 0
    assert _same_mesh(r, refs[HEX_RETRY_FACTORS[winner - 1]])
    assert rep.validity.valid and rep.hex_size == pytest.approx(H * HEX_RETRY_FACTORS[winner - 1])
    assert rep.seconds["other_attempts"] == pytest.approx(sum(a.seconds for a in rep.attempts[:winner]))


def test_without_a_valid_attempt_the_best_by_inverted_then_off_wins(box, monkeypatch):
    mesh, rotations = box
    f = HEX_RETRY_FACTORS
    forced = {H: (3, 1), H * f[0]: (1, 9), H * f[1]: (1, 4), H * f[2]: (1, 4), H * f[3]: (2, 0)}
    _judge_fails_at(monkeypatch, forced)
    r = hex_mesh(mesh, rotations, hex_size=H)
    rep = r.report
    assert len(rep.attempts) == 1 + len(f) and not any(a.valid for a in rep.attempts)
    # fewest inverted (1), then fewest off (4), and of the two ties the earlier: f[1]
    assert rep.chosen_attempt == 2 and not rep.validity.valid
    assert _same_mesh(r, hex_mesh(mesh, rotations, hex_size=H * f[1], retries=0))


def test_retries_stop_at_the_count_and_never_at_the_clock(box, monkeypatch):
    mesh, rotations = box
    _judge_fails_at(monkeypatch, {H * f: (1, 1) for f in (1.0, *HEX_RETRY_FACTORS)})
    assert len(hex_mesh(mesh, rotations, hex_size=H, retries=2).report.attempts) == 3
    assert len(hex_mesh(mesh, rotations, hex_size=H, retries=0).report.attempts) == 1
    steady = hex_mesh(mesh, rotations, hex_size=H)
    # a clock on which every retry's stages take 1000 times the first attempt's: a loaded machine
    # must not change which attempts run, nor the mesh returned
    calls, real = [0], mesher.time.perf_counter

    def slow_retries():
        calls[0] += 1
        return real() + (1000.0 * calls[0] if calls[0] > 2 * len(mesher.STAGE_NAMES) else 0.0)

    monkeypatch.setattr(mesher.time, "perf_counter", slow_retries)
    loaded = hex_mesh(mesh, rotations, hex_size=H)
    monkeypatch.undo()
    assert loaded.report.attempts[1].seconds > 1000 * max(loaded.report.attempts[0].seconds, 1e-3)
    assert [a.factor for a in loaded.report.attempts] == [a.factor for a in steady.report.attempts]
    assert len(steady.report.attempts) == 1 + len(HEX_RETRY_FACTORS)
    assert loaded.report.chosen_attempt == steady.report.chosen_attempt and _same_mesh(loaded, steady)


def test_sizes_the_budget_refuses_are_left_out(box, monkeypatch):
    mesh, rotations = box
    _judge_fails_at(monkeypatch, {H * f: (1, 1) for f in (1.0, *HEX_RETRY_FACTORS)})
    cap = int(np.rint(1.0 / H ** 3))  # the asked size's estimate: smaller sizes make more hexes
    r = hex_mesh(mesh, rotations, hex_size=H, max_hexes=cap)
    assert [a.factor for a in r.report.attempts] == [1.0] + [f for f in HEX_RETRY_FACTORS if f >= 1]


def test_cancelling_between_attempts_stops_the_retries(box, monkeypatch):
    mesh, rotations = box
    _judge_fails_at(monkeypatch, {H: (1, 1)})
    seen = []

    def progress(stage):
        seen.append(stage)
        if stage == "frames" and seen.count("frames") == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        hex_mesh(mesh, rotations, hex_size=H, progress=progress)
    assert seen[-1] == "frames" and seen.count("validity") == 1
    # the check hook is also called between attempts: once the first is judged, the next never starts
    seen.clear()

    def check():
        if "validity" in seen:
            raise InterruptedError

    with pytest.raises(InterruptedError):
        hex_mesh(mesh, rotations, hex_size=H, progress=seen.append, check=check)
    assert seen.count("frames") == 1 and seen[-1] == "validity"


def test_the_json_report_carries_every_attempt(box, monkeypatch):
    mesh, rotations = box
    _judge_fails_at(monkeypatch, {H: (2, 3)})
    r = hex_mesh(mesh, rotations, hex_size=H)
    d = json.loads(json.dumps(r.report.as_dict()))
    assert d["chosen_attempt"] == r.report.chosen_attempt == len(d["attempts"]) - 1
    first = d["attempts"][0]
    assert first["factor"] == 1.0 and first["valid"] is False and first["inverted_hexes"] == 2
    assert first["boundary_faces_off_surface"] == 3 and first["reason"] == "forced by the test"
    assert d["hex_size"] == d["attempts"][-1]["hex_size"] and d["validity"]["valid"] == d["attempts"][-1]["valid"]


def test_bad_retries_fail_early_and_the_option_feeds_the_keyword(box):
    mesh, rotations = box
    for bad in (-1, len(HEX_RETRY_FACTORS) + 1, 1.5, True):
        with pytest.raises(ValueError, match="retries"):
            hex_mesh(mesh, rotations, hex_size=H, retries=bad)
    assert HexOptions().kwargs("hex")["retries"] == DEFAULT_HEX_RETRIES == len(HEX_RETRY_FACTORS)
    with pytest.raises(ValueError, match="hex_retries"):
        HexOptions(hex_retries=len(HEX_RETRY_FACTORS) + 1).validate()
    assert len(set(HEX_RETRY_FACTORS)) == len(HEX_RETRY_FACTORS) and 1.0 not in HEX_RETRY_FACTORS


def test_the_cli_flag_reaches_the_mesher_and_the_report_file_lists_the_attempts(box, tmp_path, monkeypatch, capsys):
    from solver_lib.commands import arguments, cli

    mesh, rotations = box
    parser = cli.build_parser()
    for argv in (["hexmesh", "f.npz", "--out", "h.vtk"], ["solve", "in.mesh", "--hex-out", "h.vtk"]):
        assert arguments.hex_options(parser.parse_args(argv + ["--hex-retries", "2"])) == HexOptions(hex_retries=2)
    npz = tmp_path / "field.npz"
    np.savez(npz, vertices=mesh.vertices, tets=mesh.tets, rotations=rotations)
    _judge_fails_at(monkeypatch, {H * f: (1, 1) for f in (1.0, *HEX_RETRY_FACTORS)})
    report = tmp_path / "report.json"
    status = cli.main(["hexmesh", str(npz), "--hex-size", str(H), "--hex-retries", "2", "--out",
                       str(tmp_path / "h.vtk"), "--report", str(report), "--quiet"])
    assert status == 4  # not valid (forced): the best attempt is still written
    d = json.loads(report.read_text())
    assert [a["factor"] for a in d["attempts"]] == [1.0, *HEX_RETRY_FACTORS[:2]]
    assert "attempts: *1 h: not valid" in capsys.readouterr().out


def test_only_a_near_miss_or_an_empty_mesh_is_retried(box, monkeypatch):
    mesh, rotations = box
    monkeypatch.setattr(mesher, "RETRY_NEAR_MISS", 0.05)  # 3 of the box's 64 hexes
    _judge_fails_at(monkeypatch, {H * f: (1, 2) for f in (1.0, *HEX_RETRY_FACTORS)})
    assert len(hex_mesh(mesh, rotations, hex_size=H).report.attempts) == 1 + len(HEX_RETRY_FACTORS)
    _judge_fails_at(monkeypatch, {H * f: (2, 2) for f in (1.0, *HEX_RETRY_FACTORS)})  # 4 > 3.2
    r = hex_mesh(mesh, rotations, hex_size=H)
    assert len(r.report.attempts) == 1 and not r.report.validity.valid
    # a first attempt without cells is always retried
    empty = mesher._attempt_report(r.report, 1.0)
    assert mesher._near_miss(replace(empty, hexes=0, inverted_hexes=0, boundary_faces_off_surface=0))
    assert not mesher._near_miss(replace(empty, hexes=64, inverted_hexes=4, boundary_faces_off_surface=0))
    # nor one whose rim snap ran out of work (the other sizes' snaps would spend as much again)
    near = replace(empty, hexes=64, inverted_hexes=1, boundary_faces_off_surface=1)
    assert mesher._near_miss(near) and not mesher._near_miss(replace(near, snap_out_of_work=True))
