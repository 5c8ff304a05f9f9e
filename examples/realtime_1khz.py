"""The paper's observer + controller inside your own 1 kHz loop (`RealtimeController`).

    python examples/realtime_1khz.py                 # 2 s of the paper's task, flat out
    python examples/realtime_1khz.py --paced         # paced at 1 kHz against the wall clock
    python examples/realtime_1khz.py --duration 10

The controller sees only what a real robot gives it: the measured joint angles each
period. Here "your robot" is a simulation you step yourself (sensorless.ConstrainedPlant:
the A465 on the paper's surface, RK4 over one period with the torque held); on hardware,
replace `read_encoders` and `apply_torque` with your I/O. The plant's true contact force is
printed beside the controller's estimate λ̂ only to show that the estimate works: the
controller never sees it.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import sensorless
from sensorless import CRSA465, ConstrainedPlant, InclinedLine, RealtimeController


def start_pose(scenario, robot):
    """The task's first pose on the surface: arc length s_start along the line (eq. 45)."""
    omega = math.radians(scenario.surface.angle_deg)
    s = scenario.trajectory.s_start
    x, y = scenario.surface.offset + s * math.cos(omega), s * math.sin(omega)
    return robot.ik(x, y, math.radians(scenario.trajectory.phi_tool_deg),
                    elbow=scenario.trajectory.elbow)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=2.0, help="seconds of the task")
    parser.add_argument("--paced", action="store_true", help="wait for each 1 ms tick")
    args = parser.parse_args(argv)

    scenario = sensorless.scenarios.load("paper-fig2-3", [f"duration={args.duration}"])
    T = scenario.control_period  # 1 ms
    ctrl = RealtimeController(scenario)

    # --- your robot (a simulation here) ---------------------------------------------
    robot = CRSA465()
    arm = ConstrainedPlant(robot, InclinedLine(scenario.surface.angle_deg, scenario.surface.offset))
    q, qd, lam = start_pose(scenario, robot), np.zeros(3), 0.0

    def read_encoders():
        return q

    def apply_torque(tau):
        nonlocal q, qd, lam
        q, qd, lam = arm.step(q, qd, tau, T)  # the plant advances one period, tau held

    # --- the 1 kHz loop ----------------------------------------------------------------
    latencies, late, start = [], 0, time.perf_counter()
    for k in range(ctrl.n_steps):
        if args.paced:  # sleep until the tick, then spin the last 0.2 ms
            deadline = start + k * T
            while (wait := deadline - time.perf_counter()) > 2e-4:
                time.sleep(wait - 2e-4)
            while time.perf_counter() < deadline:
                pass
            late += time.perf_counter() - deadline > T / 2
        t0 = time.perf_counter()
        tau = ctrl.step(k * T, read_encoders())  # observe + control: one compiled call
        latencies.append(time.perf_counter() - t0)
        lam_true_at_k = lam
        apply_torque(tau)
        if k % 500 == 0:
            print(f"t = {k * T:5.3f} s   lam_hat = {ctrl.lam_hat:7.3f} N   "
                  f"(true {lam_true_at_k:7.3f} N)   tau = {np.round(tau, 2).tolist()} N m")

    lat = np.array(latencies[10:]) * 1e6  # the first calls include warm-up
    print(f"{ctrl.n_steps} steps; controller step median {np.median(lat):.2f} us, "
          f"p99 {np.percentile(lat, 99):.2f} us" + (f"; {late} ticks late by > T/2" if args.paced else ""))
    print(f"final: lam_hat = {ctrl.lam_hat:.4f} N, true lam = {lam:.4f} N, "
          f"qd_hat - qd = {np.abs(ctrl.qd_hat - qd).max():.2e} rad/s")
    return ctrl, lam


if __name__ == "__main__":
    main()
