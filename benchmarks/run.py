"""Performance benchmarks of sensorless (issue 4). Run from the repository root:

    python benchmarks/run.py            # everything, a few minutes; writes benchmarks/results.json
    python benchmarks/run.py --quick    # fewer repeats, shorter batch and memory runs

Prints a table and writes the measurements (with the machine and versions) as JSON. Every
figure is a median over repeats with min-max, and every comparison is a ratio of two
figures measured in this same run:

(a) the compiled closed loop (`loop.closed_loop`) on paper-fig2-3: 10 s at 1 kHz, RK4 plant;
(b) the same closed loop with the plant on Pinocchio's constrained forward dynamics
    (`pin.forwardDynamics` with the surface's J_phi and gamma, RK4) and our observer +
    controller called once per step from Python through the per-step API;
(c) the same with the plant integrated by scipy.integrate.solve_ivp between control
    instants (zero-order hold), observer + controller through the per-step API;
(d) start-up: a fresh process `sensorless run paper-fig2-3 --out TMP`, warm and cold cache;
(e) per-step API latency over 100,000 calls, with and without the per-call budget timer,
    and where it goes: the same compiled step from a compiled loop, an empty Python method
    call, an empty compiled function through step's entry point (the step of git d33dc3e,
    before the checks and the issue 11 loop, measured 0.90 us; a frozen copy of it cannot
    run on the new loop, so it is no longer timed side by side);
(h) the closed loop with the plant in MuJoCo (`plant.engine = "mujoco"`, 4 MuJoCo steps per
    control period) against (a)'s compiled plant, paper-fig2-3, and on panda-table-circle
    (a URDF arm; process CPU time) against our compiled plant on it;
(f) batch throughput on 1 and 2 threads, and peak memory of 10,000 scenarios, keep="metrics";
(g) the arithmetic lower bound of one control step and our time as a multiple of it.

Optional dependency: Pinocchio, `pip install -e .[bench]` (or `pip install pin`); without
it (b) is reported as skipped. Benchmarks are not unit tests: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCENARIO = "paper-fig2-3"


# --- helpers ---------------------------------------------------------------------------------

def summary(samples, unit_scale=1.0) -> dict:
    """median / min / max of `samples` (seconds), scaled, and the repeat count."""
    values = np.asarray(samples, float) * unit_scale
    return {"median": float(np.median(values)), "min": float(values.min()),
            "max": float(values.max()), "repeats": int(len(values))}


def time_calls(fn, repeats, warmup=1):
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return samples


def machine() -> dict:
    import numba
    import scipy

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                  text=True, cwd=ROOT, timeout=5).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "src"], capture_output=True,
                                    text=True, cwd=ROOT, timeout=5).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        revision, dirty = "unknown", False
    try:
        import pinocchio
        pin_version = pinocchio.__version__
    except ImportError:
        pin_version = None
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "numba_threads": numba.config.NUMBA_NUM_THREADS,
            "numba_threading_layer": numba.config.THREADING_LAYER, "scipy": scipy.__version__,
            "pinocchio": pin_version, "git_revision": revision + ("+local changes" if dirty else ""),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "load_average_at_start": os.getloadavg()}


def _paper():
    from sensorless import scenarios
    return scenarios.load(SCENARIO)


# --- (a) the compiled closed loop -------------------------------------------------------------

def bench_compiled(repeats) -> dict:
    from sensorless import simulate
    from sensorless.loop import closed_loop
    from sensorless.simulate import loop_arguments, prepare

    scenario = _paper()
    prep = prepare(scenario)
    loop_samples = []
    for _ in range(repeats + 1):  # the first call loads the compiled code from the cache
        args = loop_arguments(prep)  # fresh state and logs, as simulate makes them
        start = time.perf_counter()
        closed_loop(args)
        loop_samples.append(time.perf_counter() - start)
    simulate_samples = time_calls(lambda: simulate(scenario), max(3, repeats // 3))
    steps = len(prep.t)
    loop = summary(loop_samples[1:])
    return {"steps": steps, "closed_loop_s": loop, "simulate_s": summary(simulate_samples),
            "per_step_ns": loop["median"] / steps * 1e9}


# --- (g) the arithmetic lower bound -----------------------------------------------------------

def _throughput_kernels():
    from numba import njit

    @njit(cache=True)
    def add_mul(n, x):  # 8 independent chains of one multiply and one add: the FP ports' rate
        a0, a1, a2, a3, a4, a5, a6, a7 = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
        m, c = x[8], x[9]
        for _ in range(n):
            a0 = a0 * m + c
            a1 = a1 * m - c
            a2 = a2 * m + c
            a3 = a3 * m - c
            a4 = a4 * m + c
            a5 = a5 * m - c
            a6 = a6 * m + c
            a7 = a7 * m - c
        return a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7

    @njit(cache=True)
    def divide(n, x):  # four independent divisions per iteration: the divider's rate
        s0 = s1 = s2 = s3 = 0.0
        d = x[0]
        for i in range(n):
            f = i + 1.0
            s0 += d / f
            s1 += (d + 1.0) / (f + 0.5)
            s2 += (d + 2.0) / (f + 0.25)
            s3 += (d + 3.0) / (f + 0.75)
        return s0 + s1 + s2 + s3

    @njit(cache=True)
    def sin_cos(n, x):  # eight independent sin/cos pairs per iteration (numba calls sincos)
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
        for i in range(n):
            y = x[0] + i * 1e-4
            s0 += math.sin(y) * math.cos(y)
            s1 += math.sin(y + 0.1) * math.cos(y + 0.1)
            s2 += math.sin(y + 0.2) * math.cos(y + 0.2)
            s3 += math.sin(y + 0.3) * math.cos(y + 0.3)
            s4 += math.sin(y + 0.4) * math.cos(y + 0.4)
            s5 += math.sin(y + 0.5) * math.cos(y + 0.5)
            s6 += math.sin(y + 0.6) * math.cos(y + 0.6)
            s7 += math.sin(y + 0.7) * math.cos(y + 0.7)
        return s0 + s1 + s2 + s3 + s4 + s5 + s6 + s7

    @njit(cache=True)
    def hypot(n, x):
        s0 = s1 = 0.0
        for i in range(n):
            s0 += math.hypot(x[0] + i * 1e-6, x[1])
            s1 += math.hypot(x[2] + i * 1e-6, x[3])
        return s0 + s1

    return add_mul, divide, sin_cos, hypot


def bench_lower_bound(per_step_ns) -> dict:
    counted = subprocess.run([sys.executable, str(HERE / "opcount.py")], capture_output=True,
                             text=True, cwd=ROOT, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    if counted.returncode:
        raise RuntimeError(f"opcount.py failed:\n{counted.stderr}")
    counts = json.loads(counted.stdout)["per_step"]
    add_mul, divide, sin_cos, hypot = _throughput_kernels()
    x = np.linspace(0.5, 1.0, 10)
    x[8], x[9] = 0.999999, 1e-7
    n = 5_000_000

    def rate(kernel, n, ops_per_iteration):
        kernel(10, x)
        return min(time_calls(lambda: kernel(n, x), 5, warmup=0)) / (n * ops_per_iteration)

    seconds = {"add_mul": rate(add_mul, n, 16), "div": rate(divide, n // 2, 4),
               "sin_cos_pair": rate(sin_cos, n // 20, 8), "hypot": rate(hypot, n // 4, 2)}
    # add, sub, mul, sign changes and comparisons all issue on the same two FP ports
    groups = {"add_mul": sum(counts.get(k, 0.0) for k in ("add", "mul", "sign", "compare")),
              "div": counts.get("div", 0.0),
              "sin_cos_pair": max(counts.get("sin", 0.0), counts.get("cos", 0.0)),
              "hypot": counts.get("hypot", 0.0)}
    unknown = set(counts) - {"add", "mul", "sign", "compare", "div", "sin", "cos", "hypot"}
    if unknown:
        raise RuntimeError(f"no throughput measured for {sorted(unknown)}")
    arithmetic_ns = sum(groups[k] * seconds[k] for k in ("add_mul", "div", "hypot")) * 1e9
    transcendental_ns = groups["sin_cos_pair"] * seconds["sin_cos_pair"] * 1e9
    # the bound: each operation at its measured throughput, one after the other. The
    # transcendental calls could overlap part of their latency with the arithmetic (they
    # share the FP ports), so the strict floor is the larger of the two parts.
    bound_ns = arithmetic_ns + transcendental_ns
    return {"counts_per_step": counts, "grouped_per_step": groups,
            "seconds_per_op": seconds, "scalar_gflops": 1e-9 / seconds["add_mul"],
            "arithmetic_ns_per_step": arithmetic_ns, "transcendental_ns_per_step": transcendental_ns,
            "bound_ns_per_step": bound_ns, "strict_floor_ns_per_step": max(arithmetic_ns, transcendental_ns),
            "ours_ns_per_step": per_step_ns, "ratio": per_step_ns / bound_ns,
            "ratio_to_strict_floor": per_step_ns / max(arithmetic_ns, transcendental_ns)}


# --- (b) Pinocchio plant, (c) solve_ivp plant: per-step API from Python -------------------------

def _python_loop(scenario, integrate):
    """The closed loop in Python: per-step API for observer + controller, `integrate`
    advancing (q, qd) over one control period with tau held; returns q and lam logs."""
    from sensorless.realtime import RealtimeController
    from sensorless.simulate import prepare

    ctrl = RealtimeController(scenario)
    T = ctrl.control_period
    q, qd = prepare(scenario).references.q_des[0].copy(), np.zeros(3)  # spec §5
    q_log = np.empty((ctrl.n_steps, 3))
    lam_log = np.empty(ctrl.n_steps)
    for k in range(ctrl.n_steps):
        tau = ctrl.step(k * T, q).copy()  # ideal sensing: y_k = q(t_k)
        q_log[k] = q
        q, qd, lam_log[k] = integrate(q, qd, tau, T)
    return q_log, lam_log


def _rk4(accelerate):
    def integrate(q, qd, tau, h):
        a1, lam = accelerate(q, qd, tau)
        a2, _ = accelerate(q + 0.5 * h * qd, qd + 0.5 * h * a1, tau)
        v2 = qd + 0.5 * h * a1
        a3, _ = accelerate(q + 0.5 * h * v2, qd + 0.5 * h * a2, tau)
        v3 = qd + 0.5 * h * a2
        v4 = qd + h * a3
        a4, _ = accelerate(q + h * v3, v4, tau)
        return (q + h / 6.0 * (qd + 2.0 * v2 + 2.0 * v3 + v4),
                qd + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4), lam)
    return integrate


def pinocchio_arm():
    """The planar 3R arm of spec §3 as a Pinocchio model, from the physical link data.

    Joints rotate about z; the plane is (x, y) with gravity along -y; link i's centre of
    mass sits lc_i along the link (link 3 also d3 across it) and I_i is about it. The tool
    point is a frame l3 along link 3. Viscous friction is applied as a torque (Pinocchio's
    dynamics has none). Returns (model, data, tool frame id).
    """
    import pinocchio as pin
    from sensorless.robots import crs_a465 as crs

    model = pin.Model()
    model.gravity.linear = np.array([0.0, -crs.G0, 0.0])
    offsets = ((0.0, crs.D1, 0.0), (crs.L1, 0.0, 0.0), (crs.L2, 0.0, 0.0))
    coms = ((crs.COM_AXIAL[0], 0.0, 0.0), (crs.COM_AXIAL[1], 0.0, 0.0),
            (crs.COM_AXIAL[2], crs.COM_LATERAL_3, 0.0))
    joint = 0
    for i in range(3):
        joint = model.addJoint(joint, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array(offsets[i])),
                               f"joint{i + 1}")
        model.appendBodyToJoint(joint, pin.Inertia(crs.MASSES[i], np.array(coms[i]),
                                                   np.diag([0.0, 0.0, crs.INERTIAS[i]])),
                                pin.SE3.Identity())
    tool = model.addFrame(pin.Frame("tool", joint, pin.SE3(np.eye(3), np.array([crs.L3, 0.0, 0.0])),
                                    pin.FrameType.OP_FRAME))
    return model, model.createData(), tool


def _pinocchio_acceleration(scenario):
    import pinocchio as pin
    from sensorless.robots import crs_a465 as crs
    from sensorless.surfaces import InclinedLine

    model, data, tool = pinocchio_arm()
    surface = InclinedLine(scenario.surface.angle_deg, scenario.surface.offset).kernel_params()
    normal, offset = surface[:2], surface[2]
    alpha = scenario.plant.baumgarte
    D = np.diag(crs.VISCOUS)
    zero = np.zeros(3)
    world = pin.LOCAL_WORLD_ALIGNED

    def accelerate(q, qd, tau):
        """(qdd, lam): the constrained dynamics with Pinocchio's kinematics and KKT solve."""
        pin.forwardKinematics(model, data, q, qd, zero)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J_phi = normal @ pin.getFrameJacobian(model, data, tool, world)[:2]
        phi = normal @ data.oMf[tool].translation[:2] + offset
        phi_dot = J_phi @ qd
        # gamma: J_phi_dot qd with Baumgarte terms, so that J_phi qdd + gamma = 0 (spec §6)
        gamma = (normal @ pin.getFrameClassicalAcceleration(model, data, tool, world).linear[:2]
                 + 2.0 * alpha * phi_dot + alpha * alpha * phi)
        qdd = pin.forwardDynamics(model, data, q, qd, tau - D @ qd, J_phi[None, :],
                                  np.array([gamma]), 0.0)
        return qdd.copy(), float(data.lambda_c[0])

    return model, data, accelerate


