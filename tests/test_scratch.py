"""Scratch sizes: every kernel declares the scratch it uses, and prepare checks the bundles.

The compiled kernels check no bounds (numba), so a bundle whose scratch is smaller than
its kernels use would be overrun silently; `loop.check_scratch` refuses it at prepare
from the kernels' own declarations (`kinds.implement(..., work=...)`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sensorless import controllers, observers, scenarios
from sensorless.errors import ConfigError
from sensorless.kinds import WorkContext, with_kind, work_of
from sensorless.loop import check_scratch, closed_loop
from sensorless.observers import gpi
from sensorless.robots import interface as rb
from sensorless.simulate import loop_arguments, prepare

TWO_LINK = "planar-2link-line"
GUARD = 64  # floats after the declared scratch, filled with a sentinel
SENTINEL = 1.2345e300
OWN_TASK_SCENARIO = {"phased-hybrid": "a465-approach-line"}  # kinds that plan their own task


def _scenario(robot, observer, controller):
    if controllers.REGISTRY[controller].OWN_TASK:  # its own task: the A465's scenario for it
        return dataclasses.replace(scenarios.load(OWN_TASK_SCENARIO[controller]), duration=0.05)
    sc = scenarios.load(TWO_LINK if robot == TWO_LINK else "paper-fig2-3")
    per_joint = {}
    if controller == "sliding-mode" and robot == TWO_LINK:
        per_joint["switching_gain"] = (2.0, 1.0)
    return dataclasses.replace(sc, duration=0.05, observer=with_kind(sc.observer, observer),
                               controller=with_kind(sc.controller, controller, **per_joint))


def _declared(args, n_params):
    """{(group, field): floats declared} for the scratch of observer, controller, plant."""
    c = WorkContext(args.plant.q.shape[0], n_params, 3, 3, args.robot, args.surface)
    users = {"observer": [(k, (args.observer,)) for k in
                          (observers.estimate, observers.advance, observers.read_truth)],
             "controller": [(controllers.control, (args.controller,))],
             "plant": [(rb.plant_step, (args.robot, args.surface))]}
    out = {}
    for group, kernels in users.items():
        bundle = getattr(args, group)
        for field in bundle._fields:
            need = max(work_of(stub, c, *on, field=field) for stub, on in kernels)
            if need:
                out[(group, field)] = need
    return out


@pytest.mark.parametrize("robot", ["crs-a465", TWO_LINK])
@pytest.mark.parametrize("observer, controller", [
    *[(kind, controllers.PAPER) for kind in observers.REGISTRY],
    *[("gpi", kind) for kind in controllers.task_free() if kind != controllers.PAPER],
])
def test_declared_scratch_is_what_the_kernels_use(robot, observer, controller):
    """With every scratch array cut to exactly its declared size, inside a larger buffer
    whose tail holds a sentinel, the loop gives the same run bit for bit and never writes
    past the declaration (an under-declaration would overwrite the sentinel or change the
    run); and every kind's builder allocates at least what its kernels declare."""
    prep = prepare(_scenario(robot, observer, controller))
    n_params = len(prep.robot.p_nominal)
    reference = loop_arguments(prep)
    closed_loop(reference)
    args = loop_arguments(prep)
    declared = _declared(args, n_params)
    assert ("plant", "work") in declared or robot == "crs-a465"  # the n-joint plant uses scratch
    buffers = {}
    for (group, field), need in declared.items():
        assert getattr(args, group).__getattribute__(field).size >= need  # the builder's size
        buf = np.full(need + GUARD, SENTINEL)
        buf[:need] = 0.0
        buffers[(group, field)] = buf
        bundle = getattr(args, group)
        args = args._replace(**{group: bundle._replace(**{field: buf[:need]})})
    check_scratch(args, n_params, {})  # exactly the declaration passes
    closed_loop(args)
    for key, buf in buffers.items():
        assert np.all(buf[-GUARD:] == SENTINEL), key  # nothing written past the declaration
    assert np.array_equal(args.logs.q, reference.logs.q)
    assert np.array_equal(args.logs.lam_hat, reference.logs.lam_hat)
    assert np.array_equal(args.logs.tau, reference.logs.tau)


@pytest.mark.parametrize("controller", [kind for kind, cls in controllers.REGISTRY.items()
                                        if cls.OWN_TASK])
def test_declared_scratch_of_a_kind_with_its_own_task(controller):
    """As above, for a controller that plans its own task, on the A465 scenario written for
    it (its first 0.05 s: the approach in free space)."""
    assert controller in OWN_TASK_SCENARIO  # a new such kind names its scenario here
    test_declared_scratch_is_what_the_kernels_use("crs-a465", "gpi", controller)


def test_a_builder_that_allocates_less_than_its_kernels_declare_is_refused(monkeypatch):
    sc = scenarios.load("paper-fig2-3")
    n = 3
    # the GPI observer's kernels declare 2 n (its own) + n^2 + n (the A465 computes
    # H^-1 (tau - N) without scratch, so only the default would add it) ... here: what the
    # declaration says, from the kernels, not from the builder
    args = loop_arguments(prepare(sc))
    c = WorkContext(n, 15, 3, 3, args.robot, args.surface)
    need = max(work_of(observers.advance, c, args.observer),
               work_of(observers.estimate, c, args.observer))
    assert need == 2 * n  # x2_hat and H^-1 (tau - N); eq. (25) and H^-1 are closed form
    monkeypatch.setattr(gpi, "work_size", lambda n, *sizes: 2 * n - 1)
    with pytest.raises(ConfigError) as info:
        prepare(sc)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("observer.kind: got 'gpi';")
    assert f"holds {2 * n - 1} floats" in message and f"declare {2 * n}" in message


def test_an_implementation_for_more_bundles_than_the_kernel_dispatches_on_is_refused():
    # it could never be picked (the A465's eq. (25) was registered so and silently
    # replaced by the n-joint default until the kernel dispatched on the surface too)
    from sensorless.kinds import implement
    from sensorless.robots.crs_a465 import CRSA465Bundle
    from sensorless.surfaces import LineSurface
    with pytest.raises(TypeError):
        implement(rb.n_joints, CRSA465Bundle, LineSurface)
