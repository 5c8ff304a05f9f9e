"""`panda-table-circle` in the compiled loop, against the same loop written with
Pinocchio's Python bindings, and a batch of 100 Panda variants (issue 12's speed targets).

    python benchmarks/spatial.py [--repeats 5] [--baseline-steps 500] [--batch 100]

(a) ours: `closed_loop` on the scenario's prepared arguments (10 s at 1 kHz, RK4, logs
    kept), ms per run, median (min-max) over `repeats`; references (the IK) are prepared
    once before, as `simulate` caches them per process. Target <= 60 ms.
(b) baseline: the same loop (sample -> GPI k = 2 -> adaptive hybrid law -> RK4 plant on the
    table with Baumgarte) in Python, with Pinocchio for every dynamics quantity: the plant's
    4 RK4 stages each call crba + nonLinearEffects + the frame Jacobian and classical
    acceleration; the observer crba + nonLinearEffects; the controller the frame Jacobian,
    its time variation, crba, computeCoriolisMatrix, computeGeneralizedGravity and
    computeJointTorqueRegressor (Y (7 x 70) for p_hat's update). It runs `baseline-steps`
    steps and is scaled to 10,000 (its cost per step is constant). Ratio target >= 8x.
(c) batch: `simulate_batch` of `batch` Panda variants (model_error seeds: each member's
    controller starts from a different 10 % perturbation of the parameters), runs per
    second on all numba threads. Target >= 30 runs/s on 2 cores. The references (IK over
    the 10,001 samples, about 0.5 s) are built by a first batch on the path and kept for
    the process (as simulate() keeps them); the members' preparation (Python, serial) is
    timed on its own, and "runs/s on 2 idle cores" = members / (preparation CPU + the rest
    of the batch's CPU / 2), what two otherwise idle cores would give.
(d) simulate() of panda-table-circle end to end against its compiled loop alone (target
    <= 1.25x): `rounds` rounds, each timing one call of the loop (fresh arguments, as (a)),
    of simulate() of the scenario run before (its loop state kept: simulate._RUNS) and of
    simulate() of a scenario not run before (a 1 % model error of a new seed each call:
    validated and built anew, references kept), in reverse order every other round;
    medians of the per-round ratios (a slow spell of the host hits the three alike).
    `--only-simulate` runs (d) alone.
Times: (a), (b) and (d) process CPU time (time.process_time: one thread each; (a) also wall),
(c) wall clock (time.perf_counter, its threads in parallel) and CPU; the machine's load
(printed) shows in the wall figures most.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time

import numpy as np


def ours(repeats):
    from sensorless import scenarios
    from sensorless.loop import closed_loop
    from sensorless.simulate import loop_arguments, prepare

    prep = prepare(scenarios.load("panda-table-circle"))
    closed_loop(loop_arguments(prep))  # compile / load the cache
    times, walls = [], []
    for _ in range(repeats):
        args = loop_arguments(prep)
        start, wall = time.process_time(), time.perf_counter()
        n_done, status, _ = closed_loop(args)
        times.append(time.process_time() - start)
        walls.append(time.perf_counter() - wall)
        assert status == 0 and n_done == len(prep.t)
    return prep, times, walls


def baseline(prep, steps):
    """The loop in Python + Pinocchio (module docstring (b)); seconds for `steps` steps."""
    import pinocchio as pin

    robot = prep.robot
    model, data = robot.pin_model, robot.pin_model.createData()
    fid = robot.tool_frame_id
    sc = prep.scenario
    refs = prep.references
    T = sc.control_period
    n = robot.n
    K_d, L = np.asarray(sc.controller.K_d), np.asarray(sc.controller.L)
    eta, mu = sc.controller.eta, sc.controller.mu
    normal = np.array(sc.surface.normal, float)
    c = -normal @ np.array(sc.surface.point, float)
    alpha = sc.plant.baumgarte
    D = robot.p_nominal[10 * n:]
    # GPI k = 2 from observers.gpi: the scenario's gains
    obs = sc.observer.build(robot, T, refs.q_des[0])
    lam0, lam1, lam2, lam3 = obs.params[1:5]  # k = 2: the same gains for every joint

    def dyn(q, qd, tau):
        H = pin.crba(model, data, q)
        b = pin.nonLinearEffects(model, data, q, qd) + D * qd
        pin.forwardKinematics(model, data, q, qd, np.zeros(n))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        p = data.oMf[fid].translation
        J_phi = normal @ J
        phi = normal @ p + c
        phidot = J_phi @ qd
        Hinv_f = np.linalg.solve(H, tau - b)
        Hinv_J = np.linalg.solve(H, J_phi)
        lam = -(J_phi @ Hinv_f + normal @ a + 2 * alpha * phidot + alpha**2 * phi) / (J_phi @ Hinv_J)
        return Hinv_f + Hinv_J * lam, lam

    q = refs.q_des[0].copy()
    qd = np.zeros(n)
    x1, x2, z, z2 = q.copy(), np.zeros(n), np.zeros(n), np.zeros(n)
    p_hat = prep.p_believed[:10 * n].copy()
    dF = 0.0
    start = time.process_time()
    for k in range(steps):
        y = q.copy()
        # observer: z = H^-1 J_phi^T lam estimate; lam_hat by eq. (25)
        H = pin.crba(model, data, y)
        nle = pin.nonLinearEffects(model, data, y, x2) + D * x2
        e_o = y - x1
        pin.computeJointJacobians(model, data, y)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        lam_hat = float(normal @ np.linalg.lstsq(J.T, H @ z, rcond=None)[0][:3])
        # controller (eqs. 28-32)
        pin.computeJointJacobiansTimeVariation(model, data, y, x2)
        Jd = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        J_phi, J_phi_dot = normal @ J[:3], normal @ Jd[:3]
        P = np.outer(J_phi, J_phi) / (J_phi @ J_phi)
        Q = np.eye(n) - P
        e, edot = y - refs.q_des[k], x2 - refs.qd_des[k]
        dlam = lam_hat - refs.lam_des[k]
        qd_r = Q @ (refs.qd_des[k] - L * e) + eta * J_phi * dF
        s = Q @ (edot + L * e) - eta * J_phi * dF
        qdd_r = Q @ (refs.qdd_des[k] - L * edot) + eta * (J_phi_dot * dF + J_phi * dlam)
        Hc = pin.crba(model, data, y)
        C = pin.computeCoriolisMatrix(model, data, y, x2)
        g = pin.computeGeneralizedGravity(model, data, y)
        Y = pin.computeJointTorqueRegressor(model, data, y, x2, qdd_r)
        tau = -K_d * s + Hc @ qdd_r + C @ qd_r + g + D * x2 - J_phi * (refs.lam_des[k] - mu * dF)
        p_hat -= T * 0.5 * (Y.T @ s)
        dF += T * dlam
        # observer update (GPI k = 2, eqs. 15-17, forward Euler)
        f = np.linalg.solve(H, tau - nle)
        x1, x2, z, z2 = (x1 + T * (x2 + lam3 * e_o), x2 + T * (f + z + lam2 * e_o),
                         z + T * (z2 + lam1 * e_o), z2 + T * lam0 * e_o)
        # plant: one RK4 step
        a1, lam = dyn(q, qd, tau)
        a2, _ = dyn(q + 0.5 * T * qd, qd + 0.5 * T * a1, tau)
        a3, _ = dyn(q + 0.5 * T * (qd + 0.5 * T * a1), qd + 0.5 * T * a2, tau)
        a4, _ = dyn(q + T * (qd + 0.5 * T * a2), qd + T * a3, tau)
        q = q + T / 6 * (qd + 2 * (qd + 0.5 * T * a1) + 2 * (qd + 0.5 * T * a2) + qd + T * a3)
        qd = qd + T / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return time.process_time() - start


def batch(count):
    """(wall s, CPU s, CPU s of preparing the members alone, the first batch's wall s)."""
    from sensorless import scenarios
    from sensorless.batch import simulate_batch
    from sensorless.simulate import SharedWithProcess, prepare_with_arguments

    base = scenarios.load("panda-table-circle")
    members = [dataclasses.replace(base, model_error=dataclasses.replace(
        base.model_error, relative=0.1, seed=i)) for i in range(count)]
    start = time.perf_counter()
    simulate_batch(members[:2])  # compile / load the cache; the references by IK, kept
    first = time.perf_counter() - start
    shared = SharedWithProcess()
    cpu = time.process_time()
    for member in members:  # what simulate_batch does before its parallel call, serially
        prepare_with_arguments(member, shared=shared)
    prepare_cpu = time.process_time() - cpu
    start, cpu = time.perf_counter(), time.process_time()
    out = simulate_batch(members)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    assert np.all(out.complete), "a batch member diverged"
    return elapsed, cpu, prepare_cpu, first


def simulate_ratio(rounds):
    """(d): per-round CPU times of the loop, simulate() repeated and simulate() new."""
    from sensorless import scenarios, simulate
    from sensorless.loop import closed_loop
    from sensorless.simulate import loop_arguments, prepare

    scenario = scenarios.load("panda-table-circle")
    prep = prepare(scenario)
    seeds = iter(range(1, 1 << 30))

    def new_scenario():
        return dataclasses.replace(scenario, model_error=dataclasses.replace(
            scenario.model_error, relative=0.01, seed=next(seeds)))

    def timed(fn, make):
        arg = make()
        start = time.process_time()
        fn(arg)
        return time.process_time() - start

    calls = {"loop": lambda: timed(closed_loop, lambda: loop_arguments(prep)),
             "simulate_repeated": lambda: timed(simulate, lambda: scenario),
             "simulate_new": lambda: timed(simulate, new_scenario)}
    for call in calls.values():
        call()  # compile / load the caches, build the references
    times = {name: [] for name in calls}
    for r in range(rounds):
        for name in (list(calls) if r % 2 == 0 else list(calls)[::-1]):
            times[name].append(calls[name]())
    loop = np.asarray(times["loop"])
    out = {f"{name}_ms": 1e3 * float(np.median(ts)) for name, ts in times.items()}
    for name in ("simulate_repeated", "simulate_new"):
        ratios = np.asarray(times[name]) / loop
        out[f"ratio_{name}_over_loop"] = {"median": float(np.median(ratios)),
                                          "min": float(np.min(ratios)),
                                          "max": float(np.max(ratios))}
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=20, help="rounds of (d)")
    parser.add_argument("--only-simulate", action="store_true", help="run (d) alone")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline-steps", type=int, default=500)
    parser.add_argument("--batch", type=int, default=100)
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    d = simulate_ratio(args.rounds)
    print(f"(d) simulate() of panda-table-circle / its loop ({d['loop_ms']:.1f} ms CPU): "
          f"{d['ratio_simulate_repeated_over_loop']['median']:.3f}x repeated, "
          f"{d['ratio_simulate_new_over_loop']['median']:.3f}x a new scenario (medians of "
          f"{args.rounds} paired rounds; ranges {d['ratio_simulate_repeated_over_loop']['min']:.2f}-"
          f"{d['ratio_simulate_repeated_over_loop']['max']:.2f}, "
          f"{d['ratio_simulate_new_over_loop']['min']:.2f}-"
          f"{d['ratio_simulate_new_over_loop']['max']:.2f}); target <= 1.25x")
    if args.only_simulate:
        print(json.dumps({"simulate": d, "loads": [load_before, *os.getloadavg()]}))
        return
    prep, times, walls = ours(args.repeats)
    ms = 1e3 * np.median(times)
    print(f"(a) panda-table-circle loop: {ms:.1f} ms CPU per run (median of {args.repeats}; "
          f"{1e3 * min(times):.1f}-{1e3 * max(times):.1f}; wall {1e3 * np.median(walls):.1f}); "
          "target <= 60 ms")
    base_s = baseline(prep, args.baseline_steps) * len(prep.t) / args.baseline_steps
    print(f"(b) the same loop in Python + Pinocchio: {base_s * 1e3:.0f} ms CPU per run "
          f"({args.baseline_steps} steps scaled to {len(prep.t)}); ratio "
          f"{base_s * 1e3 / ms:.1f}x (target >= 8x)")
    elapsed, cpu, prepare_cpu, first = batch(args.batch)
    per_member = cpu / args.batch
    print(f"(c) batch of {args.batch} Panda variants: {args.batch / elapsed:.1f} runs/s wall "
          f"({elapsed:.2f} s on {os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}); "
          f"{per_member * 1e3:.1f} ms CPU per member, of which {prepare_cpu / args.batch * 1e3:.1f}"
          f" ms its (serial) preparation: {args.batch / (prepare_cpu + (cpu - prepare_cpu) / 2):.1f}"
          " runs/s on 2 idle cores; target >= 30 runs/s on 2 cores. The first batch on the "
          f"path also builds the references by IK: {first:.2f} s wall (2 members)")
    print(json.dumps({"loop_ms": ms, "loop_wall_ms": 1e3 * np.median(walls),
                      "baseline_ms": base_s * 1e3, "ratio": base_s * 1e3 / ms,
                      "batch_runs_per_s_wall": args.batch / elapsed,
                      "batch_cpu_ms_per_member": per_member * 1e3,
                      "batch_prepare_cpu_ms_per_member": prepare_cpu / args.batch * 1e3,
                      "batch_runs_per_s_2_idle_cores": args.batch / (prepare_cpu + (cpu - prepare_cpu) / 2),
                      "first_batch_wall_s": first, "simulate": d,
                      "loads": [load_before, *os.getloadavg()]}))


if __name__ == "__main__":
    main()
