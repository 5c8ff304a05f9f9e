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
