"""Drive `RealtimeController` at 1 kHz against a plant written here, as in a real loop.

    python examples/realtime_loop.py                 # 2 s of paper-fig2-3, paced at 1 kHz
    python examples/realtime_loop.py --duration 10 --no-pacing

The plant is the user's, not the library's: the arm's public model (`CRSA465`: H, N) on a
stiff spring-damper wall along the paper's surface, integrated by semi-implicit Euler with
10 sub-steps per control period. The loop shows the three things a real loop meets:
a dropped sample every 250 periods (declared with `miss`), one glitched encoder read
(refused by `step`, then declared missed) and the time budget per call.
Prints one line of figures; exit 0.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import sensorless
from sensorless.realtime import ImplausibleSample


class WallPlant:
    """The A465 pressing on a spring-damper wall phi(x) = 0 (k N/m, b N s/m, push only)."""

    def __init__(self, robot, surface, q0, k=2.0e5, b=2.0e3, substeps=10):
        self.robot, self.k, self.b, self.substeps = robot, k, b, substeps
        self.normal = surface.J_phi_x[:2]
        self.c = surface.kernel_params()[2]
        self.q, self.qd = np.array(q0, float), np.zeros(robot.n)
        self.lam = 0.0

    def contact(self, q, qd):
        J = self.robot.jacobian(q)[:2]
        J_phi = self.normal @ J
        x = self.robot.fk(q)
        phi = self.normal @ np.array(x[:2]) + self.c
        lam = max(0.0, -self.k * phi - self.b * (J_phi @ qd)) if phi < 0 else 0.0
        return J_phi, lam

    def advance(self, tau, T):
        h = T / self.substeps
        for _ in range(self.substeps):
            J_phi, self.lam = self.contact(self.q, self.qd)
            rhs = tau - self.robot.N(self.q, self.qd) + J_phi * self.lam
            self.qd = self.qd + h * np.linalg.solve(self.robot.H(self.q), rhs)
            self.q = self.q + h * self.qd

    def read_encoders(self):
        return self.q.copy()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="seconds of paper-fig2-3")
    parser.add_argument("--no-pacing", action="store_true", help="run as fast as possible")
    args = parser.parse_args(argv)

    # the glitched read below is refused and the loop carries on: without the live default's
    # safety supervisor, which would trip on it and hold the arm (its safe action)
    scenario = sensorless.scenarios.load("paper-fig2-3", [f"duration={args.duration}",
                                                          "supervisor.enabled=false"])
    ctrl = sensorless.RealtimeController(scenario, budget=200e-6)  # 0.2 ms of the 1 ms period
    ctrl.warm_up()
    T = ctrl.control_period
    # the plant starts pressed in by lam_d(0) / k along the normal: in contact, at rest
    plant = WallPlant(ctrl.robot, sensorless.InclinedLine(scenario.surface.angle_deg,
                                                          scenario.surface.offset),
                      ctrl.start_pose)
    plant.q = ctrl.robot.ik(*(ctrl.x_des(0.0) - np.append(plant.normal, 0.0)
                              * ctrl.lam_des(0.0) / plant.k), elbow="up")
    ctrl.start(plant.read_encoders())

    errors, late, refused = [], 0, 0
    tick = time.perf_counter()
    for k in range(ctrl.n_steps):
        t = k * T
        q = plant.read_encoders()
        if k == 777:
            q[1] = math.nan  # a glitched read
        try:
            if k > 0 and k % 250 == 0:
                tau = ctrl.miss(t)  # the sample did not arrive in time
            else:
                tau = ctrl.step(t, q)
        except ImplausibleSample:
            refused += 1
            tau = ctrl.miss(t)
        plant.advance(tau.copy(), T)  # the drives hold tau over [t, t + T)
        if t >= 1.0:
            errors.append(abs(plant.lam - ctrl.lam_des(t)))
        if not args.no_pacing:
            tick += T
            if time.perf_counter() > tick:
                late += 1
            while time.perf_counter() < tick:
                pass
    print(f"steps {ctrl.n_steps}, missed {ctrl.missed} (refused {refused}), overruns "
          f"{ctrl.overruns} of the {ctrl.budget * 1e6:.0f} us budget, late periods {late}, "
          f"max |lam - lam_des| after 1 s {max(errors):.3f} N, lam_hat {ctrl.lam_hat:.2f} N "
          f"vs lam {plant.lam:.2f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
