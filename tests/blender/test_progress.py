"""Per-stage progress from the worker's Progress messages (job.StageClock), with a fake clock."""

from framefield_addon.worker.job import StageClock
from framefield_addon.worker.protocol import Progress


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _line(stage, iteration=0):
    return Progress(stage, iteration)


def test_each_stage_has_its_own_time_and_progress():
    clock = FakeClock()
    stages = StageClock(iteration_cap=100, clock=clock)
    assert stages.fraction() is None and "starting" in stages.text()
    stages.update(_line("start"))
    clock.now = 1.0
    stages.update(_line("tetrahedralize"))
    assert stages.fraction() is None  # no iterations: no bar, only its elapsed time
    clock.now = 31.0
    assert stages.text().startswith("tetrahedralize, 30.0 s")
    stages.update(_line("operators"))
    clock.now = 32.0
    stages.update(_line("mmbo", 0))
    clock.now = 35.0
    stages.update(_line("mmbo", 25))
    assert stages.fraction() == 0.25 and stages.text().startswith("mmbo 25/100, 3.0 s")
    stages.update(_line("rtr", 5))
    assert stages.fraction() == 0.05  # a new stage starts its own bar instead of jumping back
    clock.now = 40.0
    stages.update(_line("refine", 3))
    assert stages.fraction() is None and stages.text().startswith("refine 3,")
    stages.update(_line("rtr", 7))  # refinement rounds run RTR again: time adds up
    clock.now = 42.0
    assert stages.stage_seconds("tetrahedralize") == 30.0
    assert stages.stage_seconds("mmbo") == 3.0
    assert stages.stage_seconds("rtr") == 5.0 + 2.0
    assert stages.stage_seconds("refine") == 0.0
    assert "total 42 s" in stages.text()


def test_energy_colours_are_a_log_ramp_over_four_decades():
    import numpy as np
    from framefield_addon.blender.results import log_ramp, ramp
    values = np.array([0.0, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0]) * 250.0
    colors = log_ramp(values)
    np.testing.assert_allclose(colors[[0, 1, 2]], np.repeat(ramp([0.0]), 3, axis=0))  # below 1e-4 x max
    np.testing.assert_allclose(colors[-1], ramp([1.0])[0])
    np.testing.assert_allclose(colors[4], ramp([0.5])[0])  # 1e-2 x max: half-way on the log scale
    brightness = colors[:, :3].sum(axis=1)
    assert np.all(np.diff(brightness[2:]) > 0)