def bench_pinocchio(repeats, reference) -> dict:
    try:
        import pinocchio as pin
    except ImportError:
        return {"skipped": "Pinocchio is not installed: pip install -e .[bench] (or pip install pin)"}
    from sensorless import CRSA465, ConstrainedPlant, InclinedLine

    scenario = _paper()
    model, data, accelerate = _pinocchio_acceleration(scenario)
    # sanity check: H and the constrained qdd and lam equal ours on random states
    robot = CRSA465()
    plant = ConstrainedPlant(robot, InclinedLine(scenario.surface.angle_deg, scenario.surface.offset),
                             baumgarte=scenario.plant.baumgarte)
    rng = np.random.default_rng(4)
    dH = dqdd = dlam = 0.0
    for _ in range(200):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd, tau = rng.normal(size=3), rng.normal(size=3) * 10.0
        H = pin.crba(model, data, q)
        H = np.triu(H) + np.triu(H, 1).T
        dH = max(dH, float(np.max(np.abs(H - robot.H(q)))))
        qdd, lam = accelerate(q, qd, tau)
        qdd_ours, lam_ours = plant.dynamics(q, qd, tau)
        dqdd = max(dqdd, float(np.max(np.abs(qdd - qdd_ours)) / max(1.0, np.max(np.abs(qdd_ours)))))
        dlam = max(dlam, abs(lam - lam_ours) / max(1.0, abs(lam_ours)))
    integrate = _rk4(accelerate)
    runs = []
    samples = time_calls(lambda: runs.append(_python_loop(scenario, integrate)), repeats)
    q_log, lam_log = runs[-1]
    return {"run_s": summary(samples),
            "sanity": {"max_abs_H_difference_kg_m2": dH, "max_relative_qdd_difference": dqdd,
                       "max_relative_lam_difference": dlam,
                       "closed_loop_max_abs_q_difference_rad": float(np.max(np.abs(q_log - reference.q))),
                       "closed_loop_max_abs_lam_difference_N": float(np.max(np.abs(lam_log - reference.lam)))}}


