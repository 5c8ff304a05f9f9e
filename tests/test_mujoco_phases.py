"""A task of phases (`phased-hybrid`) with MuJoCo as the plant: the paper's A465 finds its
line (a465-approach-line) and the Panda its table (panda-approach-wipe), the contact
MuJoCo's soft one with the compliant contact's stiffness and damping
(`mujoco_plant.compliant_soft`, now also on planar arms).

The controller switches on its estimates alone (the same compiled kernel as on our plant,
driven through `realtime.RealtimeController`); MuJoCo's contact force and the tool pose
score it. The bounds are issue 26's targets at 2x, as the issue allows on MuJoCo (touch
<= 20 ms, peak <= 3 lam_d, lam within 2 N 0.5 s after touch, >= 0.25 lam_d through the
slide, leave <= 100 ms and <= 2 mm), and no lift-off between touch and leave (2 x 0).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

pytest.importorskip("mujoco")

from sensorless import mujoco_plant as mp  # noqa: E402
from sensorless import scenarios  # noqa: E402
from sensorless.phase_metrics import phase_figures  # noqa: E402
from sensorless.phases import NAMES, switch_times  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402


def on_mujoco(sc):
    return dc.replace(sc, plant=dc.replace(sc.plant, engine="mujoco"))


def check_bounds(r, lam_d):
    f = phase_figures(r)
    assert r.complete, r.status
    assert [name for name, _ in switch_times(r.phase, 1e-3)] == list(NAMES)
    assert not f["false_touch"]
    assert f["detection_ms"] <= 20.0 + 1e-9
    assert f["peak_force"] <= 3.0 * lam_d
    assert f["lift_off_samples"] == 0
    assert f["force_error_settled"] <= 2.0
    assert f["min_slide_force"] >= 0.25 * lam_d
    assert f["leave_ms"] is not None and f["leave_ms"] <= 100.0
    assert f["leave_jump_mm"] <= 2.0
    return f


@pytest.mark.parametrize("k, b", [(1e5, 500.0), (1e4, 100.0)])
def test_planar_compliant_press(k, b):
    """The A465 in MuJoCo on a compliant line (plant.contact.model = "compliant", which a
    planar arm in MuJoCo now takes; the MJCF as `model_xml` writes it for
    a465-approach-line): held by a joint PD at a pose 0.1 mm into the line with 20 N pressed
    on top, MuJoCo's contact settles at lam = k delta within 0.1 % (the tolerance of the
    arms in 3-D: MuJoCo's impedance d = 0.01 and its diagonal approximation of the
    contact row leave about 1e-5 at rest)."""
    from sensorless.simulate import prepare

    sc = on_mujoco(scenarios.load("a465-approach-line"))
    sc = dc.replace(sc, plant=dc.replace(sc.plant, contact=dc.replace(
        sc.plant.contact, stiffness=k, damping=b)))
    prep = prepare(sc)
    robot, line = prep.robot, prep.surface
    normal = np.asarray(line.J_phi_x, float)
    px, py = line.point(0.45)
    q0 = robot.ik(float(px) - 1e-4 * normal[0], float(py) - 1e-4 * normal[1],
                  np.radians(sc.trajectory.phi_tool_deg), elbow=sc.trajectory.elbow)
    plant = mp.MujocoPlant(mp.model_xml(prep, sc.control_period), sc.plant.mujoco.substeps, q0)
    for _ in range(2000):  # 2 s at 1 kHz
        q, qd = plant.q.copy(), plant.qd.copy()
        tau = (robot.N(q, np.zeros(3)) - line.J_phi(robot, q) * 20.0
               - 200.0 * (q - q0) - 20.0 * qd)
        lam, touching = plant.period(tau)
    x, y, _ = robot.fk(plant.q)
    delta = -float(line.phi(x, y))
    assert touching and delta > 0.0
    assert lam == pytest.approx(k * delta, rel=1e-3)


@pytest.mark.slow
def test_a465_approach_line_on_mujoco():
    """a465-approach-line with MuJoCo as the plant: within 2x the targets (measured: touch
    3 ms, peak 20.8 N, 0.12 N settled, 19.5 N min through the slide, leave 27 ms)."""
    f = check_bounds(simulate(on_mujoco(scenarios.load("a465-approach-line"))), 20.0)
    assert f["detection_ms"] <= 10.0  # met at 1x too


@pytest.mark.slow
def test_panda_approach_wipe_on_mujoco():
    """panda-approach-wipe with MuJoCo as the plant (the 3 cm retreat): within 2x the
    targets, and at 1x too (measured: touch 10 ms, peak 11.6 N, 0.053 N settled, 9.7 N min,
    leave 24 ms, 0.1 mm)."""
    f = check_bounds(simulate(on_mujoco(scenarios.load("panda-approach-wipe"))), 10.0)
    assert f["detection_ms"] <= 10.0 + 1e-9 and f["peak_force"] <= 15.0
    assert f["leave_ms"] <= 50.0 and f["leave_jump_mm"] <= 1.0
