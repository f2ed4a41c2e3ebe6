"""The modal Compute loop, driven with synthetic events: only Esc cancels, the status text names
the stage and its time, and the result is built at the end.

What the bpy module cannot do, so no test here does: run the operator modally. It runs in
background mode, where ``bpy.ops.framefield.compute('INVOKE_DEFAULT')`` calls execute (the
synchronous path), there is no event loop (no timer or key events are ever delivered, and
``bpy.app.timers`` never fire), and a running operator's instance is not reachable from Python.
So the real window manager, window and workspace are used (timer add / remove, progress,
status text), but the events are stand-ins and ``modal_handler_add`` is recorded, not made.
Needs a real Blender window: the status bar and progress drawing, Esc from the keyboard, the
timer firing every 0.2 s, and Blender stopping the operator (file load, window closed).
"""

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


class _RealWindowManager:
    """The real window manager (timers, progress), recording modal_handler_add: the one call the
    bpy module cannot make for a runner that is not a running operator (see the module doc)."""

    def __init__(self, wm):
        self._wm, self.handlers, self.timers = wm, [], []

    def modal_handler_add(self, op):
        self.handlers.append(op)
        return True

    def event_timer_add(self, *args, **kwargs):
        timer = self._wm.event_timer_add(*args, **kwargs)
        self.timers.append(timer)
        return timer

    def __getattr__(self, name):
        return getattr(self._wm, name)


def test_begin_and_end_use_the_real_window_manager_timer_and_status(cube, fast_settings):
    """The bpy module has a window, a window manager and a workspace: the modal loop's own
    _begin_modal / _modal / _end run on them (real timer, progress and status calls)."""
    from framefield_addon.operators import _WorkerModal

    context = bpy.context
    assert context.window is not None and context.workspace is not None
    messages = []

    class Runner(_WorkerModal):  # the operator's own loop, on a class Python can instantiate
        _busy = FRAMEFIELD_OT_compute._busy
        _poll_target = FRAMEFIELD_OT_compute._poll_target
        poll_message_set = staticmethod(messages.append)

        def report(self, kind, text):
            pass

    runner = Runner()
    runner._settings_used = fast_settings
    wm = _RealWindowManager(context.window_manager)
    real = types.SimpleNamespace(window=context.window, window_manager=wm, workspace=context.workspace,
                                 scene=context.scene)
    runner._finish = types.MethodType(FRAMEFIELD_OT_compute._finish, runner)
    runner._report_result = types.MethodType(FRAMEFIELD_OT_compute._report_result, runner)
    job = start_job(context, cube, fast_settings)
    try:
        assert runner._begin_modal(real, job, cube) == {'RUNNING_MODAL'}
        assert Runner._running and wm.handlers == [runner] and len(wm.timers) == 1
        assert abs(wm.timers[0].time_step - 0.2) < 1e-6
        # while running, a second run is refused with the busy message
        assert not Runner.poll(context) and messages == [FRAMEFIELD_OT_compute._busy]
        assert runner.modal(real, _event('MOUSEMOVE', 'NOTHING')) == {'PASS_THROUGH'}
        deadline = time.time() + 120
        while runner.modal(real, _event('TIMER', 'NOTHING')) == {'RUNNING_MODAL'}:
            assert time.time() < deadline
            time.sleep(0.1)
        assert not Runner._running and results.find_results(cube) is not None
        assert Runner.poll(context)
    finally:
        job.cancel()