def bench_solve_ivp(repeats, reference, rtol=1e-3, atol=1e-6) -> dict:
    """solve_ivp (RK45, its default tolerances: the naive use) over each control period.

    Two right-hand sides: the library's public `ConstrainedPlant.dynamics` (what a user
    would call; it allocates per call), and, as solve_ivp's best case, the compiled
    `plant.contact_dynamics` kernel on preallocated arrays.
    """
    from scipy.integrate import solve_ivp

    from sensorless import ConstrainedPlant, CRSA465, InclinedLine
    from sensorless.plant import plant_params
    from sensorless.robots.crs_a465_plant import contact_dynamics  # the A465 on the line

    scenario = _paper()
    robot = CRSA465()
    geometry = InclinedLine(scenario.surface.angle_deg, scenario.surface.offset)
    plant = ConstrainedPlant(robot, geometry, baumgarte=scenario.plant.baumgarte)
    surface = geometry.kernel_params()
    params = plant_params(3, baumgarte=scenario.plant.baumgarte)
    p = robot.p_nominal
    qdd_out = np.zeros(3)

    def public(x, tau):
        return plant.dynamics(x[:3], x[3:], tau)

    def kernel(x, tau):
        lam = contact_dynamics(x[:3], x[3:], tau, p, surface, params, qdd_out)
        return qdd_out, lam

    out = {"method": "RK45", "rtol": rtol, "atol": atol}
    for name, dynamics in (("public_api", public), ("compiled_rhs", kernel)):
        evaluations = [0]

        def integrate(q, qd, tau, h, dynamics=dynamics, evaluations=evaluations):
            def rhs(t, x):
                evaluations[0] += 1
                return np.concatenate([x[3:], dynamics(x, tau)[0]])
            lam = dynamics(np.concatenate([q, qd]), tau)[1]
            x = solve_ivp(rhs, (0.0, h), np.concatenate([q, qd]), method="RK45", rtol=rtol,
                          atol=atol).y[:, -1]
            return x[:3].copy(), x[3:].copy(), lam

        runs = []
        samples = time_calls(lambda: runs.append(_python_loop(scenario, integrate)), repeats)
        q_log, lam_log = runs[-1]
        out[name] = {
            "run_s": summary(samples),
            "rhs_evaluations_per_step": evaluations[0] / (len(runs) * len(q_log)),
            "sanity": {"closed_loop_max_abs_q_difference_rad": float(np.max(np.abs(q_log - reference.q))),
                       "closed_loop_max_abs_lam_difference_N": float(np.max(np.abs(lam_log - reference.lam)))}}
    out["run_s"] = out["public_api"]["run_s"]
    return out


