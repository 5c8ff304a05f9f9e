"""Cost of the `urdf` robot kind's compiled kernels for the Franka Panda (n = 7), against
Pinocchio's Python calls for the same quantities, in the same run.

    python benchmarks/urdf_kernels.py [--repeats 7] [--count 20000]

Ours: each kernel is called `count` times from a compiled loop on a slowly changing state
(so nothing is hoisted out of the loop), including `at(robot, q)` (the forward kinematics
shared by the kernels at one q), ns per call, median (min-max) over `repeats`; the arrays
are borrowed (`sensorless.borrow`) as the closed loop passes them.
Pinocchio: the Python call that gives the same quantity (crba, rnea, nonLinearEffects,
computeJointTorqueRegressor, computeJointJacobians + getFrameJacobian, ...), called
count / 10 times from Python, ns per call; "x" is Pinocchio / ours. Pinocchio's C++ is
not slower than ours: its Python call costs most of its time; the ratio is what a loop
written with Pinocchio's Python bindings pays per call.

Last: one closed-loop step's robot work as the issue 12 loop needs it (RK4: 4 stages of
at + tool pose + H + N + J + Jdot qd; the controller's at + regressor (7 x 77) + H + N +
J; the observer's H + N), in one compiled function, us per step, and what it implies for
`panda-table-circle` (10 s at 1 kHz = 10,000 steps) against the 60 ms target. The loop
itself (wip-spatial) adds its Cholesky solves, surface and logging on top.
Times are process CPU time (time.process_time).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from numba import njit

from sensorless.borrow import borrowed
from sensorless.robots import interface as rb
from sensorless.robots.urdf import UrdfRobotConfig

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})


@njit(cache=True)
def _bump(q):
    for i in range(q.shape[0]):
        q[i] += 1e-7


@njit(cache=True)
def run_at(robot, q, qd, p, count):
    robot, q, qd, p = borrowed((robot, q, qd, p,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        kin = rb.at(robot, q)
        acc += kin[0]
    return acc


@njit(cache=True)
def run_inertia(robot, q, qd, p, H, count):
    robot, q, qd, p, H = borrowed((robot, q, qd, p, H,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.inertia(robot, rb.at(robot, q), q, p, H)
        acc += H[0, 0]
    return acc


@njit(cache=True)
def run_nle(robot, q, qd, p, N, count):
    robot, q, qd, p, N = borrowed((robot, q, qd, p, N,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.nonlinear_forces(robot, rb.at(robot, q), q, qd, p, N)
        acc += N[0]
    return acc


@njit(cache=True)
def run_coriolis(robot, q, qd, p, C, count):
    robot, q, qd, p, C = borrowed((robot, q, qd, p, C,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.coriolis(robot, rb.at(robot, q), q, qd, p, C)
        acc += C[0, 0]
    return acc


@njit(cache=True)
def run_regressor(robot, q, qd, v, a, Y, count):
    robot, q, qd, v, a, Y = borrowed((robot, q, qd, v, a, Y,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.regressor(robot, rb.at(robot, q), q, qd, v, a, Y)
        acc += Y[0, 0]
    return acc


@njit(cache=True)
def run_jacobian(robot, q, J, count):
    robot, q, J = borrowed((robot, q, J,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.jacobian(robot, rb.at(robot, q), q, J)
        acc += J[0, 0]
    return acc


@njit(cache=True)
def run_jdqd(robot, q, qd, a, count):
    robot, q, qd, a = borrowed((robot, q, qd, a,))  # as the loop passes them
    acc = 0.0
    for _ in range(count):
        _bump(q)
        rb.jacobian_dot_qd(robot, rb.at(robot, q), q, qd, a)
        acc += a[0]
    return acc


@njit(cache=True)
def run_step(robot, q, qd, v, a, p, x, H, N, J, jd, Y, count):
    robot, q, qd, v, a, p, x, H, N, J, jd, Y = borrowed((robot, q, qd, v, a, p, x, H, N, J, jd, Y,))  # as the loop passes them
    """One loop step's robot kernels (module docstring)."""
    acc = 0.0
    n = q.shape[0]
    for _ in range(count):
        for stage in range(4):  # the plant's RK4 stages
            for i in range(n):
                q[i] += 1e-7
            kin = rb.at(robot, q)
            rb.tool_pose(robot, kin, q, x)
            rb.inertia(robot, kin, q, p, H)
            rb.nonlinear_forces(robot, kin, q, qd, p, N)
            rb.jacobian(robot, kin, q, J)
            rb.jacobian_dot_qd(robot, kin, q, qd, jd)
            acc += H[0, 0] + N[0] + J[0, 0] + jd[0] + x[0]
        for i in range(n):  # the sample y
            q[i] += 1e-7
        kin = rb.at(robot, q)
        rb.inertia(robot, kin, q, p, H)  # observer
        rb.nonlinear_forces(robot, kin, q, qd, p, N)
        rb.tool_pose(robot, kin, q, x)  # controller
        rb.jacobian(robot, kin, q, J)
        rb.jacobian_dot_qd(robot, kin, q, qd, jd)
        rb.regressor(robot, kin, q, qd, v, a, Y)
        rb.inertia(robot, kin, q, p, H)
        rb.nonlinear_forces(robot, kin, q, qd, p, N)
        acc += H[0, 0] + N[0] + J[0, 0] + jd[0] + Y[0, 0]
    return acc


