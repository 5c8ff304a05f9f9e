"""Cost of the planar arm's kernels (ns per evaluation) for n = 2, 3, 5, 8, and of its path IK.

    python benchmarks/planar_kernels.py [--repeats 7] [--count 200000]

Each kernel is called `count` times from a compiled loop on a slowly changing state (so
nothing is hoisted out of the loop), medians (min-max) over `repeats`. Baseline in the same
run: the CRS A465's closed-form kernels (n = 3), as ratios "x A465". Last: the inverse
kinematics of the proposed scenarios' paths (10,001 samples), us per sample.
Times are process CPU time (time.process_time), which the other sessions sharing the host
inflate less than wall time.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from numba import njit

from sensorless.plant import plant_params, rk4_step
from sensorless.robots import crs_a465 as a465
from sensorless.robots import planar
from sensorless.surfaces import InclinedLine
from sensorless.trajectories import QuinticMove


def _loop(kernel, kind):
    """A compiled loop calling `kernel` count times; kind: the argument pattern."""
    if kind == "H":
        @njit
        def run(c, q, qd, p, out, count):
            acc = 0.0
            for k in range(count):
                for i in range(q.shape[0]):
                    q[i] += 1e-7
                kernel(c, q, p, out)
                acc += out[0, 0]
            return acc
    elif kind == "N":
        @njit
        def run(c, q, qd, p, out, count):
            acc = 0.0
            for k in range(count):
                for i in range(q.shape[0]):
                    q[i] += 1e-7
                kernel(c, q, qd, p, out)
                acc += out[0]
            return acc
    elif kind == "Y":
        @njit
        def run(c, q, qd, p, out, count):
            acc = 0.0
            for k in range(count):
                for i in range(q.shape[0]):
                    q[i] += 1e-7
                kernel(c, q, qd, qd, p, out)  # p stands in for qdd_r: same length n here
                acc += out[0, 0]
            return acc
    elif kind == "P":  # plant_terms: pose, H, N, J, Jdot qd in one call
        @njit
        def run(c, q, qd, p, out, count):
            n = q.shape[0]
            x, H, N, J, a = np.empty(3), np.empty((n, n)), np.empty(n), np.empty((3, n)), np.empty(3)
            acc = 0.0
            for k in range(count):
                for i in range(n):
                    q[i] += 1e-7
                kernel(c, q, qd, p, x, H, N, J, a)
                acc += H[0, 0] + N[0]
            return acc
    else:  # J
        @njit
        def run(c, q, qd, p, out, count):
            acc = 0.0
            for k in range(count):
                for i in range(q.shape[0]):
                    q[i] += 1e-7
                kernel(c, q, out)
                acc += out[0, 0]
            return acc
    return run


# The A465's kernels take no constants: adapters with the planar signature.
@njit
def _a465_H(c, q, p, out):
    a465.inertia(q, p, out)


@njit
def _a465_N(c, q, qd, p, out):
    a465.nonlinear_forces(q, qd, p, out)


@njit
def _a465_Y(c, q, qd, v, a, out):
    a465.regressor(q, qd, v, a, out)


@njit
def _a465_J(c, q, out):
    a465.jacobian(q, out)


def _jdqd_as_N(kernel):
    @njit
    def adapted(c, q, qd, p, out):
        kernel(c, q, qd, out)
    return adapted


def _pose_as_N(kernel):
    @njit
    def adapted(c, q, qd, p, out):
        kernel(c, q, out)
    return adapted


@njit(error_model="numpy")
def _cholesky_solve(L, vec, n):
    """vec <- (L L^T)^-1 vec."""
    for i in range(n):
        acc = vec[i]
        for k in range(i):
            acc -= L[i, k] * vec[k]
        vec[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = vec[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * vec[k]
        vec[i] = acc / L[i, i]


@njit(error_model="numpy")
def _constrained_acceleration(c, q, qd, tau, p, normal, offset, alpha, x, H, N, J, a, L, u, w,
                              J_phi, qdd):
    """Spec §6's constrained dynamics on a line with plant_terms and a Cholesky solve:
    the plant's share of a closed-loop step (an estimate for the loop, not the loop's code)."""
    n = q.shape[0]
    planar.plant_terms(c, q, qd, p, x, H, N, J, a)
    for i in range(n):  # Cholesky H = L L^T
        for j in range(i + 1):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
    # u = H^-1 (tau - N), w = H^-1 J_phi^T
    for i in range(n):
        u[i] = tau[i] - N[i]
        J_phi[i] = w[i] = normal[0] * J[0, i] + normal[1] * J[1, i]
    _cholesky_solve(L, u, n)
    _cholesky_solve(L, w, n)
    phi = normal[0] * x[0] + normal[1] * x[1] + offset
    phidot = 0.0
    num = normal[0] * a[0] + normal[1] * a[1] + alpha * alpha * phi
    den = 0.0
    for i in range(n):
        phidot += J_phi[i] * qd[i]
        num += J_phi[i] * u[i]
        den += J_phi[i] * w[i]
    lam = -(num + 2.0 * alpha * phidot) / den
    for i in range(n):
        qdd[i] = u[i] + w[i] * lam
    return lam


@njit(error_model="numpy")
def _rk4_steps(c, q, qd, tau, p, normal, offset, h, count):
    n = q.shape[0]
    x, H, N, J, a = np.empty(3), np.empty((n, n)), np.empty(n), np.empty((3, n)), np.empty(3)
    L = np.zeros((n, n))
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    qs, qds, u, w, J_phi = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    q0, qd0 = q.copy(), qd.copy()
    total = 0.0
    for _ in range(count):  # the same state each step: the cost of one step, nothing else
        total += _constrained_acceleration(c, q0, qd0, tau, p, normal, offset, 50.0,
                                           x, H, N, J, a, L, u, w, J_phi, k1)
        for stage in range(3):
            f = 1.0 if stage == 2 else 0.5
            kin = k1 if stage == 0 else k2 if stage == 1 else k3
            kout = k2 if stage == 0 else k3 if stage == 1 else k4
            for i in range(n):
                qs[i] = q0[i] + f * h * qd0[i]
                qds[i] = qd0[i] + f * h * kin[i]
            _constrained_acceleration(c, qs, qds, tau, p, normal, offset, 50.0,
                                      x, H, N, J, a, L, u, w, J_phi, kout)
    return total


@njit
def _a465_steps(q, qd, tau, p, surface, params, h, count):
    q_next, qd_next = np.empty(3), np.empty(3)
    total = 0.0
    for _ in range(count):
        total += rk4_step(q, qd, tau, p, surface, params, h, q_next, qd_next)
    return total


def _time(run, args, repeats, count):
    run(*args, 10)
    times = []
    for _ in range(repeats):
        start = time.process_time()
        run(*args, count)
        times.append((time.process_time() - start) / count * 1e9)
    return float(np.median(times)), min(times), max(times)


def _arm(n, rng):
    return planar.PlanarArm(planar.PlanarArmConfig(
        lengths=rng.uniform(0.1, 0.4, n), masses=rng.uniform(0.5, 5, n),
        com=rng.uniform(-0.05, 0.2, (n, 2)), inertias=rng.uniform(0.01, 0.2, n),
        friction=rng.uniform(0, 2, n), q_min_deg=[-170.0] * n, q_max_deg=[170.0] * n))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--count", type=int, default=200_000)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(1)
    import os
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    kinds = {"H": ("inertia", _a465_H), "N": ("nonlinear_forces", _a465_N),
             "Y": ("regressor", _a465_Y), "J": ("jacobian", _a465_J)}
    shapes = {"H": lambda n, npar: (n, n), "N": lambda n, npar: (n,),
              "Y": lambda n, npar: (n, npar), "J": lambda n, npar: (3, n)}
    base = {}
    q3 = rng.uniform(-1, 1, 3)
    for kind, (_, a465_kernel) in kinds.items():
        out = np.zeros(shapes[kind](3, 15))
        p = a465.P_NOMINAL if kind != "Y" else rng.normal(size=3)
        base[kind] = _time(_loop(a465_kernel, kind),
                           (np.zeros(1), q3.copy(), rng.normal(size=3), p, out), args.repeats,
                           args.count)
    print(f"{'kernel':<8}{'A465 (closed form)':>22}" + "".join(f"{'n = ' + str(n):>24}"
                                                            for n in (2, 3, 5, 8)))
    for kind, (name, _) in kinds.items():
        row = f"{kind:<8}{base[kind][0]:>10.1f} ns ({base[kind][1]:.0f}-{base[kind][2]:.0f})"
        for n in (2, 3, 5, 8):
            arm = _arm(n, rng)
            out = np.zeros(shapes[kind](n, arm.n_params))
            p = arm.p_nominal if kind != "Y" else rng.normal(size=n)
            med, lo, hi = _time(_loop(arm.kernels[name], kind),
                                (arm.constants, rng.uniform(-1, 1, n), rng.normal(size=n), p,
                                 out), args.repeats, args.count)
            row += f"{med:>9.1f} ns {med / base[kind][0]:>4.1f}x A465"
        print(row)
    print("(ratios: the planar kernel's median over the A465 closed form's, same run)")
    row = f"{'H+N+J+a':<8}{'(separate calls)':>22}"
    fused = f"{'fused':<8}{'plant_terms':>22}"
    for n in (2, 3, 5, 8):
        arm = _arm(n, rng)
        q, qd = rng.uniform(-1, 1, n), rng.normal(size=n)
        total = 0.0
        for kind, name in (("H", "inertia"), ("N", "nonlinear_forces"), ("J", "jacobian"),
                           ("N", "jacobian_dot_qd"), ("N", "tool_pose")):
            out = np.zeros((n, n) if kind == "H" else (3, n) if kind == "J" else (max(n, 3),))
            kernel = arm.kernels[name]
            if name == "jacobian_dot_qd":
                out = np.zeros(3)
                kernel = _jdqd_as_N(kernel)
            elif name == "tool_pose":
                out = np.zeros(3)
                kernel = _pose_as_N(kernel)
            total += _time(_loop(kernel, kind), (arm.constants, q.copy(), qd, arm.p_nominal, out),
                           args.repeats, args.count)[0]
        med = _time(_loop(arm.kernels["plant_terms"], "P"),
                    (arm.constants, q.copy(), qd, arm.p_nominal, None), args.repeats,
                    args.count)[0]
        row += f"{total:>9.1f} ns {'':>9}"
        fused += f"{med:>9.1f} ns {med / total:>4.2f}x sep."
    print(row)
    print(fused)
    surface = InclinedLine()
    arm5 = planar.PlanarArm(planar.PlanarArmConfig.from_table(planar.PLANAR_5LINK))
    _, q_path, _, _ = planar.line_references(arm5, surface, QuinticMove(), np.zeros(1))
    rk4 = []
    for _ in range(args.repeats):
        q, qd = q_path[0].copy(), np.zeros(5)
        tau = arm5.g(q) - 50.0 * (surface.J_phi_x @ arm5.jacobian(q))
        nx, ny, c = surface.kernel_params()
        _rk4_steps(arm5.constants, q, qd, tau, arm5.p_nominal, np.array([nx, ny]), c, 1e-3, 10)
        start = time.process_time()
        _rk4_steps(arm5.constants, q, qd, tau, arm5.p_nominal, np.array([nx, ny]), c, 1e-3,
                   args.count // 10)
        rk4.append((time.process_time() - start) / (args.count // 10) * 1e6)
    a465_rk4 = []
    robot = a465.CRSA465()
    q3 = robot.ik(*surface.point(0.45), np.radians(-22.0))
    tau3 = robot.g(q3) - surface.J_phi(robot, q3) * 50.0
    plant_args = (q3, np.zeros(3), tau3, robot.p_nominal, surface.kernel_params(),
                  plant_params(3), 1e-3)
    _a465_steps(*plant_args, 10)
    for _ in range(args.repeats):
        start = time.process_time()
        _a465_steps(*plant_args, args.count // 10)
        a465_rk4.append((time.process_time() - start) / (args.count // 10) * 1e6)
    ratio = np.median(rk4) / np.median(a465_rk4)
    print(f"RK4 step of a constrained 5-link plant (4 x plant_terms + Cholesky): "
          f"{np.median(rk4):.3f} us ({min(rk4):.3f}-{max(rk4):.3f}), {ratio:.1f}x the A465's "
          f"plant.rk4_step ({np.median(a465_rk4):.3f} us) in the same run")
    t = np.arange(10001) * 1e-3
    for name, scenario in planar.SCENARIOS.items():
        arm = planar.PlanarArm(planar.PlanarArmConfig.from_table(scenario["robot"]))
        traj = scenario["trajectory"]
        move = QuinticMove(s_start=traj["s_start"], length=traj["length"],
                           duration=traj["duration"], phi_tool_deg=traj.get("phi_tool_deg", -22.0))
        m = traj["task_dims"]
        x, xd, xdd = planar.line_path(InclinedLine(), move, t, m)
        q_c = 0.5 * (arm.q_min + arm.q_max)
        w = 1.0 / (arm.q_max - arm.q_min) ** 2
        out = [np.empty((len(t), arm.n)) for _ in range(3)] + [np.empty(len(t))]
        times = []
        for _ in range(args.repeats):
            start = time.process_time()
            status = planar.solve_path(arm.constants, m, x, xd, xdd, t, -1.0, q_c, q_c, w, *out)
            times.append((time.process_time() - start) / len(t) * 1e6)
        print(f"IK {name}: {np.median(times):.3f} us per sample ({min(times):.3f}-"
              f"{max(times):.3f}), 10,001 samples, {status[2]} Newton steps")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
