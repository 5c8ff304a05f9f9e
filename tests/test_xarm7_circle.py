"""xarm7-table-circle (the observer at omega0 = 100 rad/s, the rest designed) within the
per-arm targets: 0.5 N and 0.5 mm over 0.5-4.5 s, in contact throughout."""

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import metrics, scenarios  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402


@pytest.mark.slow
def test_the_xarm7_circle_meets_the_per_arm_targets():
    run = simulate(scenarios.load("xarm7-table-circle"))  # checked first (on by default)
    assert run.complete
    w = metrics.window_metrics(run, 0.5, 4.5)
    # measured 0.063 N and 0.035 mm (1.06 N with the designed 50 rad/s observer): the
    # targets themselves, with room for another host's last bits
    assert w["max_abs_force_tracking_N"] <= 0.5
    assert w["max_tip_position_error_mm"] <= 0.5
    assert np.min(run.lam) > 0.0
