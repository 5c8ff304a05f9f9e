"""Arms with designed gains (no [observer] or [controller] gains in their files): the
Panda with real drives the model lacks, a new arm from four sections, and the old per-joint
rule that the stability check refuses. One run per scenario, shared by its assertions."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import metrics, scenarios, stability  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402

CIRCLE = (0.5, 4.5)  # s: after the observer's start-up, through the circle and its settling


@pytest.fixture(scope="module")
def drives():
    """panda-table-circle-drives: armature 0.1 kg m^2 and damping 1 N m s/rad per joint in
    the plant only, the gains designed from the model that lacks them."""
    return simulate(scenarios.load("panda-table-circle-drives"))


def test_panda_with_unmodelled_drives_tracks_the_force(drives):
    """Targets: completes, in contact throughout, max abs(lam - lam_des) <= 0.8 N and tool
    error <= 1 mm over 0.5-4.5 s (measured 0.43 N, 0.43 mm at the designed omega0 = 100
    rad/s, 0.44 / 0.44 at 50; with the shipped per-joint gains the same plant diverges at
    2.5 s, below)."""
    assert drives.complete
    w = metrics.window_metrics(drives, *CIRCLE)
    assert w["max_abs_force_tracking_N"] <= 0.8
    assert w["max_tip_position_error_mm"] <= 1.0
    assert np.min(drives.lam) > 0.0  # in contact from the first sample to the last


def test_the_old_per_joint_rule_on_real_drives_is_refused_and_diverges():
    """K_d = 25 1/s x H_jj per joint, L = 20, Gamma^-1 = 0.5 (what panda-table-circle
    shipped with) on the drives' plant: the check finds a growing mode of a few 1/s at about
    3 Hz (measured +2.75 1/s, 2.9 Hz; without adaptation +2.1 1/s, 3.5 Hz in joints 1 and
    3, the nearly coaxial pair), and the run, forced, diverges."""
    sc = scenarios.load("panda-table-circle-drives")
    old = dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, K_d=(30.0, 43.0, 29.0, 26.0, 0.7, 1.4, 0.17),
                                           L=20.0, Gamma_inv=0.5),
        observer=dataclasses.replace(sc.observer, omega0=50.0))
    report = stability.check(old)
    assert not report.stable
    mode = report.points[0].growing
    assert 0.5 < mode.rate < 10.0 and 1.0 < mode.frequency < 6.0
    with pytest.raises(stability.UnstableError):
        simulate(old, check=True)
    assert not simulate(old, check=False).complete


@pytest.fixture(scope="module")
def ur5():
    """ur5-table-circle: a file of four sections (robot, surface, task, force)."""
    return simulate(scenarios.load("ur5-table-circle"))


def test_a_new_arm_from_four_sections(ur5):
    """Targets: completes with the designed gains, <= 0.5 N and <= 0.5 mm over 0.5-4.5 s."""
    assert ur5.complete
    assert ur5.scenario.controller.K_d is not None  # the prepared scenario states them
    w = metrics.window_metrics(ur5, *CIRCLE)
    assert w["max_abs_force_tracking_N"] <= 0.5
    assert w["max_tip_position_error_mm"] <= 0.5


# the per-arm circles of four sections (robot, surface, task, force; UR5 above, the xArm7
# in test_xarm7_circle.py): each within the targets on the designed gains
PER_ARM = ("panda-table-circle", "ur3-table-circle", "ur10-table-circle",
           "kinova-table-circle", "z1-table-circle")


@pytest.mark.slow
@pytest.mark.parametrize("name", PER_ARM)
def test_every_per_arm_circle_meets_the_targets(name):
    """Targets: completes, in contact throughout, <= 0.5 N and <= 0.5 mm over 0.5-4.5 s
    (measured, docs/spatial.md's table: 0.0085-0.019 N and 0.016-0.044 mm; the bounds are
    the targets themselves). The file gives no gains (checked: designed, not given)."""
    sc = scenarios.load(name)
    assert sc.observer.omega0 is None and sc.controller.K_d is None  # designed, not given
    run = simulate(scenarios.load(name, ["duration=5.0"]))  # panda-table-circle runs 10 s
    assert run.complete
    w = metrics.window_metrics(run, *CIRCLE)
    assert w["max_abs_force_tracking_N"] <= 0.5
    assert w["max_tip_position_error_mm"] <= 0.5
    assert np.min(run.lam) > 0.0