# --- (d) start-up --------------------------------------------------------------------------------

def _cli():
    script = Path(sys.executable).with_name("sensorless")
    return [str(script)] if script.exists() else [sys.executable, "-m", "sensorless"]


def bench_startup(warm_repeats, cold_repeats) -> dict:
    def run(env):
        out = Path(tempfile.mkdtemp(prefix="sensorless-bench-out-"))
        try:
            start = time.perf_counter()
            done = subprocess.run([*_cli(), "run", SCENARIO, "--out", str(out / "run")],
                                  env=env, capture_output=True, text=True)
            elapsed = time.perf_counter() - start
            if done.returncode or not (out / "run" / "timeseries.csv").exists():
                raise RuntimeError(f"sensorless run failed: {done.stderr[-2000:]}")
            return elapsed
        finally:
            shutil.rmtree(out, ignore_errors=True)

    env = dict(os.environ)
    run(env)  # make sure the default cache is warm
    warm = [run(env) for _ in range(warm_repeats)]
    cold = []
    for _ in range(cold_repeats):
        cache = tempfile.mkdtemp(prefix="sensorless-bench-cache-")
        try:
            cold.append(run({**env, "NUMBA_CACHE_DIR": cache}))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    return {"warm_s": summary(warm), "cold_s": summary(cold)}


# --- (e) per-step latency ----------------------------------------------------------------------

