"""The modal Compute loop, driven with synthetic events (no window in background mode): only Esc
cancels, the status text names the stage and its time, and the result is built at the end."""

import time
import types

import bpy

from framefield_addon.blender import results
from framefield_addon.compute import start_job
from framefield_addon.operators import FRAMEFIELD_OT_compute


def _modal_runner(context, source, settings):
    log = {"status": [], "reports": [], "progress": []}
    runner = types.SimpleNamespace(
        _job=start_job(context, source, settings), _timer=None, _source=source, _settings_used=settings,
        _warned=0, _started=time.perf_counter(),
        report=lambda kind, text: log["reports"].append((set(kind), text)))
    runner._end = lambda ctx: None
    runner._status_title, runner._task = FRAMEFIELD_OT_compute._status_title, FRAMEFIELD_OT_compute._task
    runner._finish = types.MethodType(FRAMEFIELD_OT_compute._finish, runner)
    runner._report_result = types.MethodType(FRAMEFIELD_OT_compute._report_result, runner)
    fake = types.SimpleNamespace(
        scene=context.scene,
        workspace=types.SimpleNamespace(status_text_set=log["status"].append),
        window_manager=types.SimpleNamespace(progress_update=log["progress"].append))
    return runner, fake, log


def _event(kind, value='PRESS'):
    return types.SimpleNamespace(type=kind, value=value)


def test_right_click_passes_through_and_the_run_finishes(cube, fast_settings):
    runner, fake, log = _modal_runner(bpy.context, cube, fast_settings)
    assert FRAMEFIELD_OT_compute._modal(runner, fake, _event('RIGHTMOUSE')) == {'PASS_THROUGH'}
    assert runner._job.process.poll() is None  # still running
    deadline = time.time() + 120
    while True:
        outcome = FRAMEFIELD_OT_compute._modal(runner, fake, _event('TIMER', 'NOTHING'))
        if outcome != {'RUNNING_MODAL'} or time.time() > deadline:
            break
        time.sleep(0.1)
    assert outcome == {'FINISHED'}, log["reports"]
    assert results.find_results(cube) is not None
    assert any("tetrahedralize" in text and " s" in text for text in log["status"])
    assert all(0 <= value <= 100 for value in log["progress"])
    (kind, summary), = [r for r in log["reports"] if 'INFO' in r[0]]
    assert "tetrahedralize" in summary and "build" in summary


def test_esc_cancels_and_leaves_nothing(cube, fast_settings):
    before = len(bpy.data.objects)
    runner, fake, log = _modal_runner(bpy.context, cube, fast_settings)
    assert FRAMEFIELD_OT_compute._modal(runner, fake, _event('ESC')) == {'CANCELLED'}
    assert runner._job.process.poll() is not None  # the worker was stopped
    assert runner._job.temp_dir is None
    assert len(bpy.data.objects) == before and results.find_results(cube) is None
    assert ({'WARNING'}, "Frame field computation cancelled") in log["reports"]