def _ours(fn, args, count, repeats):
    fn(*args, 10)  # compile / load
    times = []
    for _ in range(repeats):
        t = time.process_time()
        fn(*args, count)
        times.append((time.process_time() - t) / count * 1e9)
    return float(np.median(times)), float(min(times)), float(max(times))


def _theirs(call, count, repeats):
    call()
    times = []
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(count):
            call()
        times.append((time.process_time() - t) / count * 1e9)
    return float(np.median(times)), float(min(times)), float(max(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--count", type=int, default=20000)
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    import pinocchio as pin

    arm = UrdfRobotConfig(**PANDA).build()
    robot = arm.bundle()
    n = arm.n
    rng = np.random.default_rng(0)
    q = 0.5 * (arm.q_min + arm.q_max) + rng.uniform(-0.3, 0.3, n)
    qd, v, a = (rng.normal(size=n) for _ in range(3))
    p = arm.p_nominal.copy()
    H, C = np.empty((n, n)), np.empty((n, n))
    N = np.empty(n)
    Y = np.empty((n, arm.n_params))
    J = np.empty((6, n))
    jd, x = np.empty(6), np.empty(12)
    model = arm.pin_model
    data = model.createData()
    fid = arm.tool_frame_id
    zero = np.zeros(n)

    def pin_jacobian():
        pin.computeJointJacobians(model, data, q)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    def pin_jdqd():
        pin.forwardKinematics(model, data, q, qd, zero)
        return pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    rows = [
        ("at (forward kinematics)", (run_at, (robot, q, qd, p)), None),
        ("H (crba)", (run_inertia, (robot, q, qd, p, H)), lambda: pin.crba(model, data, q)),
        ("N (rnea / nonLinearEffects)", (run_nle, (robot, q, qd, p, N)),
         lambda: pin.nonLinearEffects(model, data, q, qd)),
        ("C matrix (computeCoriolisMatrix)", (run_coriolis, (robot, q, qd, p, C)),
         lambda: pin.computeCoriolisMatrix(model, data, q, qd)),
        ("Y 7x77 Slotine-Li (computeJointTorqueRegressor, Y(q, qd, qdd) only)",
         (run_regressor, (robot, q, qd, v, a, Y)),
         lambda: pin.computeJointTorqueRegressor(model, data, q, qd, a)),
        ("J 6x7 (computeJointJacobians + getFrameJacobian)", (run_jacobian, (robot, q, J)),
         pin_jacobian),
        ("Jdot qd (forwardKinematics + getFrameClassicalAcceleration)",
         (run_jdqd, (robot, q, qd, jd)), pin_jdqd),
    ]
    out = {}
    print(f"Panda n = {n}, ns per call, median (min-max) of {args.repeats}; "
          f"ours x{args.count}, Pinocchio x{args.count // 10} from Python")
    for name, (fn, fargs), theirs in rows:
        ours = _ours(fn, fargs, args.count, args.repeats)
        line = f"  {name:<70} ours {ours[0]:8.0f} ({ours[1]:.0f}-{ours[2]:.0f})"
        row = {"ours_ns": ours}
        if theirs is not None:
            th = _theirs(theirs, max(args.count // 10, 1), args.repeats)
            line += f"   pinocchio {th[0]:8.0f}   x{th[0] / ours[0]:.1f}"
            row.update(pinocchio_ns=th, ratio=th[0] / ours[0])
        print(line)
        out[name] = row
    step = _ours(run_step, (robot, q, qd, v, a, p, x, H, N, J, jd, Y), max(args.count // 10, 1),
                 args.repeats)
    per_run = step[0] * 1e-9 * 10000 * 1e3
    print(f"  one loop step's robot kernels (4 RK4 stages + observer + controller): "
          f"{step[0] / 1e3:.2f} us ({step[1] / 1e3:.2f}-{step[2] / 1e3:.2f}); x 10,000 steps = "
          f"{per_run:.1f} ms of the 60 ms budget of panda-table-circle")
    out["step_us"] = [s / 1e3 for s in step]
    out["per_run_ms"] = per_run
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