def bench_latency(calls) -> dict:
    """Latency of `RealtimeController.step` with its checks, and with the per-call budget
    timer on, interleaved to share the machine's state; and where it goes: the same
    compiled step called from a compiled loop (no Python), an empty Python method call and
    an empty compiled function called through the same entry point as `step`'s."""
    from numba import njit, types

    from sensorless import simulate
    from sensorless.native import entry_point
    from sensorless.realtime import _SAMPLE, RealtimeController, _realtime_step

    scenario = dataclasses.replace(_paper(), duration=math.ceil(calls / 1000.0))
    result = simulate(scenario)
    samples = [np.ascontiguousarray(q) for q in result.q[:calls]]
    times = [float(t) for t in result.t[:calls]]
    clock = time.perf_counter_ns

    def measure(make):
        warm = make()  # a throwaway controller loads the compiled code
        for k in range(1000):
            warm.step(times[k], samples[k])
        ctrl = make()
        step = ctrl.step
        latency = np.empty(len(samples))
        for k in range(len(samples)):
            start = clock()
            step(times[k], samples[k])
            latency[k] = clock() - start
        return latency

    @njit
    def compiled_loop(ts, qs, address, state):
        for k in range(ts.shape[0]):
            status = _realtime_step(ts[k], qs[k], address, state)
            if status != 0:
                return k
        return -1

    all_t, all_q = np.array(times), np.ascontiguousarray(result.q[:calls])

    def kernel_alone(count, chunk=100):
        """Per-call time of the compiled step from a compiled loop, timed per chunk of
        `chunk` consecutive calls: the median over chunks, comparable to the median per
        call from Python (a single timing of the whole run would count every preemption
        of a shared machine)."""
        ctrl = RealtimeController(scenario)
        state = ctrl._record.type_ref.instance_type
        per_call = []
        for k0 in range(0, count - chunk + 1, chunk):
            ts, qs = all_t[k0:k0 + chunk], all_q[k0:k0 + chunk]
            start = clock()
            failed = compiled_loop(ts, qs, ctrl._address, state)
            per_call.append((clock() - start) / chunk)
            assert failed == -1
        return float(np.median(per_call))

    @njit
    def empty(t, q, address, state):
        return 0

    class Empty:
        def __init__(self, tau):
            self._tau = tau

        def step(self, t, q):
            return self._tau

    def floor(kind):
        ctrl = RealtimeController(scenario)
        entry = entry_point(empty, (types.float64, _SAMPLE, types.intp,
                                    ctrl._record.type_ref))
        address = ctrl._address
        method = Empty(ctrl.tau_commanded).step
        latency = np.empty(len(samples))
        for k in range(len(samples)):
            if kind == "method":
                start = clock()
                method(times[k], samples[k])
            else:
                start = clock()
                entry(times[k], samples[k], address, None)
            latency[k] = clock() - start
        return latency

    kernel_alone(1000)  # compiles the loop
    variants_ = {"checked": lambda: measure(lambda: RealtimeController(scenario)),
                 "checked_with_budget": lambda: measure(
                     lambda: RealtimeController(scenario, budget=1e-3)),
                 "empty_method": lambda: floor("method"),
                 "empty_compiled_call": lambda: floor("entry")}
    runs = {name: [] for name in variants_}
    kernel = []
    for _ in range(3):  # interleaved rounds
        for name, run in variants_.items():
            runs[name].append(run())
        kernel.append(kernel_alone(len(samples)))
    overhead = np.median([-(clock() - clock()) for _ in range(10000)])
    out = {"calls": len(samples), "rounds": 3, "clock_overhead_us": float(overhead) / 1e3,
           "compiled_step_in_compiled_loop_us": float(np.median(kernel)) / 1e3,
           "compiled_step_chunk": 100,
           "compiled_step_rounds_us": [k / 1e3 for k in kernel]}
    for name, rounds in runs.items():
        latency = np.concatenate(rounds)
        out[name] = {"median_us": float(np.median(latency)) / 1e3,
                     "p99_us": float(np.percentile(latency, 99)) / 1e3,
                     "p999_us": float(np.percentile(latency, 99.9)) / 1e3,
                     "max_us": float(latency.max()) / 1e3, "mean_us": float(latency.mean()) / 1e3}
    out.update(out["checked"])  # the headline figures: the step as shipped
    out["python_share_us"] = out["median_us"] - out["compiled_step_in_compiled_loop_us"]
    out["baseline_unavailable"] = ("the frozen d33dc3e step needs the loop of before issue 11; "
                                   "compare with the 0.90 us measured at d33dc3e")
    return out


# --- (h) MuJoCo plant --------------------------------------------------------------------------

