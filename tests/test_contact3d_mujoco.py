"""The compliant contact in MuJoCo (`mujoco_plant.compliant_soft`): solref/solimp chosen
for the stated stiffness and damping, checked against our plant on the Panda - a press at
rest (the force against the penetration) and a bounce (peak force, rebound speed)."""

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pinocchio")

import test_contact3d as c3  # noqa: E402
from sensorless import mujoco_plant as mp  # noqa: E402
from sensorless.config import ContactConfig, MujocoConfig  # noqa: E402

pytestmark = pytest.mark.slow  # compiles the plant kernels (shared with test_contact3d)


@pytest.fixture(scope="module")
def panda():
    return c3.UrdfRobotConfig(**c3.PANDA).build()


def _mujoco(panda, plane, contact, q0, qd0=None, substeps=4):
    """MuJoCo's plant of the Panda on `plane` (its 0.25 ms step, `substeps` per period)."""
    xml = mp.spatial_mjcf(panda, plane, MujocoConfig(), contact.friction_coefficient, 2.5e-4,
                          None, contact)
    plant = mp.MujocoPlant(xml, substeps, q0)
    if qd0 is not None:
        plant.data.qvel[:] = qd0
    return plant


@pytest.mark.parametrize("k, b, mu", [(1e5, 2000.0, 0.0), (1e5, 2000.0, 0.5), (1e4, 300.0, 1.0)])
def test_press_at_rest_matches(panda, k, b, mu):
    """Held by the same truth-fed pusher (20 N down, the rest of the pose held) from 0.1 mm
    into the table, MuJoCo's contact settles at lam = k delta within 0.1 % (measured
    1e-5), frictionless and with friction (pyramidal cone), and at our plant's
    penetration within 0.1 %."""
    p0 = panda.tool_pose(c3.Q_READY)[0:3]
    plane = c3.Plane(tuple(p0 + np.array([0.0, 0.0, 1e-4])), (0.0, 0.0, 1.0))
    contact = ContactConfig(model="compliant", stiffness=k, damping=b, friction_coefficient=mu)
    hold = c3._pusher(panda, 0.0)
    plant = _mujoco(panda, plane, contact, c3.Q_READY)
    for _ in range(2000):  # 0.5 s
        plant.period(hold(plant.q.copy(), plant.qd.copy()))
    lam, touching = plant.period(hold(plant.q.copy(), plant.qd.copy()))
    delta = -plane.phi(panda.tool_pose(plant.q)[0:3])
    assert touching and lam == pytest.approx(20.0, rel=1e-3)
    assert lam == pytest.approx(k * delta, rel=1e-3)
    ours = c3.Run(panda, plane, c3.Q_READY, np.zeros(7), hold, 1e-4, 5000, stiffness=k,
                  damping=b, friction_coefficient=mu)
    assert delta == pytest.approx(-plane.phi(ours.tool(5000)[0]), rel=1e-3)


@pytest.mark.parametrize("b", [0.0, 200.0, 1000.0])
def test_bounce_matches(panda, b):
    """The tool thrown down at 0.1 m/s onto the table from 1 mm (frictionless, the torque
    holding gravity only), both plants sampled every 0.25 ms (MuJoCo's step): the peak force
    and the tool's rebound speed after 40 ms agree within 3 % (MuJoCo steps across touch
    and lift-off without locating them, and its impedance d = 0.01 adds about A / R ~ 2 %
    to the contact's effective mass; measured: the assertion message)."""
    contact = ContactConfig(model="compliant", stiffness=1e5, damping=b)
    plane, qd0 = c3._start(panda, 1e-3, (0.0, 0.0, -0.1))
    tau = panda.g(c3.Q_READY)
    ours = c3.Run(panda, plane, c3.Q_READY, qd0, tau, 2.5e-4, 160, damping=b)
    plant = _mujoco(panda, plane, contact, c3.Q_READY, qd0, substeps=1)
    lam_mj = [plant.period(tau)[0] for _ in range(160)]
    peak = (max(lam_mj), max(ours.lam))
    rebound = ((panda.jacobian(plant.q)[0:3] @ plant.qd)[2], ours.tool(160)[1][2])
    message = f"peak force MuJoCo {peak[0]:.3f} ours {peak[1]:.3f} N; rebound {rebound} m/s"
    assert peak[0] == pytest.approx(peak[1], rel=0.03), message
    assert rebound[1] > 0 and rebound[0] == pytest.approx(rebound[1], rel=0.03), message


def test_scenario_on_mujocos_compliant_table():
    """panda-table-circle's first second with MuJoCo as the plant and the compliant contact
    (1e5 N/m, 500 N s/m): it completes and the force stays within 0.5 N of 20 N after
    0.5 s (measured over 3 s: 0.078 N, as on our compliant plant; MuJoCo's default stiff
    contact 0.070 N)."""
    from sensorless import scenarios
    from sensorless.simulate import simulate

    result = simulate(scenarios.load("panda-table-circle", [
        "duration=1.0", "plant.engine=mujoco", "plant.contact.model=compliant"]))
    late = result.t >= 0.5
    assert result.complete
    assert np.max(np.abs(result.lam[late] - 20.0)) < 0.5
