"""xarm7-table-circle on the designed gains (the file gives none; 8 plant steps per period
and no Coulomb friction, for the plant's integration) within the per-arm targets: 0.5 N and
0.5 mm over 0.5-4.5 s, in contact throughout."""

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import gains, metrics, scenarios  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402


@pytest.mark.slow
def test_the_xarm7_circle_meets_the_per_arm_targets():
    sc = scenarios.load("xarm7-table-circle")
    assert sc.observer.omega0 is None and sc.controller.K_d is None  # designed, not given
    run = simulate(sc)  # checked first (on by default)
    assert run.complete
    assert run.scenario.observer.omega0 * sc.control_period == pytest.approx(gains.OBSERVER_RATE)
    w = metrics.window_metrics(run, 0.5, 4.5)
    # measured 0.063 N and 0.035 mm at omega0 = 100 rad/s (at the former rule's 50 rad/s the
    # observer's start-up transient still held 1.06 N at 0.5 s): the targets themselves
    assert w["max_abs_force_tracking_N"] <= 0.5
    assert w["max_tip_position_error_mm"] <= 0.5
    assert np.min(run.lam) > 0.0
