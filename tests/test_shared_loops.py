"""Scenarios whose kinds agree run one compiled loop: what the loop's numba type holds
besides the kinds (array flags, layouts) does not depend on incidental settings, so that
the suite, the warm-up and a user's cache compile each kind combination once."""

import numba
import pytest

from sensorless import scenarios
from sensorless.simulate import _run_arguments

pytest.importorskip("pinocchio")


def test_a_declared_coulomb_friction_keeps_the_arms_loop():
    """xarm7-table-circle declares its drives' Coulomb friction (0 N m), which the plant
    takes out of the parameter schedule into a copy: that copy is read-only like the
    schedule, so the xArm7 runs the Panda's compiled loop (both 7 joints, a plane, GPI
    and the adaptive hybrid controller) instead of compiling its own (a writable array
    is another numba type)."""
    panda = numba.typeof(_run_arguments(scenarios.load("panda-table-circle"))[1])
    xarm = numba.typeof(_run_arguments(scenarios.load("xarm7-table-circle"))[1])
    assert scenarios.load("xarm7-table-circle").robot.coulomb is not None  # the premise
    assert xarm == panda


def test_the_plant_api_passes_p_as_the_loop_does(robot, surface):
    """ConstrainedPlant.step/dynamics call the plant kernels with p typed as the loop's
    parameter row (read-only), so that they load the kernels a run compiled instead of
    compiling them again for a writable p; a caller's own p is left writable."""
    from sensorless import ConstrainedPlant
    from sensorless.simulate import loop_arguments, prepare

    loop_p = loop_arguments(prepare(scenarios.load("paper-fig2-3"))).plant.p_schedule[0]
    plant = ConstrainedPlant(robot, surface, baumgarte=50.0)
    q = [0.5, 1.0, -1.0]
    mine = robot.p_nominal.copy()
    for p in (None, mine):
        api_p = plant._args(q, [0.0] * 3, [0.0] * 3, p)[5]
        assert numba.typeof(api_p) == numba.typeof(loop_p)
    assert mine.flags.writeable