def bench_mujoco(repeats, reference) -> dict:
    """paper-fig2-3 with plant.engine = "mujoco" (4 MuJoCo RK4 steps per period, observer
    and controller compiled through the per-step API), end to end like simulate(), against
    simulate() on the compiled plant, timed in alternation in this run."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return {"skipped": "mujoco not installed (pip install -e .[mujoco])"}
    from sensorless import scenarios, simulate

    scenario = scenarios.load(SCENARIO, ["plant.engine=mujoco"])
    builtin = scenarios.load(SCENARIO)
    simulate(scenario)  # compiled code and MuJoCo loaded
    mj, ours = [], []
    for _ in range(repeats):
        mj += time_calls(lambda: simulate(scenario), 1, warmup=0)
        ours += time_calls(lambda: simulate(builtin), 1, warmup=0)
    result = simulate(scenario)
    return {"mujoco_s": summary(mj), "builtin_s": summary(ours),
            "ratio": float(np.median(mj) / np.median(ours)),
            "substeps": scenario.plant.mujoco.substeps,
            "sanity": {"max_abs_q_difference_rad": float(np.max(np.abs(result.q - reference.q))),
                       "max_abs_lam_difference_N": float(np.max(np.abs(result.lam - reference.lam)))},
            "panda": bench_mujoco_urdf(repeats)}


def bench_mujoco_urdf(repeats) -> dict:
    """panda-table-circle (a URDF arm, 7 joints, on a MuJoCo plane; 10 s at 1 kHz) with
    plant.engine = "mujoco" against simulate() on the compiled plant, in alternation, in
    process CPU time (a busy host's other processes do not count)."""
    from sensorless import scenarios, simulate

    try:
        scenario = scenarios.load("panda-table-circle", ["plant.engine=mujoco"])
        builtin = scenarios.load("panda-table-circle")
        reference = simulate(builtin)  # compiled code loaded
    except Exception as e:  # noqa: BLE001 - no Pinocchio or example-robot-data
        return {"skipped": f"panda-table-circle needs pip install -e .[urdf] ({e})"}
    result = simulate(scenario)

    def cpu(fn):
        start = time.process_time()
        fn()
        return time.process_time() - start

    mj, ours = [], []
    for _ in range(repeats):
        mj.append(cpu(lambda: simulate(scenario)))
        ours.append(cpu(lambda: simulate(builtin)))
    return {"mujoco_cpu_s": summary(mj), "builtin_cpu_s": summary(ours),
            "ratio": float(np.median(mj) / np.median(ours)),
            "sanity": {"max_abs_q_difference_rad": float(np.max(np.abs(result.q - reference.q))),
                       "max_abs_lam_difference_N": float(np.max(np.abs(result.lam - reference.lam)))}}


# --- (f) batch -------------------------------------------------------------------------------------

def variants(count, duration=None):
    """`count` paper-fig2-3 variants: seeded 5 % model error of p_hat(0) and +-10 % K_d."""
    from sensorless.config import ModelErrorConfig

    base = _paper()
    if duration is not None:
        base = dataclasses.replace(base, duration=duration)
    for i in range(count):
        scale = np.random.default_rng(i).uniform(0.9, 1.1, 3)
        yield dataclasses.replace(
            base, name=f"variant-{i}", model_error=ModelErrorConfig(relative=0.05, seed=i),
            controller=dataclasses.replace(base.controller,
                                           K_d=tuple(float(k) for k in np.array(base.controller.K_d) * scale)))


def bench_batch(count, repeats) -> dict:
    import numba

    from sensorless.batch import simulate_batch

    members = list(variants(count))
    simulate_batch(members[:2], keep="metrics")  # load the compiled code
    out = {"scenarios": count}
    for threads in (1, 2):
        samples = time_calls(lambda: simulate_batch(members, keep="metrics", threads=threads),
                             repeats, warmup=0)
        rate = [count / s for s in samples]
        out[f"threads_{threads}"] = {"scenarios_per_s": summary(rate), "run_s": summary(samples)}
    rows = simulate_batch(members, keep="metrics")
    out["complete"] = int(np.sum(rows.complete))
    out["threading_layer"] = numba.threading_layer()
    return out


def _status_mb(field):
    """A memory figure of this process from /proc/self/status (Linux), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def memory_child(count, duration, trace):
    """Run in a fresh process: peak memory of a keep="metrics" batch of `count` members.

    trace=False: peak RSS, with nothing else in the process. trace=True: the Python heap's
    peak by tracemalloc, whose own bookkeeping (a trace per live block) inflates the RSS,
    so the two are measured in separate processes.
    """
    import tracemalloc

    from sensorless.batch import simulate_batch

    simulate_batch(list(variants(2, duration)), keep="metrics")  # imports and compiled code
    gc.collect()
    before = _status_mb("VmRSS")
    if trace:
        tracemalloc.start()
    start = time.perf_counter()
    rows = simulate_batch(variants(count, duration), keep="metrics")
    elapsed = time.perf_counter() - start
    out = {"scenarios": count, "duration_s": duration, "run_s": elapsed,
           "complete": int(np.sum(rows.complete))}
    if trace:
        out["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
    else:
        # VmHWM, the peak RSS of this address space: getrusage's maxrss would include the
        # parent's resident set at fork time, which Linux carries across exec
        peak = _status_mb("VmHWM")
        if not math.isfinite(peak):
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        out.update(rss_before_mb=before, peak_rss_mb=peak, peak_rss_growth_mb=peak - before)
    json.dump(out, sys.stdout)


def _memory_child(count, duration, trace):
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--memory-child",
                           str(count), str(duration), str(int(trace))],
                          capture_output=True, text=True, cwd=ROOT)
    if done.returncode:
        raise RuntimeError(f"memory child failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout)


def bench_batch_memory(count, duration, trace=True) -> dict:
    """Peak RSS of `count` members (untraced process) and, if `trace`, the heap's peak."""
    out = _memory_child(count, duration, trace=False)
    if trace:
        out["tracemalloc_peak_mb"] = _memory_child(count, duration, trace=True)[
            "tracemalloc_peak_mb"]
    return out


# --- report ----------------------------------------------------------------------------------

def _ms(s):
    return f"{s['median'] * 1e3:.2f} ms ({s['min'] * 1e3:.2f}-{s['max'] * 1e3:.2f})"


def _s(s):
    return f"{s['median']:.2f} s ({s['min']:.2f}-{s['max']:.2f})"


def table(results) -> str:
    rows = []
    a = results["compiled"]
    base = a["closed_loop_s"]["median"]
    rows.append(("(a) compiled closed loop, paper-fig2-3, 1 thread", _ms(a["closed_loop_s"]),
                 f"{a['per_step_ns']:.0f} ns/step", "1"))
    rows.append(("    simulate() end to end (prepare + loop + Result)", _ms(a["simulate_s"]), "", ""))
    for key, label in (("pinocchio", "(b) Pinocchio plant (RK4) + per-step API, Python loop"),
                       ("solve_ivp", "(c) solve_ivp plant (RK45, public dynamics) + per-step API")):
        b = results.get(key)
        if b is None:
            continue
        if "skipped" in b:
            rows.append((label, "skipped", b["skipped"], ""))
        else:
            sanity = b["sanity"] if key == "pinocchio" else b["public_api"]["sanity"]
            detail = (f"H within {sanity['max_abs_H_difference_kg_m2']:.0e}, qdd and lam within "
                      f"{max(sanity['max_relative_qdd_difference'], sanity['max_relative_lam_difference']):.0e} "
                      "relative; " if key == "pinocchio" else
                      f"{b['public_api']['rhs_evaluations_per_step']:.0f} RHS evaluations per period; ")
            detail += (f"closed loop within {sanity['closed_loop_max_abs_q_difference_rad']:.0e} rad "
                       "of simulate")
            rows.append((label, _s(b["run_s"]), detail, f"{b['run_s']['median'] / base:.0f}x slower"))
            if key == "solve_ivp":
                best = b["compiled_rhs"]["run_s"]
                rows.append(("    same, compiled right-hand side (solve_ivp's best case)", _s(best),
                             "", f"{best['median'] / base:.0f}x slower"))
    if "startup" in results:
        d = results["startup"]
        rows.append(("(d) fresh `sensorless run paper-fig2-3`, warm cache", _s(d["warm_s"]), "", ""))
        rows.append(("    same, cold cache (empty NUMBA_CACHE_DIR)", _s(d["cold_s"]), "", ""))
    if "latency" in results:
        e = results["latency"]
        per_step_us = results["compiled"]["per_step_ns"] / 1e3
        rows.append((f"(e) per-step API latency, {e['calls']} calls",
                     f"median {e['median_us']:.2f} us", f"p99 {e['p99_us']:.2f}, p99.9 "
                     f"{e['p999_us']:.2f}, max {e['max_us']:.0f} us",
                     f"{e['median_us'] / per_step_us:.2f}x (a)'s step"))
        rows.append(("    same, per-call budget timer on",
                     f"median {e['checked_with_budget']['median_us']:.2f} us",
                     f"p99 {e['checked_with_budget']['p99_us']:.2f}, p99.9 "
                     f"{e['checked_with_budget']['p999_us']:.2f} us",
                     f"{e['checked_with_budget']['median_us'] / per_step_us:.2f}x"))
        rows.append(("    its compiled call alone, from a compiled loop",
                     f"{e['compiled_step_in_compiled_loop_us']:.2f} us", "observer + controller "
                     "+ checks + drive model", f"{e['compiled_step_in_compiled_loop_us'] / per_step_us:.2f}x"))
        rows.append(("    an empty Python method call, same loop",
                     f"median {e['empty_method']['median_us']:.2f} us", "", ""))
        rows.append(("    an empty compiled function through step's entry point",
                     f"median {e['empty_compiled_call']['median_us']:.2f} us", "", ""))
    if "mujoco" in results:
        h = results["mujoco"]
        if "skipped" in h:
            rows.append(("(h) MuJoCo plant, paper-fig2-3", "skipped", h["skipped"], ""))
        else:
            rows.append((f"(h) MuJoCo plant ({h['substeps']} RK4 steps/period) + per-step API",
                         _s(h["mujoco_s"]),
                         f"q within {h['sanity']['max_abs_q_difference_rad']:.0e} rad, lam within "
                         f"{h['sanity']['max_abs_lam_difference_N']:.2f} N of ours",
                         f"{h['ratio']:.0f}x simulate() ({_ms(h['builtin_s'])})"))
            u = h["panda"]
            if "skipped" in u:
                rows.append(("(h) MuJoCo plant, panda-table-circle", "skipped", u["skipped"], ""))
            else:
                rows.append(("(h) MuJoCo plant, panda-table-circle (CPU time)", _s(u["mujoco_cpu_s"]),
                             f"q within {u['sanity']['max_abs_q_difference_rad']:.0e} rad, lam within "
                             f"{u['sanity']['max_abs_lam_difference_N']:.2f} N of ours",
                             f"{u['ratio']:.1f}x simulate() ({_ms(u['builtin_cpu_s'])})"))
    if "batch" in results:
        f = results["batch"]
        one = f["threads_1"]["scenarios_per_s"]
        two = f["threads_2"]["scenarios_per_s"]
        rows.append((f"(f) batch, {f['scenarios']} paper-length variants, 1 thread",
                     f"{one['median']:.0f} /s ({one['min']:.0f}-{one['max']:.0f})", "", ""))
        rows.append(("    same, 2 threads", f"{two['median']:.0f} /s ({two['min']:.0f}-{two['max']:.0f})",
                     "", f"{two['median'] / one['median']:.2f}x 1 thread"))
    for key in ("batch_memory", "batch_memory_short"):
        if key not in results:
            continue
        m = results[key]
        rows.append((f"    {m['scenarios']} x {m['duration_s']:g} s runs, keep='metrics': peak memory",
                     f"{m['peak_rss_mb']:.0f} MB RSS", f"+{m['peak_rss_growth_mb']:.0f} MB over the "
                     f"{m['rss_before_mb']:.0f} MB process before it; "
                     + (f"Python heap peak {m['tracemalloc_peak_mb']:.0f} MB (traced in a separate "
                        "run); " if "tracemalloc_peak_mb" in m else "")
                     + f"{m['run_s']:.0f} s", ""))
    if "lower_bound" in results:
        g = results["lower_bound"]
        c = g["grouped_per_step"]
        rows.append(("(g) arithmetic lower bound of one step",
                     f"{g['bound_ns_per_step']:.0f} ns/step",
                     f"{c['add_mul']:.0f} add/mul/cmp, {c['div']:.0f} div, {c['hypot']:.0f} hypot at "
                     f"{g['scalar_gflops']:.1f} Gop/s = {g['arithmetic_ns_per_step']:.0f} ns; "
                     f"{c['sin_cos_pair']:.0f} sin+cos pairs = {g['transcendental_ns_per_step']:.0f} ns",
                     f"ours = {g['ratio']:.2f}x bound ({g['ratio_to_strict_floor']:.2f}x the larger part)"))
    width = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [" | ".join(cell.ljust(w) for cell, w in zip(r, width)).rstrip() for r in rows]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, smaller batches")
    parser.add_argument("--out", default=str(HERE / "results.json"), help="JSON output path")
    parser.add_argument("--skip", default="", help="comma-separated: lower_bound,pinocchio,solve_ivp,"
                                                   "startup,latency,mujoco,batch,memory")
    parser.add_argument("--memory-child", nargs=3, metavar=("COUNT", "DURATION", "TRACE"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        memory_child(int(args.memory_child[0]), float(args.memory_child[1]),
                     bool(int(args.memory_child[2])))
        return 0
    skip = set(filter(None, args.skip.split(",")))
    quick = args.quick
    from sensorless import simulate

    results = {"machine": machine(), "quick": quick}
    reference = simulate(_paper())

    def section(name, fn):
        print(f"... {name}", file=sys.stderr, flush=True)
        results[name] = fn()

    section("compiled", lambda: bench_compiled(10 if quick else 30))
    if "lower_bound" not in skip:
        # opcount.py runs the loop with NUMBA_DISABLE_JIT=1, which the kinds-as-parameters
        # loop of issue 11 no longer supports (its generic kernels dispatch only compiled)
        section("lower_bound", lambda: bench_lower_bound(results["compiled"]["per_step_ns"]))
    if "pinocchio" not in skip:
        section("pinocchio", lambda: bench_pinocchio(1 if quick else 3, reference))
    if "solve_ivp" not in skip:
        section("solve_ivp", lambda: bench_solve_ivp(1 if quick else 3, reference))
    if "startup" not in skip:
        section("startup", lambda: bench_startup(2 if quick else 5, 1 if quick else 2))
    if "latency" not in skip:
        section("latency", lambda: bench_latency(100_000))
    if "mujoco" not in skip:
        section("mujoco", lambda: bench_mujoco(1 if quick else 3, reference))
    if "batch" not in skip:
        section("batch", lambda: bench_batch(50 if quick else 200, 2 if quick else 3))
    if "memory" not in skip:
        # the same 10,000 members at two run lengths: keep="metrics" memory must not grow
        section("batch_memory_short", lambda: bench_batch_memory(2_000 if quick else 10_000, 1.0))
        if not quick:
            # the heap is the same at both lengths; traced once, at 1 s
            section("batch_memory", lambda: bench_batch_memory(10_000, 10.0, trace=False))
    results["machine"]["load_average_at_end"] = os.getloadavg()
    text = table(results)
    print(text)
    results["table"] = text
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"written: {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
