"""Targets given while the controller runs: a Panda in MuJoCo draws a square on the table
while the force steps 10 -> 20 -> 5 N, in a 1 kHz loop (`RealtimeController`, online).

    python examples/realtime_targets_mujoco.py            # flat out, 8 s
    python examples/realtime_targets_mujoco.py --paced    # paced at 1 kHz by the wall clock

The controller is built from the scenario `panda-table-circle` (its robot, surface, gains,
observer and start pose) with ``references="online"``: no path is computed before the
run and it has no end time; `set_target` gives it a tool point on the table and a force,
each reached along a quintic over the duration given. "Your robot" is MuJoCo here
(`stepped_plant.ScenarioPlant`, with the drives' armature and damping that the model
lacks); on hardware, replace `read_encoders` and `send_torque` with your I/O (see the
docs page "The controller as a robot controller"). The true contact force is printed only
to show the estimate at work: the controller never sees it. Needs the `mujoco` and
`urdf` extras.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sensorless import RealtimeController, scenarios
from sensorless.stepped_plant import ScenarioPlant

SIDE = 0.06  # m, the square's side
MOVE = 1.2  # s per side
FORCES = ((0.0, 10.0), (2.5, 20.0), (5.0, 5.0))  # (t, N): the force steps


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=8.0, help="seconds to run")
    parser.add_argument("--paced", action="store_true", help="wait for each 1 ms tick")
    args = parser.parse_args(argv)

    scenario = scenarios.load("panda-table-circle", [
        "plant.engine=mujoco", "plant.unmodelled.armature=0.05",
        "plant.unmodelled.damping=0.2"])  # drives the model does not know
    ctrl = RealtimeController(scenario, references="online").warm_up()
    robot_arm = ScenarioPlant(scenario)  # MuJoCo: "your robot"
    T = ctrl.control_period
    read_encoders = lambda: robot_arm.q  # noqa: E731  (what a real robot gives: angles)
    send_torque = robot_arm.period

    ctrl.start(read_encoders())  # the observer starts where the arm is
    # the square's corners from the start point, in the table's plane (world x, y)
    p0 = np.asarray(ctrl.robot.tool_pose(read_encoders()))[:3]
    corners = [p0 + SIDE * np.array(d) for d in ((0, 1, 0), (-1, 1, 0), (-1, 0, 0), (0, 0, 0))]
    moves = {int(round((0.5 + i * MOVE) / T)): c for i, c in enumerate(corners)}
    forces = {int(round(t / T)): f for t, f in FORCES}

    latencies = np.empty(int(round(args.duration / T)))
    wall = time.perf_counter()
    for k in range(len(latencies)):
        if k in moves:  # a new corner: reached in MOVE - 0.2 s, then held
            ctrl.set_target(position=moves[k], duration=MOVE - 0.2)
        if k in forces:
            ctrl.set_target(force=forces[k], force_duration=0.2)
        if args.paced:  # sleep until the tick, then spin the last 0.2 ms
            deadline = wall + k * T
            while (wait := deadline - time.perf_counter()) > 2e-4:
                time.sleep(wait - 2e-4)
            while time.perf_counter() < deadline:
                pass
        q = read_encoders()
        t0 = time.perf_counter_ns()
        tau = ctrl.step(k * T, q)  # observe, reference, control: one compiled call
        latencies[k] = time.perf_counter_ns() - t0
        lam = send_torque(tau)
        if k % 500 == 0:
            x, x_des = np.asarray(ctrl.robot.tool_pose(q))[:3], ctrl.x_des(k * T)[:3]
            print(f"t = {k * T:5.2f} s  tool ({x[0]:.4f}, {x[1]:.4f}) m, desired ({x_des[0]:.4f}, "
                  f"{x_des[1]:.4f})  lam_des = {ctrl.lam_des(k * T):5.1f} N  lam_hat = "
                  f"{ctrl.lam_hat:6.2f} N  (true {lam:6.2f} N)")
    us = latencies[100:] * 1e-3
    print(f"{len(latencies)} steps with online targets; step latency median {np.median(us):.1f} us, "
          f"p99 {np.percentile(us, 99):.1f} us, p99.9 {np.percentile(us, 99.9):.1f} us, "
          f"max {us.max():.1f} us")
    return ctrl


if __name__ == "__main__":
    main()
