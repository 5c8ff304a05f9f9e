"""Where a control step's time goes: the loop's kernels timed one kind at a time (issue 11).

    python benchmarks/loop_profile.py [SCENARIO ...] [--repeats 15]

For each scenario (default paper-fig2-3 and planar-5link-line) one run of `simulate` gives
the logged samples; each kernel group is then replayed over those 10,001 samples in its
own compiled loop, with the bundles of `loop_arguments` and the same compile options as
the loop (`kinds.NO_NRT`, borrowed arrays), so that what is measured is what the loop
runs:

  at + pose   rb.at(q) + rb.tool_pose: what each of the rows below includes once
  observer    rb.at(y) + estimate + advance (GPI: eq. 25 and H^-1 (tau - N))
  controller  rb.at(y) + control (the adaptive hybrid law, eqs. 28-32)
  plant       rb.at(q) + one RK4 step of the plant (4 contact-dynamics evaluations)
  loop        the whole closed loop (`loop.closed_loop`), for the sum's remainder:
              sampling, actuation, tool pose, logs, statistics, checks.

Medians (min) in ns per sample over `repeats` replays, in process CPU time (which the other
sessions sharing the host inflate less than wall time); the figure depends on the host's
load (the other sessions), the ratios between the rows much less.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from sensorless import scenarios
from sensorless.borrow import borrowed
from sensorless.controllers import control
from sensorless.kinds import NO_NRT
from sensorless.loop import closed_loop
from sensorless.observers import advance, estimate
from sensorless.robots import interface as rb
from sensorless.simulate import loop_arguments, prepare, simulate


@njit(**NO_NRT)
def _at(robot, surface, q, x):
    q, x = borrowed((q, x))
    acc = 0.0
    for k in range(q.shape[0]):
        kin = rb.at(robot, q[k])
        rb.tool_pose(robot, kin, q[k], x)
        acc += x[0]
    return acc


@njit(**NO_NRT)
def _observer(observer, robot, surface, p, q, tau, T, qd_hat, z_hat):
    observer, q, tau, qd_hat, z_hat = borrowed((observer, q, tau, qd_hat, z_hat))
    acc = 0.0
    for k in range(q.shape[0]):
        kin = rb.at(robot, q[k])
        acc += estimate(observer, robot, surface, kin, q[k], p, qd_hat, z_hat)
        advance(observer, robot, kin, q[k], tau[k], p, T)
    return acc


@njit(**NO_NRT)
def _controller(controller, robot, surface, q, qd_hat, lam_hat, q_des, qd_des, qdd_des,
                lam_des, T, z_hat, tau):
    controller, q, qd_hat, lam_hat = borrowed((controller, q, qd_hat, lam_hat))
    q_des, qd_des, qdd_des, lam_des, z_hat, tau = borrowed((q_des, qd_des, qdd_des, lam_des,
                                                           z_hat, tau))
    acc = 0.0
    for k in range(q.shape[0]):
        kin = rb.at(robot, q[k])
        control(controller, robot, surface, kin, q[k], qd_hat[k], lam_hat[k], z_hat,
                q_des[k], qd_des[k], qdd_des[k], lam_des[k], T, tau)
        acc += tau[0]
    return acc


@njit(**NO_NRT)
def _plant(robot, surface, q, qd, tau, p, params, h, work, q_next, qd_next):
    q, qd, tau, p, params = borrowed((q, qd, tau, p, params))
    work, q_next, qd_next = borrowed((work, q_next, qd_next))
    acc = 0.0
    for k in range(q.shape[0]):
        acc += rb.plant_step(robot, surface, rb.at(robot, q[k]), q[k], qd[k], tau[k], p,
                             params, h, work, q_next, qd_next)
    return acc


def _median_min(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        ts.append(time.process_time() - start)
    return float(np.median(ts)), float(np.min(ts))


def profile(name, repeats):
    scenario = scenarios.load(name)
    result = simulate(scenario)
    prep = prepare(scenario)
    n = prep.robot.n
    pose_size = rb.task_sizes(prep.robot)[1]
    steps = len(result.t)
    T = float(scenario.control_period)
    h = T / scenario.plant.substeps
    p = prep.p_schedule[0]
    refs = prep.references

    def at():
        a = loop_arguments(prep)
        _at(a.robot, a.surface, result.q, np.zeros(pose_size))  # 12 for a spatial arm

    def observer():
        a = loop_arguments(prep)
        _observer(a.observer, a.robot, a.surface, p, result.q, result.tau, T, np.zeros(n),
                  np.zeros(n))

    def controller():
        a = loop_arguments(prep)
        _controller(a.controller, a.robot, a.surface, result.q, result.qd_hat,
                    result.lam_hat, refs.q_des, refs.qd_des, refs.qdd_des, refs.lam_des, T,
                    np.zeros(n), np.zeros(n))

    def plant():
        a = loop_arguments(prep)
        _plant(a.robot, a.surface, result.q, result.qd, result.tau_applied, p, a.plant.params,
               h, a.plant.work, np.zeros(n), np.zeros(n))

    def loop():
        closed_loop(loop_arguments(prep))

    rows = {}
    for label, fn in (("at + pose", at), ("observer", observer), ("controller", controller), ("plant", plant),
                      ("loop", loop)):
        med, low = _median_min(fn, repeats)
        rows[label] = (1e9 * med / steps, 1e9 * low / steps)
    parts = sum(rows[k][1] for k in ("observer", "controller", "plant"))
    print(f"{name} (n = {n}, {steps} samples), ns per sample, median (min):")
    for label, (med, low) in rows.items():
        print(f"  {label:11s} {med:8.0f} ({low:.0f})")
    print(f"  rest of the loop (min): {rows['loop'][1] - parts:.0f}")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenarios", nargs="*", default=["paper-fig2-3", "planar-5link-line"])
    parser.add_argument("--repeats", type=int, default=15)
    opts = parser.parse_args(argv)
    for name in opts.scenarios:
        profile(name, opts.repeats)


if __name__ == "__main__":
    main()
