"""Cost of one compiled RK4 plant step (4 constrained-dynamics evaluations), in µs.

    python benchmarks/plant_step.py

Median (min-max) over 7 repeats of 200,000 steps at rest on the surface, pressing 50 N.
"""

import time

import numpy as np
from numba import njit

from sensorless import CRSA465, InclinedLine
from sensorless.plant import plant_params
from sensorless.robots.crs_a465_plant import rk4_step  # the A465 on the line, arrays


@njit
def _steps(q, qd, tau, p, surface, params, h, count):
    q_next, qd_next = np.empty(3), np.empty(3)
    total = 0.0
    for _ in range(count):
        total += rk4_step(q, qd, tau, p, surface, params, h, q_next, qd_next)
    return total


def main(repeats=7, count=200_000):
    robot, surface = CRSA465(), InclinedLine()
    q = robot.ik(*surface.point(0.45), np.radians(-22.0))
    tau = robot.g(q) - surface.J_phi(robot, q) * 50.0
    args = (q, np.zeros(3), tau, robot.p_nominal, surface.kernel_params(), plant_params(3), 1e-3)
    _steps(*args, 10)  # compile
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        _steps(*args, count)
        times.append((time.perf_counter() - start) / count * 1e6)
    print(f"RK4 plant step: {np.median(times):.3f} µs median ({min(times):.3f}-{max(times):.3f}), "
          f"{repeats} x {count} steps")


if __name__ == "__main__":
    main()
